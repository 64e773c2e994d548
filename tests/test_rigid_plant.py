"""The rigid-grasp plant (7)–(8) with rotation against its analytic solutions."""

from __future__ import annotations

import numpy as np
import pytest

from microhands.interface import Command, Measurement, RigDescription
from microhands.physics.parameters import ObjectSpec, RigSpec
from microhands.simulator import simulate
from tests.conftest import FOV_CENTRE, grasp_layout, make_setup


class _OffsetTraps:
    """Test controller: traps held at their start, shifted by ``shift`` and turned by ``angle``."""

    def __init__(self, shift: tuple[float, float], angle: float) -> None:
        self.shift, self.angle = np.array(shift), angle

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        start = first.fingertip_position_um - first.stage_position_um
        centre = start.mean(axis=0)
        c, s = np.cos(self.angle), np.sin(self.angle)
        offset = start - centre
        turned = np.stack(
            [c * offset[:, 0] - s * offset[:, 1], s * offset[:, 0] + c * offset[:, 1]], 1
        )
        self.q = centre + self.shift + turned

    def step(self, measurement: Measurement) -> Command:
        return Command(trap_position_fov_um=self.q, stage_input_pN=np.zeros(2))


@pytest.fixture
def rigid_run():
    obj = ObjectSpec(shape="circle", semi_axes_um=(4.0, 4.0), position_um=FOV_CENTRE)
    layout = grasp_layout(object_spec=obj, n_fingers=4)
    rig = RigSpec(brownian=False)
    setup = make_setup(layout, duration_s=0.1, rig=rig, plant="rigid")
    shift, angle = (0.5, -0.3), 0.4
    return rig, layout, obj, shift, angle, simulate(setup, _OffsetTraps(shift, angle))


def test_rigid_translation_is_the_exponential_of_8(rigid_run) -> None:
    rig, layout, obj, shift, _, result = rigid_run
    n = len(layout.fingertips)
    kappa = rig.trap.stiffness_pN_per_um
    gamma_f = rig.bead.drag_pN_s_per_um(rig.medium)
    gamma_o = obj.drag(rig.medium)[0]
    rate = n * kappa / (n * gamma_f + gamma_o)  # (8): (n B_f + B_o) x' = kappa sum(q + z - y)
    t = result.time[:, None]
    expected = np.array(obj.position_um) + np.array(shift) * (1 - np.exp(-rate * t))
    assert np.abs(result["x"][:, 0] - expected).max() < 1e-3 * np.linalg.norm(shift)


def test_rigid_rotation_follows_the_trap_torque(rigid_run) -> None:
    rig, layout, obj, _, angle, result = rigid_run
    n = len(layout.fingertips)
    kappa = rig.trap.stiffness_pN_per_um
    gamma_f = rig.bead.drag_pN_s_per_um(rig.medium)
    lever = np.linalg.norm(np.array(layout.fingertips[0].position_um) - obj.position_um)
    rot_drag = obj.drag(rig.medium)[2] + n * gamma_f * lever**2
    k = n * kappa * lever**2 / rot_drag
    # theta' = k sin(alpha - theta)  =>  tan((alpha - theta)/2) = tan(alpha/2) exp(-k t)
    expected = angle - 2 * np.arctan(np.tan(angle / 2) * np.exp(-k * result.time))
    assert np.abs(result["theta"][:, 0] - expected).max() < 1e-3 * angle
    # fingertips keep their formation exactly
    y = result["y"]
    spread = np.linalg.norm(y[:, 0] - y[:, 2], axis=-1)
    assert np.ptp(spread) < 1e-9
