"""Neighbour search: all pairs of points within a cut-off, in compiled code.

A cell list (cells one cut-off wide, or wider when the points are so far-flung that the grid
would have many more cells than points) for many points, and a direct double loop below
:data:`DIRECT_BELOW` points, where it is faster. Pairs come out sorted (by i, then j) without
a sort: the loops visit i in order and each i's few partners are insertion-sorted. Used for the
controller's collision pairs and the contact plant's Verlet list; the reference they are tested
against is ``scipy.spatial.cKDTree.query_pairs``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DIRECT_BELOW = 96
"""Below this many points every pair is tested directly."""


@numba.njit(cache=True)
def _accept(i: int, j: int, d2: float, cutoff: float, group: IntArray, extent: FloatArray) -> bool:
    """Whether pair (i, j) at squared distance d2 is kept (see :func:`_pairs_kernel`)."""
    if group.shape[0] > 0:
        if group[i] < 0 or group[j] < 0 or group[i] == group[j]:
            return False
    if extent.shape[0] > 0:
        return math.sqrt(d2) - extent[i] - extent[j] < cutoff
    return d2 <= cutoff * cutoff


@numba.njit(cache=True)
def _find_pairs(
    points: FloatArray,
    cutoff: float,
    group: IntArray,
    extent: FloatArray,
    first: IntArray,
    second: IntArray,
) -> int:
    """Write the accepted pairs into ``first``/``second`` while they have room; return how many
    there are (more than the room means: call again with larger arrays)."""
    n = points.shape[0]
    reach = cutoff
    if extent.shape[0] > 0:
        reach = cutoff + 2.0 * extent.max()
    room = first.shape[0]
    count = 0
    if n < DIRECT_BELOW:
        for i in range(n):
            for j in range(i + 1, n):
                dx = points[i, 0] - points[j, 0]
                dy = points[i, 1] - points[j, 1]
                d2 = dx * dx + dy * dy
                if d2 <= reach * reach and _accept(i, j, d2, cutoff, group, extent):
                    if count < room:
                        first[count], second[count] = i, j
                    count += 1
        return count
    x0, y0 = points[:, 0].min(), points[:, 1].min()
    width, height = points[:, 0].max() - x0, points[:, 1].max() - y0
    cell_size = reach  # cells at least one reach wide; wider when the points are far-flung,
    while (np.int64(width / cell_size) + 3) * (np.int64(height / cell_size) + 3) > 8 * n + 64:
        cell_size *= 2.0  # so that the grid never has many more cells than points
    cols = np.int64(width / cell_size) + 3
    rows = np.int64(height / cell_size) + 3
    cell = np.empty(n, dtype=np.int64)
    start = np.zeros(cols * rows + 1, dtype=np.int64)
    for i in range(n):
        cx = np.int64((points[i, 0] - x0) / cell_size) + 1
        cy = np.int64((points[i, 1] - y0) / cell_size) + 1
        cell[i] = cx * rows + cy
        start[cell[i] + 1] += 1
    for c in range(cols * rows):
        start[c + 1] += start[c]
    filled = start[:-1].copy()
    member = np.empty(n, dtype=np.int64)
    for i in range(n):
        member[filled[cell[i]]] = i
        filled[cell[i]] += 1
    for i in range(n):
        first_of_i = count
        for shift_x in range(-1, 2):
            for shift_y in range(-1, 2):
                c = cell[i] + shift_x * rows + shift_y
                for b in range(start[c], start[c + 1]):
                    j = member[b]
                    if j <= i:
                        continue
                    dx = points[i, 0] - points[j, 0]
                    dy = points[i, 1] - points[j, 1]
                    d2 = dx * dx + dy * dy
                    if d2 <= reach * reach and _accept(i, j, d2, cutoff, group, extent):
                        if count < room:
                            first[count], second[count] = i, j
                        count += 1
        # the partners of i in increasing order (insertion sort: a handful of them)
        for a in range(first_of_i + 1, min(count, room)):
            j = second[a]
            b = a - 1
            while b >= first_of_i and second[b] > j:
                second[b + 1] = second[b]
                b -= 1
            second[b + 1] = j
    return count


@numba.njit(cache=True)
def _pairs_kernel(
    points: FloatArray, cutoff: float, group: IntArray, extent: FloatArray
) -> IntArray:
    """Pairs within ``cutoff``; with ``group`` only pairs of different non-negative groups; with
    ``extent`` the criterion is the surface gap ``d − e_i − e_j < cutoff`` instead of ``d``."""
    n = points.shape[0]
    if n < 2:
        return np.empty((0, 2), dtype=np.int64)
    room = 4 * n + 16
    first = np.empty(room, dtype=np.int64)
    second = np.empty(room, dtype=np.int64)
    count = _find_pairs(points, cutoff, group, extent, first, second)
    if count > room:
        first = np.empty(count, dtype=np.int64)
        second = np.empty(count, dtype=np.int64)
        _find_pairs(points, cutoff, group, extent, first, second)
    out = np.empty((count, 2), dtype=np.int64)  # found by increasing i, then j: sorted
    out[:, 0] = first[:count]
    out[:, 1] = second[:count]
    return out


_NO_GROUP = np.empty(0, dtype=np.int64)
_NO_EXTENT = np.empty(0, dtype=np.float64)


def _finite_points(points: ArrayLike) -> FloatArray:
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(points).all():
        raise ValueError("neighbour search needs finite positions")
    return points


def pairs_within(points: ArrayLike, cutoff_um: float) -> IntArray:
    """All pairs ``i < j`` with ``‖p_i − p_j‖ ≤ cutoff_um``, (P, 2), sorted lexicographically."""
    points = _finite_points(points)
    return _pairs_kernel(points, float(cutoff_um), _NO_GROUP, _NO_EXTENT)


def pairs_of_different_groups(points: ArrayLike, group: ArrayLike, cutoff_um: float) -> IntArray:
    """Pairs ``i < j`` within ``cutoff_um`` whose groups differ and are both ≥ 0, sorted."""
    points = _finite_points(points)
    group = np.ascontiguousarray(group, dtype=np.int64)
    return _pairs_kernel(points, float(cutoff_um), group, _NO_EXTENT)


def pairs_with_gap_below(points: ArrayLike, extent_um: ArrayLike, gap_um: float) -> IntArray:
    """Pairs ``i < j`` of discs of radii ``extent_um`` whose surface gap is below ``gap_um``."""
    points = _finite_points(points)
    extent = np.ascontiguousarray(extent_um, dtype=np.float64)
    return _pairs_kernel(points, float(gap_um), _NO_GROUP, extent)
