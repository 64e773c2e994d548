"""The Perram–Wertheim contact function of two ellipses: its maximiser (a safeguarded Newton
search) against SciPy, F(λ) written out with NumPy matrices: the maximum by bounded scalar
maximisation of F (which fixes F, flat there, but λ only to ~1e-8), the maximiser by Brent's root
of F'(λ) = (1 − 2λ) rᵀu − λ(1 − λ) uᵀ(Σ_j − Σ_i)u, u = C(λ)⁻¹ r (λ to 1e-15); the contact
quantities that follow from λ against their definitions in ``physics/geometry.py``."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from microhands.physics.geometry import pair_geometry


def _shape(a: float, b: float, angle: float) -> np.ndarray:
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return rotation @ np.diag([a * a, b * b]) @ rotation.T


def _pairs(count: int, seed: int):
    rng = np.random.default_rng(seed)
    for k in range(count):
        ai, bi, aj, bj = rng.uniform(0.5, 6.0, 4)
        if k % 3 == 0:
            aj = bj  # bead–ellipse pairs, as in a grasp
        thi, thj = rng.uniform(-np.pi, np.pi, 2)
        r = rng.normal(0.0, 6.0, 2)
        yield ai, bi, thi, aj, bj, thj, r


def test_the_maximiser_is_scipys_and_the_contact_quantities_follow_from_it() -> None:
    checked = 0
    for ai, bi, thi, aj, bj, thj, r in _pairs(400, seed=7):
        si, sj = _shape(ai, bi, thi), _shape(aj, bj, thj)

        def minus_f(lam, si=si, sj=sj, r=r):
            return -lam * (1 - lam) * r @ np.linalg.solve((1 - lam) * si + lam * sj, r)

        best = minimize_scalar(minus_f, bounds=(0.0, 1.0), method="bounded",
                               options={"xatol": 1e-12})  # fmt: skip
        depth, nx, ny, _, px, py, f = pair_geometry(0.0, 0.0, ai, bi, thi, r[0], r[1], aj, bj, thj)
        assert f == pytest.approx(-best.fun, rel=1e-12)  # F at the maximum (flat there)
        assert depth == pytest.approx(np.linalg.norm(r) * (1 / np.sqrt(f) - 1), rel=1e-12)

        def slope(lam, si=si, sj=sj, r=r):
            u = np.linalg.solve((1 - lam) * si + lam * sj, r)
            return (1 - 2 * lam) * r @ u - lam * (1 - lam) * u @ (sj - si) @ u

        lam = brentq(slope, 0.0, 1.0, xtol=1e-15, rtol=8.9e-16)
        assert abs(lam - best.x) < 1e-6  # the two SciPy references agree
        # the normal is C⁻¹ r at the maximiser, the contact point (1 − λ) Σ_i C⁻¹ r
        u = np.linalg.solve((1 - lam) * si + lam * sj, r)
        assert np.hypot(nx, ny) == pytest.approx(1.0, abs=1e-14)
        assert np.array([nx, ny]) == pytest.approx(u / np.linalg.norm(u), abs=1e-12)
        assert np.array([px, py]) == pytest.approx((1 - lam) * si @ u, abs=1e-12 * max(ai, bi))
        checked += 1
    assert checked == 400


def test_touching_ellipses_have_contact_function_one() -> None:
    """Bodies placed to touch (centres at r/√F from a first evaluation) give F = 1 and depth 0."""
    for ai, bi, thi, aj, bj, thj, r in _pairs(100, seed=8):
        f = pair_geometry(0.0, 0.0, ai, bi, thi, r[0], r[1], aj, bj, thj)[6]
        touching = r / np.sqrt(f)  # F is homogeneous of degree 2 in r
        depth, *_, f_touch = pair_geometry(0.0, 0.0, ai, bi, thi, *touching, aj, bj, thj)
        assert f_touch == pytest.approx(1.0, abs=1e-12)
        assert abs(depth) < 1e-11 * np.linalg.norm(r)
