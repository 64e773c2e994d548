"""microhands' rigid-grasp plant against the plain solve_ivp closed loop of the benchmark.

``benchmarks/peer_solve_ivp.py`` writes exp1's rigid-grasp equations and stage carry in NumPy
and integrates them with ``scipy.integrate.solve_ivp``, without any of microhands' plant code;
here it runs tight (DOP853, rtol = atol = 1e-10) as the reference for microhands' RK4 plant at
its default substeps.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

from microhands.interface import Command, Measurement, RigDescription

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
peer = importlib.import_module("peer_solve_ivp")

TIGHT = {"rtol": 1e-10, "method": "DOP853"}

CLOSED_LOOP_S = 1.0
CLOSED_LOOP_TOLERANCE_UM = 3e-6
"""Measured: the objects of microhands' plant are at most 8.7e-7 µm from the tight solve_ivp
trajectory after 1 s of exp1's closed loop (3.5e-8 µm at twice the substeps; before the
Runge–Kutta stages read the stage at their own times it was 2.1e-3 µm, second order). Wrong
physics in the plain model moves them by more than this tolerance (measured):
bead + object drag ×1.01 by 1.8e-2 µm, trap stiffness ×1.01 by 1.8e-2 µm, stage damping ×1.01
by 1.4e-2 µm, the traps carried with the stage position at the start of the frame instead of
z(t) by 1.7 µm, not carried at all by 76 µm."""

OPEN_LOOP_S = 0.1
OPEN_LOOP_POSITION_TOLERANCE_UM = 1.5e-6
OPEN_LOOP_ANGLE_TOLERANCE_RAD = 1.5e-6
"""Measured: over 0.1 s of step commands that shift and turn both hands while the stage
accelerates, microhands' plant is at most 3.6e-7 µm and 3.6e-7 rad from the tight solve_ivp
trajectory (2.1e-8 µm and 2.1e-8 rad at twice the substeps: fourth order). In the plain model,
(measured)
bead + object drag ×1.01 moves the objects by 1.6e-3 µm, stage damping ×1.01 by 7.5e-4 µm, the
frame-start stage carry by 9.3e-3 µm, no carry by 35 µm; rotational drag ×1.01 moves the angles
by 8.6e-4 rad, trap stiffness ×1.01 by 8.5e-4 rad (and the objects by 1.6e-3 µm)."""


@pytest.fixture(scope="module")
def exp1():
    scenario, setup = peer.exp1_rigid(CLOSED_LOOP_S)
    return scenario, setup


def test_closed_loop_of_exp1_matches_solve_ivp(exp1) -> None:
    scenario, setup = exp1
    ours = peer.run_microhands(setup, scenario.make_controller(setup))
    reference = peer.run_solve_ivp(setup, scenario.make_controller(setup), **TIGHT)
    moved = np.linalg.norm(reference.x[-1] - reference.x[0], axis=-1).min()
    assert moved > 0.5  # the objects travel: the comparison is not of two resting states
    assert peer.max_position_error(ours, reference) < CLOSED_LOOP_TOLERANCE_UM


class _ShiftAndTurn:
    """Each hand's traps stepped by ``shift`` and turned by ``angle`` about the hand's centre;
    a constant stage drive ``drive``."""

    def __init__(
        self, shift: tuple[float, float], angle: float, drive: tuple[float, float]
    ) -> None:
        self.shift, self.angle, self.drive = np.array(shift), angle, np.array(drive)

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        start = first.fingertip_position_um - first.stage_position_um
        q = np.empty_like(start)
        c, s = np.cos(self.angle), np.sin(self.angle)
        for hand in np.unique(rig.fingertip_hand):
            mine = rig.fingertip_hand == hand
            centre = start[mine].mean(axis=0)
            offset = start[mine] - centre
            turned = np.stack(
                [c * offset[:, 0] - s * offset[:, 1], s * offset[:, 0] + c * offset[:, 1]], 1
            )
            q[mine] = centre + self.shift + turned
        self.q = q

    def step(self, measurement: Measurement) -> Command:
        return Command(trap_position_fov_um=self.q, stage_input_pN=self.drive)


def test_step_response_with_rotation_and_stage_matches_solve_ivp(exp1) -> None:
    _, setup = exp1
    setup = dataclasses.replace(
        setup, timing=dataclasses.replace(setup.timing, duration_s=OPEN_LOOP_S)
    )

    def controller() -> _ShiftAndTurn:
        return _ShiftAndTurn(shift=(0.4, -0.3), angle=0.3, drive=(2.0, -1.0))

    ours = peer.run_microhands(setup, controller())
    reference = peer.run_solve_ivp(setup, controller(), **TIGHT)
    assert np.ptp(reference.angle, axis=0).min() > 0.25  # the hands turn
    assert peer.max_position_error(ours, reference) < OPEN_LOOP_POSITION_TOLERANCE_UM
    assert np.abs(ours.angle - reference.angle).max() < OPEN_LOOP_ANGLE_TOLERANCE_RAD


def test_rigid_plant_is_fourth_order_with_the_moving_stage(exp1) -> None:
    """Doubling the substeps divides the error by about 16 (measured 17), positions included:
    the traps' travel with the stage is integrated to the Runge–Kutta order (a stage position
    held over each substep would give 4)."""
    _, setup = exp1
    setup = dataclasses.replace(
        setup, timing=dataclasses.replace(setup.timing, duration_s=OPEN_LOOP_S)
    )

    def controller() -> _ShiftAndTurn:
        return _ShiftAndTurn(shift=(0.4, -0.3), angle=0.3, drive=(2.0, -1.0))

    reference = peer.run_solve_ivp(setup, controller(), **TIGHT)
    default = peer.run_microhands(setup, controller())
    doubled = peer.run_microhands(setup, controller(), substeps=2 * default.substeps)
    ratio = peer.max_position_error(default, reference) / peer.max_position_error(
        doubled, reference
    )
    assert ratio > 10.0
