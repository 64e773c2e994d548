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
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from microhands.vision.tiff_stack import TiffStack as TiffStack
from microhands.vision.tiff_stack import read_tiff_stack as read_tiff_stack
from microhands.vision.tiff_stack import write_tiff_stack as write_tiff_stack

FloatArray = NDArray[np.float64]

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


def transmission(
    spec: CameraSpec,
    fingertip_position_fov_um: ArrayLike,
    bead_radius_um: ArrayLike,
    object_position_fov_um: ArrayLike,
    object_semi_axes_um: ArrayLike,
    object_angle_rad: ArrayLike,
) -> FloatArray:
    """The noise-free image of the bodies, blurred by the optics: 1 where the medium is empty.

    Arguments as for :func:`render`. Returns an array of shape ``spec.shape``.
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


def expose(spec: CameraSpec, image: FloatArray, rng: np.random.Generator) -> NDArray:
    """Turn a transmission image into a recorded frame: shot and read noise, saturation, ADC.

    Shot noise is Poisson; above :data:`POISSON_EXACT_BELOW` electrons per pixel it is drawn
    from its Gaussian limit (relative error of the variance < 1e-3), which is 3× faster.
    """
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


def render(
    spec: CameraSpec,
    fingertip_position_fov_um: ArrayLike,
    bead_radius_um: ArrayLike,
    object_position_fov_um: ArrayLike,
    object_semi_axes_um: ArrayLike,
    object_angle_rad: ArrayLike,
    rng: np.random.Generator,
) -> NDArray:
    """One bright-field frame of the FOV.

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
    image = transmission(
        spec,
        fingertip_position_fov_um,
        bead_radius_um,
        object_position_fov_um,
        object_semi_axes_um,
        object_angle_rad,
    )
    return expose(spec, image, rng)


def describe(spec: CameraSpec) -> str:
    """The spec as one line of JSON (for result files and TIFF descriptions)."""
    return json.dumps(dataclasses.asdict(spec))
