"""The stage, model (1): step response, end stops, quantisation."""

from __future__ import annotations

import numpy as np
import pytest

from microhands.control.simple import OpenLoopController
from microhands.experiments.physics_checks import stage_step_check
from microhands.physics.layout import FingertipSpec, Layout
from microhands.physics.parameters import RigSpec, StageSpec
from microhands.simulator import simulate
from tests.conftest import make_setup

STAGE = StageSpec(
    mass_pN_s2_per_um=(0.2, 0.05),
    damping_pN_s_per_um=(1.0, 0.5),
    initial_position_um=(10.0, -5.0),
    initial_velocity_um_s=(0.0, 0.3),
)


def _run_step(stage: StageSpec, u: tuple[float, float], duration_s: float = 1.5):
    layout = Layout(fingertips=(FingertipSpec(position_um=(34.0, 13.0)),))
    rig = RigSpec(stage=stage, brownian=False)
    setup = make_setup(layout, duration_s=duration_s, rig=rig)
    controller = OpenLoopController(trap_velocity_um_s=np.zeros(2), stage_input_pN=np.array(u))
    return simulate(setup, controller)


def test_step_response_matches_analytic_solution() -> None:
    check = stage_step_check(RigSpec(stage=STAGE, brownian=False), input_pN=(2.0, -1.0))
    assert check.measured < 1e-3, check


def test_recorded_stage_motion_satisfies_model_1() -> None:
    """Independent of the analytic formula: finite differences of z obey M z'' + B z' = u."""
    u = np.array([2.0, -1.0])
    result = _run_step(STAGE, tuple(u))
    m, b = np.array(STAGE.mass_pN_s2_per_um), np.array(STAGE.damping_pN_s_per_um)
    dt = result.time[1] - result.time[0]
    z = result["z"]
    velocity = (z[2:] - z[:-2]) / (2 * dt)
    acceleration = (z[2:] - 2 * z[1:-1] + z[:-2]) / dt**2
    residual = m * acceleration + b * velocity - u
    assert np.abs(residual).max() < 1e-3 * np.abs(u).max()


def test_stage_stops_at_end_of_travel_and_reports_it() -> None:
    stage = StageSpec(range_um=((-1.0, 1.0), (-1.0, 1.0)))
    result = _run_step(stage, (5.0, 0.0), duration_s=1.0)
    assert result["z"][:, 0].max() <= 1.0
    assert result["z"][-1, 0] == pytest.approx(1.0)
    assert len(result.events_of("stage_limit")) == 1


def test_quantised_stage_sits_on_resolution_grid() -> None:
    stage = StageSpec(quantize=True, resolution_um=0.01)
    result = _run_step(stage, (0.37, 0.11), duration_s=0.5)
    z = result["z"]
    assert np.abs(z / 0.01 - np.round(z / 0.01)).max() < 1e-6
    assert np.abs(np.diff(z[:, 0])).max() > 0  # it moved
