"""An animation of a recorded run: the field of view, frame by frame, as a GIF.

Each drawn frame is :func:`microhands.figures.plotting.draw_fov` at one recorded frame (beads
coloured by hand, traps ``+``, objects with their trails, the FOV dashed, the regions when their
shapes are given); frames are picked evenly from the whole run so a long run stays a short file.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import PillowWriter
from numpy.typing import NDArray

from microhands.figures.plotting import Shapes, draw_fov
from microhands.storage.result import SimulationResult


def animation_frames(n_recorded: int, max_frames: int) -> NDArray[np.int64]:
    """Indices of at most ``max_frames`` recorded frames, evenly spread, first and last included.

    Parameters
    ----------
    n_recorded
        Number of recorded frames (≥ 1).
    max_frames
        Largest number of frames to draw (≥ 1).

    Returns
    -------
    numpy.ndarray
        Increasing, distinct frame indices.
    """
    if n_recorded < 1 or max_frames < 1:
        raise ValueError(f"need ≥ 1 recorded and drawn frame (got {n_recorded}, {max_frames})")
    count = min(n_recorded, max_frames)
    return np.unique(np.round(np.linspace(0, n_recorded - 1, count)).astype(np.int64))


def animate(
    result: SimulationResult,
    path: str | Path,
    shapes: Shapes | None = None,
    fps: int = 15,
    max_frames: int = 150,
    dpi: int = 72,
) -> Path:
    """Write a GIF of the field of view over the run.

    Parameters
    ----------
    result
        A recorded run.
    path
        The GIF file to write.
    shapes
        Region shape of each hand (or one for all), fixed or per frame, to outline the regions;
        ``None``: none.
    fps
        Frames per second of the GIF.
    max_frames
        Largest number of frames drawn; recorded frames are decimated evenly to fit.
    dpi
        Resolution of each frame (the figure is 6.4 × 4.8 in).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    frames = animation_frames(len(result.time), max_frames)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    writer = PillowWriter(fps=fps)
    try:
        with writer.saving(fig, str(path), dpi):
            for frame in frames:
                for artist in [*ax.patches, *ax.lines, *ax.collections]:
                    artist.remove()  # cheaper than ax.clear(), which rebuilds the axes
                draw_fov(ax, result, int(frame), shapes)
                writer.grab_frame()
    finally:
        plt.close(fig)
    return Path(path)
