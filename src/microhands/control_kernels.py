"""Compiled versions of the controller's per-fingertip sums (its fast path).

Each function here has a plain NumPy reference with the same meaning in
:mod:`microhands.formation`, and the tests check they agree:

* :func:`desired_distances_compiled` — :func:`~microhands.formation.desired_distances`;
* :func:`formation_eta` — the ``eta`` of :func:`~microhands.formation.formation_terms`;
* :func:`hand_centroids_compiled` — :func:`~microhands.formation.hand_centroids`.

The loops add in the order NumPy's ``bincount`` does, so the results agree with the references to
rounding (a few units in the last place).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@numba.njit(cache=True)
def _desired_distances(scaling: FloatArray, offsets0: FloatArray) -> FloatArray:
    out = np.empty(offsets0.shape[0])
    for p in range(offsets0.shape[0]):
        ox = scaling[p, 0, 0] * offsets0[p, 0] + scaling[p, 0, 1] * offsets0[p, 1]
        oy = scaling[p, 1, 0] * offsets0[p, 0] + scaling[p, 1, 1] * offsets0[p, 1]
        out[p] = math.sqrt(ox * ox + oy * oy)
    return out


def desired_distances_compiled(offsets0: FloatArray, scaling: FloatArray) -> FloatArray:
    """``D_ij = ‖S_ij Δy_ij0‖`` of (16): (P, 2) offsets and (P, 2, 2) scalings → (P,) µm."""
    return _desired_distances(
        np.ascontiguousarray(scaling, np.float64), np.ascontiguousarray(offsets0, np.float64)
    )


@numba.njit(cache=True)
def _formation_eta(
    y: FloatArray, pairs: IntArray, distance: FloatArray, strength: float, chi: int
) -> FloatArray:
    eta = np.zeros((y.shape[0], 2))
    n_pairs = pairs.shape[0]
    force = np.empty((n_pairs, 2))
    power = float(2 * chi - 1)
    for p in range(n_pairs):
        i, j = pairs[p, 0], pairs[p, 1]
        dx = y[i, 0] - y[j, 0]
        dy = y[i, 1] - y[j, 1]
        g = (dx * dx + dy * dy) - distance[p] * distance[p]
        weight = strength * g**power * 2.0
        force[p, 0] = weight * dx
        force[p, 1] = weight * dy
    for p in range(n_pairs):  # the i sides first, then the j sides, as bincount adds them
        eta[pairs[p, 0], 0] += force[p, 0]
        eta[pairs[p, 0], 1] += force[p, 1]
    for p in range(n_pairs):
        eta[pairs[p, 1], 0] += -force[p, 0]
        eta[pairs[p, 1], 1] += -force[p, 1]
    return eta


def formation_eta(
    y: FloatArray, pairs: IntArray, desired_distance_um: FloatArray, strength: float, chi: int
) -> FloatArray:
    """η_i of (18) for every fingertip, (F, 2), with one strength λ for every pair."""
    return _formation_eta(
        np.ascontiguousarray(y, np.float64),
        np.ascontiguousarray(pairs, np.int64).reshape(-1, 2),
        np.ascontiguousarray(desired_distance_um, np.float64),
        float(strength),
        int(chi),
    )


@numba.njit(cache=True)
def _hand_centroids(y: FloatArray, hand: IntArray, n_hands: int, mask: BoolArray) -> FloatArray:
    sums = np.zeros((n_hands, 2))
    count = np.zeros(n_hands)
    for i in range(y.shape[0]):
        if hand[i] >= 0 and mask[i]:
            sums[hand[i], 0] += y[i, 0]
            sums[hand[i], 1] += y[i, 1]
            count[hand[i]] += 1.0
    out = np.empty((n_hands, 2))
    for k in range(n_hands):
        if count[k] > 0:
            out[k, 0] = sums[k, 0] / count[k]
            out[k, 1] = sums[k, 1] / count[k]
        else:
            out[k, 0] = np.nan
            out[k, 1] = np.nan
    return out


def hand_centroids_compiled(
    y: FloatArray, hand: IntArray, n_hands: int, mask: BoolArray | None = None
) -> FloatArray:
    """Centroid of each hand's (selected) fingertips, (H, 2); NaN for a hand with none."""
    y = np.ascontiguousarray(y, np.float64)
    keep = np.ones(y.shape[0], dtype=np.bool_) if mask is None else np.asarray(mask, np.bool_)
    return _hand_centroids(y, np.ascontiguousarray(hand, np.int64), int(n_hands), keep)


@numba.njit(cache=True)
def _hand_angles(
    y: FloatArray, hand: IntArray, n_hands: int, grasping: BoolArray, reference: FloatArray
) -> FloatArray:
    centroid = _hand_centroids(y, hand, n_hands, grasping)
    cross = np.zeros(n_hands)
    dot = np.zeros(n_hands)
    for i in range(y.shape[0]):
        k = hand[i]
        weight = 1.0 if grasping[i] else 0.0
        ox = (y[i, 0] - centroid[k, 0]) * weight
        oy = (y[i, 1] - centroid[k, 1]) * weight
        cross[k] += reference[i, 0] * oy - reference[i, 1] * ox
        dot[k] += reference[i, 0] * ox + reference[i, 1] * oy
    out = np.empty(n_hands)
    for k in range(n_hands):
        out[k] = math.atan2(cross[k], dot[k])
    return out


def hand_angles_compiled(
    y: FloatArray, hand: IntArray, n_hands: int, grasping: BoolArray, reference: FloatArray
) -> FloatArray:
    """Rotation of each hand's grasping fingertips about their centroid relative to the
    reference offsets (a least-squares, Procrustes angle), (H,) rad.

    Parameters
    ----------
    y
        (T, 2) positions of fingertips that all belong to a hand.
    hand
        (T,) their hand indices (≥ 0).
    n_hands
        H.
    grasping
        (T,) which fingertips count.
    reference
        (T, 2) each fingertip's offset from its hand's centroid at the start.
    """
    return _hand_angles(
        np.ascontiguousarray(y, np.float64), np.ascontiguousarray(hand, np.int64), int(n_hands),
        np.ascontiguousarray(grasping, np.bool_), np.ascontiguousarray(reference, np.float64),
    )  # fmt: skip
