"""Run the paper's experiments, draw their figures, and write ``report.md`` and ``summary.json``."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Literal

import numpy as np

from microhands.experiments.measures import (
    Claim,
    ShapeSchedule,
    phase_starts,
    region_distance_um,
    region_shapes_over_time,
)
from microhands.experiments.registry import (
    Experiment,
    get_experiment,
    lyapunov_claim,
    theorem_coverage_claim,
)
from microhands.interface import Command, Controller, Measurement, RigDescription
from microhands.scenario import MeasurementSection, Scenario, parse_scenario
from microhands.storage.result import SimulationResult

Plant = Literal["contact", "rigid"]


@dataclass(kw_only=True)
class ExperimentOutcome:
    """What :func:`run_experiment` produced.

    Attributes
    ----------
    experiment
        The registry entry.
    plant
        ``contact`` or ``rigid``.
    stem
        File stem, ``<name>`` or ``<name>_rigid``.
    claims
        The measured claims.
    files
        Kind (``result``, ``region_errors``, ``stage``, ``snapshots``, ``lyapunov``,
        ``animation``) → written file.
    wall_time_s
        Wall time of the run and its figures.
    seed
        The scenario's seed.
    command
        The command line that reproduces it.
    """

    experiment: Experiment
    plant: Plant
    stem: str
    claims: list[Claim]
    files: dict[str, Path] = field(default_factory=dict)
    wall_time_s: float = 0.0
    seed: int = 0
    command: str = ""

    @property
    def passed(self) -> bool:
        """Whether every claim passed."""
        return all(claim.passed for claim in self.claims)


def measure(result: SimulationResult, experiment: Experiment) -> list[Claim]:
    """All claims of ``experiment`` on ``result``; for a rigid-plant result also V's and the
    fraction of steps the theorem covers."""
    claims = experiment.claims(result, experiment)
    if result.attrs.get("plant") == "rigid" and "lyapunov" in result.telemetry:
        claims.append(lyapunov_claim(result, experiment))
        claims.append(theorem_coverage_claim(result, experiment))
    return claims


def load_experiment(name: str, plant: Plant = "contact") -> Scenario:
    """The packaged scenario of experiment ``name``, validated, for ``plant``.

    The scenario runs in ``plant``. For ``plant="rigid"`` it becomes the paper's reduced model
    (7)–(8) with exact measurements: no Brownian motion, no measurement noise or latency.

    Raises
    ------
    KeyError
        For an unknown experiment.
    ScenarioError
        When the packaged scenario is missing or does not validate.
    """
    experiment = get_experiment(name)
    scenario = parse_scenario(experiment.scenario_text(), source=experiment.source)
    if plant == "rigid":
        physics = scenario.physics.model_copy(update={"brownian": False})
        scenario = scenario.model_copy(
            update={"plant": "rigid", "physics": physics, "measurement": MeasurementSection()}
        )
    else:
        scenario = scenario.model_copy(update={"plant": plant})
    scenario.to_setup()  # raises ScenarioError for an inadmissible layout
    return scenario


class _Reporting:
    """Passes a controller through, calling ``report(time_s)`` each frame."""

    def __init__(self, inner: Controller, report: Callable[[float], None]) -> None:
        self.controller = inner
        self._report = report

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        self.controller.reset(rig, first)

    def step(self, measurement: Measurement) -> Command:
        self._report(measurement.time_s)
        return self.controller.step(measurement)


class _AdaptiveReporting(_Reporting):
    def adaptation_gains(self) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
        return self.controller.adaptation_gains()  # type: ignore[attr-defined]


def run_experiment(
    name: str,
    out_dir: str | Path,
    plant: Plant = "contact",
    progress: bool = True,
    *,
    animation: bool = True,
    max_frames: int = 150,
    on_progress: Callable[[float], None] | None = None,
) -> ExperimentOutcome:
    """Run one experiment, save its result and figures, and measure its claims.

    Parameters
    ----------
    name
        ``exp1``, ``exp2`` or ``exp3``.
    out_dir
        Existing folder for ``<stem>.nc``, ``<stem>_region_errors.png``, ``<stem>_stage.png``,
        ``<stem>_snapshots.png`` (the paper's instants, regions outlined),
        ``<stem>_lyapunov.png`` (rigid plant) and ``<stem>_animation.gif``; ``stem`` is ``name``
        or ``<name>_rigid``.
    plant
        ``contact`` (full physics with Brownian motion, as the scenario says) or ``rigid`` (see
        :func:`load_experiment`).
    progress
        Show the simulator's progress bar (ignored when ``on_progress`` is given).
    animation
        Also write the GIF.
    max_frames
        Largest number of frames in the GIF (:func:`microhands.figures.animation.animate`).
    on_progress
        Called with the fraction of the run simulated, every frame, and with 1.0 once the
        simulation is done (before the figures).

    Returns
    -------
    ExperimentOutcome
        Claims, files, wall time.
    """
    from microhands.figures import plotting
    from microhands.figures.animation import animate
    from microhands.interface import AdaptiveController
    from microhands.simulator import simulate

    start = time.perf_counter()
    experiment = get_experiment(name)
    scenario = load_experiment(name, plant)
    setup = scenario.to_setup()
    controller = scenario.make_controller(setup)
    if on_progress is not None:
        duration = setup.timing.duration_s
        wrapper = _AdaptiveReporting if isinstance(controller, AdaptiveController) else _Reporting
        controller = wrapper(controller, lambda t: on_progress(min(t / duration, 1.0)))
        progress = False
    result = simulate(setup, controller, progress=progress, scenario_text=scenario.to_yaml())
    if on_progress is not None:
        on_progress(1.0)  # simulated; figures next
    out = Path(out_dir)
    stem = name if plant == "contact" else f"{name}_{plant}"
    files = {"result": result.save(out / f"{stem}.nc")}
    shapes = region_shapes_over_time(result)
    files["region_errors"] = plotting.region_error_figure(result, out / f"{stem}_region_errors.png")
    if shapes is not None and "region_reference" in result.telemetry:
        files["region_distance"] = plotting.region_distance_figure(
            result, region_distance_um(result, shapes), out / f"{stem}_region_distance.png",
            marks=_paper_region_marks(experiment, shapes), phases=phase_starts(result),
        )  # fmt: skip
    if _stage_moves(result):  # a stage held still would give empty panels
        files["stage"] = plotting.stage_figure(result, out / f"{stem}_stage.png")
    times = experiment.snapshot_times_s
    files["snapshots"] = plotting.snapshot_panels(
        result, times, out / f"{stem}_snapshots.png", shapes, columns=min(len(times), 4)
    )
    if plant == "rigid" and "lyapunov" in result.telemetry:
        files["lyapunov"] = plotting.lyapunov_figure(result, out / f"{stem}_lyapunov.png")
    if animation:
        files["animation"] = animate(
            result, out / f"{stem}_animation.gif", shapes, max_frames=max_frames
        )
    return ExperimentOutcome(
        experiment=experiment,
        plant=plant,
        stem=stem,
        claims=measure(result, experiment),
        files=files,
        wall_time_s=time.perf_counter() - start,
        seed=int(setup.seed),
        command=f"microhands reproduce {name} --out {out} --plant {plant}",
    )


def _stage_moves(result: SimulationResult) -> bool:
    """Whether the stage moved, or was ever away from where it was asked to be."""
    z, desired = result["z"], result["z_desired"]
    error = np.abs(z - desired)
    return bool(np.ptp(z, axis=0).any() or (np.isfinite(error) & (error > 0)).any())


def _paper_region_marks(experiment: Experiment, shapes: ShapeSchedule) -> list[tuple[float, str]]:
    """The paper's own region as an offset from the one the controller aims at (circles)."""
    from microhands.control.region_shapes import Circle

    aim = shapes.initial[0] if shapes.initial else None
    paper = experiment.paper_region
    if isinstance(aim, Circle) and isinstance(paper, Circle) and paper != aim:
        return [
            (paper.radius_um - aim.radius_um, f"the paper's region (R = {paper.radius_um:g} µm)")
        ]
    return []


def versions() -> dict[str, str]:
    """Versions of Python, microhands and its main dependencies."""
    found = {"python": platform.python_version()}
    for package in ("microhands", "numpy", "scipy", "numba", "xarray", "matplotlib"):
        try:
            found[package] = version(package)
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            found[package] = "unknown"
    return found


def format_measured(claim: Claim) -> str:
    """A claim's measured value with its unit, for people (``"0.0021 µm"``, ``"never"``)."""
    value = claim.measured
    return value if isinstance(value, str) else f"{value:.4g} {claim.unit}".strip()


def _cell(text: str) -> str:
    """Text for a markdown table cell (``|`` escaped)."""
    return text.replace("|", "\\|")


def _figure_links(outcome: ExperimentOutcome, out: Path) -> list[str]:
    lines = []
    for kind, path in outcome.files.items():
        relative = Path(path).resolve().relative_to(out.resolve())
        if kind == "result":
            lines.append(f"Result file: [`{relative}`]({relative})")
        else:
            lines.append(f"![{outcome.stem} {kind.replace('_', ' ')}]({relative})")
    return lines


def _experiment_section(outcome: ExperimentOutcome, out: Path) -> list[str]:
    e = outcome.experiment
    passed = sum(c.passed for c in outcome.claims)
    lines = [
        f"## {outcome.stem}: {e.title}",
        "",
        f"Paper ({e.figures}): {e.paper_outcome}.",
        "",
        f"Plant: {outcome.plant}; seed {outcome.seed}; wall time {outcome.wall_time_s:.1f} s; "
        f"{passed} of {len(outcome.claims)} claims pass. Command: `{outcome.command}`",
        "",
        "| claim | paper | our reading | measured | threshold | result |",
        "|---|---|---|---|---|---|",
    ]
    for c in outcome.claims:
        note = f" ({c.note})" if c.note else ""
        cells = (f"{c.name}{note}", c.paper_says, c.reading or "as printed", format_measured(c),
                 c.threshold,
                 "pass" if c.passed else "**FAIL**")  # fmt: skip
        lines.append("| " + " | ".join(_cell(cell) for cell in cells) + " |")
    return [*lines, "", *_figure_links(outcome, out), ""]


def write_report(
    outcomes: Sequence[ExperimentOutcome],
    out_dir: str | Path,
    not_applicable: Mapping[str, str] | None = None,
) -> tuple[Path, Path]:
    """Write ``report.md`` and ``summary.json`` for the given outcomes into ``out_dir``.

    ``report.md`` has, per experiment, the paper's outcome, a table claim | paper | measured |
    threshold | result, the figures (relative links), the wall time and the command;
    ``summary.json`` the same values plus the package versions. ``not_applicable``: experiment
    → why it was not run (listed as such, never as passed).

    Returns
    -------
    tuple of pathlib.Path
        The two files.
    """
    out = Path(out_dir)
    stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    found = versions()
    lines = [
        "# The paper's experiments, reproduced",
        "",
        f"Generated {stamp} by microhands {found['microhands']} (Python {found['python']}). "
        "Each claim of Section 4 is measured from the result file; thresholds are the named "
        "constants of `microhands.experiments`. Choices and deviations: `docs/experiments.md`.",
        "",
    ]
    for outcome in outcomes:
        lines += _experiment_section(outcome, out)
    skipped = dict(not_applicable or {})
    if skipped:
        lines += ["## Not applicable", ""]
        lines += [f"- **{name}**: not run: {why}." for name, why in skipped.items()]
        lines.append("")
    report = out / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    summary = {
        "generated": stamp,
        "versions": found,
        "experiments": [
            {
                "name": o.experiment.name,
                "stem": o.stem,
                "plant": o.plant,
                "seed": o.seed,
                "wall_time_s": round(o.wall_time_s, 3),
                "command": o.command,
                "passed": o.passed,
                "claims_passed": sum(c.passed for c in o.claims),
                "claims_total": len(o.claims),
                "files": {
                    k: str(Path(p).resolve().relative_to(out.resolve())) for k, p in o.files.items()
                },
                "claims": [c.as_dict() for c in o.claims],
            }
            for o in outcomes
        ],
        "not_applicable": skipped,
    }
    path = out / "summary.json"
    path.write_text(
        json.dumps(summary, indent=2, allow_nan=False, ensure_ascii=False) + "\n", encoding="utf-8"
    )
    return report, path
