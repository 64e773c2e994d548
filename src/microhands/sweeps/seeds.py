"""``microhands reproduce … --seeds N``: each experiment over N seeds, pass rates per claim.

Each experiment is a sweep with no varied parameter (``base: expK``, ``seeds: N``,
``measures: [claims]``) into ``<out>/<stem>_seeds/``, all on one Dask cluster; ``<out>/report.md``
gathers, per experiment, each claim's pass rate, median and worst value over the seeds. The
seeds are spawned from the experiment's own seed, so the packaged single-seed run is not one of
them.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from microhands.experiments.measures import CLAIM_PASS_RATE
from microhands.experiments.registry import get_experiment
from microhands.storage.atomic import write_atomically
from microhands.sweeps.engine import open_client
from microhands.sweeps.pipeline import SweepOutcome, execute_sweep
from microhands.sweeps.results import claim_statistics, claim_table
from microhands.sweeps.spec import SweepPlan, plan_sweep


@dataclass(frozen=True, kw_only=True)
class SeedsReport:
    """What :func:`reproduce_over_seeds` wrote."""

    outcomes: dict[str, SweepOutcome]
    report: Path
    summary: Path
    wall_time_s: float


def seed_plan(name: str, plant: str, seeds: int) -> SweepPlan:
    """The sweep of experiment ``name`` over ``seeds`` seeds."""
    text = f"base: {name}\nplant: {plant}\nseeds: {seeds}\nmeasures: [claims, success]\n"
    return plan_sweep(text, source=f"{name} over {seeds} seeds")


def reproduce_over_seeds(
    names: Sequence[str],
    plant: str,
    seeds: int,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> SeedsReport:
    """Run each experiment of ``names`` over ``seeds`` seeds; write ``report.md``."""
    start = time.perf_counter()
    out = Path(out_dir)
    plans = {name: seed_plan(name, plant, seeds) for name in names}
    outcomes = {}
    first = next(iter(plans.values()))
    with open_client(workers, scheduler, first.scenario_data(0, 0)) as client:
        for name, plan in plans.items():
            stem = name if plant == "contact" else f"{name}_{plant}"
            folder = out / f"{stem}_seeds"
            folder.mkdir(exist_ok=True)
            outcomes[stem] = execute_sweep(plan, folder, progress=progress, client=client)
    wall = time.perf_counter() - start
    lines = [
        f"# The paper's experiments over {seeds} seeds",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M:%S %Z')}; {plant} plant; wall time "
        f"{wall:.1f} s. Each claim is measured from each run's result, as in the single-seed "
        "report; the seeds are spawned from each experiment's own seed. Per experiment, the "
        "data are in `<stem>_seeds/sweep.nc`.",
        "",
    ]
    summary: dict[str, object] = {
        "generated": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "seeds": seeds,
        "plant": plant,
        "met_at_pass_rate": CLAIM_PASS_RATE,
        "experiments": [],
    }
    for stem, outcome in outcomes.items():
        dataset = outcome.dataset
        experiment = get_experiment(stem.split("_")[0])
        status = dataset["status"].values
        every = int(dataset["success"].sum()) if "success" in dataset else 0
        lines += [
            f"## {stem}: {experiment.title}",
            "",
            f"Paper ({experiment.figures}): {experiment.paper_outcome}.",
            "",
            f"{int((status == 'done').sum())} of {status.size} runs done; every claim passes in "
            f"{every} of them. Details: [`{stem}_seeds/report.md`]({stem}_seeds/report.md).",
            "",
        ]
        stats = claim_statistics(dataset, {}) if "claim" in dataset.dims else []
        if stats:
            met = sum(s["met"] for s in stats)
            lines += [f"{met} of {len(stats)} claims met (pass in ≥ {CLAIM_PASS_RATE:.0%} of the "
                      "seeds).", "", *claim_table(dataset, {}), ""]  # fmt: skip
        summary["experiments"].append({  # type: ignore[attr-defined]
            "stem": stem, "runs": int(status.size), "done": int((status == "done").sum()),
            "every_claim_passed": every, "claims": [_json_ready(s) for s in stats],
        })  # fmt: skip
    text = "\n".join(lines) + "\n"
    report = write_atomically(out / "report.md", lambda t: Path(t).write_text(text, "utf-8"))
    body = json.dumps(summary, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    summary_path = write_atomically(
        out / "summary.json", lambda t: Path(t).write_text(body, "utf-8")
    )
    return SeedsReport(outcomes=outcomes, report=report, summary=summary_path, wall_time_s=wall)


def _json_ready(stats: dict[str, object]) -> dict[str, object]:
    """Non-finite numbers as strings (``"nan"``), so the JSON is strict."""
    return {k: (str(v) if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in stats.items()}  # fmt: skip
