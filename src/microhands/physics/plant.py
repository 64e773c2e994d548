"""What every plant offers the simulator: its true state and one frame of motion."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from microhands.interface import Command, Measurement
from microhands.storage.events import Event

FloatArray = NDArray[np.float64]

SUBSTEPS_PER_RELAXATION_TIME = 40
"""Physics substeps per trap relaxation time γ/κ (see :func:`substeps_per_frame`).

Euler–Maruyama on a trapped bead over-estimates ⟨x²⟩ by a factor 1/(1 − κΔt/(2γ)): 40 substeps
per γ/κ keep that bias at 1.3 % and the deterministic relaxation error below 1.3 % per step.
"""

RK4_SUBSTEPS_PER_RELAXATION_TIME = 8
"""Substeps per relaxation time for the deterministic RK4 integration of the rigid-grasp plant:
its local error per step is ~ (Δt/τ)⁵/120 ≈ 2e-7, far below anything the controller sees.
"""


def substeps_per_frame(
    frame_s: float,
    shortest_relaxation_time_s: float,
    per_relaxation_time: int = SUBSTEPS_PER_RELAXATION_TIME,
    fixed: int | None = None,
) -> int:
    """Physics substeps per control frame for a plant whose fastest relaxation time is given.

    Parameters
    ----------
    frame_s
        Control period (one camera frame).
    shortest_relaxation_time_s
        Fastest relaxation time of the plant (``inf``: nothing relaxes, one substep).
    per_relaxation_time
        Substeps wanted per relaxation time (depends on the integrator).
    fixed
        A number of substeps set by the user; returned unchanged when given.
    """
    if fixed is not None:
        return fixed
    if not math.isfinite(shortest_relaxation_time_s):
        return 1
    per_frame = frame_s / shortest_relaxation_time_s
    return max(1, math.ceil(per_frame * per_relaxation_time))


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


@dataclass(frozen=True, kw_only=True, slots=True)
class TrapLight:
    """What a trap device with uneven light makes of a pattern, for one frame.

    Attributes
    ----------
    gain
        Each trap's stiffness over its nominal one, (F,) (its share of the light).
    ghost_fov_um
        Spots of stray light strong enough to act on a bead (an SLM hologram's ghosts), FOV
        frame, (G, 2); they move with the stage as the traps do.
    ghost_gain
        Each ghost's stiffness over the nominal trap's, (G,).
    """

    gain: FloatArray
    ghost_fov_um: FloatArray
    ghost_gain: FloatArray


class Plant(Protocol):
    """A simulated rig."""

    n_substeps: int
    """Physics substeps per control frame."""
    stiffness_pN_per_um: FloatArray
    """Each trap's stiffness now, (F,); a trap device with uneven spots sets it per frame."""

    def truth(self, time_s: float) -> Measurement:
        """The true state, in the form a perfect measurement would report it."""
        ...

    def trap_fov_um(self) -> FloatArray:
        """Where the traps actually are, FOV frame, (F, 2)."""
        ...

    def advance(self, command: Command, time_s: float) -> FrameReport:
        """Hold ``command`` for one frame starting at ``time_s``."""
        ...
