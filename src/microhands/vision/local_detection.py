"""Detection near known bodies: what a real-time loop does once it knows where everything is.

:func:`~microhands.vision.detection.detect` segments the whole frame (labelling, hole filling,
watershed splits): ~3 ms for the paper's scene on a 2-core machine, most of a 210 frames/s
camera's 4.76 ms period. A loop that tracked every body in the last frame knows where to look,
and :func:`detect_near` measures each body in a small window around where it was, in one
compiled pass (tens of µs per body, :mod:`benchmarks.live_bench`):

* **Beads**: inside a square of half-width ``0.7 a + margin`` around the last position, the
  intensity-weighted centroid of the flattened frame above ``1 + spot_threshold`` (the weights
  of :func:`~microhands.vision.detection.detect`), computed twice: the second time in a square
  of half-width ``0.7 a + 3 px`` around the first estimate, the box ``detect`` uses. Two beads
  cannot overlap, so for ``margin < 0.6 a`` no other bead's spot (within 0.7 a of its centre)
  reaches the window. No spot above the threshold: the bead is missed (the tracker decides).
* **Objects**: the pixels darker than ``1 − object_threshold`` inside the object's last
  equal-moment ellipse grown by the margin, less the discs of radius ``bead_mask_factor · a``
  around this frame's beads (as in ``detect``; a bead whose spot was not found is masked where
  it was); centre and orientation from their first and
  second moments (covariance + 1/12 px² for the pixels' own extent, as in ``detect``). Holes
  are not filled: the renderer's grains have none at the threshold, and the tests compare the
  result with ``detect`` and with the truth.

The windows are valid while bodies move less than the margin between frames and while no two
objects' grown ellipses meet (:func:`objects_apart`); otherwise a loop falls back to
``detect`` (the live loop does, :mod:`microhands.rig.live`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from microhands.vision.background import Background
from microhands.vision.detection import Detections, DetectorSpec, ellipses_of

FloatArray = NDArray[np.float64]

SPOT_REACH = 0.7
"""A bead's spot lies within this many radii of its centre (``detect``'s largest spot)."""


@numba.njit(cache=True, nogil=True)
def _spots(image, surface, centres, half_outer, half_inner, threshold, out):  # pragma: no cover
    """Two-pass weighted centroids of the spots near ``centres`` (x, y); ``out`` NaN if none."""
    ny, nx = image.shape
    for n in range(centres.shape[0]):
        cx, cy = centres[n, 0], centres[n, 1]
        out[n, 0], out[n, 1] = np.nan, np.nan
        for half in (half_outer, half_inner):
            ix, iy = math.floor(cx + 0.5), math.floor(cy + 0.5)
            x0, x1 = max(ix - half, 0), min(ix + half + 1, nx)
            y0, y1 = max(iy - half, 0), min(iy + half + 1, ny)
            total = sx = sy = 0.0
            for j in range(y0, y1):
                for i in range(x0, x1):
                    w = np.float32(image[j, i]) / surface[j, i] - threshold
                    if w > 0:
                        total += w
                        sx += w * i
                        sy += w * j
            if total <= 0:
                cx = np.nan
                break
            cx, cy = sx / total, sy / total
        if not math.isnan(cx):
            out[n, 0], out[n, 1] = cx, cy


@numba.njit(cache=True, nogil=True)
def _dark_moments(image, surface, centres, angles, axes, margin, threshold, beads, bead_r,
                  out):  # pragma: no cover  # fmt: skip
    """Pixel count, centroid and covariance of the dark pixels in each grown ellipse.

    A pixel (i, j) is in object m's grown ellipse when (u/a)² + (v/b)² ≤ 1, (u, v) its offset
    from the centre in the ellipse's axes. Along a row that is the interval of i between the
    roots of a quadratic; only the pixels from a pixel before the interval to a pixel after it
    are tested (with the same test; those a pixel or more inside both roots, where the sum is
    below 1 by at least 1/max(a, b)², need none), so the pixels counted are the same as testing the
    whole bounding square. A pixel is tested against the beads whose disc reaches its row only.
    """
    ny, nx = image.shape
    r2 = bead_r * bead_r
    row = np.empty(beads.shape[0], dtype=np.int64)  # the beads reaching the current row
    for m in range(centres.shape[0]):
        cx, cy = centres[m, 0], centres[m, 1]
        c, s = math.cos(angles[m]), math.sin(angles[m])
        a, b = axes[m, 0] + margin, axes[m, 1] + margin
        x0, x1 = max(int(cx - a) - 1, 0), min(int(cx + a) + 2, nx)
        y0, y1 = max(int(cy - a) - 1, 0), min(int(cy + a) + 2, ny)
        # (u/a)² + (v/b)² = p dx² + q dy dx + r dy² along a row (dy fixed)
        ia2, ib2 = 1.0 / (a * a), 1.0 / (b * b)
        p = c * c * ia2 + s * s * ib2
        q = 2.0 * c * s * (ia2 - ib2)
        r = s * s * ia2 + c * c * ib2
        count = sx = sy = sxx = sxy = syy = 0.0
        for j in range(y0, y1):
            n_row = 0  # the beads whose disc reaches this row: (j − b_y)² ≤ r²
            for k in range(beads.shape[0]):
                if (j - beads[k, 1]) ** 2 <= r2:
                    row[n_row] = k
                    n_row += 1
            dy = j - cy
            vertex = -0.5 * q * dy / p
            half = math.sqrt(max(vertex * vertex - (r * dy * dy - 1.0) / p, 0.0))
            i0 = max(math.floor(cx + vertex - half) - 1, x0)
            i1 = min(math.ceil(cx + vertex + half) + 2, x1)
            # a pixel one or more pixels inside both roots: the sum below 1 by p ≥ 1/max(a, b)²
            inner0 = math.ceil(cx + vertex - half) + 1
            inner1 = math.floor(cx + vertex + half) - 1
            for i in range(i0, i1):
                if i < inner0 or i > inner1:
                    dx = i - cx
                    u, v = dx * c + dy * s, -dx * s + dy * c
                    if (u / a) ** 2 + (v / b) ** 2 > 1.0:
                        continue
                if np.float32(image[j, i]) / surface[j, i] >= threshold:
                    continue
                inside_bead = False
                for n in range(n_row):
                    k = row[n]
                    if (i - beads[k, 0]) ** 2 + (j - beads[k, 1]) ** 2 <= r2:
                        inside_bead = True
                        break
                if inside_bead:
                    continue
                count += 1.0
                sx += i
                sy += j
                sxx += i * i
                sxy += i * j
                syy += j * j
        out[m, 0] = count
        if count > 0:
            mx, my = sx / count, sy / count
            out[m, 1], out[m, 2] = mx, my
            out[m, 3] = sxx / count - mx * mx + 1.0 / 12.0
            out[m, 4] = sxy / count - mx * my
            out[m, 5] = syy / count - my * my + 1.0 / 12.0


def objects_apart(centres_px: FloatArray, axes_px: FloatArray, margin_px: float) -> bool:
    """Whether no two objects' grown ellipses can meet (their bounding circles are apart)."""
    centres = np.asarray(centres_px, dtype=float).reshape(-1, 2)
    if len(centres) < 2:
        return True
    reach = np.asarray(axes_px, dtype=float).reshape(-1, 2)[:, 0] + margin_px
    distance = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    limit = reach[:, None] + reach[None]
    np.fill_diagonal(distance, np.inf)
    return bool(np.all(distance > limit))


def detect_near(
    frame: NDArray,
    spec: DetectorSpec,
    background: Background,
    bead_px: FloatArray,
    object_px: FloatArray,
    object_angle_rad: FloatArray,
    object_axes_px: FloatArray,
    margin_px: float,
) -> Detections:
    """The beads and objects near where they were (see the module notes).

    Parameters
    ----------
    frame
        The full frame (2-D).
    spec
        Detector settings (thresholds, bead radius, pixel size).
    background
        The illumination fitted on a full frame of this camera.
    bead_px, object_px
        (N, 2), (M, 2) last positions (x, y) in px.
    object_angle_rad, object_axes_px
        (M,), (M, 2) the objects' last orientation and semi-axes (major, minor) in px.
    margin_px
        How far a body may have moved since (px); below ``0.6 a`` for the bead windows to hold
        one spot each.

    Returns
    -------
    Detections
        The beads and objects found, in px (beads with no spot and objects with no dark pixel
        are left out, as ``detect`` leaves out what it does not see).
    """
    image = _read_only(np.asarray(frame))
    if image.ndim != 2 or image.shape != background.shape:
        raise ValueError(f"frame: expected a 2-D image of shape {background.shape}")
    a = spec.bead_radius_px
    if not 0 <= margin_px < 0.6 * a:
        raise ValueError(f"margin_px: must be in [0, 0.6 a = {0.6 * a:.1f} px) (got {margin_px})")
    surface = background.full()
    beads = np.ascontiguousarray(bead_px, dtype=float).reshape(-1, 2)
    found = np.empty_like(beads)
    _spots(image, surface, beads, math.ceil(SPOT_REACH * a + margin_px),
           math.ceil(SPOT_REACH * a) + 3, np.float32(1.0 + spec.spot_threshold), found)  # fmt: skip
    seen_bead = ~np.isnan(found[:, 0])
    masks = np.where(seen_bead[:, None], found, beads)  # a bead not seen is masked where it was
    found = found[seen_bead]
    centres = np.ascontiguousarray(object_px, dtype=float).reshape(-1, 2)
    moments = np.zeros((len(centres), 6))
    _dark_moments(image, surface, centres,
                  np.ascontiguousarray(object_angle_rad, dtype=float).reshape(-1),
                  np.ascontiguousarray(object_axes_px, dtype=float).reshape(-1, 2),
                  float(margin_px), np.float32(1.0 - spec.object_threshold), masks,
                  spec.bead_mask_factor * a, moments)  # fmt: skip
    min_area = spec.min_object_area_um2 / (spec.pixel_size_um[0] * spec.pixel_size_um[1])
    seen = moments[moments[:, 0] >= min_area]
    angles, major, minor = ellipses_of(seen[:, 3], seen[:, 4], seen[:, 5])
    return Detections(
        bead_positions_px=found,
        object_positions_px=seen[:, 1:3].copy(),
        object_angles_rad=angles,
        object_axes_px=np.stack([major, minor], axis=1),
    )


def _read_only(image: NDArray) -> NDArray:
    """``image`` as a read-only array (a view if it was writable): the kernels then see one
    array type whatever the camera hands over, so the ones :func:`warm_up` loaded serve."""
    if not image.flags.writeable:
        return image
    view = image.view()
    view.flags.writeable = False
    return view


WARM_UP_DTYPES = (np.uint8, np.uint16)
"""Frame types the kernels are loaded for: 8-bit and 12/16-bit cameras."""


def warm_up() -> None:
    """Compile (or load from the cache) the kernels before a clock starts, on a tiny frame of
    each of :data:`WARM_UP_DTYPES`, read-only as :func:`detect_near` passes frames and as
    :meth:`~microhands.vision.background.Background.full` makes surfaces. A kernel first
    compiled on the clock stalls a loop by ~1 s on a fresh installation; loaded from the cache,
    by tens of milliseconds."""
    surface = np.ones((8, 8), dtype=np.float32)
    surface.flags.writeable = False
    centres = np.full((1, 2), 4.0)
    for dtype in WARM_UP_DTYPES:
        image = _read_only(np.ones((8, 8), dtype=dtype))
        _spots(image, surface, centres, 2, 2, np.float32(1.5), np.empty((1, 2)))
        _dark_moments(image, surface, centres, np.zeros(1), np.ones((1, 2)), 0.5,
                      np.float32(0.5), centres, 1.0, np.zeros((1, 6)))  # fmt: skip
