"""The illumination of a bright-field frame: a robust quadratic surface, and 2 × 2 binning.

The background is fitted to the means of tiles of ``block_px`` pixels, with iterative 3σ (MAD)
rejection of the tiles the bodies cover; dividing a frame by it gives 1 for empty medium
whatever the illumination's gradient and vignetting. The illumination is fixed to the camera,
so a fitted :class:`Background` can be reused for the frames that follow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Background:
    """A quadratic illumination surface fitted to a frame of shape ``shape`` (ny, nx).

    ``coefficients`` multiply ``1, u, v, u², uv, v²`` with ``u = 2x/nx − 1``, ``v = 2y/ny − 1``
    in full-resolution pixel coordinates.
    """

    coefficients: tuple[float, ...]
    shape: tuple[int, int]

    def at(self, rows: slice, cols: slice) -> NDArray[np.float32]:
        """The surface on a block of full-resolution pixels."""
        ny, nx = self.shape
        y = (np.arange(rows.start, rows.stop, dtype=np.float32) * (2 / ny) - 1)[:, None]
        x = (np.arange(cols.start, cols.stop, dtype=np.float32) * (2 / nx) - 1)[None, :]
        c = np.asarray(self.coefficients, dtype=np.float32)
        surface = (c[0] + c[2] * y + c[5] * y * y) + x * (c[1] + c[4] * y) + c[3] * x * x
        return np.maximum(surface, np.float32(1e-6))

    def full(self) -> NDArray[np.float32]:
        """The surface on the whole frame."""
        return self.at(slice(0, self.shape[0]), slice(0, self.shape[1]))


def fit_background(frame: NDArray, block_px: int = 16) -> Background:
    """Fit the illumination of a (full-resolution) frame, robust to the bodies on it."""
    image = np.asarray(frame)
    return fit_binned(bin2(image), block_px, image.shape)


def _block_means(image: NDArray, block: int) -> tuple[FloatArray, tuple[int, int]]:
    """Means of ``block`` × ``block`` tiles (cropped to whole tiles) and the tile size."""
    ny, nx = image.shape
    by, bx = max(ny // block, 1), max(nx // block, 1)
    hy, hx = ny // by, nx // bx
    rows = image[: by * hy, : bx * hx].reshape(by, hy, bx * hx).sum(axis=1, dtype=np.float64)
    return rows.reshape(by, bx, hx).sum(axis=2) / (hy * hx), (hy, hx)


def fit_binned(small: NDArray, block_px: int, shape: tuple[int, ...]) -> Background:
    """Fit the background from the 2 × 2-binned frame (tiles of ``block_px`` full pixels)."""
    blocks, (hy, hx) = _block_means(small, max(block_px // 2, 1))
    return _fit_blocks(blocks, (2 * hy, 2 * hx), (int(shape[0]), int(shape[1])))


def _fit_blocks(blocks: FloatArray, block: tuple[int, int], shape: tuple[int, int]) -> Background:
    """Quadratic surface through block means with iterative 3σ (MAD) outlier rejection."""
    (by, bx), (hy, hx), (ny, nx) = blocks.shape, block, shape
    yc = ((np.arange(by) + 0.5) * hy - 0.5) * (2 / ny) - 1
    xc = ((np.arange(bx) + 0.5) * hx - 0.5) * (2 / nx) - 1
    yy, xx = np.meshgrid(yc, xc, indexing="ij")
    design = np.stack([np.ones_like(xx), xx, yy, xx * xx, xx * yy, yy * yy], -1).reshape(-1, 6)
    values = blocks.ravel()
    keep = np.ones(values.size, dtype=bool)
    coeffs = np.array([values.mean(), 0, 0, 0, 0, 0])
    for _ in range(5):
        if keep.sum() < 6:
            break
        kept = design[keep]
        coeffs = np.linalg.solve(kept.T @ kept + 1e-12 * np.eye(6), kept.T @ values[keep])
        residual = values - design @ coeffs
        spread = 1.4826 * np.median(np.abs(residual[keep])) + 1e-3 * abs(coeffs[0])
        keep = np.abs(residual) < 3 * spread
    return Background(tuple(float(c) for c in coeffs), (ny, nx))


def flatten_background(frame: NDArray, block_px: int = 16) -> tuple[NDArray, NDArray]:
    """The frame divided by a robust quadratic fit of its background.

    Returns
    -------
    flat, background
        float32 arrays of the frame's shape; ``flat`` is 1 where the medium is empty.
    """
    background = fit_background(frame, block_px).full()
    return np.asarray(frame, dtype=np.float32) / background, background


def bin2(image: NDArray) -> NDArray[np.float32]:
    """Mean of 2 × 2 blocks (the last row/column of an odd-sized image is dropped)."""
    ny, nx = image.shape[0] // 2 * 2, image.shape[1] // 2 * 2
    top, bottom = image[0:ny:2], image[1:ny:2]
    total = top[:, 0:nx:2].astype(np.float32) + top[:, 1:nx:2] + bottom[:, 0:nx:2]
    return (total + bottom[:, 1:nx:2]) * np.float32(0.25)


def binned_surface(background: Background, shape: tuple[int, int]) -> NDArray[np.float32]:
    """The background at the centres of the binned pixels."""
    ny, nx = background.shape
    y = ((2 * np.arange(shape[0]) + 0.5) * (2 / ny) - 1).astype(np.float32)[:, None]
    x = ((2 * np.arange(shape[1]) + 0.5) * (2 / nx) - 1).astype(np.float32)[None, :]
    c = np.asarray(background.coefficients, dtype=np.float32)
    surface = (c[0] + c[2] * y + c[5] * y * y) + x * (c[1] + c[4] * y) + c[3] * x * x
    return np.maximum(surface, np.float32(1e-6))
