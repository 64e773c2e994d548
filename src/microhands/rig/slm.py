"""A phase-only spatial light modulator in a Fourier plane as the rig's trap device.

An SLM of n × n pixels in the back focal plane of the trapping objective makes a trap at
far-field position (u, v) (in the far field's own pixels, the discrete Fourier transform of
the SLM: one pixel is λf/(n p) in the sample) with the blazed grating
``φ(x, y) = 2π (u x + v y)/n``. Several traps: the phase of the superposed gratings,

    φ(x, y) = arg Σᵢ aᵢ e^{iθᵢ} e^{2πi uᵢ x/n} e^{2πi vᵢ y/n}          ("superposition")

(θᵢ fixed random phases, so the gratings do not add in step). Each term is a product of a row
and a column, so the sum is one complex matrix product, (n × N)(N × n): 26 M multiply-adds for
100 traps at 512², against N full n × n exponentials for the direct sum. That is the per-frame
fast path. Its spots are uneven: the far field of ``e^{iφ}`` under the SLM's illumination,
|FFT|², gives each trap's share of the light (:meth:`SLMTrapDevice.far_field`), and the plant
takes each trap's stiffness in proportion (:func:`relative_stiffness`). Light also goes
elsewhere: the strongest far-field pixel away from every trap is the strongest *ghost* spot.
Weighted Gerchberg–Saxton holograms (slmsuite) even the spots out but take many FFTs:
:func:`wgs_phase`.

Positions map to the far field through the camera↔trap calibration (docs/calibration.md: the
far-field pixels are the device coordinates). Units: SLM and far-field pixels; µm in the FOV.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from microhands.physics.plant import TrapLight
from microhands.rig.devices import DeviceError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, slots=True)
class SLMSpec:
    """An SLM in a Fourier plane.

    Parameters
    ----------
    pixels
        n: the SLM is n × n (so is its far field).
    farfield_px_per_um
        Far-field pixels per FOV µm (2 × 2: the SLM need not be aligned with the camera).
    zero_order_fov_um
        Where the undiffracted beam lands in the FOV (µm).
    illumination_waist_fraction
        The Gaussian illumination's 1/e² radius over the SLM's half-width.
    refresh_Hz
        The SLM's frame rate (a new hologram at most this often; latency one frame).
    seed
        Of the gratings' random phases θᵢ.
    """

    pixels: int = 512
    farfield_px_per_um: tuple[tuple[float, float], tuple[float, float]] = ((2.0, 0.0), (0.0, 2.0))
    zero_order_fov_um: tuple[float, float] = (-20.0, -20.0)
    illumination_waist_fraction: float = 0.8
    refresh_Hz: float = 60.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not 16 <= self.pixels <= 4096:
            raise ValueError(f"SLM: pixels must be in [16, 4096] (got {self.pixels})")
        matrix = np.asarray(self.farfield_px_per_um, dtype=float)
        if matrix.shape != (2, 2) or abs(np.linalg.det(matrix)) < 1e-12:
            raise ValueError("SLM: farfield_px_per_um must be an invertible 2 × 2 matrix")
        if not (self.illumination_waist_fraction > 0 and self.refresh_Hz > 0):
            raise ValueError("SLM: illumination waist and refresh rate must be > 0")


def _unit_phasors(phase_rad: FloatArray) -> NDArray[np.complex64]:
    """e^{iφ} in complex64 from float32 cosines and sines (several times faster than the
    complex exponential; the phase is first reduced to one turn in float64)."""
    reduced = np.mod(phase_rad, 2 * np.pi).astype(np.float32)
    out = np.empty(reduced.shape, dtype=np.complex64)
    out.real = np.cos(reduced)
    out.imag = np.sin(reduced)
    return out


_ATAN = (0.99997726, -0.33262347, 0.19354346, -0.11643287, 0.05265332, -0.01172120)
"""Odd minimax polynomial of atan on [0, 1] (error below 1e-5 rad)."""


@numba.njit(cache=True, fastmath=True, nogil=True)
def _field_phase(field: NDArray, out: NDArray) -> None:  # pragma: no cover - compiled
    """arg of each element, four-quadrant, by octant reduction and :data:`_ATAN` (vectorises,
    unlike the C library's atan2); error below 1e-5 rad, against the SLM's 8-bit 0.025 rad."""
    c0, c1, c2, c3, c4, c5 = _ATAN
    flat, result = field.ravel(), out.ravel()
    for k in range(flat.size):
        x, y = flat[k].real, flat[k].imag
        ax, ay = abs(x), abs(y)
        big, small = max(ax, ay), min(ax, ay)
        a = small / big if big > 0 else np.float32(0.0)
        s = a * a
        r = a * (c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5)))))
        r = np.float32(np.pi / 2) - r if ay > ax else r
        r = np.float32(np.pi) - r if x < 0 else r
        result[k] = -r if y < 0 else r


def superposition_phase(
    farfield_px: FloatArray, pixels: int, weights: FloatArray | None = None, seed: int = 0
) -> NDArray[np.float32]:
    """φ (n, n) in [−π, π] of the superposed gratings for traps at ``farfield_px`` (N, 2;
    (u, v) from the zero order), computed separably (see the module notes): unit phasors from
    float32 cosines and sines, one complex64 matrix product, the argument by a polynomial."""
    uv = np.asarray(farfield_px, dtype=float).reshape(-1, 2)
    n = len(uv)
    a = np.ones(n) if weights is None else np.asarray(weights, dtype=float).reshape(n)
    theta = np.random.default_rng(seed).uniform(0, 2 * np.pi, n)
    coordinate = np.arange(pixels, dtype=np.float64)
    # rows: e^{2πi v y/n} per trap (n × N) scaled by a e^{iθ}; columns: e^{2πi u x/n} (N × n)
    column = _unit_phasors((2 * np.pi / pixels) * np.outer(coordinate, uv[:, 1]) + theta)
    column *= a.astype(np.float32)
    row = _unit_phasors((2 * np.pi / pixels) * np.outer(uv[:, 0], coordinate))
    field = column @ row
    phase = np.empty(field.shape, dtype=np.float32)
    _field_phase(field, phase)
    return phase


def illumination(spec: SLMSpec) -> NDArray[np.float32]:
    """The Gaussian amplitude on the SLM (n, n), normalised to unit power."""
    n = spec.pixels
    r = (np.arange(n) - (n - 1) / 2) / (spec.illumination_waist_fraction * n / 2)
    profile = np.exp(-(r**2))  # amplitude e^{−r²/w²}: intensity 1/e² at r = w
    amplitude = np.outer(profile, profile)
    return (amplitude / math.sqrt(float(np.sum(amplitude**2)))).astype(np.float32)


def far_field_intensity(phase: NDArray, amplitude: NDArray) -> FloatArray:
    """|FFT(A e^{iφ})|² (n, n), the zero order at [0, 0]; sums to 1 for unit-power A."""
    field = np.fft.fft2(amplitude * np.exp(1j * phase.astype(np.float32)), norm="ortho")
    return np.abs(field) ** 2


def spot_powers(intensity: FloatArray, farfield_px: FloatArray, radius_px: int = 1) -> FloatArray:
    """Power in a (2r + 1)² box about each trap's far-field pixel, (N,)."""
    n = intensity.shape[0]
    uv = np.rint(np.asarray(farfield_px, dtype=float).reshape(-1, 2)).astype(int)
    offsets = np.arange(-radius_px, radius_px + 1)
    cols = (uv[:, 0, None, None] + offsets[None, None, :]) % n
    rows = (uv[:, 1, None, None] + offsets[None, :, None]) % n
    return intensity[rows, cols].sum(axis=(1, 2))


def strongest_ghost(intensity: FloatArray, farfield_px: FloatArray, exclude_px: int = 3) -> float:
    """The brightest far-field pixel farther than ``exclude_px`` from every trap and from the
    zero order, as a fraction of the mean trap's brightest pixel."""
    n = intensity.shape[0]
    uv = np.rint(np.asarray(farfield_px, dtype=float).reshape(-1, 2)).astype(int) % n
    mask = np.ones_like(intensity, dtype=bool)
    for u, v in np.vstack([uv, [[0, 0]]]):
        rows = np.arange(v - exclude_px, v + exclude_px + 1) % n
        cols = np.arange(u - exclude_px, u + exclude_px + 1) % n
        mask[np.ix_(rows, cols)] = False
    peaks = intensity[uv[:, 1], uv[:, 0]]
    return float(intensity[mask].max() / peaks.mean())


GHOSTS_FROM = 0.01
"""Ghost spots with at least this share of the mean trap's power act on beads in the plant. A
ghost of share g pulls a bead held by a mean trap at most g w e^{-1/2} off it (w the trap's
width, one bead radius): below 0.015 µm, a fifth of a camera pixel, for g < 1 %."""


def ghost_spots(
    intensity: FloatArray, farfield_px: FloatArray, share_from: float = GHOSTS_FROM,
    exclude_px: int = 3,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The far field's local maxima farther than ``exclude_px`` from every trap and the zero
    order whose power (3 × 3 box, as :func:`spot_powers`) is at least ``share_from`` of the
    mean trap's: their far-field pixels (G, 2, signed: −n/2 … n/2) and power shares (G,)."""
    n = intensity.shape[0]
    peaks = intensity == ndimage.maximum_filter(intensity, size=3, mode="wrap")
    uv = np.rint(np.asarray(farfield_px, dtype=float).reshape(-1, 2)).astype(int) % n
    for u, v in np.vstack([uv, [[0, 0]]]):
        rows = np.arange(v - exclude_px, v + exclude_px + 1) % n
        cols = np.arange(u - exclude_px, u + exclude_px + 1) % n
        peaks[np.ix_(rows, cols)] = False
    rows, cols = np.nonzero(peaks)
    candidates = np.stack([cols, rows], axis=1).astype(float)
    mean_trap = spot_powers(intensity, uv).mean()
    share = spot_powers(intensity, candidates) / mean_trap
    keep = share >= share_from
    signed = (candidates[keep] + n / 2) % n - n / 2
    return signed, share[keep]


def relative_stiffness(powers: FloatArray) -> FloatArray:
    """Each trap's stiffness over the mean trap's: its power over the mean power."""
    p = np.asarray(powers, dtype=float)
    return p / p.mean()


class SLMTrapDevice:
    """:class:`~microhands.rig.devices.TrapDevice` computing a hologram per pattern.

    Parameters
    ----------
    spec
        The SLM.
    send
        Takes the phase (n, n, radians): the SLM driver (slmsuite's ``SLM.set_phase``, a
        UniMMCore ``SLMDevice``'s image, or the virtual rig).
    """

    def __init__(self, spec: SLMSpec, send: Callable[[NDArray], None]) -> None:
        self.spec = spec
        self._send = send
        self._matrix = np.asarray(spec.farfield_px_per_um, dtype=float)
        self._zero = np.asarray(spec.zero_order_fov_um, dtype=float)
        self._amplitude = illumination(spec)
        self.held = False
        self.last_phase: NDArray | None = None
        self.last_farfield_px: FloatArray | None = None

    @property
    def latency_s(self) -> float:
        """A hologram shows at the SLM's next frame."""
        return 1.0 / self.spec.refresh_Hz

    @property
    def max_update_rate_Hz(self) -> float:
        """The SLM's frame rate."""
        return self.spec.refresh_Hz

    def farfield_px(self, positions_fov_um: FloatArray) -> FloatArray:
        """(u, v) of each trap: far-field pixels from the zero order."""
        q = np.asarray(positions_fov_um, dtype=float).reshape(-1, 2)
        return (q - self._zero) @ self._matrix.T

    def set_positions(self, positions_fov_um: FloatArray) -> None:
        """Compute the superposition hologram and send it; a trap beyond the far field's
        half-width (aliased onto another position) raises before anything is sent."""
        if self.held:
            return
        uv = self.farfield_px(positions_fov_um)
        if np.any(np.abs(uv) >= self.spec.pixels / 2):
            first = int(np.argmax(np.any(np.abs(uv) >= self.spec.pixels / 2, axis=1)))
            raise DeviceError(f"SLM: trap {first} needs far-field pixel {np.round(uv[first], 1)}, "
                              f"beyond ±{self.spec.pixels // 2}")  # fmt: skip
        phase = superposition_phase(uv, self.spec.pixels, seed=self.spec.seed)
        self._send(phase)
        self.last_phase, self.last_farfield_px = phase, uv

    def hold(self) -> None:
        """Safe state: the hologram shown stays; later patterns are ignored."""
        self.held = True

    def far_field_intensity(self) -> FloatArray:
        """|FFT|² of the hologram shown under the SLM's illumination (n, n; sums to 1)."""
        if self.last_phase is None or self.last_farfield_px is None:
            raise DeviceError("SLM: no hologram shown yet")
        return far_field_intensity(self.last_phase, self._amplitude)

    def far_field(self) -> tuple[FloatArray, float]:
        """Of the hologram shown: each trap's power (fractions of the light) and the strongest
        ghost (over the mean trap's peak)."""
        intensity = self.far_field_intensity()
        assert self.last_farfield_px is not None  # checked by far_field_intensity
        return (spot_powers(intensity, self.last_farfield_px),
                strongest_ghost(intensity, self.last_farfield_px))  # fmt: skip


def wgs_phase(
    farfield_px: FloatArray, pixels: int, iterations: int = 20, amplitude: NDArray | None = None
) -> NDArray:
    """A weighted Gerchberg–Saxton hologram (slmsuite's ``SpotHologram``, method ``WGS-Kim``)
    for traps at ``farfield_px`` (from the zero order), under the illumination ``amplitude``
    (default: :func:`illumination` of an n-pixel SLM), started from the superposition
    hologram (so the result does not depend on NumPy's global random state): even spots, at
    many FFTs' cost.
    slmsuite's far-field pixels ("knm") have the zero order at the centre, n/2."""
    import warnings

    with warnings.catch_warnings():  # "cupy is not installed; using numpy": the CPU is meant
        warnings.simplefilter("ignore", UserWarning)
        from slmsuite.holography.algorithms import SpotHologram

    uv = np.asarray(farfield_px, dtype=float).reshape(-1, 2)
    knm = (np.rint(uv) + pixels // 2).T
    amp = illumination(SLMSpec(pixels=pixels)) if amplitude is None else amplitude
    start = superposition_phase(uv, pixels)  # a deterministic start (not the global RNG's)
    hologram = SpotHologram((pixels, pixels), knm, basis="knm", cameraslm=None,
                            amp=np.asarray(amp, dtype=float),
                            phase=np.asarray(start, dtype=float))  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):  # its weights divide by the zero
        hologram.optimize(method="WGS-Kim", maxiter=iterations, verbose=False)  # target off-spot
    return np.asarray(hologram.get_phase())


def hologram_light(
    spec: SLMSpec, ghosts_from: float | None = GHOSTS_FROM
) -> Callable[[FloatArray], TrapLight]:
    """For :func:`microhands.simulator.simulate`'s ``trap_gain``: each frame, the superposition
    hologram of the commanded traps and its far field: each trap's power over the mean trap's
    (the plant's stiffness follows the light) and the ghost spots with at least ``ghosts_from``
    of a mean trap's power (:func:`ghost_spots`), placed in the FOV by the inverse of the
    device's map (``None``: no ghosts)."""
    device = SLMTrapDevice(spec, lambda phase: None)
    to_fov = np.linalg.inv(np.asarray(spec.farfield_px_per_um, dtype=float))
    zero = np.asarray(spec.zero_order_fov_um, dtype=float)

    def light(positions_fov_um: FloatArray) -> TrapLight:
        device.set_positions(positions_fov_um)
        intensity = device.far_field_intensity()
        assert device.last_farfield_px is not None  # set just above
        gain = relative_stiffness(spot_powers(intensity, device.last_farfield_px))
        if ghosts_from is None:
            return TrapLight(gain=gain, ghost_fov_um=np.zeros((0, 2)), ghost_gain=np.zeros(0))
        uv, share = ghost_spots(intensity, device.last_farfield_px, ghosts_from)
        return TrapLight(gain=gain, ghost_fov_um=zero + uv @ to_fov.T, ghost_gain=share)

    return light
