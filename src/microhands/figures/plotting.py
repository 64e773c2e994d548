"""Figures from a recorded result: FOV snapshot panels, an overview of the run, and the
figures of the paper's experiments (region errors, stage path and error, Lyapunov function).

Everything here reads a :class:`~microhands.storage.result.SimulationResult` (or its file) and
nothing else, so figures can be made from any result file, long after the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Ellipse, Rectangle

from microhands.control.region_shapes import Region
from microhands.storage.result import SimulationResult

HAND_COLOURS = plt.get_cmap("tab10").colors


def _frame_at(result: SimulationResult, time_s: float) -> int:
    return int(np.clip(np.searchsorted(result.time, time_s), 0, len(result.time) - 1))


class ShapesOverTime(Protocol):
    """Region shapes that change during a run (:class:`.experiments.measures.ShapeSchedule`)."""

    def at(self, frame: int) -> Sequence[Region | None]:
        """Each hand's shape at ``frame`` (``None``: no region)."""
        ...


Shapes = Sequence[Region | None] | ShapesOverTime
"""Region shape of each hand (or one for all), fixed or changing with the frame."""


def draw_regions(
    ax: Axes,
    result: SimulationResult,
    frame: int,
    shapes: Shapes,
    fov: tuple[float, float],
) -> None:
    """Outline each hand's dynamic region (``max_l h_l = 0``) at one frame, dashed green.

    ``shapes`` holds the region shape of each hand (or one for all; ``None``: no region), or
    gives them per frame (``shapes.at(frame)``); the reference point and the scaling come from
    the recorded telemetry ``region_reference`` and ``region_scaling``.
    """
    if "region_reference" not in result.telemetry:
        return
    if not isinstance(shapes, Sequence):
        shapes = shapes.at(frame)
    z = result["z"][frame]
    gx, gy = np.meshgrid(
        np.linspace(z[0] - 2, z[0] + fov[0] + 2, 240), np.linspace(z[1] - 2, z[1] + fov[1] + 2, 180)
    )
    points = np.stack([gx.ravel(), gy.ravel()], axis=1)
    drawn = set()
    for k in range(result["region_reference"].shape[1]):
        shape = shapes[k] if len(shapes) > 1 else shapes[0]
        if shape is None:
            continue
        reference = result["region_reference"][frame, k]
        scaling = result["region_scaling"][frame, k]
        key = (id(shape), *np.round(reference, 6), *np.round(scaling, 6))
        if key in drawn:
            continue
        drawn.add(key)
        h, _ = shape.constraints((points - reference) / scaling)
        level = h.max(axis=1).reshape(gx.shape)
        if level.min() >= 0.0 or level.max() <= 0.0:
            continue  # no boundary in view (contour would warn)
        ax.contour(gx, gy, level, levels=[0.0], colors="forestgreen", linestyles="--",
                   linewidths=1.2)  # fmt: skip


def draw_fov(
    ax: Axes,
    result: SimulationResult,
    frame: int,
    shapes: Shapes | None = None,
    limits: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> None:
    """Draw the FOV at one frame, stage frame: objects, beads (coloured by hand), traps, trails,
    and the regions when their ``shapes`` are given; ``limits`` ((x0, x1), (y0, y1)) fixes the
    axes (default: the FOV with a 2 µm margin)."""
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
    (x0, x1), (y0, y1) = limits or ((z[0] - 2, z[0] + fov[0] + 2), (z[1] - 2, z[1] + fov[1] + 2))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_title(f"t = {result.time[frame]:.2f} s")
    ax.set_xlabel("x (µm, stage frame)")
    ax.set_ylabel("y (µm)")


def snapshot_panels(
    result: SimulationResult,
    times_s: Sequence[float],
    path: str | Path,
    shapes: Shapes | None = None,
    columns: int | None = None,
) -> Path:
    """Save FOV panels at the given times (beads, traps ``+``, objects, FOV dashed, regions
    dashed green when their ``shapes`` are given), ``columns`` per row (default: one row)."""
    columns = columns or len(times_s)
    rows = -(-len(times_s) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.8 * rows), squeeze=False)
    frames = [_frame_at(result, t) for t in times_s]
    fov = (float(result.attrs["fov_x_um"]), float(result.attrs["fov_y_um"]))
    z = result["z"][frames] if frames else np.zeros((1, 2))
    limits = ((float(z[:, 0].min()) - 2, float(z[:, 0].max()) + fov[0] + 2),
              (float(z[:, 1].min()) - 2, float(z[:, 1].max()) + fov[1] + 2))  # fmt: skip
    for n, ax in enumerate(axes.ravel()):
        if n < len(frames):
            draw_fov(ax, result, frames[n], shapes, limits)
        else:
            ax.set_axis_off()
    if frames:
        _snapshot_legend(fig, result, shapes is not None)
    fig.tight_layout(rect=(0.0, 0.5 / (3.8 * rows), 1.0, 1.0))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def _snapshot_legend(fig: plt.Figure, result: SimulationResult, regions: bool) -> None:
    """One legend for all panels: beads by hand, traps, objects and trails, FOV, regions."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    hands = sorted({int(h) for h in result.fingertip_hand if h >= 0})
    handles = [Patch(facecolor=HAND_COLOURS[k % len(HAND_COLOURS)], edgecolor="k", alpha=0.55,
                     label=f"beads of hand {k}") for k in hands]  # fmt: skip
    handles += [
        Line2D([], [], marker="+", color="crimson", ls="none", ms=8, mew=1.5, label="traps"),
        Patch(facecolor="#b5946a", edgecolor="#5c4326", label="objects"),
        Line2D([], [], color="0.55", lw=0.8, label="object trails"),
        Line2D([], [], color="0.4", ls="--", lw=1.0, label="field of view"),
    ]
    if regions:
        handles.append(Line2D([], [], color="forestgreen", ls="--", lw=1.2, label="region"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize="small",
               frameon=False, bbox_to_anchor=(0.5, 0.0))  # fmt: skip


def overview_figure(result: SimulationResult, path: str | Path) -> Path:
    """Save the run at a glance: stage path, trap–bead distances, contact forces, overlap."""
    t = result.time
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ax = axes[0, 0]
    ax.plot(*result["z"].T, label="actual")
    if np.isfinite(result["z_desired"]).any():
        ax.plot(*result["z_desired"].T, ls="--", label="desired")
    ax.set(title="stage path z", xlabel="z₁ (µm)", ylabel="z₂ (µm)", aspect="equal")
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


def _finite_positive(values: np.ndarray) -> bool:
    return bool(np.any(np.isfinite(values) & (values > 0)))


def region_error_figure(result: SimulationResult, path: str | Path, log_y: bool = True) -> Path:
    """Save the region error ‖Δξ_k‖ (15) of each hand over time (the paper's Fig. 12a, 14, 16a).

    Frames where every hand's region error is zero (all objects inside their regions) are
    shaded. With ``log_y`` zeros leave gaps in the curves; the axis falls back to linear when
    nothing is positive.
    """
    t = result.time
    error = result["region_error"]
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for k in range(error.shape[1]):
        ax.plot(t, error[:, k], color=HAND_COLOURS[k % len(HAND_COLOURS)], lw=1.2,
                label=f"hand {k}")  # fmt: skip
    inside = np.all(error == 0.0, axis=1)
    ax.fill_between(t, 0, 1, where=inside, transform=ax.get_xaxis_transform(),
                    color="forestgreen", alpha=0.12, lw=0, label="all inside")  # fmt: skip
    if log_y and _finite_positive(error):
        ax.set_yscale("log", nonpositive="mask")
    ax.set(title="region errors ‖Δξ_k‖", xlabel="t (s)", ylabel="‖Δξ_k‖ (µm^(2β−1))")
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def region_distance_figure(
    result: SimulationResult,
    distance_um: np.ndarray,
    path: str | Path,
    *,
    marks: Sequence[tuple[float, str]] = (),
    phases: Sequence[tuple[float, str]] = (),
) -> Path:
    """Save each object's signed distance to its hand's region boundary over time (µm).

    ``distance_um`` (T, H): > 0 outside, < 0 inside, NaN where a hand has no region. 0 is the
    boundary the controller aims at; ``marks`` are further boundaries as (offset in µm, label),
    e.g. the paper's region 0.5 µm outside the aim; ``phases`` (time, name) are drawn as vertical
    lines (release, merge, …).
    """
    t = result.time
    fig, ax = plt.subplots(figsize=(7.0, 4.0))
    for k in range(distance_um.shape[1]):
        ax.plot(t, distance_um[:, k], color=HAND_COLOURS[k % len(HAND_COLOURS)], lw=1.0,
                label=f"object of hand {k}")  # fmt: skip
    ax.axhline(0.0, color="forestgreen", ls="--", lw=1.0, label="region the controller aims at")
    for offset, label in marks:
        ax.axhline(offset, color="k", ls=":", lw=1.0, label=label)
    for time_s, name in phases:
        ax.axvline(time_s, color="0.5", lw=0.8)
        ax.annotate(name, (time_s, 1.0), xycoords=("data", "axes fraction"), rotation=90,
                    va="top", ha="right", fontsize=8, color="0.3")  # fmt: skip
    ax.set(title="distance to the region boundary (> 0 outside)", xlabel="t (s)",
           ylabel="signed distance (µm)")  # fmt: skip
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def stage_figure(result: SimulationResult, path: str | Path) -> Path:
    """Save the stage's path, desired against actual, and its error z − z_d over time.

    The paper's Fig. 12b/c (tracking) and 16b/c (regulation): the path in the stage plane, the
    error components, and ‖z − z_d‖ on a log scale with the 0.05 µm line the claims use.
    """
    t, z, desired = result.time, result["z"], result["z_desired"]
    error = z - desired
    norm = np.linalg.norm(error, axis=1)
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.9))
    ax = axes[0]
    ax.plot(*z.T, label="actual")
    if np.isfinite(desired).any():
        ax.plot(*desired.T, ls="--", label="desired")
    ax.plot(*z[0], "o", color="k", ms=4, label="start")
    ax.set(title="stage path", xlabel="z₁ (µm)", ylabel="z₂ (µm)", aspect="equal")
    ax.legend()
    ax = axes[1]
    ax.plot(t, error[:, 0], label="z₁ − z_d1")
    ax.plot(t, error[:, 1], label="z₂ − z_d2")
    ax.set(title="stage error", xlabel="t (s)", ylabel="µm")
    ax.legend()
    ax = axes[2]
    ax.plot(t, norm, color="k", lw=1.0)
    ax.axhline(0.05, color="crimson", ls=":", label="0.05 µm")
    if _finite_positive(norm):
        ax.set_yscale("log", nonpositive="mask")
    ax.set(title="‖z − z_d‖", xlabel="t (s)", ylabel="µm")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


LYAPUNOV_PARTS = ("lyapunov_region", "lyapunov_hand_adaptation", "lyapunov_stage_sliding",
                  "lyapunov_stage_adaptation")  # fmt: skip
"""Telemetry names of the parts of V (48)–(50)."""


def lyapunov_figure(result: SimulationResult, path: str | Path) -> Path:
    """Save V (48)–(50) and its parts over time, and its change per frame ΔV / V(0)."""
    t, v = result.time, result["lyapunov"]
    scale = v[0] if np.isfinite(v[0]) and v[0] > 0 else 1.0
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.9))
    ax = axes[0]
    ax.plot(t, v / scale, color="k", lw=1.6, label="V")
    for name in LYAPUNOV_PARTS:
        if name in result.telemetry:
            ax.plot(t, result[name] / scale, lw=1.0, label=name.removeprefix("lyapunov_"))
    ax.set(title="Lyapunov function", xlabel="t (s)", ylabel="V / V(0)")
    ax.legend()
    ax = axes[1]
    ax.plot(t[1:], np.diff(v) / scale, color="k", lw=0.8)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set(title="change per frame", xlabel="t (s)", ylabel="ΔV / V(0)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
