"""Sweeps: the sweep file, seeds, the Dataset and report, and the Dask engine (determinism,
resume, a killed worker, a failing task, per-worker numba caches)."""

from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from typer.testing import CliRunner

from microhands.cli import app
from microhands.errors import ScenarioError
from microhands.sweeps.engine import done_record, sweep_tasks
from microhands.sweeps.pipeline import execute_sweep
from microhands.sweeps.results import assemble
from microhands.sweeps.spec import plan_sweep, set_path, spawn_seeds
from microhands.sweeps.task import run_task

# exp1 cut to 1.5 s: the paper's controller, contact plant, Brownian motion; ~0.1 s per run
SHORT = """
base: exp1
vary:
  controller.k_q: [5.0e-4, 1.0e-3]
  timing.duration_s: [{duration}]
seeds: {seeds}
measures: [claims, success, escapes, min_inter_hand_distance_um, time_to_region_s]
"""


@pytest.fixture(scope="module", autouse=True)
def numba_cache(tmp_path_factory: pytest.TempPathFactory):
    """Workers' numba caches in a folder of this test module (compiled once for all tests)."""
    root = tmp_path_factory.mktemp("numba-workers")
    previous = os.environ.get("MICROHANDS_NUMBA_CACHE")
    os.environ["MICROHANDS_NUMBA_CACHE"] = str(root)
    yield root
    if previous is None:
        os.environ.pop("MICROHANDS_NUMBA_CACHE", None)
    else:
        os.environ["MICROHANDS_NUMBA_CACHE"] = previous


def _plan(duration: float = 1.5, seeds: int = 3):
    return plan_sweep(SHORT.format(duration=duration, seeds=seeds), source="test.yaml")


def _serial(plan) -> dict[str, dict]:
    """Every task run in this process, no Dask: the reference."""
    return {t.key: done_record(run_task(t)) for t in sweep_tasks(plan)}


def _measures(records: dict[str, dict]) -> dict[str, str]:
    """Each task's measures and claims as JSON text: equal text is equal bits (floats are
    written by repr, which round-trips exactly; NaN as NaN)."""
    return {k: json.dumps([r["measures"], r["claims"]], sort_keys=True) for k, r in records.items()}


# --- the sweep file ----------------------------------------------------------------------------


def test_grid_is_the_product_in_file_order_and_every_point_is_a_valid_scenario() -> None:
    text = (
        "base: exp1\nvary:\n  controller.k_q: [1.0e-4, 2.0e-4, 3.0e-4]\n"
        "  rig.trap.power_W: [0.05, 0.1]\n"
    )
    plan = plan_sweep(text, source="grid.yaml")
    assert plan.shape == (3, 2)
    assert plan.point_values(1) == (1.0e-4, 0.1)
    assert plan.point_values(4) == (3.0e-4, 0.05)
    assert plan.points[4]["controller"]["k_q"] == 3.0e-4
    assert plan.points[4]["rig"]["trap"]["power_W"] == 0.05
    assert plan.measures == ("claims",)  # an experiment's default
    assert plan.n_tasks == 6


def test_seeds_come_from_seed_sequence_spawn() -> None:
    assert spawn_seeds(7, 5)[:3] == spawn_seeds(7, 3)  # seed j does not depend on the count
    assert spawn_seeds(7, 3) != spawn_seeds(8, 3)
    assert len(set(spawn_seeds(7, 1000))) == 1000
    plan = plan_sweep("base: exp1\nseeds: 4\n", source="s.yaml")
    assert plan.root_seed == 1  # exp1's own seed
    assert plan.seeds == spawn_seeds(1, 4)
    assert plan.scenario_data(0, 2)["seed"] == plan.seeds[2]
    expected = np.random.SeedSequence(1).spawn(4)[2].generate_state(1, dtype=np.uint64)[0] >> 1
    assert plan.seeds[2] == int(expected)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "base: exp1\nvary: {controller.k_q: [-1.0]}\n",
            "vary controller.k_q=-1.0: controller.k_q: must be > 0",
        ),
        ("base: exp1\nvary: {controller.nope: [1]}\n", "controller.nope: unknown key"),
        ("base: exp1\nvary: {objects.5.radius_um: [1]}\n", "is not an index of a list of 2"),
        ("base: exp1\nvary: {seed: [1, 2]}\n", "plant and seed are not varied"),
        ("base: exp1\nseeds: 0\n", "seeds: must be >= 1"),
        ("base: exp1\nmeasures: [nope]\n", "unknown measure 'nope'"),
        ("base: exp1\nsurprise: 1\n", "surprise: unknown key"),
        ("base: nothere.yaml\n", "neither a packaged experiment"),
        ("base: exp1\nvary: {timing.duration_s: []}\n", "must have at least 1 item"),
        ("- just a list\n", "not a sweep file"),
        (
            "base: exp1\nseeds: 100000\nvary: {timing.duration_s: [1,2,3,4,5,6,7,8,9,10,11]}",
            "more than 1000000",
        ),
    ],
)
def test_bad_sweep_files_give_one_line(text: str, message: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        plan_sweep(text, source="bad.yaml")
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


def test_set_path_walks_sections_and_lists() -> None:
    data = {"objects": [{"radius_um": 4.0}], "controller": {"kind": "paper"}}
    set_path(data, "objects.0.radius_um", 3.0)
    set_path(data, "controller.stage.sigma_per_s", 2.0)
    assert data == {"objects": [{"radius_um": 3.0}],
                    "controller": {"kind": "paper", "stage": {"sigma_per_s": 2.0}}}  # fmt: skip
    with pytest.raises(KeyError):
        set_path(data, "controller.kind.deeper", 1)


# --- Dataset and report from records (no Dask) --------------------------------------------------


def test_dataset_pass_rates_medians_and_worst(tmp_path: Path) -> None:
    plan = plan_sweep(
        "base: exp1\nvary: {controller.k_q: [1.0e-4, 2.0e-4]}\nseeds: 3\n", source="d.yaml"
    )
    tasks = sweep_tasks(plan)

    def claim(value, passed):
        return {"name": "gap", "measured": value, "threshold": "≥ 8 µm", "passed": passed,
                "unit": "µm", "op": "≥", "limit": 8.0}  # fmt: skip

    values = [8.5, 7.0, 9.0, 8.1, "never", 8.2]
    records = {t.key: {"key": t.key, "point": t.point, "seed_index": t.seed_index, "status": "done",
                       "measures": {}, "claims": [claim(v, v != "never" and v >= 8)],
                       "wall_time_s": 1.0, "error": ""}
               for t, v in zip(tasks, values, strict=True)}  # fmt: skip
    ds = assemble(plan, tasks, records)
    rate = ds["claim_passed"].mean("seed").values[:, 0]
    assert rate.tolist() == [2 / 3, 2 / 3]
    assert ds["claim_value"].values[0, :, 0].tolist() == [8.5, 7.0, 9.0]
    assert math.isnan(ds["claim_value"].values[1, 1, 0])  # a word is not a number
    from microhands.sweeps.results import claim_table

    rows = claim_table(ds, {"controller.k_q": 0})
    assert "| gap | ≥ 8 µm | 2/3 (67%) | 8.5 µm | 7 µm | **no** |" in rows
    rows = claim_table(ds, {"controller.k_q": 1})
    assert "no value in a run" in rows[-1]


# --- the engine on Dask -------------------------------------------------------------------------


def test_same_measures_whatever_the_workers_and_equal_to_a_serial_run(tmp_path: Path) -> None:
    plan = _plan(seeds=2)  # four tasks: two for each of two workers
    reference = _measures(_serial(plan))
    runs = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        out.mkdir()
        outcome = execute_sweep(plan, out, workers=workers, progress=False)
        assert outcome.run.failed == 0 and outcome.run.ran == plan.n_tasks
        runs.append(_measures(outcome.run.records))
        ds = xr.open_dataset(out / "sweep.nc")
        assert set(ds["status"].values.ravel()) == {"done"}
        assert ds.sizes == {"controller.k_q": 2, "timing.duration_s": 1, "seed": 2, "claim": 6}
        ds.close()
    assert runs[0] == reference
    assert runs[1] == reference  # bit-identical: JSON keeps every float exactly
    assert len(set(reference.values())) == plan.n_tasks  # the seeds and points differ


def test_rerun_skips_what_is_done_and_reruns_what_is_missing(tmp_path: Path) -> None:
    plan = _plan(seeds=2)
    first = execute_sweep(plan, tmp_path, workers=1, progress=False)
    assert first.run.ran == 4
    again = execute_sweep(plan, tmp_path, workers=1, progress=False)
    assert (again.run.ran, again.run.skipped) == (0, 4)
    victim = sorted((tmp_path / "tasks").glob("*.json"))[1]
    victim.unlink()
    third = execute_sweep(plan, tmp_path, workers=1, progress=False)
    assert (third.run.ran, third.run.skipped) == (1, 3)
    assert _measures(third.run.records) == _measures(first.run.records)
    assert not list(tmp_path.glob("tasks/.*.tmp"))  # no temporary file left behind


def test_a_killed_worker_loses_and_duplicates_nothing(tmp_path: Path) -> None:
    plan = _plan(duration=4.0, seeds=3)  # six runs of ~0.4 s
    reference = _measures(_serial(plan))
    killed: list[int] = []

    def kill_a_busy_worker(client) -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            busy = [w for w, keys in client.processing().items() if keys]
            if busy:
                pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.05)

    outcome = execute_sweep(plan, tmp_path, workers=2, progress=False, on_client=kill_a_busy_worker)
    assert killed, "no worker was busy"
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)  # that process is gone
    assert outcome.run.failed == 0
    assert len(list((tmp_path / "tasks").glob("*.json"))) == plan.n_tasks
    assert _measures(outcome.run.records) == reference


def test_a_task_that_raises_is_recorded_and_the_sweep_goes_on(tmp_path: Path) -> None:
    # k_q = 1e308 without saturation overflows to a non-finite trap command: SimulationError
    text = ("base: exp1\nvary:\n  controller.k_q: [5.0e-4, 1.0e308]\n"
            "  controller.max_hand_speed_um_s: [null]\n  controller.max_trap_offset_um: [null]\n"
            "  timing.duration_s: [0.5]\nseeds: 2\nmeasures: [success, escapes]\n")  # fmt: skip
    plan = plan_sweep(text, source="fail.yaml")
    outcome = execute_sweep(plan, tmp_path, workers=2, progress=False)
    status = outcome.dataset["status"].values.reshape(2, 2)
    assert status.tolist() == [["done", "done"], ["failed", "failed"]]
    errors = outcome.dataset["error"].values.reshape(2, 2)
    assert all("SimulationError" in e and "non-finite" in e for e in errors[1])
    assert np.isnan(outcome.dataset["success"].values.reshape(2, 2)[1]).all()
    assert "## Failed runs" in (tmp_path / "report.md").read_text()


def test_every_worker_has_its_own_warm_numba_cache(tmp_path: Path, numba_cache: Path) -> None:
    from microhands.sweeps.engine import open_client

    plan = _plan(seeds=1)

    def where() -> tuple[str, list[str]]:
        import numba

        from microhands.physics import contact_plant

        return numba.config.CACHE_DIR, [str(contact_plant._advance_substeps._cache._cache_path)]

    with open_client(2, None, plan.scenario_data(0, 0)) as client:
        client.wait_for_workers(2)
        found = client.run(where)
    dirs = {d for d, _ in found.values()}
    assert len(dirs) == 2
    for directory, paths in found.values():
        assert Path(directory).parent == numba_cache
        assert paths[0].startswith(directory)
        assert list(Path(directory).rglob("*.nbi")), "warm-up compiled nothing into the cache"


# --- command line ------------------------------------------------------------------------------


def test_cli_sweep_bad_file_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: exp1\nvary: {controller.k_q: [0]}\n")
    result = CliRunner().invoke(app, ["sweep", str(bad), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert result.output.strip().startswith("error: ")
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_cli_sweep_keeps_results_and_reports(tmp_path: Path) -> None:
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: exp1\nvary: {timing.duration_s: [0.5, 1.0]}\nseeds: 2\n"
                     "measures: [claims, escapes]\nkeep_results: true\n")  # fmt: skip
    result = CliRunner().invoke(
        app, ["sweep", str(sweep), "--out", str(tmp_path / "o"), "--workers", "2"]
    )
    assert result.exit_code == 0, result.output
    assert "4 runs: 4 run now, 0 done before, 0 failed" in result.output
    kept = sorted((tmp_path / "o" / "results").glob("*.nc"))
    assert len(kept) == 4
    with xr.open_dataset(kept[0]) as ds:
        assert ds.attrs["plant"] == "contact"
    report = (tmp_path / "o" / "report.md").read_text()
    assert "## timing.duration_s = 0.5" in report and "pass_rates.png" in report
    assert (tmp_path / "o" / "pass_rates.png").stat().st_size > 0


def test_reproduce_over_seeds_reports_pass_rates(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["reproduce", "exp1", "--seeds", "2", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    report = (tmp_path / "report.md").read_text()
    assert "# The paper's experiments over 2 seeds" in report
    assert "| objects inside the region by 17 s | ≤ 17 s |" in report
    assert "/2 (" in report
    with xr.open_dataset(tmp_path / "exp1_seeds" / "sweep.nc") as ds:
        assert ds.sizes["seed"] == 2 and set(ds["status"].values.ravel()) == {"done"}
        rates = ds["claim_passed"].mean("seed").values
    summary = json.loads((tmp_path / "summary.json").read_text())
    (entry,) = summary["experiments"]
    assert entry["stem"] == "exp1" and entry["runs"] == 2
    assert [c["pass_rate"] for c in entry["claims"]] == rates.tolist()
    assert all(c["met"] == (c["pass_rate"] >= 0.95) for c in entry["claims"])


@pytest.mark.parametrize(
    ("op", "limit", "worst"),
    [("≤", 17.0, 9.0), ("<", 0.05, 9.0), ("≥", 8.15, 1.0), (">", 0.5, 1.0), ("=", 0.0, 9.0),
     ("±", 6.0, 1.0)],
)  # fmt: skip
def test_worst_value_is_the_far_side_of_the_pass_condition(op: str, limit: float, worst: float):
    from microhands.experiments.measures import worst_value

    assert worst_value(np.array([3.0, 1.0, 9.0, 5.0]), op, limit) == worst
    assert math.isnan(worst_value(np.array([3.0, np.nan]), op, limit))


def _synthetic(plan) -> dict[str, dict]:
    """Records with made-up claims for every task (for figures and tables, no simulation)."""
    records = {}
    for i, task in enumerate(sweep_tasks(plan)):
        claims = [{"name": "a", "measured": float(i), "threshold": "≤ 3", "passed": i <= 3,
                   "unit": "", "op": "≤", "limit": 3.0}]  # fmt: skip
        records[task.key] = {"key": task.key, "point": task.point, "seed_index": task.seed_index,
                             "status": "done", "measures": {"success": float(i % 2)},
                             "claims": claims, "wall_time_s": 0.1, "error": ""}  # fmt: skip
    return records


@pytest.mark.parametrize(
    ("vary", "figures"),
    [
        ("", ["pass_rates.png"]),
        ("vary: {controller.k_q: [1.0e-4, 2.0e-4, 4.0e-4]}\n", ["pass_rates.png", "measures.png"]),
        ("vary: {controller.k_q: [1.0e-4, 2.0e-4], rig.trap.power_W: [0.05, 0.1, 0.2]}\n",
         ["heatmap.png"]),
    ],
)  # fmt: skip
def test_figures_suit_the_number_of_varied_parameters(tmp_path: Path, vary: str, figures) -> None:
    from microhands.figures.sweeps import sweep_figures

    plan = plan_sweep(f"base: exp1\n{vary}seeds: 2\nmeasures: [claims, success]\n", source="f")
    dataset = assemble(plan, sweep_tasks(plan), _synthetic(plan))
    written = sweep_figures(dataset, tmp_path)
    assert [p.name for p in written] == figures
    assert all(p.stat().st_size > 5000 for p in written)  # a drawn PNG, not an empty canvas


def test_an_existing_cluster_by_its_scheduler_address(tmp_path: Path) -> None:
    import logging

    from distributed import LocalCluster

    sweep = tmp_path / "s.yaml"
    sweep.write_text(
        "base: exp1\nvary: {timing.duration_s: [0.5]}\nseeds: 2\nmeasures: [escapes]\n"
    )
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster:  # fmt: skip
        result = CliRunner().invoke(
            app,
            [
                "sweep",
                str(sweep),
                "--out",
                str(tmp_path / "o"),
                "--scheduler",
                cluster.scheduler_address,
            ],
        )
    assert result.exit_code == 0, result.output
    assert "2 runs: 2 run now, 0 done before, 0 failed" in result.output


def test_an_unreachable_scheduler_is_one_line(tmp_path: Path, monkeypatch) -> None:
    from microhands.sweeps import engine

    monkeypatch.setattr(engine, "SCHEDULER_TIMEOUT_S", 2)
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: exp1\nvary: {timing.duration_s: [0.5]}\n")
    result = CliRunner().invoke(
        app, ["sweep", str(sweep), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"]
    )
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cannot run on Dask:")


@pytest.mark.skipif(not Path("/proc/sys").is_dir(), reason="needs /proc")
def test_an_output_folder_that_cannot_be_made_is_refused_before_any_work(tmp_path: Path) -> None:
    sweep = tmp_path / "s.yaml"
    sweep.write_text("base: exp1\n")
    result = CliRunner().invoke(app, ["sweep", str(sweep), "--out", "/proc/sys/microhands-sweep"])
    assert result.exit_code == 3  # I/O failure (microhands.cli.exits)
    assert result.output.strip().startswith("error: --out /proc/sys/microhands-sweep: cannot write")
    assert len(result.output.strip().splitlines()) == 1


@pytest.mark.parametrize(("failures", "met"), [(0, True), (1, True), (2, False)])
def test_a_claim_is_met_when_it_passes_in_95_percent_of_seeds(failures: int, met: bool) -> None:
    from microhands.sweeps.results import claim_statistics

    plan = plan_sweep("base: exp1\nseeds: 20\n", source="m")
    tasks = sweep_tasks(plan)
    records = {t.key: {"key": t.key, "point": 0, "seed_index": t.seed_index, "status": "done",
                       "measures": {}, "wall_time_s": 1.0, "error": "",
                       "claims": [{"name": "c", "measured": float(t.seed_index), "threshold": "",
                                   "passed": t.seed_index >= failures, "unit": "", "op": "≥",
                                   "limit": float(failures)}]}
               for t in tasks}  # fmt: skip
    (stats,) = claim_statistics(assemble(plan, tasks, records), {})
    assert (stats["passed"], stats["runs"], stats["met"]) == (20 - failures, 20, met)
    assert stats["worst"] == 0.0 and stats["median"] == 9.5
