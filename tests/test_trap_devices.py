"""Trap devices: an AOD's frequencies and time-sharing, and what time-sharing does to a trap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from microhands.experiments import load_experiment
from microhands.physics.time_sharing import (
    duty_cycles,
    ripple_variance_ratio,
    time_shared_stiffness,
)
from microhands.rig.aod import AODSpec, AODTrapDevice, time_shared_setup
from microhands.rig.devices import DeviceError, TrapDevice
from microhands.simulator import make_plant

GAMMA, KT = 0.04196, 4.114e-3  # a 5 µm bead in water at 25 °C (pN·s/µm, pN·µm)


def _switched_variance(kappa_b: float, cycle_s: float, duty: float, rng) -> float:
    """Brute force: 4000 beads from the averaged trap's equilibrium, each step exact (lit: OU
    towards 0; dark: free diffusion), 200 steps a cycle; the variance averaged over the cycles
    after five relaxation times of the averaged trap (stationary), over as many again."""
    steps = 200
    dt = cycle_s / steps
    lit_steps = round(duty * steps)
    omega, diffusion = kappa_b / GAMMA, KT / GAMMA
    decay = math.exp(-omega * dt)
    lit_spread = math.sqrt(KT / kappa_b * (1 - decay**2))
    dark_spread = math.sqrt(2 * diffusion * dt)
    settle = math.ceil(5 * GAMMA / (kappa_b * duty) / cycle_s)
    x = rng.standard_normal(4000) * math.sqrt(KT / (kappa_b * duty))
    total, count = 0.0, 0
    for cycle in range(2 * settle):
        for k in range(steps):
            if k < lit_steps:
                x = x * decay + lit_spread * rng.standard_normal(x.size)
            else:
                x = x + dark_spread * rng.standard_normal(x.size)
            if cycle >= settle:
                total += float(np.mean(x * x))
                count += 1
    return total / count


@pytest.mark.parametrize(("cycle_s", "duty"), [(2e-3, 0.25), (5e-3, 0.125)])  # ratios 1.16, 1.33
def test_the_ripple_variance_is_that_of_a_switched_trap(cycle_s, duty) -> None:
    kappa_b = 80.0
    simulated = _switched_variance(kappa_b, cycle_s, duty, np.random.default_rng(0))
    averaged = KT / (kappa_b * duty)
    ratio = ripple_variance_ratio(kappa_b, GAMMA, KT, cycle_s, duty)
    assert ratio > 1.0
    # 4000 beads × 20 correlated cycles: the simulated variance to ~1 %
    assert simulated / averaged == pytest.approx(ratio, rel=0.02)


def test_a_fast_cycle_is_the_time_averaged_trap() -> None:
    assert time_shared_stiffness(160.0, np.full(8, 10e-6)) == pytest.approx(np.full(8, 20.0))
    assert duty_cycles([1.0, 3.0]) == pytest.approx([0.25, 0.75])
    ratio = ripple_variance_ratio(160.0, GAMMA, KT, 80e-6, 1 / 8)
    assert 1.0 < ratio < 1.0 + 1e-3  # an 80 µs cycle against a 0.26 ms lit relaxation time
    with pytest.raises(ValueError, match="dwell"):
        duty_cycles([1.0, 0.0])


def test_the_aod_sends_frequencies_and_refuses_positions_outside_its_band() -> None:
    sent = []
    spec = AODSpec(mhz_per_um=((0.25, 0.01), (-0.01, 0.25)), dwell_s=10e-6)
    device = AODTrapDevice(spec, 8, lambda f, dwell: sent.append((f.copy(), dwell)))
    assert isinstance(device, TrapDevice)
    q = np.array([[23.975, 18.055], [33.975, 18.055], [23.975, 8.055]] + [[20.0, 20.0]] * 5)
    device.set_positions(q)
    f, dwell = sent[-1]
    assert dwell == 10e-6
    np.testing.assert_allclose(f[0], [75.0, 75.0])
    np.testing.assert_allclose(f[1], [77.5, 74.9])  # 10 µm along x: 2.5 MHz, a little on y
    np.testing.assert_allclose(f[2], [74.9, 72.5])
    assert device.latency_s == pytest.approx(80e-6)
    assert device.max_update_rate_Hz == pytest.approx(12_500.0)
    np.testing.assert_allclose(device.duty, 1 / 8)
    far = q.copy()
    far[3] = [200.0, 18.0]  # 44 MHz more: outside 60–90 MHz
    with pytest.raises(DeviceError, match=r"trap 3 .* outside the band"):
        device.set_positions(far)
    assert len(sent) == 1  # nothing sent
    device.hold()
    device.set_positions(q + 1.0)
    assert len(sent) == 1  # held: the last cycle keeps running
    with pytest.raises(ValueError, match="dwell"):
        AODSpec(dwell_s=1e-7)


def test_time_sharing_sets_each_traps_stiffness_in_the_plant() -> None:
    setup = load_experiment("exp1").to_setup()
    ideal = make_plant(setup, np.random.default_rng(0)).stiffness_pN_per_um
    matched = make_plant(time_shared_setup(setup, 0.8, 10e-6), np.random.default_rng(0))
    shared = make_plant(time_shared_setup(setup, 0.1, 10e-6), np.random.default_rng(0))
    np.testing.assert_allclose(matched.stiffness_pN_per_um, ideal)  # 0.8 W / 8 = 0.1 W each
    np.testing.assert_allclose(shared.stiffness_pN_per_um, ideal / 8)


def test_an_aod_is_set_up_from_its_camera_trap_calibration() -> None:
    from microhands.calibration.affine import calibrate_traps

    pixel = (0.07492, 0.07523)
    m = np.array([[0.25, 0.02], [-0.02, 0.25]])  # MHz per µm
    px = np.array([(x, y) for x in np.linspace(40, 600, 5) for y in np.linspace(40, 440, 5)])
    um = (px + 0.5) * np.asarray(pixel)
    mhz = 75.0 + (um - [24.0, 18.0]) @ m.T
    spec = AODSpec.from_calibration(calibrate_traps(px, mhz), pixel)
    device = AODTrapDevice(spec, 8, lambda f, dwell: None)
    np.testing.assert_allclose(device.frequencies_MHz(um), mhz, atol=1e-9)


def test_a_trap_lit_in_turn_is_lit_for_its_dwell_in_every_cycle() -> None:
    from microhands.physics.contact_plant import _lit_until

    n, dwell = 4, 0.5e-3
    for slot in range(n):
        assert _lit_until(0.0, slot, n, dwell) == 0.0
        assert _lit_until(slot * dwell, slot, n, dwell) == pytest.approx(0.0, abs=1e-15)
        assert _lit_until((slot + 0.5) * dwell, slot, n, dwell) == pytest.approx(0.5 * dwell)
        assert _lit_until(7 * n * dwell, slot, n, dwell) == pytest.approx(7 * dwell)
    t = 0.01234
    assert sum(_lit_until(t, i, n, dwell) for i in range(n)) == pytest.approx(t)  # one beam


def test_a_slow_cycle_shows_its_ripple_in_the_plant() -> None:
    """Four beads, one beam of 0.4 W dwelling 0.5 ms on each (lit relaxation 0.53 ms): the
    variance is the lit/dark cycle's, 21 % above the time-averaged trap's at the phases
    sampled. 5 s × 4 beads × 2 axes at 1 kHz give the variance to ~1.5 % (1 sd; the samples
    are ~2 per averaged relaxation time): 5 % is 3 sd."""
    from microhands.experiments.physics_checks import time_shared_trap_check

    check, averaged = time_shared_trap_check(duration_s=5.0)
    assert abs(check.relative_error) < 0.05, check
    assert check.measured / averaged > 1.12, (check, averaged)  # the averaged model would fail


def test_a_fast_cycle_is_the_time_averaged_trap_in_the_plant() -> None:
    from microhands.experiments.physics_checks import time_shared_trap_check

    check, averaged = time_shared_trap_check(dwell_s=10e-6, duration_s=5.0)
    assert check.expected / averaged == pytest.approx(1.0, abs=1e-3)  # ripple × 1.0001
    assert abs(check.measured / averaged - 1.0) < 0.05, (check, averaged)
