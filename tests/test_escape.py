"""A trap moved faster than its bead can follow loses it, and the escape is recorded."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from microhands.control.simple import OpenLoopController
from microhands.interface import Command, Measurement, RigDescription
from microhands.physics.layout import FingertipSpec, Layout
from microhands.physics.parameters import RigSpec, TrapSpec
from microhands.simulator import simulate
from tests.conftest import make_setup

START = (4.0, 18.0)


class _JumpTo:
    """Test controller: command every trap to one far target at once."""

    def __init__(self, target_fov_um: tuple[float, float]) -> None:
        self.target = np.array(target_fov_um)

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        self.n = rig.n_fingertips

    def step(self, measurement: Measurement) -> Command:
        return Command(
            trap_position_fov_um=np.tile(self.target, (self.n, 1)), stage_input_pN=np.zeros(2)
        )


def _drag_at(speed_fraction: float):
    """Drag one bead 40 µm by a trap that moves continuously at a fraction of the escape speed."""
    rig = RigSpec()
    escape_speed = rig.trap.escape_speed_um_s(rig.bead, rig.medium)
    trap = dataclasses.replace(rig.trap, speed_limit_um_s=speed_fraction * escape_speed)
    rig = dataclasses.replace(rig, trap=trap)
    layout = Layout(fingertips=(FingertipSpec(position_um=START),))
    setup = make_setup(layout, duration_s=0.2, rig=rig, seed=11)
    return simulate(setup, _JumpTo((44.0, 18.0)))


def test_bead_follows_a_trap_below_escape_speed() -> None:
    result = _drag_at(0.85)
    assert not result.events_of("bead_escape")
    assert result["y"][-1, 0, 0] == pytest.approx(44.0, abs=0.2)


def test_bead_escapes_a_trap_above_escape_speed() -> None:
    result = _drag_at(1.15)
    escapes = result.events_of("bead_escape")
    assert len(escapes) == 1
    assert escapes[0].body == "fingertips[0]"
    assert escapes[0].value > 2 * RigSpec().bead.radius_um
    assert result["y"][-1, 0, 0] < 20.0  # left behind


def test_trap_jump_loses_the_bead_and_slow_steps_do_not() -> None:
    layout = Layout(fingertips=(FingertipSpec(position_um=START),))
    rig = RigSpec()
    jump = simulate(make_setup(layout, duration_s=0.05, rig=rig), _JumpTo((14.0, 18.0)))
    assert jump.events_of("bead_escape")
    slow = simulate(
        make_setup(layout, duration_s=0.5, rig=rig),
        OpenLoopController(trap_velocity_um_s=np.array([20.0, 0.0]), stage_input_pN=np.zeros(2)),
    )
    assert not slow.events_of("bead_escape")


def test_linear_trap_never_loses_its_bead() -> None:
    rig = dataclasses.replace(RigSpec(), trap=TrapSpec(profile="linear"))
    layout = Layout(fingertips=(FingertipSpec(position_um=START),))
    result = simulate(make_setup(layout, duration_s=0.05, rig=rig), _JumpTo((14.0, 18.0)))
    assert not result.events_of("bead_escape")
    assert result["y"][-1, 0, 0] == pytest.approx(14.0, abs=0.1)
