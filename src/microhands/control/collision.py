"""Collision avoidance between hands (26)–(30) with the adaptive rotation of (54)–(56).

For a fingertip i of hand k and a fingertip j of another hand k̄ (a pair (i, j), ``i < j``),
with ``Δy = y_i − y_j``::

    g   = r² − ‖Δy‖²                                   (26), active where g > 0
    W_i = Σ_j (λ/β) max(0, g)^β                        (27)
    ψ   = max(0, g)^(β−1) (∂g/∂Δy)ᵀ = −2 max(0, g)^(β−1) Δy      (28)
    ρ_i = Σ_j λ R(θ) ψ,   R(θ) = [[cos θ, sin θ], [−sin θ, cos θ]]  (29), (30)

ψ is the gradient of the pair's potential with respect to ``y_i`` (``∂W_i/∂y_i = Σ_j λ ψ``);
for the j side the gradient is ``−ψ``, so ρ gets ``+λRψ`` at i and ``−λRψ`` at j. In the
derivative of the Lyapunov function the pair then appears as ``γ λ w R(θ) ψ`` with the row
``w = Δξ_kᵀ Λ_k − Δξ_k̄ᵀ Λ_k̄`` (k the hand of i, k̄ that of j), and θ is chosen per pair so
that this bracket (55) vanishes: the avoidance forces do no work against V and the hands slide
around each other (:func:`adaptive_rotation`). Fingertips that belong to no hand (negative
hand index) take no part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microhands.control.formation import pair_scatter
from microhands.physics.neighbours import pairs_of_different_groups

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_DEGENERATE = 1e-300
"""Below this norm, w or ψ counts as zero and the previous angle is kept."""

_PARALLEL = 1e-14
"""Below this |sin| of the angle between w and ψ, they count as parallel (θ = ±π/2)."""


def collision_pairs(y: ArrayLike, hand: ArrayLike, r_um: float) -> IntArray:
    """Pairs of fingertips of different hands at most ``r_um`` apart.

    Parameters
    ----------
    y
        (F, 2) fingertip positions (µm).
    hand
        (F,) hand indices; fingertips with a negative index (no hand) are left out.
    r_um
        Safety distance r.

    Returns
    -------
    ndarray
        (P, 2) int64 pairs with ``i < j``, sorted lexicographically.
    """
    if not r_um > 0:
        return np.empty((0, 2), dtype=np.int64)
    return pairs_of_different_groups(y, hand, r_um)


@dataclass(frozen=True, kw_only=True, slots=True)
class CollisionTerms:
    """Collision-avoidance terms of one evaluation.

    Attributes
    ----------
    g
        (P,) ``g = r² − ‖y_i − y_j‖²`` (26), µm²; the pair is active where g > 0.
    potential
        (F,) ``W_i`` (27): each pair contributes ``(λ/β) max(0, g)^β`` to both fingertips.
    psi
        (P, 2) ψ of (28) for the i side (the j side is −ψ).
    """

    g: FloatArray
    potential: FloatArray
    psi: FloatArray


def collision_terms(
    y: ArrayLike, pairs: IntArray, r_um: float, beta: int, strength: ArrayLike
) -> CollisionTerms:
    """Collision potential (27) and its pair gradient ψ (28).

    Parameters
    ----------
    y
        (F, 2) fingertip positions (µm).
    pairs
        (P, 2) pairs of fingertips of different hands (:func:`collision_pairs`).
    r_um
        Safety distance r.
    beta
        Integer exponent β ≥ 2.
    strength
        λ, scalar or (P,).

    Returns
    -------
    CollisionTerms
    """
    if int(beta) != beta or beta < 2:
        raise ValueError(f"beta must be an integer >= 2, got {beta!r}")
    beta = int(beta)
    y = np.asarray(y, dtype=float)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    delta = y[pairs[:, 0]] - y[pairs[:, 1]]
    g = r_um * r_um - np.einsum("pa,pa->p", delta, delta)
    active = np.maximum(g, 0.0)
    lam = np.broadcast_to(np.asarray(strength, dtype=float), g.shape)
    pair_potential = lam / beta * active**beta
    psi = (-2.0 * active ** (beta - 1))[:, None] * delta
    potential = pair_scatter(pairs, pair_potential, pair_potential, y.shape[0])
    return CollisionTerms(g=g, potential=potential, psi=psi)


def rotate(theta: ArrayLike, v: ArrayLike) -> FloatArray:
    """``R(θ) v`` of (30) for each row: (P,) angles, (P, 2) vectors -> (P, 2)."""
    theta = np.asarray(theta, dtype=float)
    v = np.asarray(v, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    return np.stack((c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]), axis=-1)


def bracket_rows(pairs: IntArray, hand: ArrayLike, hand_rows: ArrayLike) -> FloatArray:
    """Rows ``w = Δξ_kᵀΛ_k − Δξ_k̄ᵀΛ_k̄`` of (55) for each pair.

    Parameters
    ----------
    pairs
        (P, 2) collision pairs.
    hand
        (F,) hand indices.
    hand_rows
        (H, 2) ``Δξ_kᵀ Λ_k`` of each hand.

    Returns
    -------
    ndarray
        (P, 2): row of the hand of i minus that of the hand of j.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    hand = np.asarray(hand, dtype=np.int64)
    rows = np.asarray(hand_rows, dtype=float)
    return rows[hand[pairs[:, 0]]] - rows[hand[pairs[:, 1]]]


def adaptive_rotation(w: ArrayLike, psi: ArrayLike, theta_prev: ArrayLike) -> FloatArray:
    """Angle θ of each pair such that the bracket (55) ``w R(θ) ψ`` is zero.

    ``w R(θ) ψ = a cos θ + b sin θ`` with ``a = w·ψ`` and ``b = w₁ψ₂ − w₂ψ₁``; of its two roots
    θ and θ + π the one with ``cos θ ≥ 0`` is taken, so ``R(θ)ψ`` keeps a non-negative component
    along ψ (the force stays repulsive or turns tangential, never attractive)::

        θ = arctan(−a/b)                 where b ≠ 0,
        θ = ±π/2, nearer θ_prev           where b = 0 ≠ a (w ∥ ψ; ties go to +π/2),
        θ = θ_prev                        where w = 0 or ψ = 0 (the bracket is zero for any θ).

    a and b are computed from w and ψ normalised to unit length, so that the choice does not
    depend on their scale (ψ can be tiny near the edge of the safety distance); w and ψ count
    as parallel when ``|b| < 1e-14`` after normalisation, and as zero when their norm is below
    1e-300. The printed (56) may carry sign typos; this realises (55) itself.

    Parameters
    ----------
    w
        (P, 2) rows ``Δξ_kᵀΛ_k − Δξ_k̄ᵀΛ_k̄`` (:func:`bracket_rows`).
    psi
        (P, 2) ψ of each pair (i side).
    theta_prev
        (P,) angles of the previous control step (:class:`PairAngles`).

    Returns
    -------
    ndarray
        (P,) angles in [−π/2, π/2], except where θ_prev is kept.
    """
    w = np.asarray(w, dtype=float).reshape(-1, 2)
    psi = np.asarray(psi, dtype=float).reshape(-1, 2)
    theta_prev = np.broadcast_to(np.asarray(theta_prev, dtype=float), (w.shape[0],))
    norm_w = np.hypot(w[:, 0], w[:, 1])
    norm_psi = np.hypot(psi[:, 0], psi[:, 1])
    degenerate = (norm_w < _DEGENERATE) | (norm_psi < _DEGENERATE)
    safe_w = np.where(degenerate[:, None], 0.0, w / np.where(degenerate, 1.0, norm_w)[:, None])
    safe_psi = np.where(
        degenerate[:, None], 0.0, psi / np.where(degenerate, 1.0, norm_psi)[:, None]
    )
    a = np.einsum("pa,pa->p", safe_w, safe_psi)
    b = safe_w[:, 0] * safe_psi[:, 1] - safe_w[:, 1] * safe_psi[:, 0]
    parallel = ~degenerate & (np.abs(b) < _PARALLEL)
    general = ~degenerate & ~parallel
    theta = np.array(theta_prev, dtype=float, copy=True)
    theta[general] = np.arctan(-a[general] / b[general])
    up = np.abs(_wrap(np.pi / 2 - theta_prev))
    down = np.abs(_wrap(-np.pi / 2 - theta_prev))
    theta[parallel] = np.where(down[parallel] < up[parallel], -np.pi / 2, np.pi / 2)
    return theta


def _wrap(angle: FloatArray) -> FloatArray:
    """Angles wrapped to [−π, π)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


def rho(
    pairs: IntArray,
    psi: ArrayLike,
    theta: ArrayLike,
    strength: ArrayLike,
    n_fingertips: int,
) -> FloatArray:
    """Adaptive avoidance force ρ of (29) on every fingertip.

    Parameters
    ----------
    pairs
        (P, 2) collision pairs.
    psi
        (P, 2) ψ of each pair (i side).
    theta
        (P,) rotation angle of each pair (:func:`adaptive_rotation`).
    strength
        λ, scalar or (P,).
    n_fingertips
        F.

    Returns
    -------
    ndarray
        (F, 2): ``Σ λ R(θ)ψ`` over the pairs where the fingertip is i, minus the same over the
        pairs where it is j (equal and opposite, so the sum over all fingertips is zero).
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    lam = np.broadcast_to(np.asarray(strength, dtype=float), (pairs.shape[0],))
    force = lam[:, None] * rotate(theta, np.asarray(psi, dtype=float).reshape(-1, 2))
    return pair_scatter(pairs, force, -force, n_fingertips)


@dataclass(frozen=True, kw_only=True, slots=True)
class PairAngles:
    """Rotation angles of collision pairs, carried across control steps.

    Pairs are keyed by ``i·F + j``; pairs not seen before start at θ = 0.

    Attributes
    ----------
    n_fingertips
        F, used to build the keys.
    keys
        Sorted int64 keys of the stored pairs.
    angles
        Angle of each stored key.
    """

    n_fingertips: int
    keys: IntArray
    angles: FloatArray

    @classmethod
    def empty(cls, n_fingertips: int) -> PairAngles:
        """No pairs stored yet."""
        return cls(
            n_fingertips=n_fingertips,
            keys=np.empty(0, dtype=np.int64),
            angles=np.empty(0, dtype=float),
        )

    def _keys(self, pairs: IntArray) -> IntArray:
        pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        return pairs[:, 0] * self.n_fingertips + pairs[:, 1]

    def previous(self, pairs: IntArray) -> FloatArray:
        """(P,) stored angle of each pair, 0 for pairs not stored."""
        keys = self._keys(pairs)
        if self.keys.size == 0:
            return np.zeros(keys.shape[0])
        at = np.minimum(np.searchsorted(self.keys, keys), self.keys.size - 1)
        return np.where(self.keys[at] == keys, self.angles[at], 0.0)

    def updated(self, pairs: IntArray, theta: ArrayLike) -> PairAngles:
        """The angles of ``pairs`` (the current pair set; pairs not listed are forgotten)."""
        keys = self._keys(pairs)
        order = np.argsort(keys, kind="stable")
        theta = np.broadcast_to(np.asarray(theta, dtype=float), keys.shape)
        return PairAngles(
            n_fingertips=self.n_fingertips, keys=keys[order], angles=theta[order].copy()
        )


def avoidance_terms(
    y: ArrayLike,
    pairs: IntArray,
    hand: ArrayLike,
    hand_rows: ArrayLike,
    theta_prev: ArrayLike,
    r_um: float,
    beta: int,
    strength: float,
    guard_fraction: float,
) -> tuple[FloatArray, FloatArray, int]:
    """Collision avoidance (26)–(30) with the angles of (55): the plain reference composition.

    :func:`collision_terms`, :func:`bracket_rows`, :func:`adaptive_rotation`, the optional guard
    (pairs closer than ``guard_fraction · r`` pushed straight apart; NaN: none) and :func:`rho`.
    :func:`microhands.control.kernels.avoidance_compiled` is the same in one compiled pass.

    Returns
    -------
    theta, rho, n_guarded
        (P,) angles of (55) (before the guard), (F, 2) ρ of (29), number of guarded pairs.
    """
    y = np.asarray(y, dtype=float)
    collision = collision_terms(y, pairs, r_um, beta, strength)
    theta = adaptive_rotation(bracket_rows(pairs, hand, hand_rows), collision.psi, theta_prev)
    applied, guarded = theta, np.zeros(len(pairs), dtype=bool)
    if not np.isnan(guard_fraction):
        gap = np.linalg.norm(y[pairs[:, 0]] - y[pairs[:, 1]], axis=1)
        guarded = gap < guard_fraction * r_um
        applied = np.where(guarded, 0.0, theta)
    return theta, rho(pairs, collision.psi, applied, strength, len(y)), int(guarded.sum())
