"""Physical constants and drag laws against textbook values."""

from __future__ import annotations

import math

import pytest

from microhands.physics import laws as physics
from microhands.physics.parameters import BeadSpec, Medium, ObjectSpec, RigSpec, TrapSpec


def test_water_at_25C_and_kT() -> None:
    medium = Medium()
    assert medium.viscosity == pytest.approx(0.890e-3, rel=5e-3)  # IAPWS: 0.8900 mPa s
    assert medium.kT_pN_um == pytest.approx(4.116e-3, rel=1e-3)


def test_bead_drag_and_diffusion_from_stokes() -> None:
    medium = Medium(viscosity_pN_s_per_um2=1e-3)
    bead = BeadSpec(radius_um=2.5)
    assert bead.drag_pN_s_per_um(medium) == pytest.approx(6 * math.pi * 1e-3 * 2.5, rel=1e-12)
    assert bead.diffusion_um2_per_s(medium) == pytest.approx(
        medium.kT_pN_um / (6 * math.pi * 1e-3 * 2.5), rel=1e-12
    )


def test_faxen_increases_drag_and_vanishes_far_from_wall() -> None:
    assert physics.faxen_parallel_factor(2.5, 1e6) == pytest.approx(1.0, abs=1e-5)
    # at h = 2a the series gives 1/(1 - 9/32 + 1/64 - 45/4096 - 1/512) = 1.385
    assert physics.faxen_parallel_factor(2.5, 5.0) == pytest.approx(1.3852, rel=1e-3)
    with pytest.raises(ValueError, match="must exceed"):
        physics.faxen_parallel_factor(2.5, 2.0)


def test_perrin_spheroid_tends_to_sphere_and_orders_correctly() -> None:
    eta = 1e-3
    par, perp, rot = physics.prolate_spheroid_drag(eta, 4.0, 4.0 * (1 - 1e-5))
    assert par == pytest.approx(6 * math.pi * eta * 4.0, rel=1e-4)
    assert perp == pytest.approx(6 * math.pi * eta * 4.0, rel=1e-4)
    par, perp, rot = physics.prolate_spheroid_drag(eta, 4.0, 3.999)
    assert par == pytest.approx(6 * math.pi * eta * 4.0, rel=1e-3)
    assert rot == pytest.approx(8 * math.pi * eta * 64.0, rel=1e-3)
    par, perp, rot = physics.prolate_spheroid_drag(eta, 5.0, 2.5)
    assert par < perp  # a rod moves more easily along its axis
    # a 2:1 prolate spheroid: gamma_par / (6 pi eta b) = 1.204 (Happel & Brenner table)
    assert par / (6 * math.pi * eta * 2.5) == pytest.approx(1.204, rel=5e-3)


def test_ellipse_object_drag_follows_its_body_axes() -> None:
    medium = Medium()
    along_x = ObjectSpec(shape="ellipse", semi_axes_um=(5.0, 2.5)).drag(medium)
    along_y = ObjectSpec(shape="ellipse", semi_axes_um=(2.5, 5.0)).drag(medium)
    assert along_x[0] < along_x[1]
    assert along_x[0] == pytest.approx(along_y[1])


def test_trap_calibration_in_the_literature_range() -> None:
    rig = RigSpec()
    kappa = rig.trap.stiffness_pN_per_um
    assert 5.0 <= kappa <= 50.0  # 5 µm bead at 100 mW
    assert rig.trap.peak_force_pN(rig.bead) == pytest.approx(kappa * 2.5 * math.exp(-0.5))
    assert TrapSpec(profile="linear").peak_force_pN(rig.bead) == math.inf
    # overdamped model: momentum relaxes in microseconds, far below the physics substep
    assert rig.bead.momentum_relaxation_time_s(rig.medium) < 1e-5
