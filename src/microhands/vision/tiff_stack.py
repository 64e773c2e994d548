"""TIFF image stacks in and out (tifffile), with their calibration.

Stacks are written ImageJ-compatible: (T, ny, nx) frames, the pixel size in the resolution tags
(unit µm) and the frame interval as ``finterval``, so Fiji shows them calibrated and
:func:`read_tiff_stack` gives the calibration back. Writing is atomic.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tifffile
from numpy.typing import ArrayLike, NDArray

from microhands.storage.atomic import write_atomically


@dataclass(frozen=True, kw_only=True, slots=True)
class TiffStack:
    """Frames read from a TIFF file and what the file says about them.

    Parameters
    ----------
    frames
        (T, ny, nx) integer or float array.
    pixel_size_um
        (s_x, s_y) from the file's resolution tags, ``None`` if it has none in µm.
    frame_interval_s
        Time between frames from the ImageJ metadata, ``None`` if absent.
    """

    frames: NDArray
    pixel_size_um: tuple[float, float] | None
    frame_interval_s: float | None


def write_tiff_stack(
    path: str | os.PathLike[str],
    frames: ArrayLike,
    *,
    pixel_size_um: tuple[float, float] | None = None,
    frame_interval_s: float | None = None,
) -> Path:
    """Write frames (T, ny, nx) as an ImageJ-compatible TIFF stack, atomically.

    The pixel size goes into the resolution tags (unit µm) and the frame interval into the
    ImageJ ``finterval``, so Fiji and :func:`read_tiff_stack` see the calibration.
    """
    data = np.asarray(frames)
    if data.ndim == 2:
        data = data[None]
    if data.ndim != 3 or data.shape[0] == 0:
        raise ValueError(f"frames: expected (T, ny, nx) with T >= 1 (got shape {data.shape})")
    target = Path(path)
    metadata: dict[str, object] = {"axes": "TYX", "unit": "um"}
    if frame_interval_s is not None:
        metadata["finterval"] = frame_interval_s
    resolution = None if pixel_size_um is None else (1 / pixel_size_um[0], 1 / pixel_size_um[1])
    return write_atomically(
        target,
        lambda name: tifffile.imwrite(
            name, data, imagej=True, resolution=resolution, metadata=metadata
        ),
    )


def read_tiff_stack(path: str | os.PathLike[str]) -> TiffStack:
    """Read a TIFF file as (T, ny, nx) frames with its calibration, if any.

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        Not a TIFF file, or no 2-D frames in it.
    """
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"{source}: no such file")
    try:
        with tifffile.TiffFile(source) as tif:
            frames = tif.asarray()
            pixel = _pixel_size(tif)
            info = tif.imagej_metadata or {}
    except (tifffile.TiffFileError, ValueError, OSError) as error:
        raise ValueError(f"{source}: not a readable TIFF file ({error})") from error
    if frames.ndim == 2:
        frames = frames[None]
    if frames.ndim != 3 or frames.size == 0:
        raise ValueError(f"{source}: expected a stack of 2-D grey frames (got {frames.shape})")
    interval = info.get("finterval")
    return TiffStack(
        frames=frames,
        pixel_size_um=pixel,
        frame_interval_s=float(interval) if interval else None,
    )


def _pixel_size(tif: tifffile.TiffFile) -> tuple[float, float] | None:
    """Pixel size in µm from the first page's resolution tags (ImageJ unit µm or cm)."""
    tags = tif.pages.first.tags
    if "XResolution" not in tags or "YResolution" not in tags:
        return None
    per_unit = []
    for name in ("XResolution", "YResolution"):
        numerator, denominator = tags[name].value
        if numerator == 0:
            return None
        per_unit.append(denominator / numerator)
    unit = str((tif.imagej_metadata or {}).get("unit", "")).lower()
    if unit in ("um", "µm", "micron", "\\u00b5m"):
        return per_unit[0], per_unit[1]
    if "ResolutionUnit" in tags and int(tags["ResolutionUnit"].value) == 3:  # centimetre
        return per_unit[0] * 1e4, per_unit[1] * 1e4
    return None
