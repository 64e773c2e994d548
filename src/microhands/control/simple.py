"""Simple controllers that need no model: hold and open loop.

They make the plant testable on its own and serve as baselines; the paper's cooperative
controller lives in its own module and uses the same seam (:mod:`microhands.interface`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from microhands.interface import Command, Measurement, RigDescription

FloatArray = NDArray[np.float64]


class OpenLoopController:
    """Traps move at constant velocities from where they start; the stage drive is constant.

    ``q_i(t) = q_i(0) + v_i t`` in the FOV frame and ``u(t) = u`` (a step at t = 0), with
    ``q_i(0) = y_i(0) − z(0)`` (each trap starts on its bead).

    Parameters
    ----------
    trap_velocity_um_s
        (F, 2) per fingertip, or (2,) for all.
    stage_input_pN
        Constant stage drive, (2,).
    """

    def __init__(self, *, trap_velocity_um_s: FloatArray, stage_input_pN: FloatArray) -> None:
        self._velocity = np.asarray(trap_velocity_um_s, dtype=float)
        self._input = np.asarray(stage_input_pN, dtype=float).reshape(2)
        self._start = np.zeros((0, 2))
        self._t0 = 0.0
        self._z0 = np.zeros(2)

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        """Remember where the traps start."""
        self._start = first.fingertip_position_um - first.stage_position_um
        self._velocity = np.broadcast_to(self._velocity, self._start.shape).copy()
        self._t0 = first.time_s
        self._z0 = first.stage_position_um.copy()

    def step(self, measurement: Measurement) -> Command:
        """Traps at ``q(0) + v t``; stage drive ``u``."""
        elapsed = measurement.time_s - self._t0
        return Command(
            trap_position_fov_um=self._start + self._velocity * elapsed,
            stage_input_pN=self._input.copy(),
            stage_target_um=self._z0.copy(),
        )


class HoldController(OpenLoopController):
    """Every trap stays where it started in the FOV frame; no stage drive."""

    def __init__(self) -> None:
        super().__init__(trap_velocity_um_s=np.zeros(2), stage_input_pN=np.zeros(2))
