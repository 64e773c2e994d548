"""Compiled kernels of the synthetic camera's exposure: shot and read noise with the law of the
reference (``expose_reference`` in :mod:`microhands.vision.camera`), and the recorded frame.

For PCG64 (NumPy's default bit generator) the outputs of the caller's generator are produced here,
four interleaved steps at a time, and turned into normals by NumPy's float32 ziggurat (its tables,
its arithmetic), pixel i starting from the i-th 32-bit draw of its row (:func:`_row_normals`); the
generator is then advanced past the words used. Same law as
``Generator.standard_normal(dtype=np.float32)``, not the same order. Other bit generators: NumPy
draws the normals and passes them in. The exposure's arithmetic is float32 (:func:`_adu32`).

Where numba compiles for a CPU with AVX2 (:data:`AVX2_GATHERS`, decided at import from the CPU
numba targets), the ziggurat's first tries read its tables eight at a time with the CPU's gather
instructions (:func:`_first_tries8`), which the compiler does not emit for that loop: a third
less time for the first tries, the same bits as one by one. numba's cache is kept per CPU, so a
cache made on one machine is not loaded on another.

The random-number kernels are compiled without the contraction of multiply-adds and with
numba's default error model; the entry points release the GIL.
"""

from __future__ import annotations

import math
import platform
from typing import Any

import numba
import numpy as np
from llvmlite import binding, ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

try:  # NumPy's float32 ziggurat tables, as numba ships them for its own Generator support
    from numba.np.random import _constants as _zig

    _WI = np.ascontiguousarray(_zig.wi_float, dtype=np.float32)
    _KI = np.ascontiguousarray(_zig.ki_float, dtype=np.uint32)
    _FI = np.ascontiguousarray(_zig.fi_float, dtype=np.float32)
    _R_F = np.float32(_zig.ziggurat_nor_r_f)
    _INV_R_F = np.float32(_zig.ziggurat_nor_inv_r_f)
    ZIGGURAT_TABLES = _WI.shape == (256,) and _KI.shape == (256,) and _FI.shape == (256,)
except (ImportError, AttributeError):  # pragma: no cover - another numba layout
    _WI = np.zeros(256, dtype=np.float32)
    _KI = np.zeros(256, dtype=np.uint32)
    _FI = np.zeros(256, dtype=np.float32)
    _R_F = _INV_R_F = np.float32(0.0)
    ZIGGURAT_TABLES = False
"""Whether the normals can be drawn here (else NumPy draws them)."""

# Indices of the exposure parameters in the ``noise`` array.
N_READ2, N_FULL_WELL, N_GAIN, N_BLACK, N_MAX_ADU, N_POISSON_BELOW = 0, 1, 2, 3, 4, 5
N_NOISE = 6

_U = np.uint64
_M32 = _U(0xFFFFFFFF)
_TO_FLOAT = np.float32(1.0 / 16777216.0)


# -- bit-level helpers -------------------------------------------------------------------------


@intrinsic
def _umulhi(typingctx: Any, a: Any, b: Any) -> tuple[Any, Any]:
    """High 64 bits of the 128-bit product of two uint64."""
    sig = types.uint64(types.uint64, types.uint64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        wide = ir.IntType(128)
        product = builder.mul(builder.zext(args[0], wide), builder.zext(args[1], wide))
        return builder.trunc(builder.lshr(product, ir.Constant(wide, 64)), ir.IntType(64))

    return sig, codegen


@intrinsic
def _trailing_zeros(typingctx: Any, value: Any) -> tuple[Any, Any]:
    """Number of trailing zero bits of a nonzero uint64."""
    sig = types.uint64(types.uint64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))

    return sig, codegen


@intrinsic
def _negate_if(typingctx: Any, value: Any, bit: Any) -> tuple[Any, Any]:
    """The float32 ``value`` with its sign bit flipped if ``bit`` (0 or 1) is 1.

    Bit for bit ``value * (1 - 2 bit)``, zero included, without a multiplication.
    """
    sig = types.float32(types.float32, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i32 = ir.IntType(32)
        bits = builder.bitcast(args[0], i32)
        mask = builder.shl(builder.trunc(args[1], i32), ir.Constant(i32, 31))
        return builder.bitcast(builder.xor(bits, mask), ir.FloatType())

    return sig, codegen


def _compiles_for_avx2() -> bool:
    """Whether numba compiles for a CPU with AVX2 (the host's, unless ``NUMBA_CPU_NAME`` /
    ``NUMBA_CPU_FEATURES`` name another)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    if numba.config.CPU_NAME or numba.config.CPU_FEATURES:
        return "+avx2" in (numba.config.CPU_FEATURES or "").split(",")
    return bool(binding.get_host_cpu_features().get("avx2", False))


AVX2_GATHERS = _compiles_for_avx2()
"""Whether the ziggurat's first tries look their tables up with AVX2 gathers (eight at once),
else one by one; the two give the same bits."""


@intrinsic
def _first_tries8(
    typingctx: Any, draws: Any, values: Any, accepted: Any, wi: Any, ki: Any, at: Any
) -> tuple[Any, Any]:
    """:func:`_first_tries` on the eight draws from ``at``, the tables read by two AVX2 gathers
    (``vgatherdps``, ``vpgatherdd``), which the compiler does not emit for this loop itself."""
    expected = (draws, types.uint32), (values, types.float32), (accepted, types.uint8), (
        wi, types.float32), (ki, types.uint32)  # fmt: skip
    for array, dtype in expected:
        if not (isinstance(array, types.Array) and array.ndim == 1 and array.layout == "C"
                and array.dtype == dtype):  # fmt: skip
            return None  # a typing error: the gathers read contiguous 32-bit entries
    if not isinstance(at, types.Integer):
        return None
    sig = types.void(draws, values, accepted, wi, ki, at)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i8, i32 = ir.IntType(8), ir.IntType(32)
        v8i32, v8f32, v8i8 = (
            ir.VectorType(i32, 8),
            ir.VectorType(ir.FloatType(), 8),
            ir.VectorType(i8, 8),
        )
        i8p = i8.as_pointer()
        draws_a, values_a, accepted_a, wi_a, ki_a = (
            context.make_array(t)(context, builder, v)
            for t, v in zip(signature.args[:5], args[:5], strict=True)
        )

        def at_(array: Any, vector: Any) -> Any:
            return builder.bitcast(builder.gep(array.data, [args[5]]), vector.as_pointer())

        def splat(value: int) -> Any:
            return ir.Constant(v8i32, [value] * 8)

        gather_ps = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(v8f32, [v8f32, i8p, v8i32, v8f32, i8]),
            "llvm.x86.avx2.gather.d.ps.256",
        )  # fmt: skip
        gather_dd = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(v8i32, [v8i32, i8p, v8i32, v8i32, i8]),
            "llvm.x86.avx2.gather.d.d.256",
        )  # fmt: skip
        r = builder.load(at_(draws_a, v8i32), align=4)
        idx = builder.and_(r, splat(0xFF))
        rabs = builder.and_(builder.lshr(r, splat(9)), splat(0x7FFFFF))
        sign = builder.shl(builder.and_(builder.lshr(r, splat(8)), splat(1)), splat(31))
        every, scale = splat(-1), ir.Constant(i8, 4)  # all lanes; 4-byte entries
        w = builder.call(gather_ps, [ir.Constant(v8f32, [0.0] * 8), builder.bitcast(wi_a.data, i8p),
                                     idx, builder.bitcast(every, v8f32), scale])  # fmt: skip
        k = builder.call(gather_dd, [splat(0), builder.bitcast(ki_a.data, i8p), idx, every, scale])
        x = builder.fmul(builder.sitofp(rabs, v8f32), w)  # rabs < 2^23: exact, as float32(rabs)
        x = builder.bitcast(builder.xor(builder.bitcast(x, v8i32), sign), v8f32)
        builder.store(x, at_(values_a, v8f32), align=4)
        builder.store(builder.zext(builder.icmp_unsigned("<", rabs, k), v8i8),
                      at_(accepted_a, v8i8), align=1)  # fmt: skip
        return context.get_dummy_value()

    return sig, codegen


# -- shot and read noise -----------------------------------------------------------------------

G_CHAINS, G_JUMP, G_SIZE = 0, 8, 12
"""Layout of the ``generator`` array: four PCG64 states (high, low words) that are 1, 2, 3, 4
steps ahead of the generator, and the 4-step jump (multiplier, increment; high, low words)."""

_HALVES = 4096  # 32-bit draws kept at hand (at least: a row, the margin and a group of words)
_MARGIN = 64  # the ziggurat's rare slow paths virtually never need more (else: refill, retry)
_ALL_ACCEPTED = np.uint64(0x0101010101010101)  # eight first tries accepted (bytes of 1)

C_NEXT, C_LEVEL, C_WORDS = 0, 1, 2
"""Entries of the ``cursor`` of the draws: next draw, draws held, 64-bit words generated."""


@numba.njit(cache=True, inline="always")
def _mul_add128(hi: int, lo: int, m_hi: int, m_lo: int, c_hi: int, c_lo: int) -> tuple[int, int]:
    """``(hi, lo) · (m_hi, m_lo) + (c_hi, c_lo)`` modulo 2¹²⁸."""
    low = lo * m_lo
    high = _umulhi(lo, m_lo) + lo * m_hi + hi * m_lo
    lo2 = low + c_lo
    return high + c_hi + (_U(1) if lo2 < low else _U(0)), lo2


@numba.njit(cache=True, inline="always")
def _xsl_rr(hi: int, lo: int) -> int:
    """PCG64's output of a state: (high xor low) rotated right by the state's top 6 bits."""
    x = hi ^ lo
    rot = hi >> _U(58)
    return (x >> rot) | (x << ((_U(64) - rot) & _U(63)))


@numba.njit(cache=True)
def _words(halves: NDArray[np.uint32], at: int, groups: int, generator: NDArray[np.uint64]) -> None:
    """The next 4 × groups words of PCG64 into ``halves[at:]``, low half first (as NumPy's
    ``next_uint32`` splits them), from four interleaved chains: no step waits for another."""
    h0, l0, h1, l1 = generator[0], generator[1], generator[2], generator[3]
    h2, l2, h3, l3 = generator[4], generator[5], generator[6], generator[7]
    m_hi, m_lo, c_hi, c_lo = generator[8], generator[9], generator[10], generator[11]
    out = halves[at : at + 8 * groups]
    for g in range(groups):
        w0, w1, w2, w3 = _xsl_rr(h0, l0), _xsl_rr(h1, l1), _xsl_rr(h2, l2), _xsl_rr(h3, l3)
        t = 8 * g
        out[t], out[t + 1] = np.uint32(w0 & _M32), np.uint32(w0 >> _U(32))
        out[t + 2], out[t + 3] = np.uint32(w1 & _M32), np.uint32(w1 >> _U(32))
        out[t + 4], out[t + 5] = np.uint32(w2 & _M32), np.uint32(w2 >> _U(32))
        out[t + 6], out[t + 7] = np.uint32(w3 & _M32), np.uint32(w3 >> _U(32))
        h0, l0 = _mul_add128(h0, l0, m_hi, m_lo, c_hi, c_lo)
        h1, l1 = _mul_add128(h1, l1, m_hi, m_lo, c_hi, c_lo)
        h2, l2 = _mul_add128(h2, l2, m_hi, m_lo, c_hi, c_lo)
        h3, l3 = _mul_add128(h3, l3, m_hi, m_lo, c_hi, c_lo)
    generator[0], generator[1], generator[2], generator[3] = h0, l0, h1, l1
    generator[4], generator[5], generator[6], generator[7] = h2, l2, h3, l3


@numba.njit(cache=True)
def _refill(halves: NDArray[np.uint32], cursor: IntArray, generator: NDArray[np.uint64]) -> None:
    """Drop the draws used and append new words of PCG64 behind the others."""
    p, level = cursor[C_NEXT], cursor[C_LEVEL]
    kept = level - p
    for t in range(kept):  # forward copy onto the front: safe although overlapping
        halves[t] = halves[p + t]
    groups = (halves.shape[0] - kept) // 8  # four words, eight draws, per group
    if groups == 0:
        raise RuntimeError("ziggurat: one normal needs more draws than the buffer holds")
    _words(halves, kept, groups, generator)
    cursor[C_NEXT], cursor[C_LEVEL] = 0, kept + 8 * groups
    cursor[C_WORDS] += 4 * groups


@numba.njit(cache=True)
def _first_tries_one_by_one(
    halves: NDArray[np.uint32], xs: NDArray[np.float32], flags: NDArray[np.uint8], a: int,
    b: int,
) -> None:  # fmt: skip
    """The ziggurat's first try on each draw of [a, b): its value and whether it is accepted."""
    draws, values, accepted = halves[a:b], xs[a:b], flags[a:b]  # indices from 0: vectorises
    for t in range(b - a):
        r = np.int64(draws[t])
        idx = r & 0xFF
        rabs = (r >> 9) & 0x7FFFFF
        values[t] = _negate_if(np.float32(rabs) * _WI[idx], (r >> 8) & 1)
        accepted[t] = rabs < _KI[idx]


@numba.njit(cache=True)
def _first_tries_gathered(
    halves: NDArray[np.uint32], xs: NDArray[np.float32], flags: NDArray[np.uint8], a: int,
    b: int,
) -> None:  # fmt: skip
    """:func:`_first_tries_one_by_one`, eight draws at a time by :func:`_first_tries8`, the
    rest one by one (compiled only where numba compiles for AVX2)."""
    start = a
    draws, values, accepted = halves[a:b], xs[a:b], flags[a:b]
    while start + 8 <= b:
        _first_tries8(draws, values, accepted, _WI, _KI, start - a)
        start += 8
    _first_tries_one_by_one(halves, xs, flags, start, b)


_first_tries = _first_tries_gathered if AVX2_GATHERS else _first_tries_one_by_one
"""The first tries as this CPU computes them fastest (:data:`AVX2_GATHERS`); the same bits."""


@numba.njit(cache=True)
def _collect(flags: NDArray[np.uint8], a: int, b: int, rejects: IntArray, count: int) -> int:
    """Append the draws of [a, b) whose first try is rejected (eight flags at a time)."""
    head = min(b, (a + 7) // 8 * 8)
    tail = max(head, b // 8 * 8)
    for t in range(a, head):
        if flags[t] == 0:
            rejects[count] = t
            count += 1
    packed = flags[head:tail].view(np.uint64)
    for w in range(packed.shape[0]):  # bit 8q set: draw q of the eight rejected
        missing = packed[w] ^ _ALL_ACCEPTED
        while missing != 0:
            rejects[count] = head + 8 * w + np.int64(_trailing_zeros(missing) >> _U(3))
            count += 1
            missing &= missing - _U(1)
    for t in range(tail, b):
        if flags[t] == 0:
            rejects[count] = t
            count += 1
    return count


@numba.njit(cache=True)
def _ziggurat(first: int, halves: NDArray[np.uint32], p: int, level: int) -> tuple[np.float32, int]:
    """NumPy's ``random_standard_normal_f``, its first draw ``first`` and any further draws
    from ``halves[p:level]``; returns the normal and the next p (-1: not enough draws)."""
    r = first
    while True:
        if r < 0:  # a new try
            if p >= level:
                return np.float32(0.0), -1
            r = np.int64(halves[p])
            p += 1
        idx = r & 0xFF
        rabs = (r >> 9) & 0x7FFFFF
        x = _negate_if(np.float32(rabs) * _WI[idx], (r >> 8) & 1)
        if rabs < _KI[idx]:
            return x, p
        if idx == 0:  # the tail beyond r
            while True:
                if p + 2 > level:
                    return np.float32(0.0), -1
                u1 = np.float32(np.int64(halves[p]) >> 8) * _TO_FLOAT
                u2 = np.float32(np.int64(halves[p + 1]) >> 8) * _TO_FLOAT
                p += 2
                xx = -_INV_R_F * math.log1p(-u1)
                yy = -math.log1p(-u2)
                if yy + yy > xx * xx:
                    return (-(_R_F + xx) if (rabs >> 8) & 1 else _R_F + xx), p
        if p >= level:
            return np.float32(0.0), -1
        f = np.float32(np.int64(halves[p]) >> 8) * _TO_FLOAT
        p += 1
        if (_FI[idx - 1] - _FI[idx]) * f + _FI[idx] < math.exp(
            -0.5 * np.float64(x) * np.float64(x)
        ):
            return x, p
        r = -1


@numba.njit(cache=True)
def _row_normals(
    z: NDArray[np.float32], flags: NDArray[np.uint8], rejects: IntArray,
    firsts: IntArray, halves: NDArray[np.uint32], cursor: IntArray,
    generator: NDArray[np.uint64],
) -> None:  # fmt: skip
    """A row of standard normals, each with the law of NumPy's float32 ziggurat.

    Normal i starts from the row's i-th 32-bit draw: its first try, accepted 99.3 % of the
    time, is computed for the whole row at once. Where it is rejected, the ziggurat goes on
    exactly as NumPy's would, drawing what it needs (a uniform for a wedge, pairs for the
    tail, whole new tries) from the draws after the row's. Every draw is a fresh output of
    the generator, so the normals are independent and each has NumPy's law; only their order
    in the stream differs from ``Generator.standard_normal`` (which would shift every later
    normal by the draws a rejection takes).
    """
    nx = z.shape[0]
    if cursor[C_NEXT] + nx + _MARGIN > cursor[C_LEVEL]:
        _refill(halves, cursor, generator)
    p, level = cursor[C_NEXT], cursor[C_LEVEL]
    _first_tries(halves[p : p + nx], z, flags, 0, nx)
    count = _collect(flags, 0, nx, rejects, 0)
    for k in range(count):  # saved: a refill below moves the draws
        firsts[k] = np.int64(halves[p + rejects[k]])
    p += nx
    for k in range(count):
        if p + _MARGIN > level:
            cursor[C_NEXT] = p
            _refill(halves, cursor, generator)
            p, level = cursor[C_NEXT], cursor[C_LEVEL]
        x, q = _ziggurat(firsts[k], halves, p, level)
        while q < 0:  # never in practice: this normal needs more than _MARGIN draws
            cursor[C_NEXT] = p
            _refill(halves, cursor, generator)
            p, level = cursor[C_NEXT], cursor[C_LEVEL]
            x, q = _ziggurat(firsts[k], halves, p, level)
        z[rejects[k]] = x
        p = q
    cursor[C_NEXT] = p


@numba.njit(cache=True, nogil=True)
def draw_normals(out: NDArray[np.float32], generator: NDArray[np.uint64]) -> int:
    """Fill the rows of ``out`` as :func:`expose_kernel` draws a frame's normals.

    Returns the number of 64-bit words of PCG64 generated (``generator`` advances by them).
    """
    rows, nx = out.shape
    halves = np.empty(max(_HALVES, 2 * nx + 4 * _MARGIN), dtype=np.uint32)
    flags = np.zeros(nx + 8, dtype=np.uint8)
    rejects, firsts = np.empty(nx, dtype=np.int64), np.empty(nx, dtype=np.int64)
    cursor = np.zeros(3, dtype=np.int64)
    for j in range(rows):
        _row_normals(out[j], flags[:nx], rejects, firsts, halves, cursor, generator)
    return cursor[C_WORDS]


@numba.njit(cache=True, inline="always")
def _adu32(
    mean: np.float32, sd: np.float32, z: np.float32, full_well: np.float32, gain: np.float32,
    black: np.float32, max_adu: np.float32,
) -> np.float32:  # fmt: skip
    """Grey level of a pixel: electrons ``mean + sd z`` within the well, gain, black level,
    rounded to the nearest (even) integer, within the range of the bit depth.

    In float32, eight pixels per instruction: against the reference's float64 the level
    before rounding moves by ~1e-5 grey levels (2⁻²⁴ of ~20 000 electrons, times the gain),
    so about one pixel in 10⁴ lands on the other side of a half-integer: a 10⁻⁵ change of
    the noise's law, 100 times below what a frame's 307 200 pixels could reveal.
    """
    electrons = min(max(mean + sd * z, np.float32(0.0)), full_well)
    return min(max(np.rint(gain * electrons + black), np.float32(0.0)), max_adu)


@numba.njit(cache=True, nogil=True)
def expose_kernel(
    frame: NDArray, base: FloatArray, mean0: NDArray[np.float32], sd0: NDArray[np.float32],
    image: FloatArray, sparse: bool, starts: IntArray, ends: IntArray, counts: IntArray,
    normals: NDArray[np.float32], generator: NDArray[np.uint64], noise: FloatArray,
) -> tuple[int, int]:  # fmt: skip
    """Expose a frame: Gaussian shot + read noise, saturation, gain, rounding, range.

    The normals are drawn row by row (see :func:`_row_normals`) and used at once, so that
    neither they nor ``T`` ever fill a frame-sized array.

    Parameters
    ----------
    frame
        (ny, nx) uint8 or uint16 output.
    base
        (ny, nx) electrons per pixel at T = 1 (illumination × rate × exposure; used when not
        sparse).
    mean0, sd0
        (ny, nx) float32: mean electrons of the empty medium (``base`` clipped at 0) and their
        noise ``√(mean0 + σ_r²)``.
    image
        The transmission: ``T`` itself (``sparse`` false) or ``T − 1`` on the spans (``sparse``
        true; those spans are set back to zero).
    starts, ends, counts
        Spans of ``image`` when sparse.
    normals
        (ny, nx) standard normals, or an empty (0, 0) array to draw them from ``generator``.
    generator
        PCG64 chains (layout ``G_*``), advanced when the normals are drawn here.
    noise
        Exposure parameters (indices ``N_*``).

    Returns
    -------
    tuple
        Pixels with fewer mean electrons than ``noise[N_POISSON_BELOW]`` (their shot noise is
        to be redrawn from the Poisson law), counted in the spans only when sparse (elsewhere
        the mean is ``base``); 64-bit words of PCG64 generated.
    """
    ny, nx = base.shape
    read2, below = noise[N_READ2], noise[N_POISSON_BELOW]
    well32, gain32 = np.float32(noise[N_FULL_WELL]), np.float32(noise[N_GAIN])
    black32, top32 = np.float32(noise[N_BLACK]), np.float32(noise[N_MAX_ADU])
    # float32 means may round across the threshold: count generously, the caller decides exactly
    read2_32, below32 = np.float32(read2), np.float32(below * (1.0 + 1e-6))
    draw = normals.shape[0] == 0
    z = np.empty(nx, dtype=np.float32)
    halves = np.empty(max(_HALVES, 2 * nx + 4 * _MARGIN), dtype=np.uint32)
    flags = np.zeros(nx + 8, dtype=np.uint8)
    rejects = np.empty(nx, dtype=np.int64)
    firsts = np.empty(nx, dtype=np.int64)
    cursor = np.zeros(3, dtype=np.int64)  # see C_*
    dim = 0
    for j in range(ny):
        zs = z
        if draw:
            _row_normals(z, flags[:nx], rejects, firsts, halves, cursor, generator)
        else:
            zs = normals[j]
        out = frame[j]
        if not sparse:  # T given everywhere
            row_base, row = base[j], image[j]
            for i in range(nx):
                mean = row_base[i] * row[i]
                mean = mean if mean > 0.0 else 0.0
                dim += mean < below
                m32 = np.float32(mean)
                out[i] = _adu32(m32, np.float32(math.sqrt(m32 + read2_32)), zs[i], well32, gain32,
                                black32, top32)  # fmt: skip
            continue
        # the empty medium everywhere (T = 1) ...
        row_mean, row_sd = mean0[j], sd0[j]
        for i in range(nx):
            out[i] = _adu32(row_mean[i], row_sd[i], zs[i], well32, gain32, black32, top32)
        # ... then the bodies' spans again, with T = 1 + (T − 1)
        for q in range(counts[j]):
            a, b = starts[j, q], ends[j, q]
            span_mean, deviation = mean0[j, a:b], image[j, a:b]  # T > 0: clip base, then T
            span_z, span_out = zs[a:b], out[a:b]
            for i in range(b - a):
                m32 = max(span_mean[i] * np.float32(1.0 + deviation[i]), np.float32(0.0))
                dim += m32 < below32
                span_out[i] = _adu32(m32, np.float32(math.sqrt(m32 + read2_32)), span_z[i],
                                     well32, gain32, black32, top32)  # fmt: skip
                deviation[i] = 0.0
    return dim, cursor[C_WORDS]
