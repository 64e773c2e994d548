"""Figures from a recorded result: FOV snapshot panels and an overview of the run.

Everything here reads a :class:`~microhands.result.SimulationResult` (or its file) and nothing
else, so figures can be made from any result file, long after the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Ellipse, Rectangle

from microhands.regions import Region
from microhands.result import SimulationResult

HAND_COLOURS = plt.get_cmap("tab10").colors


def _frame_at(result: SimulationResult, time_s: float) -> int:
    return int(np.clip(np.searchsorted(result.time, time_s), 0, len(result.time) - 1))


def draw_regions(
    ax: Axes,
    result: SimulationResult,
    frame: int,
    shapes: Sequence[Region],
    fov: tuple[float, float],
) -> None:
    """Outline each hand's dynamic region (``max_l h_l = 0``) at one frame, dashed green.

    ``shapes`` holds the region shape of each hand (or one for all); the reference point and the
    scaling come from the recorded telemetry ``region_reference`` and ``region_scaling``.
    """
    if "region_reference" not in result.telemetry:
        return
    z = result["z"][frame]
    gx, gy = np.meshgrid(
        np.linspace(z[0] - 2, z[0] + fov[0] + 2, 240), np.linspace(z[1] - 2, z[1] + fov[1] + 2, 180)
    )
    points = np.stack([gx.ravel(), gy.ravel()], axis=1)
    drawn = set()
    for k in range(result["region_reference"].shape[1]):
        shape = shapes[k] if len(shapes) > 1 else shapes[0]
        reference = result["region_reference"][frame, k]
        scaling = result["region_scaling"][frame, k]
        key = (id(shape), *np.round(reference, 6), *np.round(scaling, 6))
        if key in drawn:
            continue
        drawn.add(key)
        h, _ = shape.constraints((points - reference) / scaling)
        ax.contour(gx, gy, h.max(axis=1).reshape(gx.shape), levels=[0.0], colors="forestgreen",
                   linestyles="--", linewidths=1.2)  # fmt: skip


def draw_fov(
    ax: Axes, result: SimulationResult, frame: int, shapes: Sequence[Region] | None = None
) -> None:
    """Draw the FOV at one frame, stage frame: objects, beads (coloured by hand), traps, trails,
    and the regions when their ``shapes`` are given."""
    z = result["z"][frame]
    fov = (float(result.attrs["fov_x_um"]), float(result.attrs["fov_y_um"]))
    if shapes:
        draw_regions(ax, result, frame, shapes, fov)
    ax.add_patch(Rectangle(tuple(z), *fov, fill=False, lw=1.0, ls="--", color="0.4"))
    for k, (centre, angle, axes) in enumerate(
        zip(result["x"][frame], result["theta"][frame], result.object_semi_axes_um, strict=True)
    ):
        ax.plot(*result["x"][: frame + 1, k].T, color="0.55", lw=0.8)
        ax.add_patch(
            Ellipse(tuple(centre), 2 * axes[0], 2 * axes[1], angle=np.degrees(angle),
                    facecolor="#b5946a", edgecolor="#5c4326", alpha=0.9)
        )  # fmt: skip
    traps = result["q_actual"][frame] + z
    for i, (bead, radius) in enumerate(
        zip(result["y"][frame], result.fingertip_radius_um, strict=True)
    ):
        hand = result.fingertip_hand[i]
        colour = "0.6" if hand < 0 else HAND_COLOURS[hand % len(HAND_COLOURS)]
        ax.add_patch(Circle(tuple(bead), radius, facecolor=colour, edgecolor="k", alpha=0.55))
        ax.plot(*traps[i], marker="+", color="crimson", ms=8, mew=1.5)
    ax.set_aspect("equal")
    ax.set_xlim(z[0] - 2, z[0] + fov[0] + 2)
    ax.set_ylim(z[1] - 2, z[1] + fov[1] + 2)
    ax.set_title(f"t = {result.time[frame]:.2f} s")
    ax.set_xlabel("x (µm, stage frame)")
    ax.set_ylabel("y (µm)")


def snapshot_panels(
    result: SimulationResult,
    times_s: Sequence[float],
    path: str | Path,
    shapes: Sequence[Region] | None = None,
) -> Path:
    """Save a row of FOV panels at the given times (beads, traps ``+``, objects, FOV dashed,
    regions dashed green when their ``shapes`` are given)."""
    fig, axes = plt.subplots(1, len(times_s), figsize=(4.2 * len(times_s), 3.8), squeeze=False)
    for ax, t in zip(axes[0], times_s, strict=True):
        draw_fov(ax, result, _frame_at(result, t), shapes)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def overview_figure(result: SimulationResult, path: str | Path) -> Path:
    """Save the run at a glance: stage path, trap–bead distances, contact forces, overlap."""
    t = result.time
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ax = axes[0, 0]
    ax.plot(*result["z"].T, label="actual")
    if np.isfinite(result["z_desired"]).any():
        ax.plot(*result["z_desired"].T, ls="--", label="desired")
    ax.set(title="stage path z", xlabel="z₁ (µm)", ylabel="z₂ (µm)")
    ax.legend()
    ax = axes[0, 1]
    lag = np.linalg.norm(result["q_actual"] + result["z"][:, None] - result["y"], axis=-1)
    ax.plot(t, lag)
    ax.axhline(float(result.attrs["escape_distance_um"]), color="crimson", ls=":", label="escape")
    ax.set(title="trap–bead distance", xlabel="t (s)", ylabel="µm")
    ax.legend()
    ax = axes[1, 0]
    ax.plot(t, np.linalg.norm(result["object_contact_force"], axis=-1))
    ax.set(title="contact force on objects", xlabel="t (s)", ylabel="pN")
    ax = axes[1, 1]
    ax.plot(t, np.maximum(result["max_overlap"], 0.0) * 1e3)
    ax.set(title="largest interpenetration", xlabel="t (s)", ylabel="nm")
    for event in result.events_of("bead_escape"):
        axes[0, 1].axvline(event.time_s, color="crimson", alpha=0.4)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
