"""The virtual rig: the physics simulator advanced in wall-clock time behind the device seams.

A background thread, the clock, advances the plant (contact + Brownian by default) one camera
period at a time, paced by ``time.monotonic``: at each tick it holds the latest trap and stage
commands (zero-order hold, as a real device does between updates), hands the true state to the
camera and advances the physics by one frame. The camera is a second thread, as a real camera's
readout is its own hardware: it renders the state it was handed with the synthetic camera and
queues the image with its timestamp, while the clock goes on with the physics; a tick then costs
the longer of a render and a physics step, not their sum. A consumer that falls behind loses the
oldest frames (a camera's ring buffer); the frame index shows the gaps.

The physics keeps the wall clock, as the sample does. A tick is a frame the camera drops
(:attr:`VirtualRig.unrendered_frames`, :attr:`VirtualRig.worst_lateness_s`) when its render would
start more than :data:`RENDER_SLACK_PERIODS` of a period after its instant: the clock itself was
that late, or the camera was still rendering an earlier tick (a host too slow to render every
frame, a stall); the camera always renders the newest state it was handed. A rig that rendered
every tick however late would run ever further behind the clock its encoder and its commands keep:
on a host where a render takes most of a period the frames came to show states a quarter of a
second old. Commands reach the plant after the trap device's ``latency_s`` (plus a uniform jitter
up to ``jitter_s``). The true state of every tick is kept (:attr:`VirtualRig.truth`), so claims are
measured on the truth while the controller sees only camera frames.

The devices (:meth:`VirtualRig.camera`, :meth:`~VirtualRig.stage`, :meth:`~VirtualRig.traps`)
implement :mod:`microhands.rig.devices`; :mod:`microhands.rig.unicore` exposes the same devices
through Micro-Manager.
"""

from __future__ import annotations

import math
import threading
import time
from array import array
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from microhands.config import SimulationSetup
from microhands.interface import Command, Measurement, WarmsUp
from microhands.rig.devices import DeviceError, DeviceTimeoutError, Frame
from microhands.rig.stage_drive import StageDrive
from microhands.simulator import make_plant
from microhands.storage.events import MAX_EVENTS, Event
from microhands.vision.camera import CameraSpec, render

FloatArray = NDArray[np.float64]

POSITION_SERVO_FRAMES = 3
"""The virtual position servo closes (target − z) at 1/3 of the error per frame."""
RING_BUFFER_FRAMES = 8
"""Frames the virtual camera keeps for a consumer that is late."""
RENDER_SLACK_PERIODS = 0.5
"""A tick is rendered only if its render starts within this fraction of a period of its instant;
later ones are advanced unrendered (dropped frames), so the physics keeps the wall clock."""


@dataclass(frozen=True, slots=True)
class _RenderJob:
    """A tick handed from the clock to the camera: its index, true state and wall instant."""

    index: int
    truth: Measurement
    shows_s: float


@dataclass(frozen=True, kw_only=True, slots=True)
class VirtualRigSpec:
    """How the virtual devices behave besides the physics.

    Parameters
    ----------
    trap_latency_s
        Delay from a trap command to the traps moving.
    jitter_s
        Extra delay, uniform in [0, jitter_s], of each command.
    max_update_rate_Hz
        Fastest trap pattern rate the virtual trap device declares.
    stage_mode
        How the loop commands the stage through Micro-Manager: ``velocity`` (a velocity
        set-point property, held until the next one) or ``position`` (``setXYPosition`` on a
        ramp with the servo's lag; the stage stops at the last set-point when a frame is
        missed).
    """

    trap_latency_s: float = 0.0
    jitter_s: float = 0.0
    max_update_rate_Hz: float = 1000.0
    stage_mode: Literal["velocity", "position"] = "velocity"

    def __post_init__(self) -> None:
        for name in ("trap_latency_s", "jitter_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value <= 1.0):
                raise ValueError(f"{name}: must be in [0, 1] s (got {value})")
        if not (math.isfinite(self.max_update_rate_Hz) and self.max_update_rate_Hz > 0):
            raise ValueError(f"max_update_rate_Hz: must be > 0 (got {self.max_update_rate_Hz})")
        if self.stage_mode not in ("velocity", "position"):
            raise ValueError(f"stage_mode: velocity or position (got {self.stage_mode!r})")


class VirtualRig:
    """The plant in wall-clock time, with a camera, a stage and a trap device.

    Parameters
    ----------
    setup
        The run's set-up (rig, layout, timing: the camera period is the control period).
    camera
        The synthetic camera (its FOV is the rig's).
    spec
        Latency and jitter of the devices.
    """

    def __init__(
        self, setup: SimulationSetup, camera: CameraSpec, spec: VirtualRigSpec | None = None
    ) -> None:
        self.setup = setup
        self.spec = spec or VirtualRigSpec()
        self.period_s = setup.timing.control_period_s
        plant_rng, self._camera_rng, self._jitter_rng = np.random.default_rng(setup.seed).spawn(3)
        self._plant = make_plant(setup, plant_rng)
        self._camera_spec = camera
        layout = setup.layout
        self._radius = setup.rig.bead.radius_um
        self._stage_mass = np.asarray(setup.rig.stage.mass_pN_s2_per_um, dtype=float)
        self._stage_damping = np.asarray(setup.rig.stage.damping_pN_s_per_um, dtype=float)
        self._axes = np.array([o.semi_axes_um for o in layout.objects], dtype=float).reshape(-1, 2)
        z0 = np.asarray(setup.rig.stage.initial_position_um, dtype=float)
        self._command = Command(
            trap_position_fov_um=layout.fingertip_position_um - z0, stage_input_pN=np.zeros(2)
        )
        self._pending: deque[tuple[float, FloatArray]] = deque()
        self._velocity_setpoint = np.zeros(2)
        self._stage_target_um: FloatArray | None = None
        self._frames: deque[Frame] = deque(maxlen=RING_BUFFER_FRAMES)
        self._ready = threading.Condition()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._camera_thread: threading.Thread | None = None
        self._job: _RenderJob | None = None
        """The newest tick handed to the camera and not yet taken (one slot: a newer tick
        replaces it, and the replaced one is a dropped frame)."""
        self._jobs = threading.Condition()
        self._tick = 0
        self._tick_wall_s = 0.0
        self._drive = StageDrive(mass_pN_s2_per_um=tuple(self._stage_mass),
                                 damping_pN_s_per_um=tuple(self._stage_damping))  # fmt: skip
        self._encoder: tuple[float, FloatArray, FloatArray, FloatArray] | None = None
        """(tick instant, z, ż, u in force): where the encoder's position between ticks comes
        from, replaced whole (one reference) so a reader never mixes two ticks."""
        self._failure: BaseException | None = None
        self.failed_part = ""
        """Which thread failed: ``the physics`` (the clock) or ``the camera`` (a render)."""
        self.truth: list[Measurement] = []
        """The true state at every tick, in order."""
        self.events: list[Event] = []
        """The physics' events (escapes, contacts, limits), the first MAX_EVENTS + 1."""
        self.held = False
        self.unrendered_frames = 0
        """Ticks advanced without a frame: the host was too late to render them."""
        self.worst_lateness_s = 0.0
        """Largest delay of a tick's work (its physics, or its render's start) behind its
        instant on the clock."""
        self.render_s: array[float] = array("d")
        """Wall time of every render (the virtual camera's cost on this host), s: 8 bytes a
        frame (6 MB an hour at 210 frames/s)."""
        self.advance_s: array[float] = array("d")
        """Wall time of every tick's physics (one frame of the plant), s."""

    # -- the clock ---------------------------------------------------------------------------

    def warm_up(self) -> None:
        """Compile the physics and the renderer (numba) before the clock starts, on a throw-away
        plant, so the first frames keep time and no compiler runs on the clock's thread (a
        fresh installation compiles for ~10 s on this 2-core machine; later runs load the
        cache). Called by :func:`microhands.rig.session.virtual_session`."""
        plant = make_plant(self.setup, np.random.default_rng(0))
        truth = plant.truth(0.0)
        self._render_with(truth, np.random.default_rng(0))
        plant.advance(self._command, 0.0)
        if isinstance(plant, WarmsUp):  # what later contacts reach
            plant.warm_up()

    @property
    def running(self) -> bool:
        """The clock and the camera are going (started, not closed, nothing has failed)."""
        threads = (self._thread, self._camera_thread)
        return all(t is not None and t.is_alive() for t in threads) and not self._stop.is_set()

    @property
    def failure(self) -> BaseException | None:
        """What stopped the rig's threads, if the physics or the renderer failed."""
        return self._failure

    def start(self) -> None:
        """Start the clock and the camera (idempotent)."""
        if self._thread is None:
            self._camera_thread = threading.Thread(target=self._camera_run, name="virtual-camera",
                                                   daemon=True)  # fmt: skip
            self._camera_thread.start()
            self._thread = threading.Thread(target=self._run, name="virtual-rig", daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Stop the clock and the camera and wait for their threads."""
        self._halt()
        for thread in (self._thread, self._camera_thread):
            if thread is not None:
                thread.join(timeout=5.0)
        self._thread = self._camera_thread = None

    def _failed(self, error: BaseException, part: str) -> None:
        """Stop both threads on the first failure and wake whoever waits for a frame."""
        if self._failure is None:
            self._failure, self.failed_part = error, part
        self._halt()

    def _halt(self) -> None:
        """Tell both threads to stop, and wake the camera and whoever waits for a frame."""
        self._stop.set()
        with self._jobs:
            self._jobs.notify_all()
        with self._ready:
            self._ready.notify_all()

    def _dropped(self) -> None:
        with self._lock:
            self.unrendered_frames += 1

    def _late(self, lateness_s: float) -> None:
        with self._lock:
            self.worst_lateness_s = max(self.worst_lateness_s, lateness_s)

    def _run(self) -> None:
        """The clock: every tick, the commands due, the state to the camera, one frame of
        physics."""
        start = time.monotonic()
        try:
            while not self._stop.is_set():
                time_s = self._tick * self.period_s
                truth = self._plant.truth(time_s)
                self._tick_wall_s = start + self._tick * self.period_s
                self.truth.append(truth)
                now = time.monotonic()
                self._apply_due_commands(now, truth)
                late = now - self._tick_wall_s
                self._late(late)
                if late <= RENDER_SLACK_PERIODS * self.period_s:
                    job = _RenderJob(self._tick, truth, self._tick_wall_s)
                    with self._jobs:
                        replaced, self._job = self._job, job
                        self._jobs.notify()
                    if replaced is not None:  # the camera was still busy with an older tick
                        self._dropped()
                else:
                    self._dropped()
                with self._lock:
                    command = self._command
                began = time.monotonic()
                report = self._plant.advance(command, time_s)
                self.advance_s.append(time.monotonic() - began)
                room = MAX_EVENTS + 1 - len(self.events)
                if report.events and room > 0:
                    self.events.extend(report.events[:room])
                self._tick += 1
                delay = start + self._tick * self.period_s - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
        except BaseException as error:
            self._failed(error, "the physics")

    def _camera_run(self) -> None:
        """The camera: render the newest tick handed over, unless its instant is more than the
        slack ago; queue the frame (it shows that tick's state; it arrives once rendered, the
        readout)."""
        try:
            while True:
                with self._jobs:
                    while self._job is None and not self._stop.is_set():
                        self._jobs.wait()
                    if self._stop.is_set():
                        return
                    job, self._job = self._job, None
                began = time.monotonic()
                late = began - job.shows_s
                self._late(late)
                if late > RENDER_SLACK_PERIODS * self.period_s:
                    self._dropped()
                    continue
                image = self._render(job.truth)
                self.render_s.append(time.monotonic() - began)
                with self._ready:
                    self._frames.append(Frame(image=image, timestamp_s=time.monotonic(),
                                              index=job.index, exposure_s=job.shows_s))  # fmt: skip
                    self._ready.notify_all()
        except BaseException as error:
            self._failed(error, "the camera")

    def _render(self, truth: Measurement) -> NDArray:
        return self._render_with(truth, self._camera_rng)

    def _render_with(self, truth: Measurement, rng: np.random.Generator) -> NDArray:
        z = truth.stage_position_um
        return render(self._camera_spec, truth.fingertip_position_um - z, self._radius,
                      truth.object_position_um - z, self._axes, truth.object_angle_rad,
                      rng)  # fmt: skip

    def _apply_due_commands(self, now: float, truth: Measurement) -> None:
        """The trap patterns whose latency has passed, and the stage drive from this tick's
        state (a drive from a stale state would make the servo ring)."""
        with self._lock:
            while self._pending and self._pending[0][0] <= now:
                _, traps = self._pending.popleft()
                self._command = Command(trap_position_fov_um=traps,
                                        stage_input_pN=self._command.stage_input_pN)  # fmt: skip
            if self._stage_target_um is not None:
                # a position servo: velocity set-point (target − z)/(3Δt); with the velocity
                # ramping to it within a frame, the error obeys e' = 5/6 e − 1/6 e'' (poles 1/2
                # and 1/3 per frame): it settles in a few frames without overshoot
                error = self._stage_target_um - truth.stage_position_um
                self._velocity_setpoint = error / (POSITION_SERVO_FRAMES * self.period_s)
            # a velocity-servo stage: the drive that reaches the set-point within a frame
            v = truth.stage_velocity_um_s
            mass, damping = self._stage_mass, self._stage_damping
            u = damping * self._velocity_setpoint + mass * (self._velocity_setpoint - v) / (
                self.period_s
            )
            self._command = Command(trap_position_fov_um=self._command.trap_position_fov_um,
                                    stage_input_pN=u)  # fmt: skip
            self._encoder = (self._tick_wall_s, truth.stage_position_um,
                             truth.stage_velocity_um_s, u)  # fmt: skip

    # -- device calls ------------------------------------------------------------------------

    def next_frame(self, after_index: int, timeout_s: float) -> Frame:
        """The oldest queued frame with index > ``after_index``."""
        deadline = time.monotonic() + timeout_s
        with self._ready:
            while True:
                if self._failure is not None:
                    raise DeviceError(f"virtual rig: {self.failed_part} failed: {self._failure}")
                for frame in self._frames:
                    if frame.index > after_index:
                        return frame
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DeviceTimeoutError(f"virtual camera: no frame within {timeout_s:g} s")
                self._ready.wait(left)

    def set_traps(self, positions_fov_um: FloatArray) -> None:
        """Queue a trap pattern; it acts after the latency (and jitter)."""
        if self.held:
            return
        delay = self.spec.trap_latency_s + self._jitter_rng.uniform(0.0, self.spec.jitter_s)
        with self._lock:
            self._pending.append((time.monotonic() + delay, np.array(positions_fov_um, float)))

    def set_stage_velocity(self, velocity_um_s: FloatArray) -> None:
        """The stage's velocity set-point (it moves on until told otherwise)."""
        with self._lock:
            self._stage_target_um = None
            self._velocity_setpoint = np.array(velocity_um_s, dtype=float).reshape(2)

    def set_stage_target(self, position_um: FloatArray) -> None:
        """The stage's position set-point: it goes there (within a frame) and stops, so a
        command that is not followed by another leaves the stage still, as a position-servo
        stage behind Micro-Manager's ``setXYPosition`` does."""
        with self._lock:
            self._stage_target_um = np.array(position_um, dtype=float).reshape(2)

    def stage_state(self) -> tuple[FloatArray, FloatArray]:
        """Encoder position and velocity now, between ticks as the stage moves there: from the
        last tick's state, the model's exact response ``M z̈ + B ż = u`` to the drive u in force
        over the tick's frame, then (if the next tick is late) on at the velocity reached.

        A real encoder moves between camera frames: one that jumped once a frame would make
        differentiated velocities jump between 0 and twice the truth, one carried forward at
        the tick's velocity misses the servo's change of velocity within the frame, and one
        that stood still while the rig's thread was late made them dip and jump."""
        encoder = self._encoder
        if encoder is None:
            truth = self.truth[-1] if self.truth else self._plant.truth(0.0)
            return truth.stage_position_um.copy(), truth.stage_velocity_um_s.copy()
        tick_s, position, velocity, u = encoder
        since = max(time.monotonic() - tick_s, 0.0)
        within = min(since, self.period_s)
        reached = self._drive.velocity_setpoint(u, velocity, within)
        here = self._drive.position_setpoint(u, position, velocity, within)
        return here + reached * (since - within), reached

    @property
    def camera_spec(self) -> CameraSpec:
        """The synthetic camera that renders the frames."""
        return self._camera_spec

    @property
    def trap_command_fov_um(self) -> FloatArray:
        """The trap pattern in force now (FOV frame)."""
        with self._lock:
            return self._command.trap_position_fov_um.copy()

    def hold_traps(self) -> None:
        """Safe state of the traps: the pattern in force stays, later commands are ignored."""
        with self._lock:
            self.held = True
            self._pending.clear()

    def camera(self) -> VirtualCamera:
        """The camera device."""
        return VirtualCamera(self)

    def stage(self) -> VirtualStage:
        """The stage device."""
        return VirtualStage(self)

    def traps(self) -> VirtualTraps:
        """The trap device."""
        return VirtualTraps(self)


class VirtualCamera:
    """:class:`~microhands.rig.devices.Camera` of a :class:`VirtualRig`."""

    def __init__(self, rig: VirtualRig) -> None:
        self._rig = rig
        self._last = -1

    def start(self) -> None:
        """Start the rig's clock."""
        self._rig.start()

    def stop(self) -> None:
        """Nothing to stop: the clock belongs to the rig."""

    def next_frame(self, timeout_s: float) -> Frame:
        """The next frame after the last one returned."""
        frame = self._rig.next_frame(self._last, timeout_s)
        self._last = frame.index
        return frame


class VirtualStage:
    """:class:`~microhands.rig.devices.Stage` of a :class:`VirtualRig`: a velocity-servo stage."""

    def __init__(self, rig: VirtualRig) -> None:
        self._rig = rig

    def position_um(self) -> FloatArray:
        """Encoder position."""
        return self._rig.stage_state()[0]

    def velocity_um_s(self) -> FloatArray:
        """Encoder velocity."""
        return self._rig.stage_state()[1]

    def set_velocity_um_s(self, velocity: FloatArray) -> None:
        """Velocity set-point."""
        self._rig.set_stage_velocity(velocity)

    def stop(self) -> None:
        """Velocity set-point 0."""
        self._rig.set_stage_velocity(np.zeros(2))


class VirtualTraps:
    """:class:`~microhands.rig.devices.TrapDevice` of a :class:`VirtualRig`."""

    def __init__(self, rig: VirtualRig) -> None:
        self._rig = rig
        self.latency_s = rig.spec.trap_latency_s
        self.max_update_rate_Hz = rig.spec.max_update_rate_Hz

    def set_positions(self, positions_fov_um: FloatArray) -> None:
        """New trap pattern (after the latency)."""
        self._rig.set_traps(positions_fov_um)

    def hold(self) -> None:
        """Keep the traps where they are."""
        self._rig.hold_traps()
