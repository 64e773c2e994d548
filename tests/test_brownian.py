"""Thermal motion against the known answers: equipartition, Lorentzian corner, free diffusion."""

from __future__ import annotations

import pytest

from microhands.experiments.physics_checks import free_diffusion_checks, trapped_bead_checks
from microhands.physics.parameters import RigSpec


@pytest.fixture(scope="module")
def trapped():
    return trapped_bead_checks(RigSpec())


def test_equipartition(trapped) -> None:
    variance, _ = trapped
    assert abs(variance.relative_error) < 0.05, variance


def test_power_spectrum_corner_frequency(trapped) -> None:
    _, corner = trapped
    assert abs(corner.relative_error) < 0.10, corner


def test_free_bead_mean_squared_displacement() -> None:
    for check in free_diffusion_checks(RigSpec()):
        assert abs(check.relative_error) < 0.05, check


def test_equipartition_check_catches_a_too_coarse_time_step() -> None:
    """The check can fail: at 2 substeps per ms (κΔt/γ = 0.24) Euler–Maruyama inflates ⟨x²⟩ by
    1/(1 − κΔt/2γ) ≈ 14 %, which the check must see."""
    variance, _ = trapped_bead_checks(RigSpec(), duration_s=10.0, substeps=2)
    assert variance.relative_error > 0.08, variance
