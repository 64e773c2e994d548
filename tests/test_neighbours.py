"""The compiled neighbour search against scipy's k-d tree (the plain reference)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from microhands.physics.neighbours import (
    DIRECT_BELOW,
    pairs_of_different_groups,
    pairs_with_gap_below,
    pairs_within,
)


def _reference(points: np.ndarray, cutoff: float) -> np.ndarray:
    pairs = cKDTree(points).query_pairs(cutoff, output_type="ndarray").reshape(-1, 2)
    pairs = np.sort(pairs, axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


# sizes on both sides of the direct/cell-list switch; clustered and spread-out clouds
@pytest.mark.parametrize("n", [0, 1, 2, 7, DIRECT_BELOW - 1, DIRECT_BELOW, 500, 5000])
@pytest.mark.parametrize("spread_um", [5.0, 300.0])
def test_pairs_within_matches_kd_tree(n: int, spread_um: float) -> None:
    rng = np.random.default_rng(n)
    points = rng.uniform(-spread_um, spread_um, (n, 2))
    np.testing.assert_array_equal(pairs_within(points, 8.25), _reference(points, 8.25))


def test_far_outliers_do_not_blow_up_the_grid() -> None:
    rng = np.random.default_rng(1)
    points = np.vstack([rng.uniform(0, 50, (200, 2)), [[1e9, -1e9]]])
    np.testing.assert_array_equal(pairs_within(points, 3.0), _reference(points, 3.0))


@pytest.mark.parametrize("n", [40, 400])
def test_group_filter_matches_reference(n: int) -> None:
    rng = np.random.default_rng(n + 3)
    points = rng.uniform(0, 60 if n < 100 else 200, (n, 2))
    group = rng.integers(-1, 6, n)
    expected = _reference(points, 8.25)
    expected = expected[
        (group[expected[:, 0]] >= 0)
        & (group[expected[:, 1]] >= 0)
        & (group[expected[:, 0]] != group[expected[:, 1]])
    ]
    found = pairs_of_different_groups(points, group, 8.25)
    assert len(found) > 10
    np.testing.assert_array_equal(found, expected)


@pytest.mark.parametrize("n", [30, 600])
def test_gap_filter_matches_reference(n: int) -> None:
    rng = np.random.default_rng(n + 7)
    points = rng.uniform(0, 40 if n < 100 else 250, (n, 2))
    extent = rng.uniform(1.0, 4.5, n)
    reach = 2 * extent.max() + 1.0
    candidates = _reference(points, reach)
    gap = np.linalg.norm(points[candidates[:, 0]] - points[candidates[:, 1]], axis=1)
    expected = candidates[gap - extent[candidates].sum(axis=1) < 1.0]
    found = pairs_with_gap_below(points, extent, 1.0)
    assert len(found) > 5
    np.testing.assert_array_equal(found, expected)


def test_non_finite_positions_are_refused() -> None:
    with pytest.raises(ValueError, match="finite"):
        pairs_within(np.array([[0.0, 0.0], [np.nan, 1.0]]), 1.0)
