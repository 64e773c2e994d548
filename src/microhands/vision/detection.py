"""Locate beads and objects in a bright-field frame with sub-pixel precision (scikit-image).

The pipeline, per frame: median 3 ms for the paper's scene at 640 × 480 px on the 2-core
development machine, 5 ms right after rendering a frame (``benchmarks/detection_bench.py``).
Segmentation runs on the frame binned 2 × 2, which is 4× cheaper to label; every position is
then measured at full resolution inside the region's bounding box.

1. **Flatten the background**: block means (``background_block_px``) fitted by a quadratic
   surface with iterative outlier rejection (the bodies), the frame divided by it, so 1 is
   empty medium whatever the illumination's gradient and vignetting. A fitted
   :class:`Background` can be passed back in to skip the fit (the illumination does not move).
2. **Beads**: a latex bead focuses light into a bright central spot. Pixels above
   ``1 + spot_threshold`` are labelled; regions of a plausible size whose surroundings show the
   bead's dark ring (the minimum of the radial profile between 0.5 a and 1.15 a below
   ``1 − ring_threshold``) are beads, located by their intensity-weighted centroid with weights
   ``flat − 1 − spot_threshold`` (continuous at the region's edge, so free of pixel-locking).
3. **Objects**: pixels below ``1 − object_threshold`` with the bead discs (radius
   ``bead_mask_factor · a``) removed, holes filled, labelled. A dark *annulus* of a bead's size is
   a bead whose spot was missed (located by its centroid); a solid region of at least
   ``min_object_area_um2`` is an object, split by a distance-transform watershed when its
   shape shows two touching grains (it fills less than ``min_fill_ratio`` of its
   equal-moment ellipse). Its centre is the centroid of the region, its orientation
   and semi-axes those of the ellipse with the same second moments (orientation modulo π).

Positions in pixels are (x, y) = (column, row), with the centre of pixel (0, 0) at (0, 0);
:meth:`Detections.to_fov_um` turns them into the FOV frame of :mod:`microhands.vision.camera`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from skimage import segmentation
from skimage.feature import peak_local_max

from microhands.vision.background import Background, bin2, binned_surface, fit_binned
from microhands.vision.camera import CameraSpec

FloatArray = NDArray[np.float64]

DEFAULT_PIXEL_SIZE_UM = CameraSpec().pixel_size_um


@dataclass(frozen=True, kw_only=True, slots=True)
class DetectorSpec:
    """What the detector assumes about the image.

    Parameters
    ----------
    pixel_size_um
        (s_x, s_y) in the sample plane.
    bead_radius_um
        Radius a of the beads.
    spot_threshold
        A bead's central spot is brighter than ``1 + spot_threshold`` (flattened units).
    ring_threshold
        A bead's ring is darker than ``1 − ring_threshold``.
    object_threshold
        Objects are darker than ``1 − object_threshold``.
    bead_mask_factor
        Bead discs of this many radii are removed before objects are segmented.
    min_object_area_um2
        Smallest dark region taken as an object.
    min_fill_ratio
        A dark region filling less than this fraction of its equal-moment ellipse (an ellipse
        fills 1, two touching equal discs 0.89) is split into touching objects.
    background_block_px
        Side of the blocks whose means fit the background.
    """

    pixel_size_um: tuple[float, float] = DEFAULT_PIXEL_SIZE_UM
    bead_radius_um: float = 2.5
    spot_threshold: float = 0.08
    ring_threshold: float = 0.12
    object_threshold: float = 0.15
    bead_mask_factor: float = 1.0
    min_object_area_um2: float = 5.0
    min_fill_ratio: float = 0.93
    background_block_px: int = 16

    def __post_init__(self) -> None:
        if min(self.pixel_size_um) <= 0 or self.bead_radius_um <= 0:
            raise ValueError("pixel_size_um, bead_radius_um: must be > 0")
        if self.background_block_px < 2:
            raise ValueError("background_block_px: must be >= 2")

    @property
    def bead_radius_px(self) -> float:
        """Bead radius in (mean) pixels."""
        return self.bead_radius_um / math.sqrt(self.pixel_size_um[0] * self.pixel_size_um[1])


@dataclass(frozen=True, kw_only=True, slots=True)
class FovDetections:
    """Detections in the FOV frame (µm): what the tracker consumes.

    Parameters
    ----------
    bead_position_um
        (N, 2) bead centres.
    object_position_um
        (M, 2) object centres.
    object_angle_rad
        (M,) orientation of each object's major axis, in [−π/2, π/2).
    object_semi_axes_um
        (M, 2) semi-axes (major, minor) of the equal-moment ellipse.
    """

    bead_position_um: FloatArray
    object_position_um: FloatArray
    object_angle_rad: FloatArray
    object_semi_axes_um: FloatArray


@dataclass(frozen=True, kw_only=True, slots=True)
class Detections:
    """What one frame shows, in pixels.

    Parameters
    ----------
    bead_positions_px
        (N, 2) bead centres (x, y).
    object_positions_px
        (M, 2) object centres (x, y).
    object_angles_rad
        (M,) orientation of the major axis from the x (column) axis towards y (rows), in
        [−π/2, π/2).
    object_axes_px
        (M, 2) semi-axes (major, minor) of the ellipse with the region's second moments.
    """

    bead_positions_px: FloatArray
    object_positions_px: FloatArray
    object_angles_rad: FloatArray
    object_axes_px: FloatArray

    def to_fov_um(self, pixel_size_um: tuple[float, float] | CameraSpec) -> FovDetections:
        """The detections in the FOV frame, exact also for non-square pixels."""
        if isinstance(pixel_size_um, CameraSpec):
            pixel_size_um = pixel_size_um.pixel_size_um
        scale = np.asarray(pixel_size_um, dtype=float)
        angles, axes = _rescale_ellipses(self.object_angles_rad, self.object_axes_px, scale)
        return FovDetections(
            bead_position_um=(self.bead_positions_px + 0.5) * scale,
            object_position_um=(self.object_positions_px + 0.5) * scale,
            object_angle_rad=angles,
            object_semi_axes_um=axes,
        )


def _wrap_half_turn(angle: FloatArray) -> FloatArray:
    """Angles modulo π in [−π/2, π/2)."""
    return (angle + np.pi / 2) % np.pi - np.pi / 2


def ellipses_of(
    cxx: FloatArray, cxy: FloatArray, cyy: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Orientations and semi-axes (major, minor) of the ellipses with covariances
    ``[[cxx, cxy], [cxy, cyy]]`` (arrays of one shape): the angle ½ atan2(2 cxy, cxx − cyy)
    wrapped to [−π/2, π/2), the semi-axes twice the square roots of the eigenvalues."""
    angle = _wrap_half_turn(0.5 * np.arctan2(2 * cxy, cxx - cyy))
    root = np.hypot(0.5 * (cxx - cyy), cxy)
    major = 2 * np.sqrt(np.maximum(0.5 * (cxx + cyy) + root, 0.0))
    minor = 2 * np.sqrt(np.maximum(0.5 * (cxx + cyy) - root, 0.0))
    return angle, major, minor


def _ellipse_of(cov: FloatArray) -> tuple[float, float, float]:
    """Orientation and semi-axes (major, minor) of the ellipse with covariance ``cov``."""
    angle, major, minor = ellipses_of(*(np.asarray(cov[k], dtype=float) for k in
                                        ((0, 0), (0, 1), (1, 1))))  # fmt: skip
    return float(angle), float(major), float(minor)


def _rescale_ellipses(
    angles: FloatArray, axes: FloatArray, scale: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Ellipses (angle, semi-axes) in pixels → µm through the covariance ``S C S``:
    C = R diag(major²/4, minor²/4) Rᵀ, S = diag(s_x, s_y)."""
    angles = np.asarray(angles, dtype=float).reshape(-1)
    axes = np.asarray(axes, dtype=float).reshape(-1, 2)
    c, s = np.cos(angles), np.sin(angles)
    major2, minor2 = axes[:, 0] ** 2 / 4, axes[:, 1] ** 2 / 4
    cxx = (c * c * major2 + s * s * minor2) * scale[0] ** 2
    cxy = c * s * (major2 - minor2) * (scale[0] * scale[1])
    cyy = (s * s * major2 + c * c * minor2) * scale[1] ** 2
    out_angles, major, minor = ellipses_of(cxx, cxy, cyy)
    return out_angles, np.stack([major, minor], axis=1)


class _Frame:
    """A frame at full resolution and binned 2 × 2, both flattened by the same background."""

    def __init__(self, image: NDArray, background: Background | None, block_px: int) -> None:
        self.image = image
        small = bin2(image)
        if background is None or background.shape != image.shape:
            background = fit_binned(small, block_px, image.shape)
        self.background = background
        self.small = small / binned_surface(background, small.shape)

    def flat(self, rows: slice, cols: slice) -> NDArray[np.float32]:
        """Flattened full-resolution pixels of a block."""
        return self.image[rows, cols].astype(np.float32) / self.background.at(rows, cols)

    def box(self, region: tuple[slice, slice], pad: int) -> tuple[slice, slice]:
        """Full-resolution block covering a binned region's bounding box, padded."""
        ny, nx = self.image.shape
        rows, cols = region
        return (
            slice(max(2 * rows.start - pad, 0), min(2 * rows.stop + pad, ny)),
            slice(max(2 * cols.start - pad, 0), min(2 * cols.stop + pad, nx)),
        )


def _support(
    labels: NDArray, index: int, region: tuple[slice, slice], box: tuple[slice, slice], grow: int
) -> NDArray[np.bool_]:
    """A binned region upsampled into its full-resolution ``box`` and grown by ``grow`` px."""
    rows, cols = region
    local = np.repeat(np.repeat(labels[region] == index, 2, axis=0), 2, axis=1)
    canvas = np.zeros((box[0].stop - box[0].start, box[1].stop - box[1].start), dtype=bool)
    r0, c0 = 2 * rows.start - box[0].start, 2 * cols.start - box[1].start
    h, w = min(local.shape[0], canvas.shape[0] - r0), min(local.shape[1], canvas.shape[1] - c0)
    canvas[r0 : r0 + h, c0 : c0 + w] = local[:h, :w]
    return ndimage.maximum_filter(canvas, size=2 * grow + 1) if grow else canvas


def _ring_minimum(flat: NDArray, centres_xy: FloatArray, radius_px: float) -> FloatArray:
    """Minimum over 0.5–1.15 a of each candidate's mean radial profile (one sampling call)."""
    radii = radius_px * np.linspace(0.5, 1.15, 14)
    theta = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    dx = radii[:, None] * np.cos(theta)[None, :]
    dy = radii[:, None] * np.sin(theta)[None, :]
    rows = centres_xy[:, 1, None, None] + dy[None]
    cols = centres_xy[:, 0, None, None] + dx[None]
    samples = ndimage.map_coordinates(flat, [rows.ravel(), cols.ravel()], order=1, mode="nearest")
    profile = samples.reshape(len(centres_xy), len(radii), len(theta)).mean(axis=2)
    return profile.min(axis=1)


def _find_beads(frame: _Frame, spec: DetectorSpec) -> FloatArray:
    """Bead centres (x, y) in full-resolution px from their bright spots, checked by their rings."""
    a = spec.bead_radius_px
    threshold = np.float32(1.0 + spec.spot_threshold)
    labels, _ = ndimage.label(frame.small > threshold)
    smallest, largest = (0.05 * a) ** 2 * np.pi / 4, (0.7 * a) ** 2 * np.pi / 4
    found = []
    for index, region in enumerate(ndimage.find_objects(labels), start=1):
        if region is None:
            continue
        area = np.count_nonzero(labels[region] == index)
        if not smallest <= area <= largest:
            continue
        box = frame.box(region, pad=3)
        weights = np.maximum(frame.flat(*box) - threshold, 0)  # the box holds one spot
        total = weights.sum(dtype=np.float64)
        if total <= 0:
            continue
        rows = np.arange(box[0].start, box[0].stop)
        cols = np.arange(box[1].start, box[1].stop)
        x = (weights.sum(axis=0, dtype=np.float64) @ cols) / total
        y = (weights.sum(axis=1, dtype=np.float64) @ rows) / total
        found.append((x, y))
    if not found:
        return np.empty((0, 2))
    centres = np.asarray(found, dtype=float)
    ring = _ring_minimum(frame.small, (centres - 0.5) / 2, a / 2)
    return centres[ring < 1.0 - spec.ring_threshold]


def _remove_discs(
    mask: NDArray, centres_xy: FloatArray, radius_px: float, origin: tuple[int, int] = (0, 0)
) -> None:
    """Clear, in place, the pixels within ``radius_px`` of each centre.

    ``origin`` is the (row, col) of ``mask[0, 0]`` in the coordinates of the centres.
    """
    ny, nx = mask.shape
    reach = math.ceil(radius_px) + 1
    local = np.asarray(centres_xy, dtype=float).reshape(-1, 2) - (origin[1], origin[0])
    near = np.all((local > -reach) & (local < (nx + reach, ny + reach)), axis=1)
    for x, y in local[near]:
        i0, i1 = max(int(x) - reach, 0), min(int(x) + reach + 1, nx)
        j0, j1 = max(int(y) - reach, 0), min(int(y) + reach + 1, ny)
        if i0 >= i1 or j0 >= j1:
            continue
        dx = np.arange(i0, i1) - x
        dy = np.arange(j0, j1) - y
        mask[j0:j1, i0:i1] &= dx[None, :] ** 2 + dy[:, None] ** 2 > radius_px**2


def _fill_holes(mask: NDArray) -> NDArray:
    """``mask`` with every background component that does not reach the border filled."""
    background, count = ndimage.label(~mask)
    if count == 0:
        return mask
    border = np.zeros(count + 1, dtype=bool)
    for edge in (background[0], background[-1], background[:, 0], background[:, -1]):
        border[edge] = True
    border[0] = True
    return mask | ~border[background]


def _moments(image: NDArray, offset: tuple[int, int]) -> tuple[float, float, FloatArray]:
    """Centroid (x, y) and covariance of the pixels of a boolean image at ``offset`` (row, col)."""
    weights = image.astype(np.float64)
    y = np.arange(image.shape[0]) + float(offset[0])
    x = np.arange(image.shape[1]) + float(offset[1])
    area = weights.sum()
    column_sums, row_sums = weights.sum(axis=0), weights.sum(axis=1)
    mx, my = column_sums @ x / area, row_sums @ y / area
    dx, dy = x - mx, y - my
    cxx, cyy = column_sums @ (dx * dx) / area, row_sums @ (dy * dy) / area
    cxy = dy @ weights @ dx / area
    cov = np.array([[cxx, cxy], [cxy, cyy]])
    return float(mx), float(my), cov + np.eye(2) / 12.0  # + the pixel's own extent


def _split(image: NDArray, min_distance: int) -> list[NDArray]:
    """Split a region of touching grains along the watershed of its distance transform."""
    distance = ndimage.distance_transform_edt(image)
    peaks = peak_local_max(
        distance, min_distance=min_distance, threshold_rel=0.6, exclude_border=False
    )
    if len(peaks) < 2:
        return [image]
    markers = np.zeros(image.shape, dtype=np.int32)
    markers[tuple(peaks.T)] = np.arange(1, len(peaks) + 1)
    parts = segmentation.watershed(-distance, markers, mask=image)
    return [parts == k for k in range(1, len(peaks) + 1)]


def _find_dark(
    frame: _Frame, beads: FloatArray, spec: DetectorSpec
) -> tuple[list[tuple[float, float]], list[tuple[float, float, FloatArray]]]:
    """Beads seen by their ring only, and objects (centre and covariance, full-resolution px)."""
    a = spec.bead_radius_px
    threshold = np.float32(1.0 - spec.object_threshold)
    dark = frame.small < threshold
    _remove_discs(dark, (beads - 0.5) / 2, spec.bead_mask_factor * a / 2)
    labels, _ = ndimage.label(dark)
    min_area = spec.min_object_area_um2 / (spec.pixel_size_um[0] * spec.pixel_size_um[1])
    ring_beads: list[tuple[float, float]] = []
    objects: list[tuple[float, float, FloatArray]] = []
    for index, region in enumerate(ndimage.find_objects(labels), start=1):
        if region is None:
            continue
        mine = labels[region] == index
        area = 4 * np.count_nonzero(mine)
        filled = 4 * np.count_nonzero(_fill_holes(mine))
        if filled > 1.3 * area and (0.6 * a) ** 2 * np.pi < filled < (1.25 * a) ** 2 * np.pi:
            rows, cols = np.nonzero(mine)  # a bead whose spot was missed: its ring's centre
            ring_beads.append((2 * (cols.mean() + region[1].start) + 0.5,
                               2 * (rows.mean() + region[0].start) + 0.5))  # fmt: skip
            continue
        if filled < min_area:
            continue
        box = frame.box(region, pad=3)
        part = (frame.flat(*box) < threshold) & _support(labels, index, region, box, grow=2)
        _remove_discs(part, beads, spec.bead_mask_factor * a, (box[0].start, box[1].start))
        part = _fill_holes(part)
        offset = (box[0].start, box[1].start)
        x, y, cov = _moments(part, offset)
        _, major, minor = _ellipse_of(cov)
        parts = [part]
        if part.sum() < spec.min_fill_ratio * np.pi * major * minor and part.sum() > 2 * min_area:
            parts = _split(part, max(3, int(0.5 * math.sqrt(min_area / np.pi))))
        if len(parts) == 1:
            objects.append((x, y, cov))
            continue
        objects.extend(_moments(p, offset) for p in parts if p.sum() >= min_area)
    return ring_beads, objects


def detect(
    frame: NDArray, spec: DetectorSpec | None = None, background: Background | None = None
) -> Detections:
    """Find the beads and objects in one frame.

    Parameters
    ----------
    frame
        2-D grey image (any integer or float type), rows = y.
    spec
        Detector settings; default: the paper's beads on the default camera.
    background
        Illumination fitted earlier (:func:`fit_background`); ``None`` fits this frame's.

    Returns
    -------
    Detections
        Beads and objects in pixels, in no particular order.
    """
    spec = spec or DetectorSpec()
    image = np.asarray(frame)
    if image.ndim != 2 or min(image.shape) < 4:
        raise ValueError(f"frame: expected a 2-D image (got shape {image.shape})")
    prepared = _Frame(image, background, spec.background_block_px)
    beads = _find_beads(prepared, spec)
    ring_beads, objects = _find_dark(prepared, beads, spec)
    if ring_beads:
        beads = np.concatenate([beads, np.asarray(ring_beads, dtype=float)])
    ellipses = [_ellipse_of(cov) for _, _, cov in objects]
    return Detections(
        bead_positions_px=beads.reshape(-1, 2),
        object_positions_px=np.asarray([(x, y) for x, y, _ in objects], dtype=float).reshape(-1, 2),
        object_angles_rad=np.asarray([e[0] for e in ellipses], dtype=float),
        object_axes_px=np.asarray([e[1:] for e in ellipses], dtype=float).reshape(-1, 2),
    )


def search_window(
    centres_px: FloatArray, reach_px: FloatArray, shape: tuple[int, int]
) -> tuple[slice, slice]:
    """The smallest window (rows, cols) of a frame of ``shape`` holding a disc of ``reach_px``
    around every centre (x, y), with an even corner (the 2 × 2 binning stays aligned)."""
    centres = np.asarray(centres_px, dtype=float).reshape(-1, 2)
    reach = np.broadcast_to(np.asarray(reach_px, dtype=float), (len(centres),))
    ny, nx = shape
    if len(centres) == 0:
        return slice(0, ny), slice(0, nx)
    x0 = max(int(np.floor((centres[:, 0] - reach).min())) // 2 * 2, 0)
    y0 = max(int(np.floor((centres[:, 1] - reach).min())) // 2 * 2, 0)
    x1 = min(int(np.ceil((centres[:, 0] + reach).max())) + 1, nx)
    y1 = min(int(np.ceil((centres[:, 1] + reach).max())) + 1, ny)
    y0, x0 = min(y0, (ny - 4) // 2 * 2), min(x0, (nx - 4) // 2 * 2)  # bodies past the edge
    return slice(y0, min(max(y1, y0 + 4), ny)), slice(x0, min(max(x1, x0 + 4), nx))


def detect_window(
    frame: NDArray, window: tuple[slice, slice], spec: DetectorSpec, background: Background
) -> Detections:
    """:func:`detect` on a window of ``frame`` only (a real-time loop that knows where the
    bodies are), with positions in the whole frame's pixels.

    The background fitted on the whole frame is re-expressed exactly on the window
    (:meth:`Background.cropped`); a body the window cuts is measured on its visible part, so
    the window must hold every body with a margin (:func:`search_window`).
    """
    rows, cols = window
    crop = np.asarray(frame)[rows, cols]
    local = background.cropped(rows.start, cols.start, crop.shape)
    found = detect(crop, spec, local)
    offset = np.array([cols.start, rows.start], dtype=float)
    return dataclasses.replace(
        found,
        bead_positions_px=found.bead_positions_px + offset,
        object_positions_px=found.object_positions_px + offset,
    )
