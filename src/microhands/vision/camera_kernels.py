"""Compiled kernels of the synthetic camera's noise-free image (:mod:`microhands.vision.camera`).

They evaluate the image model of :mod:`microhands.vision.camera` term by term; the reference
implementation there (``transmission_reference``, ``expose_reference``) is what they are tested
against. Only the arithmetic is reorganised:

* **Only where the image differs from the empty medium.** Each body is drawn on the pixels of
  the reference's patch (an object only where its mask exceeds e^-40), as the deviation
  ``T − 1``. The clip, the blur along x and the blur along y are evaluated row span by row span
  on the bodies' rows and columns dilated by the kernel's radius; outside them the blurred
  image is exactly the empty medium. The blur along x goes into a ring of the 2r + 1 rows the
  blur along y needs, not into a second frame.
* **Same functions, cheaper forms.** ``0.5 (1 ∓ tanh z) = 1 / (1 + e^{±2z})``; the harmonics
  ``cos kφ`` of the polar angle come from double-angle recurrences of ``(u, v) / r`` instead of
  ``arctan2`` and ``cos``; the texture ``cos(k·(u, v) + p)`` and the bead's Gaussian spot are
  split into a factor per column and one per row; ``exp`` is :func:`_exp` (a polynomial,
  within one unit in the last place of the C library's, and vectorisable). The
  noise-free image agrees with the reference to ~1e-14.

The transmission kernel and its helpers (bead, object, the two blurs) stay one module of ~680
lines: they are one pass over the image's row spans, inlined into each other by the compiler.
Given a float32 image (what :func:`render` exposes) the same kernel draws the bodies with
``camera_kernels32``'s single-precision bead and object (chosen at compile time by the image's
dtype: :func:`_draw_bead`, :func:`_draw_object`) and blurs in float32. numba's cache does not
see that dependency: after editing ``camera_kernels32``, delete the cached ``*.nbi``/``*.nbc``
files of this module.
The shot and read noise of the exposure are drawn in :mod:`microhands.vision.noise_kernels`. The
image kernels are compiled with the contraction of multiply-adds allowed and NumPy's error model
(no checks for division by zero). The entry points release the GIL (a renderer thread, as the
virtual rig's, leaves the interpreter to the others).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload
from numpy.typing import NDArray

from .camera_kernels32 import bead32, object32
from .kernel_common import (
    P_BEAD_CONTRAST,
    P_INTERIOR,
    P_MIN_TRANSMISSION,
    P_OBJECT_CONTRAST,
    P_RIM,
    P_RIM_WIDTH,
    P_RING_RADIUS,
    P_RING_WIDTH,
    P_ROUGHNESS,
    P_SOFT,
    P_SPOT_CONTRAST,
    P_SPOT_WIDTH,
    P_SX,
    P_SY,
    P_TEXTURE3,
    _cos_sin,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


# -- bit-level helpers -------------------------------------------------------------------------


@intrinsic
def _as_float64(typingctx: Any, bits: Any) -> tuple[Any, Any]:
    """The float64 whose IEEE-754 bit pattern is the int64 ``bits``."""
    sig = types.float64(types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@intrinsic
def _as_int64(typingctx: Any, value: Any) -> tuple[Any, Any]:
    """The int64 whose bit pattern is the IEEE-754 float64 ``value``."""
    sig = types.int64(types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


# -- exp and the logistic function -------------------------------------------------------------

_LOG2E = 1.4426950408889634  # 1 / ln 2
_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (Cody and Waite)
_LN2_LO = 1.90821492927058770002e-10
_EXP_FLOOR = -708.0  # below: 0 (e^-708 = 3e-308; the reference's subnormals are irrelevant here)
_ROUNDER = 6755399441055744.0  # 1.5 · 2^52: t + it rounds t to an integer kept in the low bits
_C2, _C3, _C4, _C5, _C6, _C7, _C8, _C9, _C10, _C11, _C12, _C13 = (
    1.0 / math.factorial(n) for n in range(2, 14)
)  # Taylor coefficients 1/n!


@numba.njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def _exp(x: float) -> float:
    """``e^x`` for ``x ≤ 0`` (within 1 ulp of the C library's), 0 below -708.

    ``x = k ln 2 + r`` with ``|r| ≤ ln2/2``: ``e^x = 2^k e^r``, e^r by its Taylor polynomial of
    degree 13 (truncation error 4e-18 relative). No table and no calls, so the loops that use it
    compile to vector instructions (a table lookup would need a gather, which the compiler does
    not emit for this CPU class). k is rounded by adding 1.5 · 2^52, which leaves it in the low
    bits of the sum: 2^k is built from those bits by integer arithmetic, with no conversion
    from float to integer (which AVX2 has only for single lanes).
    """
    y = max(x, _EXP_FLOOR)
    shifted = y * _LOG2E + _ROUNDER  # the nearest integer k to y / ln 2, in the low bits
    k = shifted - _ROUNDER
    r = (y - k * _LN2_HI) - k * _LN2_LO
    p = _C13
    p = p * r + _C12
    p = p * r + _C11
    p = p * r + _C10
    p = p * r + _C9
    p = p * r + _C8
    p = p * r + _C7
    p = p * r + _C6
    p = p * r + _C5
    p = p * r + _C4
    p = p * r + _C3
    p = p * r + _C2
    p = p * r + 1.0
    p = p * r + 1.0
    value = p * _as_float64((_as_int64(shifted) + 1023) << 52)  # 2^k: k + 1023 in [1, 1023]
    return value if x > _EXP_FLOOR else 0.0


@numba.njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def _logistic(z: float) -> float:
    """``1 / (1 + e^{-z}) = 0.5 (1 + tanh(z / 2))``, without overflow."""
    e = _exp(-abs(z))
    return (1.0 if z >= 0.0 else e) / (1.0 + e)


# -- patches and spans -------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def _bound(t: float) -> int:
    """``int(t)`` (truncation) of a finite float, saturated far outside any image."""
    return int(min(max(t, -1.0e15), 1.0e15))


@numba.njit(cache=True, inline="always")
def _patch(
    rects: IntArray, k: int, cx: float, cy: float, half: float, sx: float, sy: float, nx: int,
    ny: int,
) -> None:  # fmt: skip
    """Row and column range [j0, j1) × [i0, i1) of the camera module's ``_patch`` into rects[k]."""
    rects[k, 0] = max(_bound((cy - half) / sy), 0)
    rects[k, 1] = min(_bound((cy + half) / sy) + 2, ny)
    rects[k, 2] = max(_bound((cx - half) / sx), 0)
    rects[k, 3] = min(_bound((cx + half) / sx) + 2, nx)


@numba.njit(cache=True)
def _row_spans(
    row: int, rows: IntArray, lo: IntArray, hi: IntArray, dcol: int, gap: int, nx: int,
    starts: IntArray, ends: IntArray,
) -> int:  # fmt: skip
    """Sorted column spans on ``row`` covering [lo[k, row] − dcol, hi[k, row] + dcol) ∩ [0, nx)
    of every body k whose rows [rows[k, 0], rows[k, 1]) hold ``row``; spans less than ``gap``
    apart are joined. Returns their number."""
    count = 0
    for k in range(rows.shape[0]):
        if row < rows[k, 0] or row >= rows[k, 1] or lo[k, row] >= hi[k, row]:
            continue
        a, b = max(lo[k, row] - dcol, 0), min(hi[k, row] + dcol, nx)
        q = count
        while q > 0 and starts[q - 1] > a:  # insertion sort by start
            starts[q], ends[q] = starts[q - 1], ends[q - 1]
            q -= 1
        starts[q], ends[q] = a, b
        count += 1
    merged = 0
    for q in range(count):
        if merged > 0 and starts[q] <= ends[merged - 1] + gap:
            ends[merged - 1] = max(ends[merged - 1], ends[q])
        else:
            starts[merged], ends[merged] = starts[q], ends[q]
            merged += 1
    return merged


@numba.njit(cache=True)
def valid_bodies(
    beads: FloatArray, radii: FloatArray, centres: FloatArray, axes: FloatArray,
    angles: FloatArray,
) -> bool:  # fmt: skip
    """Whether every value is finite and every radius and semi-axis positive."""
    for values in (beads.ravel(), centres.ravel(), angles):
        for v in values:
            if not math.isfinite(v):
                return False
    for values in (radii, axes.ravel()):
        for v in values:
            if not (v > 0.0 and math.isfinite(v)):
                return False
    return True


# -- bodies ------------------------------------------------------------------------------------

_OUTSIDE_REACH = 20.0
"""Soft widths outside an object's outline beyond which its mask (< e^-40) is not drawn."""


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _bead(
    dev: FloatArray, j0: int, j1: int, i0: int, i1: int, cx: float, cy: float, radius: float,
    params: FloatArray,
) -> None:  # fmt: skip
    """Add one bead's ring, grey interior and bright spot to ``dev`` over its patch."""
    sx, sy = params[P_SX], params[P_SY]
    ring_r = params[P_RING_RADIUS] * radius
    inv_w = 1.0 / (params[P_RING_WIDTH] * radius)
    ring_c = params[P_BEAD_CONTRAST]
    interior_c = params[P_INTERIOR] * params[P_BEAD_CONTRAST]
    spot_c = params[P_SPOT_CONTRAST]
    spot_w = params[P_SPOT_WIDTH] * radius
    half_inv_spot2 = 0.5 / (spot_w * spot_w)
    n = i1 - i0
    dxs = np.empty(n)
    spot_x = np.empty(n)
    for k in range(n):
        dx = (i0 + k + 0.5) * sx - cx
        dxs[k] = dx
        spot_x[k] = spot_c * _exp(-half_inv_spot2 * (dx * dx))
    for j in range(j0, j1):
        dy = (j + 0.5) * sy - cy
        dy2 = dy * dy
        spot_y = _exp(-half_inv_spot2 * dy2)
        row = dev[j, i0:i1]
        for k in range(n):
            dx = dxs[k]
            r = math.sqrt(dx * dx + dy2)
            q = (r - ring_r) * inv_w  # (r − R) / w
            ring = ring_c * _exp(-0.5 * (q * q))
            edge = _logistic(-4.0 * q)  # 0.5 (1 − tanh((r − R) / (w / 2)))
            row[k] += (spot_x[k] * spot_y - ring) - interior_c * edge


@numba.njit(cache=True, error_model="numpy")
def _object_columns(
    lo: IntArray, hi: IntArray, j0: int, j1: int, i0: int, i1: int, cx: float, cy: float,
    a: float, b: float, angle: float, edge: FloatArray, params: FloatArray,
) -> None:  # fmt: skip
    """Columns [lo[j], hi[j]) of each row j of an object's patch where it is drawn.

    Where the outline radius ``ρ(φ)(1 + Σ e_k cos kφ)`` plus :data:`_OUTSIDE_REACH` soft
    widths is below the distance from the centre, the mask is below e^-40: such pixels are
    skipped. They lie outside the ellipse of semi-axes ``a(1 + Σ|e_k|) + δ``,
    ``b(1 + Σ|e_k|) + δ`` (δ the reach): growing both semi-axes by δ grows every radius
    ``ρ(φ)`` by at least δ (power-mean inequality), so the test below keeps every pixel that
    matters, and one more column on each side for rounding.
    """
    sx, sy = params[P_SX], params[P_SY]
    grow = 1.0 + abs(edge[0]) + abs(edge[1]) + abs(edge[2])
    reach = _OUTSIDE_REACH * params[P_SOFT]
    big_a, big_b = a * grow + reach, b * grow + reach
    c, s = math.cos(angle), math.sin(angle)
    ia, ib = 1.0 / (big_a * big_a), 1.0 / (big_b * big_b)
    quad = c * c * ia + s * s * ib  # (u/A)² + (v/B)² = quad dx² + 2 cross dx dy + far dy²
    cross = c * s * (ia - ib)
    far = s * s * ia + c * c * ib
    for j in range(j0, j1):
        dy = (j + 0.5) * sy - cy
        disc = (cross * dy) ** 2 - quad * (far * dy * dy - 1.0)
        if disc < 0.0:
            lo[j], hi[j] = i0, i0
            continue
        root = math.sqrt(disc)
        left, right = (-cross * dy - root) / quad, (-cross * dy + root) / quad
        first = math.floor((cx + left) / sx - 0.5) - 1
        last = math.ceil((cx + right) / sx - 0.5) + 2
        lo[j] = min(max(first, i0), i1)
        hi[j] = min(max(last, lo[j]), i1)


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _object(
    dev: FloatArray, j0: int, j1: int, lo: IntArray, hi: IntArray, cx: float, cy: float,
    a: float, b: float, angle: float, edge: FloatArray, waves: FloatArray, phases: FloatArray,
    params: FloatArray,
) -> None:  # fmt: skip
    """Subtract one object's body, rim and texture from ``dev`` on columns [lo[j], hi[j]) of
    its rows j0 … j1 − 1 (see :func:`_object_columns`)."""
    sx, sy = params[P_SX], params[P_SY]
    c, s = math.cos(angle), math.sin(angle)
    e4, e6, e8 = edge[0], edge[1], edge[2]
    inv_soft2 = 2.0 / params[P_SOFT]  # 0.5 (1 + tanh(d / soft)) = logistic(2 d / soft)
    inv_rim = 1.0 / params[P_RIM_WIDTH]
    rim_c = params[P_RIM]
    contrast = params[P_OBJECT_CONTRAST]
    texture = params[P_TEXTURE3]
    ab = a * b
    aa, bb = a * a, b * b
    centre_boundary = ab / math.sqrt(bb)  # φ = 0 where r = 0, as arctan2(0, 0)
    i0, i1 = dev.shape[1], 0  # the columns of all rows together
    for j in range(j0, j1):
        if lo[j] < hi[j]:
            i0, i1 = min(i0, lo[j]), max(i1, hi[j])
    if i0 >= i1:
        return
    # k·(u, v) + p = α dx + (β dy + p): cos = cos(α dx) cos(β dy + p) − sin(α dx) sin(β dy + p)
    n, rows = i1 - i0, j1 - j0
    dxs = np.empty(n)
    for k in range(n):
        dx = (i0 + k + 0.5) * sx - cx
        dxs[k] = dx
    cos_x, sin_x = np.empty((3, n)), np.empty((3, n))
    cos_y, sin_y = np.empty((3, rows)), np.empty((3, rows))
    for w in range(3):
        alpha = waves[w, 0] * c - waves[w, 1] * s
        beta = waves[w, 0] * s + waves[w, 1] * c
        _cos_sin(alpha * dxs[0], alpha * sx, cos_x[w], sin_x[w])
        _cos_sin(beta * ((j0 + 0.5) * sy - cy) + phases[w], beta * sy, cos_y[w], sin_y[w])
    for j in range(j0, j1):
        if lo[j] >= hi[j]:
            continue
        dy = (j + 0.5) * sy - cy
        cy0, sy0 = cos_y[0, j - j0], sin_y[0, j - j0]
        cy1, sy1 = cos_y[1, j - j0], sin_y[1, j - j0]
        cy2, sy2 = cos_y[2, j - j0], sin_y[2, j - j0]
        k0, k1 = lo[j] - i0, hi[j] - i0
        row = dev[j, lo[j] : hi[j]]
        xs = dxs[k0:k1]
        c0, c1, c2_ = cos_x[0, k0:k1], cos_x[1, k0:k1], cos_x[2, k0:k1]
        s0, s1, s2_ = sin_x[0, k0:k1], sin_x[1, k0:k1], sin_x[2, k0:k1]
        for k in range(k1 - k0):
            dx = xs[k]
            u = c * dx + s * dy  # body frame
            v = -s * dx + c * dy
            uu, vv = u * u, v * v
            r2 = uu + vv
            r = math.sqrt(r2)
            root = math.sqrt(bb * uu + aa * vv)
            g = 1.0 / (r2 * root)  # one division for 1/r² and 1/√(b²u² + a²v²)
            inv_r2 = g * root
            c2 = (uu - vv) * inv_r2 if r2 > 0.0 else 1.0  # cos 2φ, sin 2φ
            s2 = 2.0 * u * v * inv_r2 if r2 > 0.0 else 0.0
            c4, s4 = c2 * c2 - s2 * s2, 2.0 * c2 * s2
            c6 = c4 * c2 - s4 * s2
            c8 = c4 * c4 - s4 * s4
            # the ellipse's radius a b / √(b² cos² φ + a² sin² φ) = a b r / √(b² u² + a² v²)
            ellipse = ab * r * (r2 * g) if r2 > 0.0 else centre_boundary
            boundary = ellipse * (1.0 + ((e4 * c4 + e6 * c6) + e8 * c8))
            inside = boundary - r
            mask = _logistic(inside * inv_soft2)
            t0 = c0[k] * cy0 - s0[k] * sy0
            t1 = c1[k] * cy1 - s1[k] * sy1
            t2 = c2_[k] * cy2 - s2_[k] * sy2
            q = inside * inv_rim
            rim = rim_c * _exp(-0.5 * (q * q))
            row[k] -= contrast * mask * ((1.0 + ((t0 + t1) + t2) * texture) + rim)


def _draw_bead(
    dev: FloatArray, j0: int, j1: int, i0: int, i1: int, cx: float, cy: float, radius: float,
    params: FloatArray,
) -> None:  # fmt: skip
    """:func:`_bead` on a float64 ``dev``, ``camera_kernels32.bead32`` on a float32 one."""
    raise NotImplementedError("compiled code only")


@overload(_draw_bead, jit_options={"cache": True})
def _draw_bead_typed(
    dev: Any, j0: Any, j1: Any, i0: Any, i1: Any, cx: Any, cy: Any, radius: Any, params: Any
) -> Any:
    if isinstance(dev, types.Array) and dev.dtype == types.float32:
        draw = bead32
    else:
        draw = _bead

    def implementation(
        dev: Any, j0: Any, j1: Any, i0: Any, i1: Any, cx: Any, cy: Any, radius: Any, params: Any
    ) -> Any:  # the typing function's signature, annotations included (numba compares them)
        draw(dev, j0, j1, i0, i1, cx, cy, radius, params)

    return implementation


def _draw_object(
    dev: FloatArray, j0: int, j1: int, lo: IntArray, hi: IntArray, cx: float, cy: float,
    a: float, b: float, angle: float, edge: FloatArray, waves: FloatArray, phases: FloatArray,
    params: FloatArray,
) -> None:  # fmt: skip
    """:func:`_object` on a float64 ``dev``, ``camera_kernels32.object32`` on a float32 one."""
    raise NotImplementedError("compiled code only")


@overload(_draw_object, jit_options={"cache": True})
def _draw_object_typed(
    dev: Any, j0: Any, j1: Any, lo: Any, hi: Any, cx: Any, cy: Any, a: Any, b: Any, angle: Any,
    edge: Any, waves: Any, phases: Any, params: Any,
) -> Any:  # fmt: skip
    if isinstance(dev, types.Array) and dev.dtype == types.float32:
        draw = object32
    else:
        draw = _object

    def implementation(
        dev: Any, j0: Any, j1: Any, lo: Any, hi: Any, cx: Any, cy: Any, a: Any, b: Any,
        angle: Any, edge: Any, waves: Any, phases: Any, params: Any,
    ) -> Any:  # fmt: skip
        draw(dev, j0, j1, lo, hi, cx, cy, a, b, angle, edge, waves, phases, params)

    return implementation


# -- the blurred transmission ------------------------------------------------------------------

_GAP_X = 64
"""Spans of the blur along x less than this many pixels apart are blurred as one."""
_GAP_Y = 16
"""Spans of the result less than this many pixels apart are computed as one."""


@numba.njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def _taps8(
    w: FloatArray, t: int, s0: FloatArray, s1: FloatArray, s2: FloatArray, s3: FloatArray,
    s4: FloatArray, s5: FloatArray, s6: FloatArray, s7: FloatArray, s8: FloatArray,
    s9: FloatArray, s10: FloatArray, s11: FloatArray, s12: FloatArray, s13: FloatArray,
    s14: FloatArray, s15: FloatArray, s16: FloatArray,
) -> float:  # fmt: skip
    """``Σ_k w[k] s_k[t]`` for a symmetric 17-tap ``w``, taps paired, all in registers."""
    inner = (w[4] * (s4[t] + s12[t]) + w[5] * (s5[t] + s11[t])) + (
        w[6] * (s6[t] + s10[t]) + w[7] * (s7[t] + s9[t])
    )
    outer = (w[0] * (s0[t] + s16[t]) + w[1] * (s1[t] + s15[t])) + (
        w[2] * (s2[t] + s14[t]) + w[3] * (s3[t] + s13[t])
    )
    return w[8] * s8[t] + (inner + outer)


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _blur_line8(out: FloatArray, line: FloatArray, w: FloatArray) -> None:
    """:func:`_blur_line` for the 17-tap kernel (radius 8 px, the paper's optics)."""
    n = out.shape[0]
    s0, s1, s2, s3 = line[0:n], line[1 : 1 + n], line[2 : 2 + n], line[3 : 3 + n]
    s4, s5, s6, s7 = line[4 : 4 + n], line[5 : 5 + n], line[6 : 6 + n], line[7 : 7 + n]
    s8, s9, s10, s11 = line[8 : 8 + n], line[9 : 9 + n], line[10 : 10 + n], line[11 : 11 + n]
    s12, s13, s14 = line[12 : 12 + n], line[13 : 13 + n], line[14 : 14 + n]
    s15, s16 = line[15 : 15 + n], line[16 : 16 + n]
    for t in range(n):
        out[t] = _taps8(w, t, s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11, s12, s13, s14,
                        s15, s16)  # fmt: skip


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _blur_column8(
    out: FloatArray, ring: FloatArray, slots: IntArray, a: int, w: FloatArray
) -> None:
    """:func:`_blur_column` for the 17-tap kernel (radius 8 px, the paper's optics)."""
    b = a + out.shape[0]
    s0, s1, s2 = ring[slots[0], a:b], ring[slots[1], a:b], ring[slots[2], a:b]
    s3, s4, s5 = ring[slots[3], a:b], ring[slots[4], a:b], ring[slots[5], a:b]
    s6, s7, s8 = ring[slots[6], a:b], ring[slots[7], a:b], ring[slots[8], a:b]
    s9, s10, s11 = ring[slots[9], a:b], ring[slots[10], a:b], ring[slots[11], a:b]
    s12, s13, s14 = ring[slots[12], a:b], ring[slots[13], a:b], ring[slots[14], a:b]
    s15, s16 = ring[slots[15], a:b], ring[slots[16], a:b]
    for t in range(b - a):
        out[t] = _taps8(w, t, s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11, s12, s13, s14,
                        s15, s16)  # fmt: skip


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _blur_line(out: FloatArray, line: FloatArray, w: FloatArray) -> None:
    """``out[t] = Σ_k w[k] line[t + k]`` for a symmetric ``w`` (taps paired, four at a time)."""
    width, r = out.shape[0], w.shape[0] // 2
    mid = line[r : r + width]
    centre = w[r]
    for t in range(width):
        out[t] = centre * mid[t]
    k = 0
    while k + 4 <= r:
        w0, w1, w2, w3 = w[k], w[k + 1], w[k + 2], w[k + 3]
        a0, b0 = line[k : k + width], line[2 * r - k : 2 * r - k + width]
        a1, b1 = line[k + 1 : k + 1 + width], line[2 * r - k - 1 : 2 * r - k - 1 + width]
        a2, b2 = line[k + 2 : k + 2 + width], line[2 * r - k - 2 : 2 * r - k - 2 + width]
        a3, b3 = line[k + 3 : k + 3 + width], line[2 * r - k - 3 : 2 * r - k - 3 + width]
        for t in range(width):
            out[t] += (w0 * (a0[t] + b0[t]) + w1 * (a1[t] + b1[t])) + (
                w2 * (a2[t] + b2[t]) + w3 * (a3[t] + b3[t])
            )
        k += 4
    while k < r:
        weight = w[k]
        a0, b0 = line[k : k + width], line[2 * r - k : 2 * r - k + width]
        for t in range(width):
            out[t] += weight * (a0[t] + b0[t])
        k += 1


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def _blur_column(out: FloatArray, ring: FloatArray, slots: IntArray, a: int, w: FloatArray) -> None:
    """``out[t] = Σ_k w[k] ring[slots[k], a + t]`` for a symmetric ``w`` (taps paired)."""
    width, r = out.shape[0], w.shape[0] // 2
    b = a + width
    mid = ring[slots[r], a:b]
    centre = w[r]
    for t in range(width):
        out[t] = centre * mid[t]
    k = 0
    while k + 4 <= r:
        w0, w1, w2, w3 = w[k], w[k + 1], w[k + 2], w[k + 3]
        a0, b0 = ring[slots[k], a:b], ring[slots[2 * r - k], a:b]
        a1, b1 = ring[slots[k + 1], a:b], ring[slots[2 * r - k - 1], a:b]
        a2, b2 = ring[slots[k + 2], a:b], ring[slots[2 * r - k - 2], a:b]
        a3, b3 = ring[slots[k + 3], a:b], ring[slots[2 * r - k - 3], a:b]
        for t in range(width):
            out[t] += (w0 * (a0[t] + b0[t]) + w1 * (a1[t] + b1[t])) + (
                w2 * (a2[t] + b2[t]) + w3 * (a3[t] + b3[t])
            )
        k += 4
    while k < r:
        weight = w[k]
        a0, b0 = ring[slots[k], a:b], ring[slots[2 * r - k], a:b]
        for t in range(width):
            out[t] += weight * (a0[t] + b0[t])
        k += 1


@numba.njit(cache=True, nogil=True, fastmath={"contract"}, error_model="numpy")
def transmission_kernel(
    dev: FloatArray, beads: FloatArray, radii: FloatArray,
    centres: FloatArray, axes: FloatArray, angles: FloatArray, edges: FloatArray,
    waves: FloatArray, phases: FloatArray, params: FloatArray, wx: FloatArray, wy: FloatArray,
) -> tuple[IntArray, IntArray, IntArray]:  # fmt: skip
    """Blurred deviation ``T − 1`` of the bodies, written into ``dev`` on its support.

    Parameters
    ----------
    dev
        (ny, nx) scratch image, zero on entry; on return it holds ``T − 1`` on the spans
        returned (zero elsewhere).
    beads, radii
        (F, 2) bead centres and (F,) radii, µm, FOV frame.
    centres, axes, angles
        (O, 2) object centres, (O, 2) semi-axes, (O,) orientations.
    edges, waves, phases
        (O, 3) edge harmonics, (O, 3, 2) texture wave vectors and (O, 3) phases of each object.
    params
        Model parameters (indices ``P_*``).
    wx, wy
        Symmetric blur kernels along x (columns) and y (rows), odd lengths.

    Returns
    -------
    tuple
        ``(starts, ends, counts)``: per row (ny, K), (ny, K), (ny,) the column spans of the
        support of ``T − 1``.
    """
    ny, nx = dev.shape
    sx, sy = params[P_SX], params[P_SY]
    n_obj, n_bead = centres.shape[0], beads.shape[0]
    n = n_obj + n_bead
    rects = np.empty((n, 4), dtype=np.int64)
    roughness, rim_reach = params[P_ROUGHNESS], 3.0 * params[P_RIM_WIDTH]
    for o in range(n_obj):
        half = max(axes[o, 0], axes[o, 1]) * roughness + rim_reach
        _patch(rects, o, centres[o, 0], centres[o, 1], half, sx, sy, nx, ny)
    for f in range(n_bead):
        _patch(rects, n_obj + f, beads[f, 0], beads[f, 1], 1.3 * radii[f], sx, sy, nx, ny)
    rx, ry = wx.shape[0] // 2, wy.shape[0] // 2
    # columns [lo, hi) of each body on its rows, and [q_lo, q_hi) of its blur along y there
    lo, hi = np.empty((n, ny), dtype=np.int64), np.empty((n, ny), dtype=np.int64)
    q_lo, q_hi = np.empty((n, ny), dtype=np.int64), np.empty((n, ny), dtype=np.int64)
    rows = np.zeros((n, 2), dtype=np.int64)  # rows of each body: [j0, j1)
    q_rows = np.zeros((n, 2), dtype=np.int64)  # and of its blur along y: [j0 − ry, j1 + ry)
    for k in range(n):
        j0, j1, i0, i1 = rects[k, 0], rects[k, 1], rects[k, 2], rects[k, 3]
        if j0 >= j1 or i0 >= i1:
            continue
        rows[k, 0], rows[k, 1] = j0, j1
        q0, q1 = max(j0 - ry, 0), min(j1 + ry, ny)
        q_rows[k, 0], q_rows[k, 1] = q0, q1
        body_lo, body_hi = lo[k], hi[k]
        if k < n_obj:
            _object_columns(body_lo, body_hi, j0, j1, i0, i1, centres[k, 0], centres[k, 1],
                            axes[k, 0], axes[k, 1], angles[k], edges[k], params)  # fmt: skip
            for y in range(q0, q1):
                a, b = nx, 0  # the object's columns on the rows y ± ry
                for j in range(max(y - ry, j0), min(y + ry + 1, j1)):
                    if body_lo[j] < body_hi[j]:
                        a, b = min(a, body_lo[j]), max(b, body_hi[j])
                q_lo[k, y], q_hi[k, y] = a, b
            # draw: objects first, then beads (the reference's order)
            _draw_object(dev, j0, j1, body_lo, body_hi, centres[k, 0], centres[k, 1], axes[k, 0],
                    axes[k, 1], angles[k], edges[k], waves[k], phases[k], params)  # fmt: skip
        else:
            body_lo[j0:j1], body_hi[j0:j1] = i0, i1  # a bead's patch: a rectangle
            q_lo[k, q0:q1], q_hi[k, q0:q1] = i0, i1
            f = k - n_obj
            _draw_bead(dev, j0, j1, i0, i1, beads[f, 0], beads[f, 1], radii[f], params)
    floor = params[P_MIN_TRANSMISSION] - 1.0  # the clip, applied as each row is read
    cap = max(n, 1)
    h_starts = np.empty((ny, cap), dtype=np.int64)  # per row: spans blurred along x
    h_ends = np.empty((ny, cap), dtype=np.int64)
    h_counts = np.zeros(ny, dtype=np.int64)
    starts = np.empty((ny, cap), dtype=np.int64)  # per row: spans of the result
    ends = np.empty((ny, cap), dtype=np.int64)
    counts = np.zeros(ny, dtype=np.int64)
    top, bottom = ny, 0  # the rows with spans
    for k in range(n):
        if q_rows[k, 0] < q_rows[k, 1]:
            top, bottom = min(top, q_rows[k, 0]), max(bottom, q_rows[k, 1])
    for j in range(top, bottom):
        h_counts[j] = _row_spans(j, rows, lo, hi, rx, _GAP_X, nx, h_starts[j], h_ends[j])
        counts[j] = _row_spans(j, q_rows, q_lo, q_hi, rx, _GAP_Y, nx, starts[j], ends[j])
    # Blur along x into a ring of the 2 ry + 1 rows the blur along y needs, then along y back
    # into dev; a row of dev is overwritten only once its blur along x is done. Edges "nearest".
    size = 2 * ry + 1
    ring = np.zeros((size, nx), dtype=dev.dtype)
    slots = np.empty(size, dtype=np.int64)
    line = np.empty(nx + 2 * rx, dtype=dev.dtype)
    done = 0  # rows blurred along x so far
    for y in range(ny):
        if counts[y] == 0:
            continue
        while done <= min(y + ry, ny - 1):
            j = done
            row = ring[j % size]
            if j >= size:  # clear what row j − size left in this slot
                for q in range(h_counts[j - size]):
                    row[h_starts[j - size, q] : h_ends[j - size, q]] = 0.0
            for q in range(h_counts[j]):
                a, b = h_starts[j, q], h_ends[j, q]
                first, last = max(a - rx, 0), min(b + rx, nx)  # line[t]: dev[j, a − rx + t]
                inner, src = line[first - (a - rx) : last - (a - rx)], dev[j, first:last]
                for t in range(last - first):
                    inner[t] = max(src[t], floor)
                line[: first - (a - rx)] = max(dev[j, 0], floor)  # "nearest" beyond the edges
                line[last - (a - rx) : b - a + 2 * rx] = max(dev[j, nx - 1], floor)
                if rx == 8:
                    _blur_line8(row[a:b], line, wx)
                else:
                    _blur_line(row[a:b], line, wx)
            done += 1
        for k in range(size):
            slots[k] = min(max(y - ry + k, 0), ny - 1) % size
        for q in range(counts[y]):
            a, b = starts[y, q], ends[y, q]
            if ry == 8:
                _blur_column8(dev[y, a:b], ring, slots, a, wy)
            else:
                _blur_column(dev[y, a:b], ring, slots, a, wy)
    return starts, ends, counts


@numba.njit(cache=True, nogil=True)
def dense_transmission(
    dev: FloatArray, starts: IntArray, ends: IntArray, counts: IntArray
) -> FloatArray:
    """The full image ``T`` (1 off the spans, ``1 + dev`` on them); sets ``dev`` back to zero."""
    ny, nx = dev.shape
    image = np.ones((ny, nx))
    for j in range(ny):
        for q in range(counts[j]):
            a, b = starts[j, q], ends[j, q]
            span, deviation = image[j, a:b], dev[j, a:b]
            for i in range(b - a):
                span[i] = 1.0 + deviation[i]
                deviation[i] = 0.0
    return image
