"""What every plant offers the simulator: its true state and one frame of motion."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from microhands.events import Event
from microhands.interface import Command, Measurement

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, slots=True)
class FrameReport:
    """What happened inside one frame, besides the new state.

    Attributes
    ----------
    fingertip_contact_force_pN
        Contact force on each fingertip averaged over the frame, (F, 2).
    object_contact_force_pN
        Contact force on each object averaged over the frame, (O, 2).
    object_contact_torque_pN_um
        Contact torque on each object averaged over the frame, (O,).
    max_overlap_um
        Largest interpenetration left by the contact solver in any substep (≤ 0: none).
    events
        Events detected during the frame.
    """

    fingertip_contact_force_pN: FloatArray
    object_contact_force_pN: FloatArray
    object_contact_torque_pN_um: FloatArray
    max_overlap_um: float
    events: list[Event]


class Plant(Protocol):
    """A simulated rig."""

    n_substeps: int
    """Physics substeps per control frame."""

    def truth(self, time_s: float) -> Measurement:
        """The true state, in the form a perfect measurement would report it."""
        ...

    def trap_fov_um(self) -> FloatArray:
        """Where the traps actually are, FOV frame, (F, 2)."""
        ...

    def advance(self, command: Command, time_s: float) -> FrameReport:
        """Hold ``command`` for one frame starting at ``time_s``."""
        ...
