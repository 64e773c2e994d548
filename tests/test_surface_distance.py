"""True gaps between circles and ellipses, against brute force on densely sampled outlines."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from microhands.physics.geometry import pair_geometry
from microhands.physics.surface_distance import point_to_ellipse, surface_gap, surface_gaps


def _outline(centre, a, b, angle, n=4000):
    s = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    local = np.stack([a * np.cos(s), b * np.sin(s)], axis=1)
    c, sn = np.cos(angle), np.sin(angle)
    return np.asarray(centre) + local @ np.array([[c, -sn], [sn, c]]).T


def test_separated_pairs_match_brute_force() -> None:
    rng = np.random.default_rng(3)
    checked = 0
    for k in range(120):
        a1, b1, a2, b2 = rng.uniform(2.0, 6.0, 4)
        if k % 3 == 0:
            b1 = a1  # circle–ellipse pairs too
        th1, th2, direction = rng.uniform(0.0, 2 * np.pi, 3)
        distance = max(a1, b1) + max(a2, b2) + rng.uniform(-2.0, 1.0)
        c1, c2 = np.zeros(2), distance * np.array([np.cos(direction), np.sin(direction)])
        gap = surface_gap(c1, a1, b1, th1, c2, a2, b2, th2)
        if gap < 0:
            continue
        brute = cKDTree(_outline(c2, a2, b2, th2)).query(_outline(c1, a1, b1, th1))[0].min()
        assert gap == pytest.approx(brute, abs=2e-4)  # brute force's own sampling error ~1e-5
        assert gap <= brute + 1e-9  # never longer than any pair of outline points
        checked += 1
    assert checked > 50


def test_circles_are_exact_and_overlaps_are_minus_the_solver_depth() -> None:
    assert surface_gap(np.zeros(2), 4.0, 4.0, 0.0, np.array([8.3, 0.0]), 4.0, 4.0, 1.0) == (
        pytest.approx(0.3, abs=1e-12)
    )
    c1, c2 = np.zeros(2), np.array([8.0, 1.0])
    depth = pair_geometry(0.0, 0.0, 5.0, 3.2, 0.3, 8.0, 1.0, 5.0, 3.2, -0.3)[0]
    assert depth > 0
    assert surface_gap(c1, 5.0, 3.2, 0.3, c2, 5.0, 3.2, -0.3) == pytest.approx(-depth)


def test_rotated_ellipses_that_do_not_touch() -> None:
    """Centre distance minus semi-axes says they overlap by 1.06 µm; they are 0.38 µm apart, and
    the solver's centre-line gap (0.42 µm) is longer than the shortest one."""
    c1, c2 = np.zeros(2), np.array([8.0, 4.0])
    gap = surface_gap(c1, 5.0, 3.2, 1.0, c2, 5.0, 3.2, 1.0)
    assert np.hypot(8.0, 4.0) - 5.0 - 5.0 < -1.0 and 0.3 < gap < 0.4
    brute = cKDTree(_outline(c2, 5.0, 3.2, 1.0)).query(_outline(c1, 5.0, 3.2, 1.0))[0].min()
    assert gap == pytest.approx(brute, abs=2e-4)
    centre_line = -pair_geometry(0.0, 0.0, 5.0, 3.2, 1.0, 8.0, 4.0, 5.0, 3.2, 1.0)[0]
    assert centre_line > gap + 0.03


def test_point_to_ellipse_known_answers() -> None:
    assert point_to_ellipse(7.0, 0.0, 5.0, 3.0) == pytest.approx(2.0)
    assert point_to_ellipse(0.0, 5.0, 5.0, 3.0) == pytest.approx(2.0)
    assert point_to_ellipse(0.0, 1.0, 5.0, 3.0) == pytest.approx(-2.0)
    assert point_to_ellipse(3.0, 4.0, 5.0, 5.0) == pytest.approx(0.0, abs=1e-9)


def test_vectorised_over_pairs() -> None:
    n = 5
    first = np.zeros((n, 2))
    second = np.stack([np.linspace(8.5, 12.5, n), np.zeros(n)], axis=1)
    axes = np.tile([4.0, 4.0], (n, 1))
    gaps = surface_gaps(first, np.zeros(n), axes, second, np.zeros(n), axes)
    np.testing.assert_allclose(gaps, np.linspace(0.5, 4.5, n), atol=1e-12)
