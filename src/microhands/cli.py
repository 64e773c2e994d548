"""The ``microhands`` command line: ``validate`` and ``run`` scenario files.

Bad input of any kind (see :mod:`microhands.scenario`) prints one line ``error: <message>`` to
stderr and exits with code 2 before anything is written; a run that fails while it runs
(:class:`~microhands.errors.SimulationError`) exits with code 1. Results are written atomically,
so an interrupted or failed run never leaves a partial file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, NoReturn

import numpy as np
import typer

from microhands.config import SimulationSetup
from microhands.errors import ScenarioError, SimulationError
from microhands.interface import Controller
from microhands.scenario import Scenario, load_scenario

BAD_INPUT = 2
RUN_FAILED = 1

app = typer.Typer(
    name="microhands",
    help="Simulate optical micro-hands: validate and run scenario files.",
    pretty_exceptions_enable=False,
    add_completion=False,
    no_args_is_help=True,
)

ScenarioFile = Annotated[Path, typer.Argument(help="Scenario YAML file.", show_default=False)]


def _fail(message: str, code: int = BAD_INPUT) -> NoReturn:
    """Print ``error: <message>`` (one line) to stderr and exit with ``code``."""
    typer.echo(f"error: {' '.join(message.split())}", err=True)
    raise typer.Exit(code)


def _prepare(file: Path) -> tuple[Scenario, SimulationSetup, Controller]:
    """Load, validate and build a scenario, turning every bad input into :func:`_fail`."""
    try:
        scenario = load_scenario(file)
    except ScenarioError as error:
        _fail(str(error))
    try:
        setup = scenario.to_setup()
        controller = scenario.make_controller(setup)
    except ScenarioError as error:
        _fail(f"{file}: {error}")
    return scenario, setup, controller


def _output_path(out: Path | None, scenario: Scenario) -> Path:
    """The result file: ``--out``, else the scenario's ``output.path``; its folder must exist."""
    if out is None:
        if scenario.output.path is None:
            _fail("no output file: give --out FILE or output.path in the scenario")
        out = Path(scenario.output.path)
    if out.is_dir():
        _fail(f"--out {out}: is a directory")
    if not out.parent.is_dir():
        _fail(f"--out {out}: output directory {out.parent} does not exist")
    return out


@app.command()
def validate(file: ScenarioFile) -> None:
    """Check a scenario file and print a one-line summary of the run it describes."""
    from microhands.simulator import make_plant

    scenario, setup, _ = _prepare(file)
    layout, timing = setup.layout, setup.timing
    substeps = make_plant(setup, np.random.default_rng(setup.seed)).n_substeps
    typer.echo(
        f"{file}: OK: {len(layout.fingertips)} fingertips, {len(layout.hands)} hands, "
        f"{len(layout.objects)} objects; {setup.plant} plant, {scenario.controller.kind} "
        f"controller; {timing.n_frames} frames at {timing.control_rate_Hz:g} Hz, "
        f"{substeps} substeps per frame"
    )


@app.command()
def run(
    file: ScenarioFile,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Result file (NetCDF); default: output.path."),
    ] = None,
    progress: Annotated[
        bool, typer.Option("--progress/--no-progress", help="Show a progress bar.")
    ] = True,
) -> None:
    """Run a scenario and write its result as NetCDF."""
    from microhands.simulator import simulate

    scenario, setup, controller = _prepare(file)
    target = _output_path(out, scenario)
    try:
        result = simulate(setup, controller, progress=progress, scenario_text=scenario.to_yaml())
    except SimulationError as error:
        _fail(f"{file}: simulation failed: {error}", RUN_FAILED)
    try:
        result.save(target)
    except OSError as error:
        _fail(f"cannot write {target}: {error.strerror or error}", RUN_FAILED)
    typer.echo(f"wrote {target} ({len(result.time)} frames, {len(result.events)} events)")


@app.command()
def plot(
    result_file: Annotated[Path, typer.Argument(help="Result file (NetCDF) from `run`.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the figures.")],
    times: Annotated[
        str | None,
        typer.Option(help="Snapshot times in s, comma-separated (default: 4 evenly spaced)."),
    ] = None,
) -> None:
    """Draw FOV snapshot panels and an overview figure of a result file."""
    from microhands import plotting
    from microhands.result import load_result

    if not result_file.is_file():
        _fail(f"{result_file}: no such result file")
    if not out.is_dir():
        _fail(f"--out {out}: folder does not exist")
    try:
        result = load_result(result_file)
    except (OSError, KeyError, ValueError) as error:
        _fail(f"{result_file}: not a microhands result file ({error})")
    if times is None:
        instants = list(np.linspace(result.time[0], result.time[-1], 4))
    else:
        try:
            instants = [float(t) for t in times.split(",")]
        except ValueError:
            _fail(f"--times {times}: expected numbers separated by commas")
        if not all(np.isfinite(instants)):
            _fail(f"--times {times}: times must be finite")
    stem = result_file.stem
    snapshots = plotting.snapshot_panels(
        result, instants, out / f"{stem}_snapshots.png", _region_shapes(result)
    )
    overview = plotting.overview_figure(result, out / f"{stem}_overview.png")
    typer.echo(f"wrote {snapshots} and {overview}")


def _region_shapes(result: object) -> list | None:
    """Region shapes of the paper's controller in the result's own scenario, if it has one."""
    from microhands.paper_controller import PaperController
    from microhands.scenario import parse_scenario

    text = str(getattr(result, "attrs", {}).get("scenario", ""))
    if not text:
        return None
    try:
        scenario = parse_scenario(text)
        controller = scenario.make_controller(scenario.to_setup())
    except ScenarioError:
        return None
    if not isinstance(controller, PaperController):
        return None
    return [region.shape for region in controller.initial_regions]


@app.command("check-physics")
def check_physics() -> None:
    """Measure the simulator against known physics on the default rig and print the table.

    Equipartition and power-spectrum corner frequency of trapped beads, free diffusion, and the
    stage's step response (about 15 s).
    """
    from rich.console import Console

    from microhands.reference import all_checks, format_check

    console = Console(stderr=True)
    with console.status("simulating reference problems…"):
        checks = all_checks()
    for check in checks:
        typer.echo(format_check(check))


if __name__ == "__main__":  # pragma: no cover - `python -m microhands.cli`
    app()
