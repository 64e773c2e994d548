"""The true gap between two bodies (circles or ellipses): the shortest distance between their
outlines, in µm; for overlapping bodies, minus the overlap depth of :mod:`~.geometry`.

The contact solver measures overlaps along the centre line (Perram–Wertheim), which is what it
needs to push bodies apart, but for two separated, rotated ellipses the gap along the centre line
is longer than the shortest one (and centre distance minus semi-axes is shorter: a lower bound,
negative for ellipses that do not touch). Touch, contact and cage measures use the shortest
distance computed here:

* circle–circle: ``|c_i − c_j| − r_i − r_j``;
* circle–ellipse: the distance from the circle's centre to the ellipse, minus the radius;
* ellipse–ellipse: the smallest, over points p on one outline, of the distance from p to the
  other ellipse; sampled at :data:`SAMPLES` points, the best one refined by golden-section
  search to :data:`ANGLE_TOLERANCE_RAD` in the outline's parameter.

The distance from a point to an ellipse is Eberly's: the root t of
``(a x/(t + a²))² + (b y/(t + b²))² = 1`` by bisection gives the closest point
``(a² x/(t + a²), b² y/(t + b²))``. Tested against brute-force sampling of both outlines.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from microhands.physics.geometry import pair_geometry

SAMPLES = 72
"""Points on the first outline sampled before the refinement."""
ANGLE_TOLERANCE_RAD = 1e-10
"""Width of the final bracket of the outline parameter (golden-section search)."""
_ROOT_STEPS = 80
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)


@numba.njit(cache=True)
def point_to_ellipse(x: float, y: float, a: float, b: float) -> float:
    """Distance from the point (x, y), in the ellipse's own frame, to the ellipse's outline
    (> 0 outside, < 0 inside)."""
    x, y = abs(x), abs(y)
    inside = (x / a) ** 2 + (y / b) ** 2 < 1.0
    # F(t) = (a x/(t + a²))² + (b y/(t + b²))² − 1 falls with t; its root is in [lo, hi]
    lo = -(min(a, b) ** 2) if inside else 0.0
    hi = 0.0 if inside else max(a, b) * math.hypot(x, y)
    for _ in range(_ROOT_STEPS):
        t = 0.5 * (lo + hi)
        f = (a * x / (t + a * a)) ** 2 + (b * y / (t + b * b)) ** 2 - 1.0
        if f > 0.0:
            lo = t
        else:
            hi = t
    t = 0.5 * (lo + hi)
    px = a * a * x / (t + a * a)
    py = b * b * y / (t + b * b)
    distance = math.hypot(px - x, py - y)
    return -distance if inside else distance


@numba.njit(cache=True)
def _to_frame(px: float, py: float, cx: float, cy: float, angle: float) -> tuple[float, float]:
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = px - cx, py - cy
    return c * dx + s * dy, -s * dx + c * dy


@numba.njit(cache=True)
def _outline_distance(
    s: float, ci: NDArray[np.float64], ai: float, bi: float, thi: float,
    cj: NDArray[np.float64], aj: float, bj: float, thj: float,
) -> float:  # fmt: skip
    """Distance from the point of parameter s on outline i to ellipse j."""
    ex, ey = ai * math.cos(s), bi * math.sin(s)
    c, sn = math.cos(thi), math.sin(thi)
    px = ci[0] + c * ex - sn * ey
    py = ci[1] + sn * ex + c * ey
    x, y = _to_frame(px, py, cj[0], cj[1], thj)
    return point_to_ellipse(x, y, aj, bj)


@numba.njit(cache=True)
def surface_gap(
    ci: NDArray[np.float64], ai: float, bi: float, thi: float,
    cj: NDArray[np.float64], aj: float, bj: float, thj: float,
) -> float:  # fmt: skip
    """Shortest distance between the outlines of bodies i and j (µm); minus the overlap depth
    of :func:`~microhands.physics.geometry.pair_geometry` when they overlap."""
    depth = pair_geometry(ci[0], ci[1], ai, bi, thi, cj[0], cj[1], aj, bj, thj)[0]
    if depth >= 0.0:
        return -depth
    if ai == bi and aj == bj:
        return math.hypot(cj[0] - ci[0], cj[1] - ci[1]) - ai - aj
    if ai == bi:  # circle i: distance from its centre to ellipse j
        x, y = _to_frame(ci[0], ci[1], cj[0], cj[1], thj)
        return point_to_ellipse(x, y, aj, bj) - ai
    if aj == bj:
        x, y = _to_frame(cj[0], cj[1], ci[0], ci[1], thi)
        return point_to_ellipse(x, y, ai, bi) - aj
    step = 2.0 * math.pi / SAMPLES
    best, best_s = math.inf, 0.0
    for k in range(SAMPLES):
        d = _outline_distance(k * step, ci, ai, bi, thi, cj, aj, bj, thj)
        if d < best:
            best, best_s = d, k * step
    lo, hi = best_s - step, best_s + step
    x1 = hi - _GOLDEN * (hi - lo)
    x2 = lo + _GOLDEN * (hi - lo)
    f1 = _outline_distance(x1, ci, ai, bi, thi, cj, aj, bj, thj)
    f2 = _outline_distance(x2, ci, ai, bi, thi, cj, aj, bj, thj)
    while hi - lo > ANGLE_TOLERANCE_RAD:
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - _GOLDEN * (hi - lo)
            f1 = _outline_distance(x1, ci, ai, bi, thi, cj, aj, bj, thj)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + _GOLDEN * (hi - lo)
            f2 = _outline_distance(x2, ci, ai, bi, thi, cj, aj, bj, thj)
    return min(best, f1, f2)


@numba.njit(cache=True)
def surface_gaps(
    first_position_um: NDArray[np.float64],
    first_angle_rad: NDArray[np.float64],
    first_semi_axes_um: NDArray[np.float64],
    second_position_um: NDArray[np.float64],
    second_angle_rad: NDArray[np.float64],
    second_semi_axes_um: NDArray[np.float64],
) -> NDArray[np.float64]:
    """:func:`surface_gap` of N pairs of bodies: positions (N, 2), angles (N,), semi-axes (N, 2)
    of the first and of the second body of each pair; shape (N,)."""
    n = first_position_um.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = surface_gap(
            first_position_um[k], first_semi_axes_um[k, 0], first_semi_axes_um[k, 1],
            first_angle_rad[k], second_position_um[k], second_semi_axes_um[k, 0],
            second_semi_axes_um[k, 1], second_angle_rad[k],
        )  # fmt: skip
    return out
