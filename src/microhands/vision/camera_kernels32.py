"""The bodies of the synthetic camera's image in single precision, for :func:`render`.

:func:`bead32` and :func:`object32` are :mod:`microhands.vision.camera_kernels`' ``_bead`` and
``_object`` with the per-pixel arithmetic in float32: eight pixels per AVX2 instruction instead
of four, and ``exp`` a degree-7 polynomial (:func:`exp32`) instead of degree 13. The geometry
per row and per column (pixel offsets from the centre, the texture's cosines) is computed in
float64 and rounded once.

Why float32 is enough for a frame. The exposure turns ``T`` into mean electrons ``N₀ T`` and
already does that in float32 (``noise_kernels._adu32``). An error δ in ``T`` moves the mean by
``N₀ δ`` electrons; :data:`microhands.vision.camera.RENDER_T_TOLERANCE` bounds δ so that this is
at most a hundredth of a grey level at 12 bits for an empty medium up to the full well: a
change of the frame's law far below what its 307 200 pixels could reveal, and far below its
shot noise (``√N₀`` ≈ 110 electrons at the paper's illumination). The tests hold the float32
image to that bound against the float64 reference on every test scene (measured: under 1e-6,
the bound 2.4e-6).

``transmission`` (the noise-free image as a result of its own) stays float64, within ~1e-14 of
the reference.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic
from numpy.typing import NDArray

from .kernel_common import (
    P_BEAD_CONTRAST,
    P_INTERIOR,
    P_OBJECT_CONTRAST,
    P_RIM,
    P_RIM_WIDTH,
    P_RING_RADIUS,
    P_RING_WIDTH,
    P_SOFT,
    P_SPOT_CONTRAST,
    P_SPOT_WIDTH,
    P_SX,
    P_SY,
    P_TEXTURE3,
    _cos_sin,
)

Float32Array = NDArray[np.float32]
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_F = np.float32


@intrinsic
def _as_float32(typingctx: Any, bits: Any) -> tuple[Any, Any]:
    """The float32 whose IEEE-754 bit pattern is the int32 ``bits``."""
    sig = types.float32(types.int32)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.FloatType())

    return sig, codegen


@intrinsic
def _as_int32(typingctx: Any, value: Any) -> tuple[Any, Any]:
    """The int32 whose bit pattern is the IEEE-754 float32 ``value``."""
    sig = types.int32(types.float32)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(32))

    return sig, codegen


_LOG2E = _F(1.4426950408889634)
_LN2_HI = _F(0.693145751953125)  # ln 2 in two parts (Cody and Waite): k · hi exact for |k| < 2^9
_LN2_LO = _F(1.428606765330187045e-06)
_EXP_FLOOR = _F(-87.0)  # below: 0 (e^-87 = 1.6e-38, the smallest normal float32 is 1.2e-38)
_ROUNDER = _F(12582912.0)  # 1.5 · 2^23: t + it rounds t to an integer kept in the low bits
_C2, _C3, _C4, _C5, _C6, _C7 = (_F(1.0 / math.factorial(n)) for n in range(2, 8))
_ONE, _ZERO = _F(1.0), _F(0.0)
_BIAS, _MANTISSA = np.int32(127), np.int32(23)


@numba.njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def exp32(x: np.float32) -> np.float32:
    """``e^x`` in float32 for ``x ≤ 0``, 0 below -87.

    ``x = k ln 2 + r``, ``|r| ≤ ln2/2``: ``e^r`` by its Taylor polynomial of degree 7
    (truncation error 6e-9 relative, a tenth of float32's unit roundoff), ``2^k`` from the low
    bits of ``x / ln 2 + 1.5 · 2^23`` as in ``camera_kernels._exp``.
    """
    y = max(x, _EXP_FLOOR)
    shifted = y * _LOG2E + _ROUNDER
    k = shifted - _ROUNDER
    r = (y - k * _LN2_HI) - k * _LN2_LO
    p = _C7
    p = p * r + _C6
    p = p * r + _C5
    p = p * r + _C4
    p = p * r + _C3
    p = p * r + _C2
    p = p * r + _ONE
    p = p * r + _ONE
    value = p * _as_float32((_as_int32(shifted) + _BIAS) << _MANTISSA)  # k + 127 in [1, 127]
    return value if x > _EXP_FLOOR else _ZERO


@numba.njit(cache=True, inline="always", fastmath={"contract"}, error_model="numpy")
def _logistic32(z: np.float32) -> np.float32:
    """``1 / (1 + e^{-z})`` in float32, without overflow."""
    e = exp32(-abs(z))
    return (_ONE if z >= _ZERO else e) / (_ONE + e)


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def bead32(
    dev: Float32Array, j0: int, j1: int, i0: int, i1: int, cx: float, cy: float, radius: float,
    params: FloatArray,
) -> None:  # fmt: skip
    """``camera_kernels._bead`` in float32: one bead's ring, interior and spot added to ``dev``."""
    sx, sy = params[P_SX], params[P_SY]
    ring_r = _F(params[P_RING_RADIUS] * radius)
    inv_w = _F(1.0 / (params[P_RING_WIDTH] * radius))
    ring_c = _F(params[P_BEAD_CONTRAST])
    interior_c = _F(params[P_INTERIOR] * params[P_BEAD_CONTRAST])
    spot_c = params[P_SPOT_CONTRAST]
    spot_w = params[P_SPOT_WIDTH] * radius
    half_inv_spot2 = 0.5 / (spot_w * spot_w)
    minus_half, minus_four = _F(-0.5), _F(-4.0)
    n = i1 - i0
    dxs = np.empty(n, dtype=np.float32)
    spot_x = np.empty(n, dtype=np.float32)
    for k in range(n):
        dx = (i0 + k + 0.5) * sx - cx
        dxs[k] = dx
        spot_x[k] = spot_c * math.exp(-half_inv_spot2 * (dx * dx))
    for j in range(j0, j1):
        dy = (j + 0.5) * sy - cy
        dy2 = _F(dy * dy)
        spot_y = _F(math.exp(-half_inv_spot2 * (dy * dy)))
        row = dev[j, i0:i1]
        for k in range(n):
            dx = dxs[k]
            r = math.sqrt(dx * dx + dy2)
            q = (r - ring_r) * inv_w  # (r − R) / w
            ring = ring_c * exp32(minus_half * (q * q))
            edge = _logistic32(minus_four * q)  # 0.5 (1 − tanh((r − R) / (w / 2)))
            row[k] += (spot_x[k] * spot_y - ring) - interior_c * edge


@numba.njit(cache=True, fastmath={"contract"}, error_model="numpy")
def object32(
    dev: Float32Array, j0: int, j1: int, lo: IntArray, hi: IntArray, cx: float, cy: float,
    a: float, b: float, angle: float, edge: FloatArray, waves: FloatArray, phases: FloatArray,
    params: FloatArray,
) -> None:  # fmt: skip
    """``camera_kernels._object`` in float32: one object's body, rim and texture subtracted
    from ``dev`` on columns [lo[j], hi[j]) of its rows j0 … j1 − 1."""
    sx, sy = params[P_SX], params[P_SY]
    c64, s64 = math.cos(angle), math.sin(angle)
    c, s = _F(c64), _F(s64)
    e4, e6, e8 = _F(edge[0]), _F(edge[1]), _F(edge[2])
    inv_soft2 = _F(2.0 / params[P_SOFT])
    inv_rim = _F(1.0 / params[P_RIM_WIDTH])
    rim_c = _F(params[P_RIM])
    contrast = _F(params[P_OBJECT_CONTRAST])
    texture = _F(params[P_TEXTURE3])
    ab, aa, bb = _F(a * b), _F(a * a), _F(b * b)
    centre_boundary = _F(a * b / math.sqrt(b * b))  # φ = 0 where r = 0, as arctan2(0, 0)
    two, minus_half = _F(2.0), _F(-0.5)
    i0, i1 = dev.shape[1], 0
    for j in range(j0, j1):
        if lo[j] < hi[j]:
            i0, i1 = min(i0, lo[j]), max(i1, hi[j])
    if i0 >= i1:
        return
    n, rows = i1 - i0, j1 - j0
    first_dx = (i0 + 0.5) * sx - cx
    dxs = np.empty(n, dtype=np.float32)
    for k in range(n):
        dxs[k] = (i0 + k + 0.5) * sx - cx
    # the texture's factors per column and per row: computed in float64, each rounded once
    cos_x, sin_x = np.empty((3, n), dtype=np.float32), np.empty((3, n), dtype=np.float32)
    cos_y, sin_y = np.empty((3, rows), dtype=np.float32), np.empty((3, rows), dtype=np.float32)
    for w in range(3):
        alpha = waves[w, 0] * c64 - waves[w, 1] * s64
        beta = waves[w, 0] * s64 + waves[w, 1] * c64
        _cos_sin(alpha * first_dx, alpha * sx, cos_x[w], sin_x[w])
        _cos_sin(beta * ((j0 + 0.5) * sy - cy) + phases[w], beta * sy, cos_y[w], sin_y[w])
    for j in range(j0, j1):
        if lo[j] >= hi[j]:
            continue
        dy = _F((j + 0.5) * sy - cy)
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
            g = _ONE / (r2 * root)
            inv_r2 = g * root
            c2 = (uu - vv) * inv_r2 if r2 > _ZERO else _ONE
            s2 = two * u * v * inv_r2 if r2 > _ZERO else _ZERO
            c4, s4 = c2 * c2 - s2 * s2, two * c2 * s2
            c6 = c4 * c2 - s4 * s2
            c8 = c4 * c4 - s4 * s4
            ellipse = ab * r * (r2 * g) if r2 > _ZERO else centre_boundary
            boundary = ellipse * (_ONE + ((e4 * c4 + e6 * c6) + e8 * c8))
            inside = boundary - r
            mask = _logistic32(inside * inv_soft2)
            t0 = c0[k] * cy0 - s0[k] * sy0
            t1 = c1[k] * cy1 - s1[k] * sy1
            t2 = c2_[k] * cy2 - s2_[k] * sy2
            q = inside * inv_rim
            rim = rim_c * exp32(minus_half * (q * q))
            row[k] -= contrast * mask * ((_ONE + ((t0 + t1) + t2) * texture) + rim)
