"""``microhands live``: a scenario in real time on a rig, the virtual one or a rig file's
(docs/rig.md); the record written as it goes, the experiment's claims on the virtual rig's
truth."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer

from microhands.cli.application import app, output_path, prepare
from microhands.cli.exits import RUN_FAILED, DeferredSignals, fail
from microhands.config import SimulationSetup
from microhands.errors import ScenarioError
from microhands.interface import Controller

if TYPE_CHECKING:
    from collections.abc import Callable

    from microhands.rig.live import LiveRig
    from microhands.rig.record import LiveRecord
    from microhands.rig.virtual import VirtualRig
    from microhands.scenario.rig_file import RigFile


@app.command()
def live(
    target: Annotated[str, typer.Argument(help="A scenario file, or exp1, exp2, exp3.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Record (NetCDF).")],
    rig: Annotated[
        str,
        typer.Option(help="virtual (the simulator behind UniMMCore devices) or a rig file."),
    ] = "virtual",
    duration_s: Annotated[
        float | None, typer.Option(help="Wall time in s (default: the scenario's duration).")
    ] = None,
    realtime: Annotated[
        bool,
        typer.Option(help="Run the loop's threads under SCHED_FIFO where allowed (docs/rig.md)."),
    ] = True,
) -> None:
    """Run a scenario in real time on a rig: frame → detection → controller → traps and stage,
    every frame with a deadline (docs/rig.md). The rig: the virtual one, or a rig file (a
    virtual rig's device behaviour, or a Micro-Manager configuration of real devices)."""
    from microhands.experiments import EXPERIMENTS, load_experiment
    from microhands.scenario.rig_file import load_rig_file

    rig_file: RigFile | None = None
    if rig != "virtual":
        try:
            rig_file = load_rig_file(Path(rig))
        except ScenarioError as error:
            fail(f"--rig: {error}")
    if target in EXPERIMENTS:
        scenario = load_experiment(target)
        setup = scenario.to_setup()
        controller = scenario.make_controller(setup)
    else:
        scenario, setup, controller = prepare(Path(target))
    target_path = output_path(out, scenario)
    wall = setup.timing.duration_s if duration_s is None else duration_s
    if not (np.isfinite(wall) and 0 < wall <= 3600):
        fail(f"--duration-s: must be > 0 and at most 3600 (got {wall})")
    with DeferredSignals() as signals:  # a signal stops the loop between frames
        record, virtual = _live_run(setup, controller, wall, target_path, signals, rig_file,
                                    realtime)  # fmt: skip
    latency = np.asarray(record.latency_s) * 1e3
    typer.echo(
        f"wrote {target_path} ({len(latency)} frames processed, {record.frames_dropped} dropped; "
        f"{record.missed_fraction:.1%} of the camera's frames missed their deadline; latency "
        f"median {np.median(latency):.2f} ms, 99th percentile {np.percentile(latency, 99):.2f} ms)"
    )
    if virtual is not None and virtual.render_s and virtual.advance_s:
        render_ms = 1e3 * np.asarray(virtual.render_s)
        physics_ms = 1e3 * np.asarray(virtual.advance_s)
        typer.echo(f"the virtual camera's renders took {np.median(render_ms):.2f} ms median, "
                   f"{np.percentile(render_ms, 99):.2f} ms at the 99th percentile, "
                   f"{render_ms.max():.2f} ms at most; the physics of a frame "
                   f"{np.median(physics_ms):.2f} ms median, {np.percentile(physics_ms, 99):.2f} ms "
                   f"at the 99th percentile (the camera period: "
                   f"{1e3 * virtual.period_s:.2f} ms)")  # fmt: skip
    if virtual is not None and virtual.unrendered_frames:
        unrendered, late_ms = virtual.unrendered_frames, virtual.worst_lateness_s * 1e3
        typer.echo(f"the virtual rig was too slow on this host to render {unrendered} of its "
                   f"{len(virtual.truth)} frames (dropped by the camera; worst lateness "
                   f"{late_ms:.1f} ms): its physics kept the clock")  # fmt: skip
    if target in EXPERIMENTS and virtual is not None:
        if wall < setup.timing.duration_s:
            typer.echo(f"{target} claims not measured: the run covered {wall:g} s of the "
                       f"experiment's {setup.timing.duration_s:g} s")  # fmt: skip
        else:
            _live_claims(target, record, virtual, controller, scenario.to_yaml())


def _live_claims(
    name: str, record: LiveRecord, virtual: VirtualRig, controller: Controller, text: str
) -> None:
    """The experiment's claims measured on the virtual rig's truth at the processed frames."""
    from microhands.experiments import get_experiment
    from microhands.experiments.runner import format_measured, measure
    from microhands.rig.virtual_result import live_result

    claims = measure(live_result(record, virtual, controller, text), get_experiment(name))
    met = sum(claim.passed for claim in claims)
    typer.echo(f"{name} claims on the recorded truth: {met} of {len(claims)} met")
    for claim in claims:
        mark = "PASS" if claim.passed else "FAIL"
        typer.echo(f"  {mark}  {claim.name}: {format_measured(claim)} ({claim.threshold})")


def _open_rig(
    setup: SimulationSetup, rig_file: RigFile | None
) -> tuple[LiveRig, VirtualRig | None, Callable[[], None]]:
    """The rig's devices behind the protocols, its virtual rig (if it is one), and how to close
    it; a Micro-Manager configuration that does not load: one line, exit 1."""
    from microhands.rig.devices import DeviceError
    from microhands.rig.session import virtual_session
    from microhands.rig.virtual import VirtualRigSpec

    model = rig_file.model if rig_file is not None else None
    if model is None or model.kind == "virtual":
        section = model.virtual if model is not None else None
        spec = VirtualRigSpec(**section.model_dump()) if section is not None else None
        session = virtual_session(setup, spec)  # compiles the physics and the camera first
        return session.live, session.virtual, session.virtual.close
    from microhands.rig.micromanager import open_micromanager

    mm = model.micromanager
    assert mm is not None and rig_file is not None and rig_file.config_path is not None
    spec_mm = rig_file.micromanager_spec()
    try:
        live_rig, core = open_micromanager(spec_mm, setup)
    except DeviceError as error:
        fail(str(error), RUN_FAILED)
    return live_rig, None, core.unloadAllDevices


@contextlib.contextmanager
def _announced(scheduling: contextlib.AbstractContextManager[str]) -> Iterator[str]:
    """``scheduling`` entered, its policy printed as the run's first line."""
    with scheduling as policy:
        typer.echo(f"the loop runs at {policy}")
        yield policy


def _live_run(
    setup: SimulationSetup,
    controller: Controller,
    wall_s: float,
    target_path: Path,
    signals: DeferredSignals,
    rig_file: RigFile | None = None,
    realtime: bool = True,
) -> tuple[LiveRecord, VirtualRig | None]:
    """The body of ``live``: warm-up, the loop (under real-time scheduling where allowed, set
    after the warm-ups and before its threads start, so they inherit it and no compilation
    runs at real-time priority), the record written as it goes."""
    from microhands.rig.live import LiveSpec, run_live
    from microhands.rig.realtime import real_time_scheduling
    from microhands.rig.record import LiveRecord
    from microhands.rig.recording import LiveRecorder

    live_rig, virtual, close = _open_rig(setup, rig_file)
    signals.raise_if_set()
    record = LiveRecord()
    layout = setup.layout
    truth = virtual.truth if virtual is not None else None
    recorder = LiveRecorder(target_path, len(layout.fingertip_position_um),
                            len(layout.object_position_um), truth)  # fmt: skip
    scheduling = (real_time_scheduling() if realtime
                  else contextlib.nullcontext("normal priority (--no-realtime)"))  # fmt: skip
    try:
        run_live(live_rig, controller, LiveSpec(duration_s=wall_s), record, recorder.on_frame,
                 check=signals.raise_if_set, scheduling=_announced(scheduling))  # fmt: skip
    except Exception as error:  # a device fault: the rig is safe, the record is written below
        record.stop_reason = record.stop_reason or f"{type(error).__name__}: {error}"
        if virtual is not None and virtual.failure is not None:
            record.stop_reason += f" (the virtual rig, {virtual.failed_part}: {virtual.failure})"
    finally:
        close()
        recorder.close(record)
    signals.raise_if_set()  # a signal during the last writes: the file is whole, say so
    if record.stop_reason:
        fail(f"live run stopped safely: {record.stop_reason}; wrote {target_path}", RUN_FAILED)
    return record, virtual
