"""Compiled versions of the controller's per-fingertip sums (its fast path).

Each function here has a plain NumPy reference with the same meaning in
:mod:`microhands.control.formation`, and the tests check they agree:

* :func:`desired_distances_compiled` — :func:`~microhands.control.formation.desired_distances`;
* :func:`formation_eta` — the ``eta`` of :func:`~microhands.control.formation.formation_terms`;
* :func:`hand_centroids_compiled` — :func:`~microhands.control.formation.hand_centroids`.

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
def _scatter(pairs: IntArray, force: FloatArray, out: FloatArray) -> FloatArray:
    """Add ``+force`` to each pair's i and ``−force`` to its j, in ``out`` (returned): the i sides
    first, then the j sides, the order in which NumPy's ``bincount`` adds them."""
    for p in range(pairs.shape[0]):
        out[pairs[p, 0], 0] += force[p, 0]
        out[pairs[p, 0], 1] += force[p, 1]
    for p in range(pairs.shape[0]):
        out[pairs[p, 1], 0] += -force[p, 0]
        out[pairs[p, 1], 1] += -force[p, 1]
    return out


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
    return _scatter(pairs, force, eta)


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


_DEGENERATE = 1e-300  # as in microhands.control.collision
_PARALLEL = 1e-14


@numba.njit(cache=True)
def _wrapped(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@numba.njit(cache=True)
def _avoidance(
    y: FloatArray,
    pairs: IntArray,
    hand: IntArray,
    hand_rows: FloatArray,
    theta_prev: FloatArray,
    r: float,
    beta: int,
    strength: float,
    guard_fraction: float,
) -> tuple[FloatArray, FloatArray, int]:
    n_pairs = pairs.shape[0]
    theta = np.empty(n_pairs)
    force = np.empty((n_pairs, 2))
    guarded = 0
    power = float(beta - 1)
    for p in range(n_pairs):
        i, j = pairs[p, 0], pairs[p, 1]
        dx = y[i, 0] - y[j, 0]
        dy = y[i, 1] - y[j, 1]
        g = r * r - (dx * dx + dy * dy)
        scale = -2.0 * max(g, 0.0) ** power
        psi_x, psi_y = scale * dx, scale * dy  # ψ of (28)
        w_x = hand_rows[hand[i], 0] - hand_rows[hand[j], 0]  # row of (55)
        w_y = hand_rows[hand[i], 1] - hand_rows[hand[j], 1]
        norm_w = math.hypot(w_x, w_y)
        norm_psi = math.hypot(psi_x, psi_y)
        angle = theta_prev[p]
        if not (norm_w < _DEGENERATE or norm_psi < _DEGENERATE):
            uw_x, uw_y = w_x / norm_w, w_y / norm_w
            up_x, up_y = psi_x / norm_psi, psi_y / norm_psi
            a = uw_x * up_x + uw_y * up_y
            b = uw_x * up_y - uw_y * up_x
            if abs(b) < _PARALLEL:
                up = abs(_wrapped(math.pi / 2 - angle))
                down = abs(_wrapped(-math.pi / 2 - angle))
                angle = -math.pi / 2 if down < up else math.pi / 2
            else:
                angle = math.atan(-a / b)
        theta[p] = angle
        if not math.isnan(guard_fraction) and math.sqrt(dx * dx + dy * dy) < guard_fraction * r:
            angle = 0.0  # pushed straight apart
            guarded += 1
        c, s = math.cos(angle), math.sin(angle)
        force[p, 0] = strength * (c * psi_x + s * psi_y)
        force[p, 1] = strength * (-s * psi_x + c * psi_y)
    return theta, _scatter(pairs, force, np.zeros((y.shape[0], 2))), guarded


def avoidance_compiled(
    y: FloatArray,
    pairs: IntArray,
    hand: IntArray,
    hand_rows: FloatArray,
    theta_prev: FloatArray,
    r_um: float,
    beta: int,
    strength: float,
    guard_fraction: float,
) -> tuple[FloatArray, FloatArray, int]:
    """Collision avoidance (26)–(30) with the angles of (55), in one pass over the pairs.

    Parameters
    ----------
    y
        (F, 2) fingertip positions.
    pairs
        (P, 2) collision pairs (:func:`~microhands.control.collision.collision_pairs`).
    hand
        (F,) hand indices.
    hand_rows
        (H, 2) ``Δξ_kᵀΛ_k`` of each hand.
    theta_prev
        (P,) the pairs' angles at the previous step.
    r_um, beta, strength
        r, β and λ of (26)–(29).
    guard_fraction
        Pairs closer than this fraction of r are pushed straight apart (NaN: no guard).

    Returns
    -------
    theta, rho, n_guarded
        (P,) angles of (55) (before the guard), (F, 2) ρ of (29), number of guarded pairs.
    """
    theta, rho, guarded = _avoidance(
        np.ascontiguousarray(y, np.float64), np.ascontiguousarray(pairs, np.int64),
        np.ascontiguousarray(hand, np.int64), np.ascontiguousarray(hand_rows, np.float64),
        np.ascontiguousarray(theta_prev, np.float64), float(r_um), int(beta), float(strength),
        float(guard_fraction),
    )  # fmt: skip
    return theta, rho, int(guarded)


@numba.njit(cache=True)
def _previous_pair_angles(
    stored_keys: IntArray, stored_angles: FloatArray, keys: IntArray
) -> FloatArray:
    out = np.zeros(keys.shape[0])
    s = 0
    for p in range(keys.shape[0]):
        while s < stored_keys.shape[0] and stored_keys[s] < keys[p]:
            s += 1
        if s < stored_keys.shape[0] and stored_keys[s] == keys[p]:
            out[p] = stored_angles[s]
    return out


def previous_pair_angles(
    stored_keys: IntArray, stored_angles: FloatArray, keys: IntArray
) -> FloatArray:
    """Each pair's angle from the previous step, 0 for a pair not seen then, (P,): what
    :meth:`~microhands.control.collision.PairAngles.previous` gives, by one merge of sorted key
    lists (``keys`` must be sorted, as those of sorted collision pairs are)."""
    return _previous_pair_angles(stored_keys, stored_angles, keys)


def warm_up() -> None:
    """Compile (or load from the cache) every kernel here for the types the controller passes,
    on two hands of one fingertip each.

    A controller's first step reaches only the paths of its first state; collision avoidance,
    for one, runs only once two hands come within r (exp1: about 6 s in), and a kernel compiled
    then (a fresh installation: ~0.5 s; loaded from the cache: milliseconds) would stall a
    real-time loop by as much. Called before a clock starts (:meth:`~microhands.control.
    paper_controller.PaperController.warm_up`)."""
    y = np.array([[0.0, 0.0], [1.0, 0.5]])
    hand = np.array([0, 1], dtype=np.int64)
    pairs = np.array([[0, 1]], dtype=np.int64)
    desired_distances_compiled(np.ones((1, 2)), np.ones((1, 2, 2)))
    formation_eta(y, pairs, np.ones(1), 1.0, 2)
    hand_centroids_compiled(y, hand, 2, np.ones(2, dtype=np.bool_))
    hand_angles_compiled(y, hand, 2, np.ones(2, dtype=np.bool_), np.zeros((2, 2)))
    avoidance_compiled(y, pairs, hand, np.ones((2, 2)), np.zeros(1), 2.0, 2, 1.0, 0.5)
    keys = np.array([1], dtype=np.int64)
    previous_pair_angles(keys, np.zeros(1), keys)
