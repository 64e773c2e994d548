"""Thermal motion against the known answers: equipartition, Lorentzian corner, free diffusion."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import curve_fit
from scipy.signal import welch

from microhands.controllers import HoldController
from microhands.layout import FingertipSpec, Layout
from microhands.parameters import RigSpec
from microhands.simulator import simulate
from tests.conftest import make_setup

CONTROL_RATE_HZ = 1000.0  # sample well above the corner frequency (≈ 76 Hz)


@pytest.fixture(scope="module")
def trapped_run():
    """Six independent trapped beads, 12 µm apart, for 30 s sampled at 1 kHz."""
    tips = tuple(
        FingertipSpec(position_um=(6.0 + 12.0 * (i % 3), 9.0 + 18.0 * (i // 3))) for i in range(6)
    )
    rig = RigSpec()
    setup = make_setup(
        Layout(fingertips=tips), duration_s=30.0, rig=rig, control_rate_Hz=CONTROL_RATE_HZ, seed=7
    )
    result = simulate(setup, HoldController())
    displacement = result["y"] - np.array([t.position_um for t in tips])[None]
    return rig, displacement.reshape(len(result.time), -1)


def test_equipartition(trapped_run) -> None:
    rig, displacement = trapped_run
    expected = rig.medium.kT_pN_um / rig.trap.stiffness_pN_per_um
    measured = displacement[500:].var(axis=0).mean()
    assert measured == pytest.approx(expected, rel=0.05)


def _aliased_lorentzian(f, variance, corner_Hz):
    """One-sided PSD of a trapped bead sampled every dt (Berg-Sørensen & Flyvbjerg 2004)."""
    dt = 1.0 / CONTROL_RATE_HZ
    c = np.exp(-2 * np.pi * corner_Hz * dt)
    return 2 * variance * dt * (1 - c * c) / (1 + c * c - 2 * c * np.cos(2 * np.pi * f * dt))


def test_power_spectrum_corner_frequency(trapped_run) -> None:
    rig, displacement = trapped_run
    expected_corner = rig.trap.stiffness_pN_per_um / (
        2 * np.pi * rig.bead.drag_pN_s_per_um(rig.medium)
    )
    f, psd = welch(displacement[500:], fs=CONTROL_RATE_HZ, nperseg=2048, axis=0)
    psd = psd.mean(axis=1)
    keep = f > 1.0
    (_variance, corner), _ = curve_fit(
        lambda f, v, fc: np.log(_aliased_lorentzian(f, v, fc)),
        f[keep],
        np.log(psd[keep]),
        p0=(1e-4, 30.0),
    )
    assert corner == pytest.approx(expected_corner, rel=0.10)


def test_free_bead_mean_squared_displacement() -> None:
    side = 14
    tips = tuple(
        FingertipSpec(position_um=(10.0 + 15.0 * (i % side), 10.0 + 15.0 * (i // side)),
                      trap_power_W=0.0)
        for i in range(side * side)
    )  # fmt: skip
    rig = RigSpec(fov_um=(250.0, 250.0))
    setup = make_setup(Layout(fingertips=tips), duration_s=10.0, rig=rig, seed=3)
    result = simulate(setup, HoldController())
    D = rig.bead.diffusion_um2_per_s(rig.medium)
    y = result["y"]
    for lag_s in (0.1, 0.5, 1.0):
        lag = round(lag_s * 210.0)
        msd = ((y[lag:] - y[:-lag]) ** 2).sum(axis=-1).mean()
        assert msd == pytest.approx(4 * D * lag / 210.0, rel=0.05), lag_s
