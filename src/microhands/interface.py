"""The seam between a rig (simulated or real) and a controller.

A controller sees only :class:`RigDescription` (once) and :class:`Measurement` (every frame) and
answers with a :class:`Command`. Nothing here refers to the simulator, so the same controller
object can drive a microscope from camera and encoder readings.

Shapes: F fingertips, O objects, H hands; positions are in µm, the trap commands in the FOV
frame, everything else in the stage frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, slots=True)
class RigDescription:
    """What a controller may know about the rig before the run starts.

    Parameters
    ----------
    control_period_s
        Time between two measurements (1/frame rate).
    fingertip_hand
        Hand index of each fingertip (−1 for none); shape (F,).
    hand_object
        Object index grasped by each hand; shape (H,).
    fov_um
        Size of the field of view; trap commands must lie inside ``[0, fov]``.
    """

    control_period_s: float
    fingertip_hand: NDArray[np.int64]
    hand_object: NDArray[np.int64]
    fov_um: tuple[float, float]

    @property
    def n_fingertips(self) -> int:
        """Number of fingertips F."""
        return int(self.fingertip_hand.shape[0])


@dataclass(frozen=True, kw_only=True, slots=True)
class Measurement:
    """What the cameras and the stage encoders report at one frame.

    Parameters
    ----------
    time_s
        Time stamp of the frame.
    fingertip_position_um
        Bead centres in the stage frame, (F, 2).
    object_position_um
        Object centres in the stage frame, (O, 2).
    object_angle_rad
        Object orientations, (O,).
    stage_position_um
        FOV origin in the stage frame, z, (2,).
    stage_velocity_um_s
        ż from the encoders, (2,).
    """

    time_s: float
    fingertip_position_um: FloatArray
    object_position_um: FloatArray
    object_angle_rad: FloatArray
    stage_position_um: FloatArray
    stage_velocity_um_s: FloatArray


@dataclass(frozen=True, kw_only=True, slots=True)
class Command:
    """What a controller sends to the rig for the next frame (held constant over the frame).

    Parameters
    ----------
    trap_position_fov_um
        Trap centres q in the FOV frame, (F, 2).
    stage_input_pN
        Stage drive u, (2,).
    stage_target_um
        The stage position the controller is aiming at this frame (z_d), recorded for plots;
        ``None`` if it has none.
    telemetry
        Extra per-frame signals the controller wants recorded (name → array of fixed shape).
    """

    trap_position_fov_um: FloatArray
    stage_input_pN: FloatArray
    stage_target_um: FloatArray | None = None
    telemetry: Mapping[str, FloatArray] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """Anything that turns measurements into commands."""

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        """Prepare for a run, given the rig and the first measurement."""
        ...

    def step(self, measurement: Measurement) -> Command:
        """Return the command to hold until the next measurement."""
        ...


@runtime_checkable
class WarmsUp(Protocol):
    """A controller or plant with compiled paths that its first step may not reach (a real-time
    loop, and the virtual rig for its plant, call :meth:`warm_up` before the clock starts, so no
    path compiles on the clock)."""

    def warm_up(self) -> None:
        """Compile, or load from the cache, everything any later step may run."""
        ...


@runtime_checkable
class AdaptiveController(Controller, Protocol):
    """A controller whose Lyapunov function the simulator can evaluate (the paper's)."""

    def adaptation_gains(self) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
        """Diagonals of the hand adaptation gain L_k and the stage adaptation gain L_s."""
        ...
