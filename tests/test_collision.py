"""Collision avoidance between hands (26)–(30) and the adaptive rotation (54)–(56)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from microhands.control.collision import (
    PairAngles,
    adaptive_rotation,
    bracket_rows,
    collision_pairs,
    collision_terms,
    rho,
    rotate,
)

R_UM = 3.25
BETA = 4


def _points(seed: int, n: int = 60, n_hands: int = 8, box: float = 25.0):
    rng = np.random.default_rng(seed)
    y = rng.uniform(0, box, size=(n, 2))
    hand = rng.integers(-1, n_hands, size=n)
    return rng, y, hand


def _brute_force_pairs(y: np.ndarray, hand: np.ndarray, r: float) -> np.ndarray:
    return np.array(
        [
            (i, j)
            for i, j in itertools.combinations(range(len(y)), 2)
            if hand[i] >= 0
            and hand[j] >= 0
            and hand[i] != hand[j]
            and np.linalg.norm(y[i] - y[j]) <= r
        ],
        dtype=np.int64,
    ).reshape(-1, 2)


@pytest.mark.parametrize("seed", range(4))
def test_collision_pairs_match_brute_force(seed: int) -> None:
    _, y, hand = _points(seed)
    pairs = collision_pairs(y, hand, R_UM)
    expected = _brute_force_pairs(y, hand, R_UM)
    assert expected.shape[0] > 5
    np.testing.assert_array_equal(pairs, expected)
    assert np.all(hand[pairs[:, 0]] != hand[pairs[:, 1]])


def test_collision_pairs_exclude_same_hand_and_handle_empty_input() -> None:
    y = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert collision_pairs(y, np.array([0, 0, 0]), R_UM).shape == (0, 2)
    assert collision_pairs(y, np.array([0, -1, -1]), R_UM).shape == (0, 2)
    np.testing.assert_array_equal(collision_pairs(y, np.array([0, 0, 1]), R_UM), [[0, 2], [1, 2]])
    assert collision_pairs(np.empty((0, 2)), np.empty(0, int), R_UM).shape == (0, 2)


def _close_pairs(seed: int):
    _, y, hand = _points(seed)
    pairs = collision_pairs(y, hand, R_UM)
    return y, hand, pairs


def test_terms_match_definitions_26_to_28() -> None:
    y, _, pairs = _close_pairs(0)
    lam = np.linspace(0.5, 2.0, len(pairs))
    terms = collision_terms(y, pairs, R_UM, BETA, lam)
    potential = np.zeros(len(y))
    for p, (i, j) in enumerate(pairs):
        d = y[i] - y[j]
        g = R_UM**2 - d @ d
        assert terms.g[p] == pytest.approx(g, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(terms.psi[p], max(g, 0.0) ** (BETA - 1) * (-2 * d), rtol=1e-12)
        potential[[i, j]] += lam[p] / BETA * max(g, 0.0) ** BETA
    np.testing.assert_allclose(terms.potential, potential, rtol=1e-12)


@pytest.mark.parametrize("beta", [2, 3, 4])
def test_psi_is_finite_difference_gradient_of_potential(beta: int) -> None:
    """∂W_i/∂y_i = Σ λ ψ over pairs where i is first, −λ ψ where it is second; the pair set is
    held fixed (pairs dropping out have g ≤ 0 and contribute nothing anyway)."""
    y, _, pairs = _close_pairs(1)
    lam = 1.7
    terms = collision_terms(y, pairs, R_UM, beta, lam)
    n = len(y)
    grad_psi = np.zeros_like(y)
    np.add.at(grad_psi, pairs[:, 0], lam * terms.psi)
    np.add.at(grad_psi, pairs[:, 1], -lam * terms.psi)
    h = 1e-6
    own = np.zeros_like(y)
    for i, a in itertools.product(range(n), range(2)):
        plus, minus = y.copy(), y.copy()
        plus[i, a] += h
        minus[i, a] -= h
        wp = collision_terms(plus, pairs, R_UM, beta, lam).potential[i]
        wm = collision_terms(minus, pairs, R_UM, beta, lam).potential[i]
        own[i, a] = (wp - wm) / (2 * h)
    scale = np.abs(grad_psi).max()
    assert scale > 0
    np.testing.assert_allclose(own, grad_psi, rtol=1e-5, atol=1e-6 * scale)


def test_psi_points_towards_the_other_fingertip_and_vanishes_outside_r() -> None:
    y = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [10.0 + R_UM, 0.0]])
    pairs = np.array([[0, 1], [2, 3]])
    terms = collision_terms(y, pairs, R_UM, BETA, 1.0)
    assert terms.psi[0, 0] > 0 and terms.psi[0, 1] == 0  # gradient of W grows towards j
    np.testing.assert_array_equal(terms.psi[1], [0.0, 0.0])
    assert terms.potential[2] == 0 and terms.potential[3] == 0


def _random_brackets(seed: int, n: int = 200):
    rng = np.random.default_rng(seed)
    scale_w = 10.0 ** rng.uniform(-8, 3, size=(n, 1))
    scale_psi = 10.0 ** rng.uniform(-30, 2, size=(n, 1))
    w = rng.normal(size=(n, 2)) * scale_w
    psi = rng.normal(size=(n, 2)) * scale_psi
    theta_prev = rng.uniform(-np.pi, np.pi, size=n)
    return w, psi, theta_prev


def _bracket(w: np.ndarray, psi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    return np.einsum("pa,pa->p", w, rotate(theta, psi))


@pytest.mark.parametrize("seed", range(3))
def test_adaptive_rotation_zeroes_bracket_55(seed: int) -> None:
    w, psi, theta_prev = _random_brackets(seed)
    theta = adaptive_rotation(w, psi, theta_prev)
    residual = np.abs(_bracket(w, psi, theta))
    size = np.linalg.norm(w, axis=1) * np.linalg.norm(psi, axis=1)
    assert np.all(residual <= 1e-12 * size)
    # without rotation the bracket would not have been zero
    assert np.median(np.abs(_bracket(w, psi, np.zeros_like(theta))) / size) > 0.1
    assert np.all(np.cos(theta) >= 0)
    # R(θ)ψ keeps a non-negative component along ψ
    assert np.all(np.einsum("pa,pa->p", rotate(theta, psi), psi) >= 0)


def test_adaptive_rotation_matches_closed_form_where_defined() -> None:
    w, psi, theta_prev = _random_brackets(3)
    a = np.einsum("pa,pa->p", w, psi)
    b = w[:, 0] * psi[:, 1] - w[:, 1] * psi[:, 0]
    np.testing.assert_allclose(adaptive_rotation(w, psi, theta_prev), np.arctan(-a / b), rtol=1e-12)


def test_adaptive_rotation_keeps_previous_angle_when_bracket_vanishes() -> None:
    rng = np.random.default_rng(4)
    theta_prev = rng.uniform(-np.pi, np.pi, size=6)
    w = rng.normal(size=(6, 2))
    psi = rng.normal(size=(6, 2))
    w[:2] = 0.0
    psi[2:4] = 0.0
    w[4], psi[4] = 1e-310, 0.0
    psi[5] = [1e-305, 0.0]
    w[5] = [0.0, 0.0]
    theta = adaptive_rotation(w, psi, theta_prev)
    np.testing.assert_array_equal(theta, theta_prev)
    assert np.all(_bracket(w, psi, theta) == 0)


def test_adaptive_rotation_parallel_case_turns_psi_tangential() -> None:
    """w ∥ ψ (cross term zero, w·ψ ≠ 0): θ = ±π/2, the one nearer the previous angle."""
    psi = np.array([[1.0, 2.0], [1.0, 2.0], [-3.0, 0.5], [-3.0, 0.5]])
    w = np.array([[2.0, 4.0], [-0.5, -1.0], [6.0, -1.0], [-3.0, 0.5]])
    theta_prev = np.array([1.0, -1.2, 3.0, -3.0])
    theta = adaptive_rotation(w, psi, theta_prev)
    np.testing.assert_allclose(theta, [np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2])
    size = np.linalg.norm(w, axis=1) * np.linalg.norm(psi, axis=1)
    assert np.all(np.abs(_bracket(w, psi, theta)) <= 1e-12 * size)


def test_adaptive_rotation_within_the_control_bracket() -> None:
    """w from per-hand rows: after rotation the pair terms of V̇, Σ_k row_k · Σ_{i∈k} ρ_i, vanish."""
    y, hand, pairs = _close_pairs(5)
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(hand.max() + 1, 2))
    terms = collision_terms(y, pairs, R_UM, BETA, 1.0)
    w = bracket_rows(pairs, hand, rows)
    theta = adaptive_rotation(w, terms.psi, np.zeros(len(pairs)))
    force = rho(pairs, terms.psi, theta, 0.8, len(y))
    members = hand >= 0
    work = np.einsum("fa,fa->", rows[hand[members]], force[members])
    unrotated = rho(pairs, terms.psi, np.zeros(len(pairs)), 0.8, len(y))
    reference = np.einsum("fa,fa->", rows[hand[members]], unrotated[members])
    assert abs(reference) > 0
    assert abs(work) <= 1e-12 * np.abs(rows[hand[members]] * np.abs(unrotated[members])).sum()


def test_rho_is_equal_and_opposite() -> None:
    y, _, pairs = _close_pairs(6)
    rng = np.random.default_rng(6)
    terms = collision_terms(y, pairs, R_UM, BETA, 1.0)
    theta = rng.uniform(-np.pi / 2, np.pi / 2, size=len(pairs))
    lam = rng.uniform(0.5, 2.0, size=len(pairs))
    force = rho(pairs, terms.psi, theta, lam, len(y))
    assert np.all(np.abs(force.sum(axis=0)) <= 1e-12 * np.abs(force).sum())
    expected = np.zeros_like(y)
    for p, (i, j) in enumerate(pairs):
        c, s = np.cos(theta[p]), np.sin(theta[p])
        v = lam[p] * np.array([[c, s], [-s, c]]) @ terms.psi[p]
        expected[i] += v
        expected[j] -= v
    np.testing.assert_allclose(force, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_pair_angles_carry_over_changed_pair_sets() -> None:
    angles = PairAngles.empty(10)
    first = np.array([[0, 5], [1, 2], [3, 9]])
    np.testing.assert_array_equal(angles.previous(first), [0.0, 0.0, 0.0])
    angles = angles.updated(first, np.array([0.1, 0.2, 0.3]))
    second = np.array([[3, 9], [2, 4], [0, 5], [8, 9]])
    np.testing.assert_array_equal(angles.previous(second), [0.3, 0.0, 0.1, 0.0])
    angles = angles.updated(second, np.array([0.4, 0.5, 0.6, 0.7]))
    third = np.array([[1, 2], [8, 9], [2, 4]])  # (1, 2) was dropped in between: forgotten
    np.testing.assert_array_equal(angles.previous(third), [0.0, 0.7, 0.5])
    assert angles.previous(np.empty((0, 2), int)).shape == (0,)
