"""The real-time loop: frame in → measurement → controller step → trap and stage commands out.

Every frame, with a deadline of one camera period after the frame's acquisition time:

1. ``camera.next_frame`` (a :class:`~microhands.rig.devices.DeviceTimeoutError` after
   ``frame_timeout_s`` stops the run safely);
2. detection and tracking (:mod:`microhands.vision`) → a
   :class:`~microhands.interface.Measurement` in the stage frame (encoder position added,
   taken back to the frame's acquisition time with the encoder velocity: z − ż (t − t_frame));
3. ``controller.step`` — the same controller object ``microhands run`` uses;
4. physical limits: trap commands clamped to the FOV (counted);
5. if the deadline has not passed, the trap pattern and the stage velocity
   (:class:`~microhands.rig.stage_drive.StageDrive`) go out; otherwise the frame is *missed*: the
   last command stays in force and the frame is counted, never silently absorbed.

The camera hands over its newest frame; frames the loop was too slow for are dropped, show as
gaps in the frame index and count as missed (:attr:`LiveRecord.missed_fraction`).

The first frame sets the loop up: the illumination is fitted on it and it is detected whole
(~30 ms); it gets no command, and the record, its deadlines and its dropped frames start with
the frame after it.

Per frame the loop records the frame index and acquisition time, the latency from acquisition
to the command leaving, whether the deadline was missed, the measurement and the command.

Safety: a device error, a timeout, a lost fingertip identity, or any exception (Ctrl-C and
SIGTERM arrive as exceptions, :mod:`microhands.cli.exits`) brings the rig to its safe state —
traps hold their last positions (no bead is dropped), the stage stops — records the cause as
the run's ``stop_reason``, and re-raises after the record is returned to the caller's
``finally``.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import gc
import math
import time
from collections import deque
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microhands.interface import Controller, Measurement, RigDescription, WarmsUp
from microhands.rig.devices import Camera, DeviceError, Stage, TrapDevice, dated_read
from microhands.rig.record import LiveRecord
from microhands.rig.stage_drive import StageDrive
from microhands.vision.background import Background, fit_background
from microhands.vision.detection import (
    Detections,
    DetectorSpec,
    detect,
    detect_window,
    search_window,
)
from microhands.vision.local_detection import detect_near, objects_apart
from microhands.vision.local_detection import warm_up as warm_up_detection
from microhands.vision.tracking import Tracker, TrackerSpec

FloatArray = NDArray[np.float64]


FALLBACK_AFTER_FRAMES = 2
"""Frames in a row with a body not found near where it was before the next frame is searched by
the whole-frame detector (the tracker coasts over a frame or two; the whole-frame search costs
~3 ms of the 4.76 ms period)."""

PATTERNS_KEPT = 32
"""Trap patterns remembered with the instants they act (the one in force at a frame's exposure
is among the last few: a pattern acts a latency after it leaves, a frame arrives a render after
its exposure)."""


@dataclass(frozen=True, kw_only=True, slots=True)
class LiveSpec:
    """How long and how strictly the loop runs.

    Parameters
    ----------
    duration_s
        Wall time of the run.
    frame_timeout_s
        Longest wait for a frame before the run stops safely.
    search_margin_um
        Margin of the detection window (below).
    """

    duration_s: float
    frame_timeout_s: float = 0.5
    search_margin_um: float | None = 1.0
    """After the first frame, detection looks for each body only near where it was in the last
    frame processed, within this margin (:mod:`microhands.vision.local_detection`; 1 µm is
    210 µm/s of motion between frames at 210 frames/s, and below the 0.6 a the bead windows
    allow); a body not found there sends the frame to the whole-frame detector; trap steps are
    kept within half the margin (:func:`trap_step_limit_um`); ``None``: the whole frame every
    frame."""


@dataclass(frozen=True, kw_only=True, slots=True)
class LiveRig:
    """The devices and what the loop knows of the rig.

    Parameters
    ----------
    camera, stage, traps
        The devices (:mod:`microhands.rig.devices`).
    description
        What the controller is told (period, hands, objects, FOV).
    detector
        Detection settings matched to the camera (pixel size, bead radius).
    drive
        The stage's servo model (u → velocity set-point).
    first
        The fingertips' and objects' identities at the start, as an operator sets them: the
        initial state in the stage frame.
    max_trap_speed_um_s
        Fastest a trap may move: a trap command further than this × the frame period from the
        last one sent is cut back along its step (counted). The rig sets it from the trap's
        escape speed F_max/γ and the device's own limit (``inf``: none); the loop also keeps
        each step within half its detection margin (:func:`trap_step_limit_um`).
    stage_range_um
        ((x_min, x_max), (y_min, y_max)) of stage travel: a velocity set-point that would take
        the stage past an end within the frame is set to 0 on that axis (counted).
    """

    camera: Camera
    stage: Stage
    traps: TrapDevice
    description: RigDescription
    detector: DetectorSpec
    drive: StageDrive
    first: Measurement
    max_trap_speed_um_s: float = math.inf
    stage_range_um: tuple[tuple[float, float], tuple[float, float]] = (
        (-math.inf, math.inf),
        (-math.inf, math.inf),
    )


def run_live(
    rig: LiveRig,
    controller: Controller,
    spec: LiveSpec,
    record: LiveRecord | None = None,
    on_frame: Callable[[LiveRecord], None] | None = None,
    check: Callable[[], None] | None = None,
    scheduling: AbstractContextManager[Any] | None = None,
) -> LiveRecord:
    """Run the loop for ``spec.duration_s``; see the module notes. ``record`` (if given) is
    filled as the run goes, so a caller keeps what was recorded when an exception escapes;
    ``on_frame(record)`` is called after every recorded frame (to write the record as it goes,
    :mod:`microhands.rig.recording`: it must take microseconds, not milliseconds); ``check()``
    is called once per frame and may raise to stop the run (signals: :class:`microhands.cli.exits.
    DeferredSignals`), so a stop lands between frames, never inside a device call.
    ``scheduling`` (:func:`microhands.rig.realtime.real_time_scheduling`) is entered after the
    warm-ups, which may compile, and just before the camera starts, so the threads the camera
    and a virtual rig start inherit it; it is left once the rig is in its safe state."""
    record = LiveRecord() if record is None else record
    period = rig.description.control_period_s
    fov = np.asarray(rig.description.fov_um, dtype=float)
    tracker = Tracker(
        TrackerSpec(),
        fingertip_position_um=rig.first.fingertip_position_um,
        object_position_um=rig.first.object_position_um,
        object_angle_rad=rig.first.object_angle_rad,
        fingertip_hand=rig.description.fingertip_hand,
        time_s=0.0,
        frame=0,
    )
    controller.reset(rig.description, rig.first)
    _warm_up(controller, rig.first)
    background = None
    measurement: Measurement | None = None  # the last frame's: where to look in the next
    n_beads, incomplete = len(rig.first.fingertip_position_um), 0
    reach_object = 0.0
    velocity = np.zeros(2)
    sent = rig.first.fingertip_position_um - rig.first.stage_position_um  # the traps' pattern
    # the patterns sent and when each acts (sent + the device's latency): the traps in force at
    # a frame's exposure predict where its fingertips are (they follow their traps)
    patterns: deque[tuple[float, FloatArray]] = deque([(-math.inf, sent)], maxlen=PATTERNS_KEPT)
    max_step_um = trap_step_limit_um(rig, spec)
    start = None
    warm_up_detection()
    with scheduling if scheduling is not None else contextlib.nullcontext():
        collecting = gc.isenabled()
        gc.collect()
        gc.disable()  # the loop makes no reference cycles; a collector pause would cost frames
        try:
            rig.camera.start()
            while True:
                frame = rig.camera.next_frame(spec.frame_timeout_s)
                if check is not None:
                    check()
                start = frame.shows_s if start is None else start
                time_s = frame.shows_s - start  # the controller's clock: the instants frames show
                if time_s > spec.duration_s:
                    break
                z, z_dot = stage_at(rig.stage, frame.shows_s)
                if background is None:  # the set-up frame: illumination, a whole-frame detection
                    background = fit_background(frame.image, rig.detector.background_block_px)
                    setting_up = True
                else:
                    setting_up = False
                found = _detect(rig, spec, frame.image, background, measurement, reach_object,
                                incomplete >= FALLBACK_AFTER_FRAMES)  # fmt: skip
                seen_all = len(found.bead_positions_px) >= n_beads and len(
                    found.object_positions_px
                ) >= len(rig.first.object_position_um)
                incomplete = 0 if seen_all else incomplete + 1
                seen = found.to_fov_um(rig.detector.pixel_size_um)
                if seen.object_semi_axes_um.size:
                    reach_object = max(reach_object, float(seen.object_semi_axes_um.max()))
                in_force = next(q for acts_s, q in reversed(patterns) if acts_s <= frame.shows_s)
                tracked = tracker.update(frame.index, time_s, seen, z, z_dot, in_force + z)
                if any(e.kind == "identity_lost" for e in tracker.events):
                    raise DeviceError("tracking lost a fingertip's identity")
                measurement = tracked.to_measurement()
                if setting_up:  # no command from it; the record and its deadlines start after it
                    continue
                command = controller.step(measurement)
                traps = np.asarray(command.trap_position_fov_um, dtype=float)
                inside = np.clip(traps, 0.0, fov)
                record.clamped_traps += int(np.any(inside != traps, axis=1).sum())
                inside, slowed = limit_trap_steps(inside, sent, max_step_um)
                record.speed_limited_traps += slowed
                velocity = rig.drive.velocity_setpoint(command.stage_input_pN, velocity, period)
                velocity, stopped = limit_stage(velocity, z, rig.stage_range_um, period)
                record.stage_limited_frames += int(stopped)
                late = time.monotonic() > frame.timestamp_s + period
                if not late:
                    rig.traps.set_positions(inside)
                    patterns.append((time.monotonic() + rig.traps.latency_s, inside))
                    rig.stage.set_velocity_um_s(velocity)
                    sent = inside
                record.frame_index.append(frame.index)
                record.acquired_s.append(frame.timestamp_s)
                record.latency_s.append(time.monotonic() - frame.timestamp_s)
                record.missed.append(late)
                record.measurement.append(measurement)
                record.command.append(dataclasses.replace(command, trap_position_fov_um=inside))
                if on_frame is not None:
                    on_frame(record)
        except BaseException as error:
            interrupt = _interrupt_behind(error)
            record.stop_reason = f"{type(interrupt or error).__name__}: {interrupt or error}"
            _safe_state(rig)
            if interrupt is not None:  # a signal that a device library wrapped in its own error
                raise interrupt from None
            raise
        finally:
            rig.camera.stop()
            if collecting:
                gc.enable()
        _safe_state(rig)
    return record


def stage_at(stage: Stage, instant_s: float) -> tuple[FloatArray, FloatArray]:
    """The stage's position at ``instant_s`` (a frame's exposure, earlier) and its velocity.

    The encoder is read now (dated by :func:`~microhands.rig.devices.dated_read`) and taken back
    along the encoder velocity: z − ż (t_read − t)."""
    read_s, z_now = dated_read(stage.position_um)
    z_dot = stage.velocity_um_s()
    return z_now - z_dot * (read_s - instant_s), z_dot


def trap_step_limit_um(rig: LiveRig, spec: LiveSpec) -> float:
    """How far a trap may move in one frame: the rig's trap speed limit (escape speed, device)
    and, where detection looks only near the last positions, half the search margin (a bead
    that moves further between frames than the margin is lost to the camera, and a bead
    relaxing onto a stepping trap, pushed by its contacts, moved up to 1.45× the trap's step in
    a frame in exp1's scene)."""
    period = rig.description.control_period_s
    step = rig.max_trap_speed_um_s * period
    if spec.search_margin_um is not None:
        step = min(step, 0.5 * spec.search_margin_um)
    return step


def limit_trap_steps(
    traps: FloatArray, last: FloatArray, max_step_um: float
) -> tuple[FloatArray, int]:
    """``traps`` with every step from ``last`` longer than ``max_step_um`` cut back to it along
    its direction; the number cut."""
    step = traps - last
    length = np.linalg.norm(step, axis=1)
    over = length > max_step_um
    if not over.any():
        return traps, 0
    scale = np.where(over, max_step_um / np.where(over, length, 1.0), 1.0)
    return last + step * scale[:, None], int(over.sum())


def limit_stage(
    velocity: FloatArray,
    position: FloatArray,
    range_um: tuple[tuple[float, float], tuple[float, float]],
    period_s: float,
) -> tuple[FloatArray, bool]:
    """``velocity`` with the axes that would pass an end of travel within the frame set to 0;
    whether any was."""
    low, high = np.array(range_um, dtype=float).T
    ahead = position + velocity * period_s
    past = ((ahead < low) & (velocity < 0)) | ((ahead > high) & (velocity > 0))
    if not past.any():
        return velocity, False
    return np.where(past, 0.0, velocity), True


def _warm_up(controller: Controller, first: Measurement) -> None:
    """Before the clock starts: the controller's own warm-up (:class:`~microhands.interface.
    WarmsUp`: the paths a first step does not reach, such as collision avoidance), then one
    step of a copy of it: its first step compiles or loads its kernels (~30 ms), which the
    first frame of the run must not pay. A controller that cannot be copied gets no twin step
    (its first frame may then be late)."""
    if isinstance(controller, WarmsUp):
        controller.warm_up()
    try:
        twin = copy.deepcopy(controller)
    except Exception:
        return
    twin.step(first)


def _detect(
    rig: LiveRig,
    spec: LiveSpec,
    image: NDArray,
    background: Background,
    last: Measurement | None,
    reach_object_um: float,
    fallback: bool = False,
) -> Detections:
    """This frame's detections: the whole frame first, then near the last frame's bodies
    (:func:`~microhands.vision.local_detection.detect_near`), or in the window around all of
    them while two objects are too close for separate windows."""
    detector = rig.detector
    if last is None or spec.search_margin_um is None:
        return detect(image, detector, background)
    scale = np.asarray(detector.pixel_size_um, dtype=float)
    z = last.stage_position_um
    beads = (last.fingertip_position_um - z) / scale - 0.5
    objects = (last.object_position_um - z) / scale - 0.5
    margin_px = spec.search_margin_um / scale.min()
    reach_px = np.full((len(objects), 2), reach_object_um / scale.min())
    if objects_apart(objects, reach_px, margin_px):
        angles = np.zeros(len(objects))  # circular gates: the objects' reach in every direction
        near = detect_near(image, detector, background, beads, objects, angles, reach_px,
                           margin_px)  # fmt: skip
        complete = len(near.bead_positions_px) == len(beads) and len(
            near.object_positions_px
        ) == len(objects)
        if complete or not fallback:
            return near
        # a body not seen where it was for FALLBACK_AFTER_FRAMES frames (a bead whose spot an
        # object hides, one that moved too far): the whole-frame detector searches the window
        # around all bodies, its ring test for beads without a spot included
    centres = np.concatenate([beads, objects])
    reach = np.concatenate([np.full(len(beads), detector.bead_radius_um / scale.min()),
                            reach_px[:, 0]]) + margin_px  # fmt: skip
    window = search_window(centres, reach, image.shape)
    return detect_window(image, window, detector, background)


def _interrupt_behind(error: BaseException) -> BaseException | None:
    """A signal-raised exception (a ``BaseException`` that is no ``Exception``) that ``error``
    wraps, if any: device libraries may catch it inside a call and raise their own error."""
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        if not isinstance(current, Exception):
            return current if current is not error else None
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def _safe_state(rig: LiveRig) -> None:
    """Traps hold their last positions, the stage stops (errors here are not raised again)."""
    for action in (rig.traps.hold, rig.stage.stop):
        try:
            action()
        except Exception:  # the other device must still be made safe
            pass
