"""The controller's compiled fast paths against their plain NumPy references.

They add in the same order, so they agree to rounding (a few units in the last place); the
tolerances here are a million times below any physical effect and far below what a wrong sign,
index or exponent would give.
"""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest

from microhands.control.collision import PairAngles, avoidance_terms, collision_pairs
from microhands.control.formation import (
    desired_distances,
    formation_pairs,
    formation_terms,
    hand_centroids,
)
from microhands.control.kernels import (
    avoidance_compiled,
    desired_distances_compiled,
    formation_eta,
    hand_angles_compiled,
    hand_centroids_compiled,
    previous_pair_angles,
)
from microhands.control.paper_controller import _procrustes_angle
from microhands.control.trap_command import trap_command, trap_command_reference
from microhands.experiments.gather_scenario import grid_scenario_yaml
from microhands.physics import contact_plant
from microhands.physics.contact_plant import _contact_transitions
from microhands.scenario import parse_scenario
from microhands.simulator import simulate


def _hands(rng: np.random.Generator, n_hands: int, fingers: int) -> tuple[np.ndarray, np.ndarray]:
    centres = rng.uniform(0, 40 * math.sqrt(n_hands), (n_hands, 2))
    angle = 2 * np.pi * np.arange(fingers) / fingers
    ring = 6.55 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    y = (centres[:, None] + ring[None]).reshape(-1, 2) + rng.normal(0, 0.3, (n_hands * fingers, 2))
    return y, np.repeat(np.arange(n_hands), fingers)


@pytest.mark.parametrize(("n_hands", "fingers"), [(1, 3), (2, 4), (37, 5)])
def test_formation_kernels_equal_reference(n_hands: int, fingers: int) -> None:
    rng = np.random.default_rng(n_hands)
    y, hand = _hands(rng, n_hands, fingers)
    pairs = formation_pairs(hand)
    offsets0 = y[pairs[:, 0]] - y[pairs[:, 1]] + rng.normal(0, 0.5, (len(pairs), 2))
    scaling = np.eye(2) + rng.normal(0, 0.1, (len(pairs), 2, 2))
    distance = desired_distances(offsets0, scaling)
    np.testing.assert_allclose(desired_distances_compiled(offsets0, scaling), distance, rtol=1e-14)
    for chi in (1, 2, 3):
        expected = formation_terms(y, pairs, distance, 1e-3, chi).eta
        assert np.abs(expected).max() > 0
        eta = formation_eta(y, pairs, distance, 1e-3, chi)
        np.testing.assert_allclose(eta, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_centroid_kernel_equals_reference() -> None:
    rng = np.random.default_rng(5)
    y, hand = _hands(rng, 12, 4)
    hand[[3, 17]] = -1  # fingertips of no hand
    mask = rng.random(len(hand)) > 0.3
    mask[hand == 5] = False  # a hand with no selected fingertip: NaN
    for m in (None, mask):
        np.testing.assert_array_equal(
            hand_centroids_compiled(y, hand, 13, m), hand_centroids(y, hand, 13, m)
        )
    assert np.isnan(hand_centroids_compiled(y, hand, 13, mask)[[5, 12]]).all()


@pytest.mark.parametrize("limits", ["none", "hand", "offset", "speed", "all"])
@pytest.mark.parametrize("sampled_data", [True, False])
def test_trap_command_kernel_equals_reference(limits: str, sampled_data: bool) -> None:
    rng = np.random.default_rng(len(limits) + sampled_data)
    n_hands, fingers = 6, 4
    y, hand = _hands(rng, n_hands, fingers)
    tips = np.arange(len(hand)) + 2  # two fingertips of no hand come first
    n_all = len(hand) + 2
    grasping = rng.random(len(hand)) > 0.2
    parked = ~grasping & (rng.random(len(hand)) > 0.5)
    chosen = {
        "hand": (0.5, math.nan, math.nan),
        "offset": (math.nan, 0.3, math.nan),
        "speed": (math.nan, math.nan, 40.0),
        "all": (0.5, 0.3, 40.0),
    }.get(limits, (math.nan, math.nan, math.nan))
    args = dict(
        y=y, hand=hand, tips=tips, last_q=rng.normal(0, 1, (n_all, 2)) + np.r_[np.zeros((2, 2)), y],
        z=rng.normal(0, 5, 2), z_dot=rng.normal(0, 3, 2),
        s_inv=rng.uniform(0.5, 2, (n_hands, 2)), xi=rng.normal(0, 3e3, (n_hands, 2)),
        xr_dot=rng.normal(0, 2, (n_hands, 2)), phi_hat=rng.uniform(0.005, 0.02, (n_hands, 2)),
        nominal_omega=rng.uniform(60, 100, (n_hands, 2)), grasping=grasping, parked=parked,
        interaction_um=rng.normal(0, 300, (len(hand), 2)),
        rotation_um=rng.normal(0, 0.01, (len(hand), 2)), k_q=5e-4,
        max_hand_speed_um_s=chosen[0], max_trap_offset_um=chosen[1],
        max_trap_speed_um_s=chosen[2], period_s=1 / 210, sampled_data=sampled_data,
    )  # fmt: skip
    q_ref, saturated_ref, limited_ref = trap_command_reference(**args)
    q, saturated, limited = trap_command(**args)
    np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-12)
    assert (saturated, limited) == (saturated_ref, limited_ref)
    if limits in ("offset", "all"):
        assert saturated > 0
    if limits in ("hand", "all"):
        assert limited > 0


@pytest.mark.parametrize("name", ["exp1", "exp2", "exp3"])
def test_compiled_controller_runs_like_the_reference(name: str) -> None:
    """1.5 s of each experiment in the contact + Brownian plant: same trajectories."""
    text = (resources.files("microhands") / "scenarios" / f"{name}.yaml").read_text()
    scenario = parse_scenario(text)
    setup = scenario.to_setup()
    setup = dataclasses.replace(setup, timing=dataclasses.replace(setup.timing, duration_s=1.5))
    runs = []
    for compiled in (True, False):
        controller = scenario.make_controller(setup)
        paper = getattr(controller, "inner", controller)
        paper.config = dataclasses.replace(paper.config, compiled=compiled)
        assert paper.config.compiled is compiled
        runs.append(simulate(setup, controller))
    fast, reference = runs
    for key in ("y", "x", "theta", "z"):
        np.testing.assert_allclose(fast.series[key], reference.series[key], rtol=0, atol=1e-9)
    assert [e.kind for e in fast.events] == [e.kind for e in reference.events]


def test_contact_transitions_equal_set_reference() -> None:
    """The contact plant's compiled begin/end bookkeeping against plain set operations."""
    rng = np.random.default_rng(11)
    begin, end = 0.01, 0.1
    previous = np.zeros(0, dtype=np.int64)
    for _ in range(200):
        keys = np.unique(rng.integers(0, 60, rng.integers(0, 30)))
        depth = rng.uniform(-0.2, 0.01, keys.size)
        now, began, ended = _contact_transitions(keys, depth, previous, begin, end)
        old = set(previous.tolist())
        expected = {int(k) for k, d in zip(keys, depth, strict=True) if d >= -begin} | {
            int(k) for k, d in zip(keys, depth, strict=True) if d >= -end and int(k) in old
        }
        assert now.tolist() == sorted(expected)
        assert began.tolist() == sorted(expected - old)
        assert ended.tolist() == sorted(old - expected)
        previous = now


def test_hand_angle_kernel_equals_reference() -> None:
    rng = np.random.default_rng(21)
    y0, hand = _hands(rng, 7, 4)
    centroid = hand_centroids(y0, hand, 7)
    reference = y0 - centroid[hand]
    turn = rng.uniform(-2.5, 2.5, 7)
    c, s = np.cos(turn[hand]), np.sin(turn[hand])
    y = (
        centroid[hand]
        + np.stack(
            [c * reference[:, 0] - s * reference[:, 1], s * reference[:, 0] + c * reference[:, 1]],
            1,
        )
        + rng.normal(0, 0.05, y0.shape)
    )
    grasping = rng.random(len(hand)) > 0.2
    grasping[hand == 3] = False  # a hand with no grasping fingertip: NaN in both
    expected = _procrustes_angle(
        (y - hand_centroids(y, hand, 7, grasping)[hand]) * grasping[:, None], reference, hand, 7
    )
    found = hand_angles_compiled(y, hand, 7, grasping, reference)
    np.testing.assert_allclose(found, expected, rtol=1e-13, atol=1e-15)
    keep = np.arange(7) != 3
    np.testing.assert_allclose(found[keep], turn[keep], atol=0.05)  # it measures the turn
    assert np.isnan(found[3])


@pytest.mark.parametrize("guard", [math.nan, 0.8])
def test_avoidance_kernel_equals_reference(guard: float) -> None:
    rng = np.random.default_rng(31)
    y, hand = _hands(rng, 30, 5)
    r = 8.25
    pairs = collision_pairs(y, hand, r)
    assert len(pairs) > 20
    rows = rng.normal(0, 1.0, (30, 2))
    rows[3] = 0.0  # a hand inside its region: w = 0 for its pairs unless the other moves
    rows[7] = rows[8] = 0.0  # both hands of a pair inside: degenerate, θ_prev is kept
    theta_prev = rng.uniform(-1.5, 1.5, len(pairs))
    # a pair with w parallel to ψ (the b = 0 branch of (55))
    i, j = pairs[0]
    rows[hand[i]] = rows[hand[j]] + 0.7 * (y[i] - y[j])
    expected = avoidance_terms(y, pairs, hand, rows, theta_prev, r, 4, 10.0, guard)
    found = avoidance_compiled(y, pairs, hand, rows, theta_prev, r, 4, 10.0, guard)
    np.testing.assert_allclose(found[0], expected[0], rtol=1e-12, atol=1e-14)
    scale = np.abs(expected[1]).max()
    assert scale > 0
    np.testing.assert_allclose(found[1], expected[1], rtol=1e-12, atol=1e-12 * scale)
    assert found[2] == expected[2]
    assert abs(abs(found[0][0]) - np.pi / 2) < 1e-12  # the parallel pair took ±π/2
    if not math.isnan(guard):
        assert found[2] > 0


def test_prefetched_thermal_noise_gives_the_same_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """16 hands (80 bodies, 21,840 numbers a frame): the next frame's noise drawn on a second
    thread gives the run drawn in line, bit for bit."""
    scenario = parse_scenario(grid_scenario_yaml(16, 4))
    setup = scenario.to_setup()
    setup = dataclasses.replace(setup, timing=dataclasses.replace(setup.timing, duration_s=0.3))
    assert setup.rig.brownian
    runs = []
    for threshold in (10**12, 1):
        monkeypatch.setattr(contact_plant, "PREFETCH_KICKS_FROM", threshold)
        runs.append(simulate(setup, scenario.make_controller(setup)))
    inline, prefetched = runs
    for key in ("y", "x", "theta"):
        np.testing.assert_array_equal(prefetched.series[key], inline.series[key])
    assert not np.array_equal(inline.series["y"][-1], inline.series["y"][0])


def test_previous_pair_angles_equal_pair_angles_lookup() -> None:
    rng = np.random.default_rng(41)
    n = 50
    old_pairs = np.unique(np.sort(rng.integers(0, n, (40, 2)), axis=1), axis=0)
    old_pairs = old_pairs[old_pairs[:, 0] < old_pairs[:, 1]]
    stored = PairAngles.empty(n).updated(old_pairs, rng.uniform(-1.5, 1.5, len(old_pairs)))
    new_pairs = np.unique(np.vstack([old_pairs[::2], rng.integers(0, n, (30, 2))]), axis=0)
    new_pairs = new_pairs[new_pairs[:, 0] < new_pairs[:, 1]]
    keys = new_pairs[:, 0] * n + new_pairs[:, 1]
    found = previous_pair_angles(stored.keys, stored.angles, keys)
    np.testing.assert_array_equal(found, stored.previous(new_pairs))
    assert np.count_nonzero(found) >= len(old_pairs[::2]) - 1  # the kept pairs kept their angles
