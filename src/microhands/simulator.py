"""The simulator loop: connects a plant, a measurement model and a controller, and records.

Each control frame n (period 1/control_rate_Hz): the plant's true state at ``t_n`` goes through
the measurement model to the controller, whose command is held (zero-order hold) while the plant
integrates ``n_substeps`` physics substeps to ``t_{n+1}``. A run keeps at most
:data:`~microhands.storage.events.MAX_EVENTS` events
(:func:`~microhands.storage.events.cap_events`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version

import numpy as np
from numpy.typing import NDArray
from rich.progress import Progress

from microhands.config import SimulationSetup
from microhands.errors import SimulationError
from microhands.interface import AdaptiveController, Command, Controller, RigDescription
from microhands.interrupts import raise_if_pending
from microhands.lyapunov import lyapunov_parts
from microhands.physics.contact_plant import ContactPlant
from microhands.physics.plant import FrameReport, Plant, TrapLight
from microhands.physics.rigid_plant import RigidGraspPlant
from microhands.storage.events import MAX_EVENTS, Event, cap_events
from microhands.storage.result import SimulationResult, describe
from microhands.vision.measurement import GaussianDelayedMeasurement, MeasurementModel

FloatArray = NDArray[np.float64]


def package_version() -> str:
    """Installed version of microhands."""
    try:
        return version("microhands")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def make_plant(setup: SimulationSetup, rng: np.random.Generator) -> Plant:
    """The plant named by ``setup.plant``."""
    kind = RigidGraspPlant if setup.plant == "rigid" else ContactPlant
    timing = setup.timing
    return kind(setup.rig, setup.layout, timing.control_period_s, rng, substeps=timing.substeps)


def make_measurement(setup: SimulationSetup, rng: np.random.Generator) -> MeasurementModel:
    """The measurement model ``setup.measurement`` describes: Gaussian noise and latency, or the
    camera pipeline (synthetic camera, detection, tracking)."""
    feedback = setup.measurement.camera
    if feedback is None:
        return GaussianDelayedMeasurement(setup.measurement, rng)
    from microhands.vision.camera_loop import CameraMeasurement

    layout = setup.layout
    return CameraMeasurement(
        dataclasses.replace(feedback.camera, fov_um=setup.rig.fov_um),
        bead_radius_um=setup.rig.bead.radius_um,
        object_semi_axes_um=np.array([o.semi_axes_um for o in layout.objects]).reshape(-1, 2),
        fingertip_hand=layout.fingertip_hand,
        rng=rng,
        drop_probability=feedback.drop_probability,
        miss_probability=feedback.miss_probability,
    )


def _check_command(command: Command, n_fingertips: int, time_s: float) -> None:
    q = np.asarray(command.trap_position_fov_um)
    u = np.asarray(command.stage_input_pN)
    if q.shape != (n_fingertips, 2) or u.shape != (2,):
        raise SimulationError(
            f"t={time_s:.4f} s: controller returned trap positions of shape {q.shape} and stage "
            f"input of shape {u.shape}; expected ({n_fingertips}, 2) and (2,)"
        )
    if not (np.isfinite(q).all() and np.isfinite(u).all()):
        raise SimulationError(f"t={time_s:.4f} s: controller returned a non-finite command")


class _Recorder:
    """Preallocated storage for every ``record_every``-th frame."""

    def __init__(self, n_frames: int, every: int, n_tips: int, n_objects: int) -> None:
        self.every = every
        rows = -(-n_frames // every)
        shape_of = {"axis": 2, "fingertip": n_tips, "object": n_objects}
        self.time = np.zeros(rows)
        self.series = {
            name: np.full((rows, *(shape_of[d] for d in dims)), np.nan)
            for name, (dims, _, _) in describe().items()
        }
        self.telemetry: dict[str, FloatArray] = {}
        self.rows = rows

    def record(
        self,
        frame: int,
        truth_time: float,
        state: dict[str, FloatArray],
        command: Command,
        report: FrameReport,
    ) -> None:
        if frame % self.every:
            return
        row = frame // self.every
        s = self.series
        self.time[row] = truth_time
        for name, value in state.items():
            s[name][row] = value
        s["u"][row] = command.stage_input_pN
        s["q"][row] = command.trap_position_fov_um
        if command.stage_target_um is not None:
            s["z_desired"][row] = command.stage_target_um
        s["fingertip_contact_force"][row] = report.fingertip_contact_force_pN
        s["object_contact_force"][row] = report.object_contact_force_pN
        s["object_contact_torque"][row] = report.object_contact_torque_pN_um
        s["max_overlap"][row] = report.max_overlap_um
        for name, value in command.telemetry.items():
            value = np.asarray(value, dtype=float)
            if name not in self.telemetry:
                self.telemetry[name] = np.full((self.rows, *value.shape), np.nan)
            self.telemetry[name][row] = value


def _apply_trap_light(
    plant: Plant, light: FloatArray | TrapLight, nominal_stiffness: FloatArray
) -> None:
    """Set the plant's trap stiffnesses (and ghost spots) for the next frame."""
    gain = light.gain if isinstance(light, TrapLight) else light
    n_tips = nominal_stiffness.shape[0]
    plant.stiffness_pN_per_um = nominal_stiffness * np.asarray(gain, dtype=float).reshape(n_tips)
    if not isinstance(light, TrapLight):
        return
    mean = float(nominal_stiffness.mean()) if n_tips else 0.0
    ghost_stiffness = mean * np.asarray(light.ghost_gain, dtype=float)
    if isinstance(plant, ContactPlant):
        plant.set_ghost_traps(light.ghost_fov_um, ghost_stiffness)
    elif ghost_stiffness.size:
        raise SimulationError("ghost spots act on beads in the contact plant only; this run "
                              "uses the rigid-grasp plant")  # fmt: skip


def simulate(
    setup: SimulationSetup,
    controller: Controller,
    *,
    progress: bool = False,
    scenario_text: str | None = None,
    measurement_model: MeasurementModel | None = None,
    trap_gain: Callable[[FloatArray], FloatArray | TrapLight] | None = None,
) -> SimulationResult:
    """Run a closed loop and record it.

    Parameters
    ----------
    setup
        Rig, layout, timing, plant kind, measurement spec and seed.
    controller
        Anything with ``reset`` and ``step`` (:class:`microhands.interface.Controller`).
    progress
        Show a progress bar.
    scenario_text
        The scenario file's text, stored in the result for provenance.
    measurement_model
        Overrides the model built from ``setup.measurement``.
    trap_gain
        A trap device whose spots differ in strength: given each frame's commanded trap
        positions (F, 2, FOV frame), each trap's stiffness over its nominal one, (F,) (an SLM
        hologram's far field: :mod:`microhands.rig.slm`); applied to the plant for that frame.
        A :class:`~microhands.physics.plant.TrapLight` also gives the frame's ghost spots,
        wells pulling every bead (the contact plant only).

    Returns
    -------
    SimulationResult
        Time series, events and provenance. For an
        :class:`~microhands.interface.AdaptiveController` (the paper's), the telemetry also holds
        the Lyapunov function V of (48)–(50) and its parts at every recorded frame, evaluated
        with the plant's true parameters.

    Raises
    ------
    SimulationError
        When the controller returns a malformed or non-finite command.
    """
    plant_rng, measurement_rng = np.random.default_rng(setup.seed).spawn(2)
    plant = make_plant(setup, plant_rng)
    nominal_stiffness = np.array(plant.stiffness_pN_per_um, dtype=float)
    sensor = measurement_model or make_measurement(setup, measurement_rng)
    layout, timing = setup.layout, setup.timing
    n_tips = len(layout.fingertips)
    rig = RigDescription(
        control_period_s=timing.control_period_s,
        fingertip_hand=layout.fingertip_hand,
        hand_object=layout.hand_object,
        fov_um=setup.rig.fov_um,
    )
    n_frames = timing.n_frames
    recorder = _Recorder(n_frames, timing.record_every, n_tips, len(layout.objects))
    events: list[Event] = []
    n_events = 0  # produced, kept or not: plant events beyond MAX_EVENTS + 1 are not kept
    truth = plant.truth(0.0)
    measurement = sensor.observe(truth)
    controller.reset(rig, measurement)
    with Progress(disable=not progress, transient=True) as bar:
        task = bar.add_task(f"simulating {timing.duration_s:g} s", total=n_frames)
        for frame in range(n_frames):
            raise_if_pending()  # a signal swallowed where it landed stops the run here
            time_s = frame * timing.control_period_s
            if frame > 0:
                truth = plant.truth(time_s)
                measurement = sensor.observe(truth)
            command = controller.step(measurement)
            _check_command(command, n_tips, time_s)
            state = {
                "y_measured": measurement.fingertip_position_um,
                "x_measured": measurement.object_position_um,
                "theta_measured": measurement.object_angle_rad,
                "z_measured": measurement.stage_position_um,
                "z": truth.stage_position_um,
                "z_velocity": truth.stage_velocity_um_s,
                "y": truth.fingertip_position_um,
                "x": truth.object_position_um,
                "theta": truth.object_angle_rad,
                "q_actual": plant.trap_fov_um(),
            }
            if trap_gain is not None:
                _apply_trap_light(plant, trap_gain(command.trap_position_fov_um),
                                  nominal_stiffness)  # fmt: skip
            report = plant.advance(command, time_s)
            n_events += len(report.events)
            if len(events) <= MAX_EVENTS:
                events.extend(report.events[: MAX_EVENTS + 1 - len(events)])
            recorder.record(frame, time_s, state, command, report)
            if progress and frame % 50 == 0:
                bar.update(task, completed=frame)
    sensor_events = [
        Event(time_s=e.time_s, kind=e.kind, body=e.body, value=float(e.value))  # type: ignore[arg-type]
        for e in getattr(sensor, "events", [])
    ]
    events = cap_events(events + sensor_events, n_events + len(sensor_events), MAX_EVENTS)
    attrs: dict[str, str | int | float] = {
        "title": "microhands simulation result",
        "microhands_version": package_version(),
        "seed": setup.seed,
        "plant": setup.plant,
        "control_period_s": timing.control_period_s,
        "physics_substeps_per_frame": plant.n_substeps,
        "physics_dt_s": timing.control_period_s / plant.n_substeps,
        "record_every": timing.record_every,
        "units": "length um, time s, force pN, angle rad",
        "escape_distance_um": setup.rig.trap.escape_distance_factor * setup.rig.bead.radius_um,
        "fov_x_um": setup.rig.fov_um[0],
        "fov_y_um": setup.rig.fov_um[1],
        "scenario": scenario_text or "",
    }
    result = SimulationResult(
        time=recorder.time,
        series=recorder.series,
        telemetry=recorder.telemetry,
        fingertip_hand=layout.fingertip_hand,
        hand_object=layout.hand_object,
        fingertip_radius_um=np.full(n_tips, setup.rig.bead.radius_um),
        object_semi_axes_um=np.array([o.semi_axes_um for o in layout.objects], dtype=float).reshape(
            -1, 2
        ),
        events=events,
        attrs=attrs,
    )
    if isinstance(controller, AdaptiveController):
        hand_gain, stage_gain = controller.adaptation_gains()
        result.telemetry.update(lyapunov_parts(result, setup, hand_gain, stage_gain))
    return result
