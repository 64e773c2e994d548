"""Contact geometry of circles and ellipses, compiled with numba.

Bodies are ellipses with centre ``c``, orientation ``θ`` and semi-axes ``(a, b)`` along their
body axes; a circle is an ellipse with ``a == b`` (every bead). Each body's shape matrix is
``Σ = R(θ) diag(a², b²) R(θ)ᵀ``, so the body is ``{p : (p − c)ᵀ Σ⁻¹ (p − c) ≤ 1}``.

Two bodies i, j are compared with the Perram–Wertheim contact function (Perram & Wertheim,
J. Comput. Phys. 58, 409 (1985))::

    F(r) = max_{0≤λ≤1} λ(1 − λ) rᵀ C(λ)⁻¹ r,   C(λ) = (1 − λ) Σ_i + λ Σ_j,   r = c_j − c_i,

which is < 1 when they overlap, = 1 when they touch and > 1 when apart. ``F`` is homogeneous of
degree 2 in r, so moving the centres apart along r to ``r/√F`` makes them touch: the
*depth* ``|r|(1/√F − 1)`` (positive: interpenetration; negative: gap, both measured along the
centre line) bounds the true penetration depth from above. Its gradient is
``∇_r F = 2λ(1 − λ) C⁻¹ r`` (envelope theorem), normal to both surfaces at the contact point
``p = c_i + (1 − λ) Σ_i C⁻¹ r``. For two circles all of this reduces to the closed form
``depth = a_i + a_j − |r|``, which is used directly.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

_BISECTION_STEPS = 48
"""Most steps of the search for the Perram–Wertheim maximiser (the bracket then 2⁻⁴⁸ wide)."""
_NEWTON_TOLERANCE = 1e-8
"""The search stops after a Newton step shorter than this: the error left is of the order of its
square (~1e-16), below the rounding of λ ∈ [0, 1]."""


@numba.njit(cache=True, inline="always")
def _c_inverse_r(
    lam: float, rx: float, ry: float, si11: float, si12: float, si22: float, d11: float,
    d12: float, d22: float,
) -> tuple[float, float, float, float, float, float]:  # fmt: skip
    """``C(λ) = Σ_i + λ D`` (entries 11, 12, 22), ``1/det C`` and ``u = C⁻¹ r``."""
    c11 = si11 + lam * d11
    c12 = si12 + lam * d12
    c22 = si22 + lam * d22
    inv_det = 1.0 / (c11 * c22 - c12 * c12)
    return c11, c12, c22, inv_det, (c22 * rx - c12 * ry) * inv_det, (-c12 * rx + c11 * ry) * inv_det


@numba.njit(cache=True, inline="always")
def _pw_maximiser(
    rx: float, ry: float, si11: float, si12: float, si22: float, d11: float, d12: float,
    d22: float,
) -> tuple[float, float, float]:  # fmt: skip
    """λ that maximises ``F(λ) = λ(1 − λ) rᵀ u``, ``u = C(λ)⁻¹ r``, ``C = Σ_i + λ D``, and u.

    F is concave on [0, 1] with ``F(0) = F(1) = 0``, so its maximiser is the one root of

        F'(λ)  = (1 − 2λ) rᵀu − λ(1 − λ) uᵀD u,
        F''(λ) = −2 rᵀu − 2(1 − 2λ) uᵀD u + 2λ(1 − λ) (D u)ᵀ C⁻¹ (D u)

    (from ``du/dλ = −C⁻¹ D u``). Newton steps on F' inside a bracket [lo, hi] of the root that
    every evaluation narrows; a step that would leave the bracket, or F'' ≥ 0, is replaced by
    the bracket's midpoint (bisection). It stops after a Newton step shorter than
    :data:`_NEWTON_TOLERANCE` (5 evaluations in the median, 12 at most over 6000 random and
    grasp-like pairs, against the 48 of plain bisection; λ within 1e-15 of Brent's root), or
    after :data:`_BISECTION_STEPS` evaluations; u is then evaluated at the λ returned.
    """
    lo = 0.0
    hi = 1.0
    lam = 0.5
    for _ in range(_BISECTION_STEPS):
        c11, c12, c22, inv_det, ux, uy = _c_inverse_r(lam, rx, ry, si11, si12, si22, d11, d12,
                                                      d22)  # fmt: skip
        ru = rx * ux + ry * uy
        dux = d11 * ux + d12 * uy
        duy = d12 * ux + d22 * uy
        udu = ux * dux + uy * duy
        weight = lam * (1.0 - lam)
        slope = (1.0 - 2.0 * lam) * ru - weight * udu
        if slope > 0.0:
            lo = lam
        elif slope < 0.0:
            hi = lam
        else:
            return lam, ux, uy  # the root itself
        wx = (c22 * dux - c12 * duy) * inv_det  # C⁻¹ D u
        wy = (-c12 * dux + c11 * duy) * inv_det
        curvature = -2.0 * ru - 2.0 * (1.0 - 2.0 * lam) * udu + 2.0 * weight * (dux * wx + duy * wy)
        step = -slope / curvature if curvature < 0.0 else math.inf
        if abs(step) < _NEWTON_TOLERANCE:  # converged (a last step may round onto lo or hi)
            lam = min(max(lam + step, lo), hi)
            break
        new = lam + step
        lam = new if lo < new < hi else 0.5 * (lo + hi)
    ux, uy = _c_inverse_r(lam, rx, ry, si11, si12, si22, d11, d12, d22)[4:]
    return lam, ux, uy


@numba.njit(cache=True, inline="always")
def shape_matrix(a: float, b: float, angle: float) -> tuple[float, float, float]:
    """Entries (Σ11, Σ12, Σ22) of the shape matrix of an ellipse."""
    c = math.cos(angle)
    s = math.sin(angle)
    aa = a * a
    bb = b * b
    return aa * c * c + bb * s * s, (aa - bb) * c * s, aa * s * s + bb * c * c


@numba.njit(cache=True)
def pair_geometry(
    cix: float,
    ciy: float,
    ai: float,
    bi: float,
    thi: float,
    cjx: float,
    cjy: float,
    aj: float,
    bj: float,
    thj: float,
) -> tuple[float, float, float, float, float, float, float]:
    """Contact geometry of bodies i and j.

    Returns
    -------
    tuple
        ``(depth, nx, ny, normal_gap_per_unit, px, py, contact_F)``: depth along the centre line
        (> 0 overlap), unit normal from i to j, the separation along the normal that removes the
        overlap to first order, the contact point and the Perram–Wertheim value F.
    """
    rx = cjx - cix
    ry = cjy - ciy
    dist = math.sqrt(rx * rx + ry * ry)
    if ai == bi and aj == bj:
        # two circles: closed form
        if dist > 0.0:
            nx = rx / dist
            ny = ry / dist
        else:
            nx = 1.0
            ny = 0.0
        depth = ai + aj - dist
        px = cix + nx * (ai - 0.5 * depth)
        py = ciy + ny * (ai - 0.5 * depth)
        return depth, nx, ny, depth, px, py, (dist / (ai + aj)) ** 2
    if dist == 0.0:
        rx = 1e-12
        ry = 0.0
        dist = 1e-12
    si11, si12, si22 = shape_matrix(ai, bi, thi)
    sj11, sj12, sj22 = shape_matrix(aj, bj, thj)
    d11 = sj11 - si11
    d12 = sj12 - si12
    d22 = sj22 - si22
    lam, ux, uy = _pw_maximiser(rx, ry, si11, si12, si22, d11, d12, d22)
    weight = lam * (1.0 - lam)
    contact_F = weight * (rx * ux + ry * uy)
    unorm = math.sqrt(ux * ux + uy * uy)
    nx = ux / unorm
    ny = uy / unorm
    grad_norm = 2.0 * weight * unorm
    depth = dist * (1.0 / math.sqrt(contact_F) - 1.0)
    step = (1.0 - contact_F) / grad_norm
    px = cix + (1.0 - lam) * (si11 * ux + si12 * uy)
    py = ciy + (1.0 - lam) * (si12 * ux + si22 * uy)
    return depth, nx, ny, step, px, py, contact_F


@numba.njit(cache=True, inline="always")
def _bodies_geometry(
    position_um: NDArray[np.float64],
    angle_rad: NDArray[np.float64],
    semi_axes_um: NDArray[np.float64],
    i: int,
    j: int,
) -> tuple[float, float, float, float, float, float, float]:
    """:func:`pair_geometry` of bodies i and j of the state arrays."""
    return pair_geometry(
        position_um[i, 0], position_um[i, 1], semi_axes_um[i, 0], semi_axes_um[i, 1],
        angle_rad[i], position_um[j, 0], position_um[j, 1], semi_axes_um[j, 0],
        semi_axes_um[j, 1], angle_rad[j],
    )  # fmt: skip


@numba.njit(cache=True)
def pair_depths(
    position_um: NDArray[np.float64],
    angle_rad: NDArray[np.float64],
    semi_axes_um: NDArray[np.float64],
    pairs: NDArray[np.int64],
) -> NDArray[np.float64]:
    """Depth (> 0 overlap, < 0 gap, µm) of each listed pair of bodies; shape (P,)."""
    out = np.empty(pairs.shape[0])
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        out[p] = _bodies_geometry(position_um, angle_rad, semi_axes_um, i, j)[0]
    return out


@numba.njit(cache=True)
def resolve_contacts(
    position_um: NDArray[np.float64],
    angle_rad: NDArray[np.float64],
    semi_axes_um: NDArray[np.float64],
    mobility: NDArray[np.float64],
    pairs: NDArray[np.int64],
    tolerance_um: float,
    max_iterations: int,
    impulse: NDArray[np.float64],
) -> float:
    """Remove overlaps by equal and opposite impulses (hard bodies, no friction).

    Projection scheme of Heyes & Melrose (J. Non-Newt. Fluid Mech. 46, 1 (1993)) generalised to
    rigid ellipses: for each overlapping pair, an impulse ``J`` along the contact normal ``n`` is
    chosen so that the pair just separates, ``J = δ / (m_i + m_j)`` with the effective mobility
    ``m = nᵀ M_t n + m_r (ℓ × n)²`` of each body at the contact point (``ℓ`` its lever arm).
    The bodies move by ``M_t n J`` and turn by ``m_r (ℓ × n) J`` in opposite senses; ``J`` is
    added to ``impulse`` (pN·s, and pN·µm·s for the torque column) so the contact force of the
    substep is ``impulse / Δt``. Gauss–Seidel sweeps repeat until every overlap is below a tenth
    of ``tolerance_um`` or ``max_iterations`` is reached.

    Parameters
    ----------
    position_um, angle_rad, semi_axes_um
        Body state (N, 2), (N,), (N, 2); updated in place.
    mobility
        (N, 3): body-frame translational mobilities 1/γ_x, 1/γ_y and rotational 1/γ_r.
    pairs
        (P, 2) candidate pairs.
    tolerance_um
        Allowed interpenetration.
    max_iterations
        Cap on the number of sweeps.
    impulse
        (N, 3) accumulator, updated in place.

    Returns
    -------
    float
        The largest depth left after the last sweep (≤ 0 when all bodies are apart).
    """
    target = 0.1 * tolerance_um
    worst = 0.0
    for _ in range(max_iterations):
        worst = -math.inf
        for p in range(pairs.shape[0]):
            i = pairs[p, 0]
            j = pairs[p, 1]
            depth, nx, ny, step, px, py, _f = _bodies_geometry(
                position_um, angle_rad, semi_axes_um, i, j
            )
            if depth > worst:
                worst = depth
            if depth <= 0.0:
                continue
            # effective mobility of each body along n at the contact point
            ci = math.cos(angle_rad[i])
            si = math.sin(angle_rad[i])
            nbi_x = ci * nx + si * ny
            nbi_y = -si * nx + ci * ny
            lever_i = (px - position_um[i, 0]) * ny - (py - position_um[i, 1]) * nx
            mi = mobility[i, 0] * nbi_x * nbi_x + mobility[i, 1] * nbi_y * nbi_y
            mi += mobility[i, 2] * lever_i * lever_i
            cj = math.cos(angle_rad[j])
            sj = math.sin(angle_rad[j])
            nbj_x = cj * nx + sj * ny
            nbj_y = -sj * nx + cj * ny
            lever_j = (px - position_um[j, 0]) * ny - (py - position_um[j, 1]) * nx
            mj = mobility[j, 0] * nbj_x * nbj_x + mobility[j, 1] * nbj_y * nbj_y
            mj += mobility[j, 2] * lever_j * lever_j
            J = step / (mi + mj)
            # body i pushed along -n, body j along +n (displacement = mobility · impulse)
            dxi = mobility[i, 0] * nbi_x * J
            dyi = mobility[i, 1] * nbi_y * J
            position_um[i, 0] -= ci * dxi - si * dyi
            position_um[i, 1] -= si * dxi + ci * dyi
            angle_rad[i] -= mobility[i, 2] * lever_i * J
            dxj = mobility[j, 0] * nbj_x * J
            dyj = mobility[j, 1] * nbj_y * J
            position_um[j, 0] += cj * dxj - sj * dyj
            position_um[j, 1] += sj * dxj + cj * dyj
            angle_rad[j] += mobility[j, 2] * lever_j * J
            impulse[i, 0] -= nx * J
            impulse[i, 1] -= ny * J
            impulse[i, 2] -= lever_i * J
            impulse[j, 0] += nx * J
            impulse[j, 1] += ny * J
            impulse[j, 2] += lever_j * J
        if worst <= target:
            break
    return worst


def all_pairs(n_bodies: int) -> NDArray[np.int64]:
    """Every pair (i < j) of ``n_bodies`` bodies; shape (P, 2)."""
    i, j = np.triu_indices(n_bodies, k=1)
    return np.stack([i, j], axis=1).astype(np.int64)


def body_labels(n_fingertips: int, n_objects: int) -> list[str]:
    """Scenario-style names of the bodies, fingertips first: ``fingertips[0]``, ``objects[1]``."""
    return [f"fingertips[{i}]" for i in range(n_fingertips)] + [
        f"objects[{k}]" for k in range(n_objects)
    ]
