"""A synthetic bright-field camera: what the rig's camera would record of the FOV.

The image is built as a transmission map ``T(x, y)`` (1 = empty medium) of the bodies in the
focal plane, blurred by the optics and defocus, multiplied by a slowly varying illumination, then
exposed: Poisson shot noise on the photo-electrons, Gaussian read noise, saturation at the full
well, gain and quantisation to the bit depth.

* **Beads** (latex, n = 1.60 in water): a high-index sphere acts as a ball lens, so a slightly
  defocused bead shows a dark ring just inside its outline (at 0.85 a, width 0.06 a), a grey
  interior and a bright central spot (Gaussian, σ = 0.2 a).
* **Objects** (cornflour grains): darker filled ellipses of their shape and orientation with a
  darker rim, a seeded low-frequency texture and an irregular edge. The edge perturbation uses
  only the even harmonics cos 4φ, cos 6φ, cos 8φ of the body angle φ, so the outline keeps the
  ellipse's mirror symmetries: its centroid is the body centre and its principal axes are the
  body axes exactly, and the simulator's pose stays the ground truth of the image.
  The shape of object i is fixed by ``(shape_seed, i)``, the same in every frame.

Pixel convention: image row ``j``, column ``i`` is the pixel whose centre is at
``((i + ½) s_x, (j + ½) s_y)`` in the FOV frame (µm), s the pixel size; arrays are (ny, nx).
Motion blur within an exposure is neglected (a bead at 10 µm/s moves 0.02 µm in 2 ms).

Two implementations of the same model: :func:`render`, :func:`transmission` and :func:`expose` run
compiled kernels (``vision/camera_kernels.py``, ``vision/camera_kernels32.py``,
``vision/noise_kernels.py``) and evaluate the bodies only near them, fast enough for a virtual
rig at 210 frames/s (≈ 1.6 ms a 640 × 480 frame, ``benchmarks/camera_bench.py``);
``render_reference``, ``transmission_reference`` and ``expose_reference`` write the model down in
NumPy and SciPy, and the fast ones are tested against them: the same noise-free image to ~1e-14
(to :data:`RENDER_T_TOLERANCE` for the single-precision image a frame is exposed from), the same
law of the noise. Both stay in this module (~740 lines), so that each fast function is read next
to the reference it must equal.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import threading
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from microhands.vision import camera_kernels as kernels
from microhands.vision import kernel_common as common
from microhands.vision import noise_kernels
from microhands.vision.tiff_stack import TiffStack as TiffStack
from microhands.vision.tiff_stack import read_tiff_stack as read_tiff_stack
from microhands.vision.tiff_stack import write_tiff_stack as write_tiff_stack

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_RING_RADIUS = 0.85  # dark ring centre, in bead radii
_RING_WIDTH = 0.06  # its Gaussian σ, in bead radii
_INTERIOR = 0.15  # grey interior darkness, as a fraction of the ring's
_SPOT_WIDTH = 0.2  # bright spot σ, in bead radii
_RIM_WIDTH_UM = 0.25  # σ of an object's darker rim
_RIM = 0.3  # rim darkness, as a fraction of the object's
_EDGE_HARMONICS = (4, 6, 8)
_MIN_TRANSMISSION = 0.02
POISSON_EXACT_BELOW = 1000.0
"""Mean electrons per pixel below which shot noise is drawn exactly from a Poisson law."""
RENDER_T_TOLERANCE = 0.01 / 4095
"""Largest error in the transmission T of the single-precision image :func:`render` exposes.

An error δ in T moves a pixel's mean by ``N δ`` electrons, ``N`` its empty-medium mean (≈ 12 600
at most with the default illumination); the default gain maps the full well (20 000) onto the
full range. For ``N`` up to the full well, at 12 bits (4095 grey levels), δ ≤ 0.01 / 4095 moves
a pixel by at most a hundredth of a grey level, far below its shot noise of ``√N`` electrons.
"""


@dataclass(frozen=True, kw_only=True, slots=True)
class CameraSpec:
    """The camera, its optics and how the sample looks through them.

    Defaults follow the paper's rig (a Basler pi640-210gm: 640 × 480 px, 8/12 bit, up to
    210 frames/s, behind a ≈ 100× objective giving a 47.95 × 36.11 µm FOV); the sensor numbers
    are typical of its class of CCD, not a datasheet.

    Parameters
    ----------
    fov_um
        Size of the field of view (x, y).
    resolution_px
        Pixels (nx, ny); the pixel size is ``fov_um / resolution_px``.
    bit_depth
        8 or 12 bits per pixel (frames are uint8 or uint16).
    exposure_s
        Exposure time; at most one frame period.
    frame_rate_Hz
        Frames per second.
    latency_frames
        Frames between exposure and delivery of the measurement (used by the closed loop).
    full_well_electrons
        Saturation charge of a pixel.
    read_noise_electrons
        σ of the Gaussian read noise.
    gain_adu_per_electron
        Gain; ``None`` maps the full well onto the full range of the bit depth.
    black_level_adu
        Offset added before quantisation.
    illumination_electrons_per_s
        Photo-electrons per second in a pixel of empty medium at the centre of the illumination.
    illumination_nonuniformity
        Peak-to-peak relative amplitude of the slow illumination gradient and vignetting.
    wavelength_um
        Illumination wavelength (in-focus blur σ = 0.21 λ / NA).
    numerical_aperture
        Objective NA.
    condenser_numerical_aperture, medium_refractive_index
        Half-angle of the illumination cone, which sets the defocus blur.
    defocus_um
        Distance of the beads' and objects' equatorial plane from the focal plane; the blur
        disc radius is ``|defocus| tan(asin(NA_c / n))``, taken as a Gaussian of half that σ.
    bead_contrast
        Darkness of the bead's ring (fraction of the background).
    bead_spot_contrast
        Brightness of the bead's central spot above the background.
    object_contrast
        Darkness of an object's body.
    object_edge_roughness
        Relative amplitude of the objects' irregular edge.
    object_texture
        Relative amplitude of the texture inside objects.
    shape_seed
        Seed of the objects' edges and textures (object i uses ``(shape_seed, i)``).
    """

    fov_um: tuple[float, float] = (47.95, 36.11)
    resolution_px: tuple[int, int] = (640, 480)
    bit_depth: Literal[8, 12] = 8
    exposure_s: float = 2.0e-3
    frame_rate_Hz: float = 210.0
    latency_frames: int = 1
    full_well_electrons: float = 20_000.0
    read_noise_electrons: float = 15.0
    gain_adu_per_electron: float | None = None
    black_level_adu: float = 0.0
    illumination_electrons_per_s: float = 6.0e6
    illumination_nonuniformity: float = 0.1
    wavelength_um: float = 0.55
    numerical_aperture: float = 1.2
    condenser_numerical_aperture: float = 0.55
    medium_refractive_index: float = 1.33
    defocus_um: float = 0.5
    bead_contrast: float = 0.5
    bead_spot_contrast: float = 0.35
    object_contrast: float = 0.35
    object_edge_roughness: float = 0.03
    object_texture: float = 0.15
    shape_seed: int = 0

    def __post_init__(self) -> None:
        if self.bit_depth not in (8, 12):
            raise ValueError(f"bit_depth: must be 8 or 12 (got {self.bit_depth})")
        if min(self.resolution_px) < 8 or min(self.fov_um) <= 0:
            raise ValueError(f"resolution_px, fov_um: too small (got {self.resolution_px})")
        if not 0 < self.exposure_s <= 1.0 / self.frame_rate_Hz:
            raise ValueError(f"exposure_s: must be in (0, 1/frame_rate] (got {self.exposure_s})")
        if self.latency_frames < 0:
            raise ValueError(f"latency_frames: must be >= 0 (got {self.latency_frames})")
        positive = ("full_well_electrons", "illumination_electrons_per_s", "wavelength_um",
                    "numerical_aperture", "medium_refractive_index")  # fmt: skip
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0 (got {getattr(self, name)})")
        if not 0 <= self.condenser_numerical_aperture < self.medium_refractive_index:
            raise ValueError("condenser_numerical_aperture: must be in [0, n_medium)")

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape of a frame, (ny, nx)."""
        return self.resolution_px[1], self.resolution_px[0]

    @property
    def pixel_size_um(self) -> tuple[float, float]:
        """Pixel size (s_x, s_y) in the sample plane."""
        return self.fov_um[0] / self.resolution_px[0], self.fov_um[1] / self.resolution_px[1]

    @property
    def max_adu(self) -> int:
        """Largest pixel value, 2^bits − 1."""
        return 2**self.bit_depth - 1

    @property
    def dtype(self) -> type[np.unsignedinteger]:
        """NumPy type of a frame."""
        return np.uint8 if self.bit_depth == 8 else np.uint16

    @property
    def gain(self) -> float:
        """Gain in ADU per electron actually used."""
        if self.gain_adu_per_electron is not None:
            return self.gain_adu_per_electron
        return self.max_adu / self.full_well_electrons

    @property
    def frame_period_s(self) -> float:
        """1 / frame rate."""
        return 1.0 / self.frame_rate_Hz

    @property
    def blur_sigma_um(self) -> float:
        """σ of the Gaussian point spread: diffraction and defocus in quadrature."""
        focus = 0.21 * self.wavelength_um / self.numerical_aperture
        half_angle = math.asin(self.condenser_numerical_aperture / self.medium_refractive_index)
        defocus = 0.5 * abs(self.defocus_um) * math.tan(half_angle)
        return math.hypot(focus, defocus)


def pixel_centres_um(spec: CameraSpec) -> tuple[FloatArray, FloatArray]:
    """FOV coordinates of the pixel centres: x of each column (nx,), y of each row (ny,)."""
    (sx, sy), (nx, ny) = spec.pixel_size_um, spec.resolution_px
    x = (np.arange(nx, dtype=np.float64) + 0.5) * sx
    y = (np.arange(ny, dtype=np.float64) + 0.5) * sy
    return x, y


@functools.lru_cache(maxsize=8)
def illumination(spec: CameraSpec) -> FloatArray:
    """Relative illumination (1 at the FOV centre): a linear gradient at 30° and vignetting.

    Read-only, cached per spec.
    """
    x, y = pixel_centres_um(spec)
    u = 2.0 * x / spec.fov_um[0] - 1.0
    v = 2.0 * y / spec.fov_um[1] - 1.0
    amplitude = 0.5 * spec.illumination_nonuniformity
    gradient = math.cos(math.pi / 6) * u[None, :] + math.sin(math.pi / 6) * v[:, None]
    field = 1.0 + amplitude * gradient - amplitude * 0.5 * (u[None, :] ** 2 + v[:, None] ** 2)
    field.setflags(write=False)
    return field


def _patch(
    spec: CameraSpec, centre: FloatArray, half_um: float
) -> tuple[slice, slice, FloatArray, FloatArray] | None:
    """Rows/columns of the pixels within ``half_um`` of ``centre`` and their offsets from it."""
    x, y = pixel_centres_um(spec)
    (sx, sy), (nx, ny) = spec.pixel_size_um, spec.resolution_px
    i0, i1 = max(int((centre[0] - half_um) / sx), 0), min(int((centre[0] + half_um) / sx) + 2, nx)
    j0, j1 = max(int((centre[1] - half_um) / sy), 0), min(int((centre[1] + half_um) / sy) + 2, ny)
    if i0 >= i1 or j0 >= j1:
        return None
    return slice(j0, j1), slice(i0, i1), x[i0:i1] - centre[0], y[j0:j1] - centre[1]


def _add_bead(spec: CameraSpec, image: FloatArray, centre: FloatArray, radius: float) -> None:
    patch = _patch(spec, centre, 1.3 * radius)
    if patch is None:
        return
    rows, cols, dx, dy = patch
    r = np.hypot(dx[None, :], dy[:, None])
    ring = spec.bead_contrast * np.exp(
        -0.5 * ((r - _RING_RADIUS * radius) / (_RING_WIDTH * radius)) ** 2
    )
    edge = 0.5 * (1.0 - np.tanh((r - _RING_RADIUS * radius) / (0.5 * _RING_WIDTH * radius)))
    interior = _INTERIOR * spec.bead_contrast * edge
    spot = spec.bead_spot_contrast * np.exp(-0.5 * (r / (_SPOT_WIDTH * radius)) ** 2)
    image[rows, cols] += spot - ring - interior


def _object_shape(spec: CameraSpec, index: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Edge amplitudes (per harmonic) and texture wave vectors/phases of object ``index``."""
    rng = np.random.default_rng([spec.shape_seed, index])
    edge = spec.object_edge_roughness * rng.standard_normal(len(_EDGE_HARMONICS))
    directions = rng.uniform(0.0, 2 * np.pi, 3)
    wavenumbers = rng.uniform(0.4, 1.2, 3)  # rad/µm: a few µm per period
    waves = wavenumbers[:, None] * np.stack([np.cos(directions), np.sin(directions)], axis=1)
    return edge, waves, rng.uniform(0.0, 2 * np.pi, 3)


def _add_object(
    spec: CameraSpec,
    image: FloatArray,
    index: int,
    centre: FloatArray,
    semi_axes: FloatArray,
    angle: float,
) -> None:
    a, b = float(semi_axes[0]), float(semi_axes[1])
    roughness = 1.0 + 3.0 * abs(spec.object_edge_roughness)
    patch = _patch(spec, centre, max(a, b) * roughness + 3 * _RIM_WIDTH_UM)
    if patch is None:
        return
    rows, cols, dx, dy = patch
    c, s = math.cos(angle), math.sin(angle)
    u = c * dx[None, :] + s * dy[:, None]  # body frame
    v = -s * dx[None, :] + c * dy[:, None]
    r = np.hypot(u, v)
    phi = np.arctan2(v, u)
    boundary = a * b / np.sqrt((b * np.cos(phi)) ** 2 + (a * np.sin(phi)) ** 2)
    edge, waves, phases = _object_shape(spec, index)
    boundary = boundary * (
        1.0 + sum(e * np.cos(k * phi) for e, k in zip(edge, _EDGE_HARMONICS, strict=True))
    )
    inside = boundary - r  # > 0 inside, µm (radial, close to the normal distance)
    soft = 0.35 * min(spec.pixel_size_um)
    mask = 0.5 * (1.0 + np.tanh(inside / soft))
    texture = sum(np.cos(k[0] * u + k[1] * v + p) for k, p in zip(waves, phases, strict=True)) * (
        spec.object_texture / 3.0
    )
    rim = _RIM * np.exp(-0.5 * (inside / _RIM_WIDTH_UM) ** 2)
    image[rows, cols] -= spec.object_contrast * mask * (1.0 + texture + rim)


def transmission_reference(
    spec: CameraSpec,
    fingertip_position_fov_um: ArrayLike,
    bead_radius_um: ArrayLike,
    object_position_fov_um: ArrayLike,
    object_semi_axes_um: ArrayLike,
    object_angle_rad: ArrayLike,
) -> FloatArray:
    """Reference implementation of :func:`transmission` (NumPy over each patch, SciPy blur).

    The image model as written down; :func:`transmission` is tested against it.
    """
    beads = np.asarray(fingertip_position_fov_um, dtype=float).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(bead_radius_um, dtype=float), (len(beads),))
    centres = np.asarray(object_position_fov_um, dtype=float).reshape(-1, 2)
    axes = np.asarray(object_semi_axes_um, dtype=float).reshape(-1, 2)
    angles = np.broadcast_to(np.asarray(object_angle_rad, dtype=float), (len(centres),))
    image = np.ones(spec.shape)
    for index, (centre, semi, angle) in enumerate(zip(centres, axes, angles, strict=True)):
        _add_object(spec, image, index, centre, semi, float(angle))
    for centre, radius in zip(beads, radii, strict=True):
        _add_bead(spec, image, centre, float(radius))
    np.clip(image, _MIN_TRANSMISSION, None, out=image)
    sx, sy = spec.pixel_size_um
    sigma = spec.blur_sigma_um
    return ndimage.gaussian_filter(image, sigma=(sigma / sy, sigma / sx), mode="nearest")


def expose_reference(spec: CameraSpec, image: FloatArray, rng: np.random.Generator) -> NDArray:
    """Reference implementation of :func:`expose` (NumPy), which is tested against it."""
    mean = (spec.illumination_electrons_per_s * spec.exposure_s) * illumination(spec) * image
    np.clip(mean, 0.0, None, out=mean)
    variance = mean + spec.read_noise_electrons**2
    electrons = mean + np.sqrt(variance) * rng.standard_normal(mean.shape, dtype=np.float32)
    dim = mean < POISSON_EXACT_BELOW
    if dim.any():
        low = mean[dim]
        electrons[dim] = rng.poisson(low) + spec.read_noise_electrons * rng.standard_normal(
            low.shape
        )
    np.clip(electrons, 0.0, spec.full_well_electrons, out=electrons)
    adu = np.rint(spec.gain * electrons + spec.black_level_adu)
    return np.clip(adu, 0, spec.max_adu).astype(spec.dtype)


def render_reference(
    spec: CameraSpec,
    fingertip_position_fov_um: ArrayLike,
    bead_radius_um: ArrayLike,
    object_position_fov_um: ArrayLike,
    object_semi_axes_um: ArrayLike,
    object_angle_rad: ArrayLike,
    rng: np.random.Generator,
) -> NDArray:
    """Reference implementation of :func:`render`: :func:`transmission_reference` exposed by
    :func:`expose_reference` (same arguments; 10–18× slower, ``benchmarks/camera_bench.py``).
    """
    image = transmission_reference(
        spec,
        fingertip_position_fov_um,
        bead_radius_um,
        object_position_fov_um,
        object_semi_axes_um,
        object_angle_rad,
    )
    return expose_reference(spec, image, rng)


# -- the fast path -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Constants:
    """Per-spec constants of the fast path (arrays read-only)."""

    base: FloatArray  # electrons per pixel at T = 1, (ny, nx)
    mean0_32: NDArray[np.float32]  # mean electrons of the empty medium (base clipped at 0)
    sd0_32: NDArray[np.float32]  # their noise, √(mean0 + σ_r²) (computed in float64)
    dim0: bool  # whether some pixel of the empty medium is below POISSON_EXACT_BELOW
    params: FloatArray  # image model (camera_kernels.P_*)
    noise: FloatArray  # exposure (noise_kernels.N_*)
    wx: FloatArray  # blur kernel along x (columns)
    wy: FloatArray  # blur kernel along y (rows)
    wx32: NDArray[np.float32]  # the same in float32, for the render's single-precision image
    wy32: NDArray[np.float32]


def _blur_kernel(sigma_px: float) -> FloatArray:
    """The weights SciPy's ``gaussian_filter1d`` uses for ``sigma_px``: its impulse response."""
    reach = int(4.0 * sigma_px + 0.5) + 2
    impulse = np.zeros(2 * reach + 1)
    impulse[reach] = 1.0
    weights = ndimage.gaussian_filter1d(impulse, sigma_px, mode="constant")
    support = np.flatnonzero(weights)
    weights = weights[support[0] : support[-1] + 1]
    if len(weights) % 2 == 0 or not np.array_equal(weights, weights[::-1]):
        raise AssertionError("blur kernel: expected a symmetric kernel of odd length")
    return weights


@functools.lru_cache(maxsize=8)
def _constants(spec: CameraSpec) -> _Constants:
    """The fast path's constants of ``spec`` (cached)."""
    sx, sy = spec.pixel_size_um
    params = np.zeros(common.N_PARAMS)
    params[common.P_SX], params[common.P_SY] = sx, sy
    params[common.P_RING_RADIUS], params[common.P_RING_WIDTH] = _RING_RADIUS, _RING_WIDTH
    params[common.P_INTERIOR], params[common.P_SPOT_WIDTH] = _INTERIOR, _SPOT_WIDTH
    params[common.P_BEAD_CONTRAST] = spec.bead_contrast
    params[common.P_SPOT_CONTRAST] = spec.bead_spot_contrast
    params[common.P_RIM_WIDTH], params[common.P_RIM] = _RIM_WIDTH_UM, _RIM
    params[common.P_OBJECT_CONTRAST] = spec.object_contrast
    params[common.P_TEXTURE3] = spec.object_texture / 3.0
    params[common.P_SOFT] = 0.35 * min(spec.pixel_size_um)
    params[common.P_ROUGHNESS] = 1.0 + 3.0 * abs(spec.object_edge_roughness)
    params[common.P_MIN_TRANSMISSION] = _MIN_TRANSMISSION
    noise = np.zeros(noise_kernels.N_NOISE)
    noise[noise_kernels.N_READ2] = spec.read_noise_electrons**2
    noise[noise_kernels.N_FULL_WELL] = spec.full_well_electrons
    noise[noise_kernels.N_GAIN], noise[noise_kernels.N_BLACK] = spec.gain, spec.black_level_adu
    noise[noise_kernels.N_MAX_ADU] = spec.max_adu
    noise[noise_kernels.N_POISSON_BELOW] = POISSON_EXACT_BELOW
    base = (spec.illumination_electrons_per_s * spec.exposure_s) * illumination(spec)
    mean0 = base if base.min() >= 0.0 else np.clip(base, 0.0, None)
    sd0 = np.sqrt(mean0 + spec.read_noise_electrons**2)
    sigma = spec.blur_sigma_um
    wx, wy = _blur_kernel(sigma / sx), _blur_kernel(sigma / sy)
    constants = _Constants(
        base=base,
        mean0_32=mean0.astype(np.float32),
        sd0_32=sd0.astype(np.float32),
        dim0=bool(mean0.min() < POISSON_EXACT_BELOW),
        params=params,
        noise=noise,
        wx=wx,
        wy=wy,
        wx32=wx.astype(np.float32),
        wy32=wy.astype(np.float32),
    )
    for array in (base, constants.mean0_32, constants.sd0_32, params, noise, constants.wx,
                  constants.wy, constants.wx32, constants.wy32):  # fmt: skip
        array.setflags(write=False)
    return constants


@functools.lru_cache(maxsize=64)
def _object_shapes(spec: CameraSpec, count: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`_object_shape` of objects 0 … count − 1, stacked: (O, 3), (O, 3, 2), (O, 3)."""
    shapes = [_object_shape(spec, index) for index in range(count)]
    edges = np.array([s[0] for s in shapes]).reshape(count, len(_EDGE_HARMONICS))
    waves = np.array([s[1] for s in shapes]).reshape(count, 3, 2)
    phases = np.array([s[2] for s in shapes]).reshape(count, 3)
    for array in (edges, waves, phases):
        array.setflags(write=False)
    return edges, waves, phases


_SCRATCH = threading.local()


def _take_scratch(shape: tuple[int, int], dtype: type[np.floating] = np.float64) -> NDArray:
    """A zero image of ``shape`` and ``dtype`` for this thread (handed back by
    :func:`_give_scratch`).

    One of each dtype is kept per thread and taken out while in use, so a call that fails
    half-way leaves no dirty buffer behind: the next call allocates a fresh one.
    """
    name = f"image_{np.dtype(dtype).name}"
    image = getattr(_SCRATCH, name, None)
    setattr(_SCRATCH, name, None)
    if image is None or image.shape != shape:
        image = np.zeros(shape, dtype=dtype)
    return image


def _give_scratch(image: NDArray) -> None:
    setattr(_SCRATCH, f"image_{image.dtype.name}", image)


_Bodies = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


def _per_body(values: FloatArray, count: int) -> FloatArray | None:
    """``values`` as a contiguous (count,) array (a scalar is repeated); None if it cannot be."""
    if values.shape == (count,):
        return np.ascontiguousarray(values)
    if values.ndim == 0:
        return np.full(count, float(values))
    try:
        return np.ascontiguousarray(np.broadcast_to(values, (count,)))
    except ValueError:
        return None


def _bodies(
    fingertip_position_fov_um: ArrayLike,
    bead_radius_um: ArrayLike,
    object_position_fov_um: ArrayLike,
    object_semi_axes_um: ArrayLike,
    object_angle_rad: ArrayLike,
) -> _Bodies | None:
    """The bodies as contiguous float arrays, or None where the reference must decide.

    None for what the fast path does not reproduce: non-finite values (the reference raises
    or draws NaN), non-positive radii or semi-axes, mismatched lengths (the reference raises).
    """
    beads = np.ascontiguousarray(np.asarray(fingertip_position_fov_um, dtype=float).reshape(-1, 2))
    centres = np.ascontiguousarray(np.asarray(object_position_fov_um, dtype=float).reshape(-1, 2))
    axes = np.ascontiguousarray(np.asarray(object_semi_axes_um, dtype=float).reshape(-1, 2))
    radii = _per_body(np.asarray(bead_radius_um, dtype=float), len(beads))
    angles = _per_body(np.asarray(object_angle_rad, dtype=float), len(centres))
    if radii is None or angles is None or len(axes) != len(centres):
        return None
    if not kernels.valid_bodies(beads, radii, centres, axes, angles):
        return None
    return beads, radii, centres, axes, angles


def _sparse_transmission(
    spec: CameraSpec, bodies: _Bodies, scratch: NDArray
) -> tuple[IntArray, IntArray, IntArray]:
    """``T − 1`` into ``scratch`` on the spans returned (see ``transmission_kernel``), in the
    precision of ``scratch`` (float64, or float32: ``camera_kernels32``)."""
    beads, radii, centres, axes, angles = bodies
    constants = _constants(spec)
    edges, waves, phases = _object_shapes(spec, len(centres))
    single = scratch.dtype == np.float32
    return kernels.transmission_kernel(
        scratch, beads, radii, centres, axes, angles, edges, waves, phases, constants.params,
        constants.wx32 if single else constants.wx, constants.wy32 if single else constants.wy,
    )  # fmt: skip


_PCG64_MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341
_WORD = (1 << 64) - 1
_STATE = (1 << 128) - 1


def _generator_chains(rng: np.random.Generator) -> NDArray[np.uint64] | None:
    """The kernels' view of a PCG64 generator (``noise_kernels.G_*``); None for others.

    Four states, 1 to 4 steps ahead (PCG64 steps, then outputs), and the 4-step jump
    ``s → M⁴ s + (M³ + M² + M + 1) c`` of its LCG ``s → M s + c`` (mod 2¹²⁸).
    """
    generator = rng.bit_generator
    if type(generator) is not np.random.PCG64 or not noise_kernels.ZIGGURAT_TABLES:
        return None
    state = generator.state["state"]
    value, increment = state["state"], state["inc"]
    m = _PCG64_MULTIPLIER
    words = []
    for _ in range(4):
        value = (value * m + increment) & _STATE
        words += [value >> 64, value & _WORD]
    jump_m = pow(m, 4, 1 << 128)
    jump_c = (increment * (m**3 + m**2 + m + 1)) & _STATE
    words += [jump_m >> 64, jump_m & _WORD, jump_c >> 64, jump_c & _WORD]
    return np.array(words, dtype=np.uint64)


def _advance_generator(rng: np.random.Generator, words: int) -> None:
    """Advance ``rng`` past the ``words`` 64-bit outputs the kernel drew, as
    ``rng.bit_generator.random_raw(words)`` would (NumPy's buffered 32-bit half is kept)."""
    generator = rng.bit_generator
    buffered = generator.state
    generator.advance(words)
    state = generator.state
    state["has_uint32"], state["uinteger"] = buffered["has_uint32"], buffered["uinteger"]
    generator.state = state


_NO_NORMALS = np.zeros((0, 0), dtype=np.float32)
_NO_SPANS = np.zeros((0, 0), dtype=np.int64)
_NO_COUNTS = np.zeros(0, dtype=np.int64)
_NO_CHAINS = np.zeros(noise_kernels.G_SIZE, dtype=np.uint64)


def _expose_fast(
    spec: CameraSpec,
    image: FloatArray,
    spans: tuple[IntArray, IntArray, IntArray] | None,
    rng: np.random.Generator,
) -> tuple[NDArray, int]:
    """Frame and number of dim pixels (their shot noise still to be made Poisson).

    ``image`` is ``T`` (``spans`` None) or ``T − 1`` on the spans (set back to zero).
    """
    constants = _constants(spec)
    frame = np.empty(spec.shape, dtype=spec.dtype)
    chains = _generator_chains(rng)
    normals = _NO_NORMALS
    if chains is None:
        normals = rng.standard_normal(spec.shape, dtype=np.float32)
    starts, ends, counts = spans if spans is not None else (_NO_SPANS, _NO_SPANS, _NO_COUNTS)
    dim, words = noise_kernels.expose_kernel(
        frame, constants.base, constants.mean0_32, constants.sd0_32, image, spans is not None,
        starts, ends, counts, normals, _NO_CHAINS if chains is None else chains,
        constants.noise,
    )  # fmt: skip
    if chains is not None:
        _advance_generator(rng, words)
    if spans is not None and constants.dim0:  # the kernel counts dim pixels in the spans only
        dim += 1
    return frame, dim


def _poisson_where_dim(
    spec: CameraSpec, frame: NDArray, image: FloatArray, rng: np.random.Generator
) -> None:
    """Redraw the pixels below :data:`POISSON_EXACT_BELOW` electrons as the reference does."""
    mean = _constants(spec).base * image
    np.clip(mean, 0.0, None, out=mean)
    dim = mean < POISSON_EXACT_BELOW
    low = mean[dim]
    electrons = rng.poisson(low) + spec.read_noise_electrons * rng.standard_normal(low.shape)
    np.clip(electrons, 0.0, spec.full_well_electrons, out=electrons)
    adu = np.rint(spec.gain * electrons + spec.black_level_adu)
    frame[dim] = np.clip(adu, 0, spec.max_adu).astype(spec.dtype)


def transmission(
    spec: CameraSpec,
    fingertip_position_fov_um: ArrayLike,
    bead_radius_um: ArrayLike,
    object_position_fov_um: ArrayLike,
    object_semi_axes_um: ArrayLike,
    object_angle_rad: ArrayLike,
    *,
    single: bool = False,
) -> FloatArray:
    """The noise-free image of the bodies, blurred by the optics: 1 where the medium is empty.

    Arguments as for :func:`render`. Returns an array of shape ``spec.shape``; equal to
    :func:`transmission_reference` to ~1e-14 (compiled, evaluated only near the bodies). With
    ``single`` the bodies and the blur are computed in float32 as :func:`render` computes the
    image it exposes (``vision/camera_kernels32.py``): within :data:`RENDER_T_TOLERANCE` of
    the reference, returned as float64.
    """
    bodies = _bodies(fingertip_position_fov_um, bead_radius_um, object_position_fov_um,
                     object_semi_axes_um, object_angle_rad)  # fmt: skip
    if bodies is None:
        return transmission_reference(spec, fingertip_position_fov_um, bead_radius_um,
                                      object_position_fov_um, object_semi_axes_um,
                                      object_angle_rad)  # fmt: skip
    scratch = _take_scratch(spec.shape, np.float32 if single else np.float64)
    image = kernels.dense_transmission(scratch, *_sparse_transmission(spec, bodies, scratch))
    _give_scratch(scratch)
    return image


def expose(spec: CameraSpec, image: FloatArray, rng: np.random.Generator) -> NDArray:
    """Turn a transmission image into a recorded frame: shot and read noise, saturation, ADC.

    Photo-electrons: mean ``N = rate × exposure × illumination × T`` per pixel. Shot noise is
    Poisson. Above :data:`POISSON_EXACT_BELOW` electrons it is drawn, with the Gaussian read
    noise σ_r, from the Gaussian of the same mean and variance ``N + σ_r²``: the two laws differ
    only from the third cumulant on (skewness ``N / (N + σ_r²)^{3/2}`` ≤ 0.023), and their
    distribution functions by at most 0.0016 at 1000 electrons, 0.0006 at 12 000 (the paper's
    illumination) — less than the 0.0025 that a Kolmogorov–Smirnov test on a whole 640 × 480
    frame could detect at the 5 % level. Below, the pixels are redrawn from the exact Poisson
    law plus read noise. Then saturation at the full well, gain, black level, rounding to the
    nearest integer and the range of the bit depth.

    The law of :func:`expose_reference`, not its draws. With a PCG64 generator (NumPy's
    default) the normals come from its outputs in compiled code — NumPy's float32 ziggurat,
    pixel by pixel (``vision/noise_kernels.py: _row_normals``) — and ``rng`` is advanced past
    the words used, as ``rng.bit_generator.random_raw`` would; with another bit generator they
    are ``rng.standard_normal(spec.shape, dtype=np.float32)``, the reference's draws. The
    arithmetic is float32: about one pixel in 10⁴ may round to the neighbouring grey level.
    Dim pixels then draw ``rng.poisson`` and ``rng.standard_normal`` as in the reference.
    """
    data = np.asarray(image)
    if data.dtype != np.float64 or data.shape != spec.shape or not data.flags.c_contiguous:
        return expose_reference(spec, image, rng)
    frame, dim = _expose_fast(spec, data, None, rng)
    if dim:
        _poisson_where_dim(spec, frame, data, rng)
    return frame


def render(
    spec: CameraSpec,
    fingertip_position_fov_um: ArrayLike,
    bead_radius_um: ArrayLike,
    object_position_fov_um: ArrayLike,
    object_semi_axes_um: ArrayLike,
    object_angle_rad: ArrayLike,
    rng: np.random.Generator,
) -> NDArray:
    """One bright-field frame of the FOV: :func:`transmission` exposed by :func:`expose`.

    Computed in compiled code, near the bodies only, the image in single precision
    (``transmission(..., single=True)``): ≈ 1.6 ms for the paper's scenes at 640 × 480 px
    (``benchmarks/camera_bench.py``). Its noise-free part is :func:`render_reference`'s to
    :data:`RENDER_T_TOLERANCE` and its noise has the same law,
    drawn as described in :func:`expose` (with another bit generator than PCG64 the frame is
    the reference's but for about one pixel in 10⁴, one grey level apart).

    Parameters
    ----------
    spec
        Camera and optics.
    fingertip_position_fov_um
        Bead centres in the FOV frame, (F, 2).
    bead_radius_um
        Bead radius, scalar or (F,).
    object_position_fov_um
        Object centres in the FOV frame, (O, 2).
    object_semi_axes_um
        Semi-axes along each object's body axes, (O, 2).
    object_angle_rad
        Orientation of each object's body x axis, (O,).
    rng
        Source of the shot and read noise (the shapes come from ``spec.shape_seed``).

    Returns
    -------
    numpy.ndarray
        Frame of shape ``spec.shape`` (ny, nx), uint8 (8 bit) or uint16 (12 bit).
    """
    bodies = _bodies(fingertip_position_fov_um, bead_radius_um, object_position_fov_um,
                     object_semi_axes_um, object_angle_rad)  # fmt: skip
    if bodies is None:
        return render_reference(spec, fingertip_position_fov_um, bead_radius_um,
                                object_position_fov_um, object_semi_axes_um, object_angle_rad,
                                rng)  # fmt: skip
    scratch = _take_scratch(spec.shape, np.float32)
    spans = _sparse_transmission(spec, bodies, scratch)
    frame, dim = _expose_fast(spec, scratch, spans, rng)
    _give_scratch(scratch)  # zero again: the exposure set its spans back
    if dim:  # rare (dim illumination or very dark bodies): the exact Poisson law for those,
        # from the float64 image (the draws Poisson makes depend on its mean, bit by bit)
        exact = _take_scratch(spec.shape)
        image = kernels.dense_transmission(exact, *_sparse_transmission(spec, bodies, exact))
        _give_scratch(exact)
        _poisson_where_dim(spec, frame, image, rng)
    return frame


def describe(spec: CameraSpec) -> str:
    """The spec as one line of JSON (for result files and TIFF descriptions)."""
    return json.dumps(dataclasses.asdict(spec))
