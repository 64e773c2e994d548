"""Measures of a recorded run for the paper's claims, and the :class:`Claim` they produce.

Everything here reads a :class:`~microhands.storage.result.SimulationResult` alone. Definitions:

* an object is *inside its region* at a frame when it lies at most :data:`INSIDE_TOLERANCE_UM`
  outside it (:func:`region_excess_um`, from the region shapes of the result's scenario), or,
  when the shapes are unknown, when its hand's region error ‖Δξ_k‖ is exactly 0;
* the *surface gap* of two bodies is the shortest distance between their outlines (circles and
  ellipses at their recorded positions and angles, :mod:`microhands.physics.surface_distance`;
  negative: overlap); two objects *touch* when it is ≤ :data:`TOUCH_GAP_UM`;
* an object is *grasped* while its offset from its hand's fingertip centroid, turned back by the
  hand's measured angle, stays within :data:`GRASP_DRIFT_UM` of the offset at t = 0 (for a
  centred cage, the distance between object centre and fingertip centroid);
* the steps the stability theorem covers (:func:`theorem_frames`) exclude steps whose command was
  saturated (telemetry ``saturated`` > 0) or collision-guarded (``collision_guarded`` > 0) and
  the steps next to the start of a task phase (a change of any ``phase*`` telemetry signal, or a
  given phase start time), where the region, the formation or the hands change by command.

Every threshold is a named constant.
"""

from __future__ import annotations

import dataclasses
import operator
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import yaml
from numpy.typing import NDArray

from microhands.control.region_shapes import Circle, Region
from microhands.physics.surface_distance import surface_gaps
from microhands.storage.result import SimulationResult

FloatArray = NDArray[np.float64]

TOUCH_GAP_UM = 0.1
"""Largest surface gap (µm) at which two objects count as touching."""
IN_TOUCH_FRACTION = 0.9
"""Smallest fraction of frames after the first touch that must be in touch."""
INSIDE_TOLERANCE_UM = 0.5
"""Largest distance (µm) outside its region at which an object still counts as inside. With
β = 4 the region force grows from the boundary like distance³, so an object approaches the
boundary asymptotically (noise-free) and, with Brownian motion, hovers in a band a few tenths
of a µm wide around it; 0.5 µm is 5 % of the paper's R and about 7 camera pixels."""
INSIDE_FRACTION = 0.95
"""Smallest fraction of frames, after all objects first are inside, with all still inside
(Brownian motion can nudge an object that hovers at the boundary briefly out)."""
DISTANCE_TOLERANCE_UM = 0.1
"""Tolerance on the collision distance r between fingertips of different hands (µm): the
avoidance is a potential, not a hard wall, and beads jitter by ≈ 0.01–0.05 µm in their traps."""
STAGE_TOLERANCE_UM = 0.05
"""Stage tracking / regulation tolerance (µm), the paper's 'error → 0' made a number."""
GRASP_DRIFT_UM = 1.0
"""Largest drift (µm) of an object within its hand's formation for it to count as grasped."""
CAGE_MARGIN_UM = 1.0
"""Largest surface gap (µm) between an object and its nearest grasping fingertip."""
ANGLE_TOLERANCE_DEG = 2.0
"""Tolerance on a commanded hand rotation (degrees)."""
OBJECT_ANGLE_TOLERANCE_DEG = 3.0
"""Tolerance on the rotation of a grasped object, measured on the object's own angle θ
(degrees): the hand's tolerance plus the play of a cage of frictionless beads around an ellipse;
at 3° the tip of a 5 µm semi-axis moves 0.26 µm, about 4 camera pixels."""
SELF_ROTATION_DEG = 0.5
"""Smallest hand rotation (degrees) that counts as 'the hands turned by themselves'."""
RELEASE_DISTANCE_UM = 3.0
"""How much farther from its object (µm) a released fingertip must end than it started."""
LYAPUNOV_TOLERANCE = 1e-6
"""Largest increase of V per frame, relative to V(0), in the rigid-grasp plant."""
CLAIM_PASS_RATE = 0.95
"""Over several seeds, a claim is met when it passes in at least this fraction of them: with
Brownian motion a claim holds when it holds across seeds, and 95 % leaves room for one seed in
twenty without letting a claim that fails often count as met."""
THEOREM_COVERAGE = 0.9
"""Smallest fraction of a run's steps the stability theorem must cover (not saturated, not
guarded, not at a phase start) for "V non-increasing" to be a test of the theorem at all."""


@dataclass(frozen=True, kw_only=True, slots=True)
class Claim:
    """One outcome the paper reports, measured.

    Parameters
    ----------
    name
        Short name of the claim.
    paper_says
        What the paper reports.
    measured
        The measured value (a number, or a word such as ``"never"``).
    threshold
        The pass condition, human-readable (``"≤ 17 s"``).
    passed
        Whether the measured value meets the threshold.
    unit
        Unit of ``measured``.
    note
        How it was measured, when the name does not say it.
    reading
        How this project reads the paper's words or numbers, with the reason, where that is not
        simply what the paper prints (empty otherwise).
    op, limit
        The pass condition as data: ``measured op limit`` with ``op`` one of <, ≤, >, ≥, =, or
        ``±`` for ``|measured − limit| ≤`` a tolerance; ``""`` when the claim has no number.
        :meth:`worst` uses them to find the worst of several runs.
    """

    name: str
    paper_says: str
    measured: float | str
    threshold: str
    passed: bool
    unit: str = ""
    note: str = ""
    op: str = ""
    limit: float = float("nan")
    reading: str = ""

    def as_dict(self) -> dict[str, object]:
        """The claim as JSON-ready values (non-finite numbers as strings)."""
        measured = self.measured
        if not isinstance(measured, str):
            measured = float(measured) if np.isfinite(measured) else str(float(measured))
        limit = float(self.limit) if np.isfinite(self.limit) else None
        return {
            **dataclasses.asdict(self),
            "measured": measured,
            "passed": bool(self.passed),
            "limit": limit,
        }


_COMPARE = {
    "<": operator.lt,
    "≤": operator.le,
    ">": operator.gt,
    "≥": operator.ge,
    "=": operator.eq,
}


def check(
    name: str,
    paper_says: str,
    measured: float | str,
    op: str,
    limit: float,
    unit: str = "",
    note: str = "",
    threshold: str | None = None,
    reading: str = "",
) -> Claim:
    """A :class:`Claim` that passes when ``measured op limit`` (``op``: <, ≤, >, ≥, =).

    A word (``"never"``) or NaN never passes. ``threshold`` overrides the text ``"op limit unit"``.
    """
    number = not isinstance(measured, str)
    passed = number and bool(np.isfinite(measured)) and bool(_COMPARE[op](measured, limit))
    text = threshold or f"{op} {limit:g} {unit}".strip()
    value = float(measured) if number else measured
    return Claim(name=name, paper_says=paper_says, measured=value, threshold=text,
                 passed=passed, unit=unit, note=note, op=op, limit=float(limit),
                 reading=reading)  # fmt: skip


def worst_value(values: NDArray[np.float64], op: str, limit: float) -> float:
    """The worst of several runs' measured values of one claim (NaN: a run without a number).

    For ``<``/``≤`` the largest, for ``>``/``≥`` the smallest, for ``=`` and ``±`` the one
    farthest from ``limit``; a NaN (a run that measured a word such as "never") is the worst of
    all. ``op`` empty: NaN.
    """
    values = np.asarray(values, dtype=float)
    if not op or values.size == 0 or np.isnan(values).any():
        return float("nan")
    if op in ("<", "≤"):
        return float(values.max())
    if op in (">", "≥"):
        return float(values.min())
    return float(values[np.argmax(np.abs(values - limit))])


def frame_at(result: SimulationResult, time_s: float) -> int:
    """Index of the last recorded frame at or before ``time_s`` (0 if none)."""
    return int(
        np.clip(np.searchsorted(result.time, time_s, side="right") - 1, 0, len(result.time) - 1)
    )


def first_time(result: SimulationResult, mask: NDArray[np.bool_]) -> float:
    """Time of the first frame where ``mask`` holds (NaN if never)."""
    hits = np.flatnonzero(mask)
    return float(result.time[hits[0]]) if len(hits) else float("nan")


def holds_from_s(result: SimulationResult, mask: NDArray[np.bool_]) -> float:
    """Time from which ``mask`` holds at every frame to the end (NaN: not at the last frame)."""
    if not len(mask) or not mask[-1]:
        return float("nan")
    outside = np.flatnonzero(~mask)
    return float(result.time[outside[-1] + 1 if len(outside) else 0])


def fraction_after(mask: NDArray[np.bool_], start: int) -> float:
    """Fraction of frames from ``start`` on where ``mask`` holds."""
    return float(np.mean(mask[start:])) if start < len(mask) else float("nan")


def object_radius_um(result: SimulationResult) -> FloatArray:
    """Largest semi-axis of each object (its radius for a circle), (O,)."""
    return result.object_semi_axes_um.max(axis=1)


def surface_gap_um(result: SimulationResult, a: int, b: int) -> FloatArray:
    """True surface gap of objects a and b per frame (µm, < 0: overlap), (T,).

    The shortest distance between their outlines at their recorded positions and angles
    (:func:`microhands.physics.surface_distance.surface_gaps`): exact for circles and ellipses.
    """
    x, theta, axes = result["x"], result["theta"], result.object_semi_axes_um
    n = len(result.time)
    return surface_gaps(
        np.ascontiguousarray(x[:, a]), np.ascontiguousarray(theta[:, a]),
        np.repeat(axes[a][None], n, axis=0), np.ascontiguousarray(x[:, b]),
        np.ascontiguousarray(theta[:, b]), np.repeat(axes[b][None], n, axis=0),
    )  # fmt: skip


def inter_hand_distance_um(result: SimulationResult) -> FloatArray:
    """Smallest centre distance between fingertips of different hands per frame, (T,)."""
    y, hand = result["y"], result.fingertip_hand
    d = np.linalg.norm(y[:, :, None] - y[:, None, :], axis=-1)
    other = (hand[:, None] != hand[None, :]) & (hand[:, None] >= 0) & (hand[None, :] >= 0)
    if not other.any():
        return np.full(len(result.time), np.inf)
    return np.where(other[None], d, np.inf).min(axis=(1, 2))


def stage_error_um(result: SimulationResult) -> FloatArray:
    """‖z − z_d‖ per frame (NaN where no target was recorded), (T,)."""
    return np.linalg.norm(result["z"] - result["z_desired"], axis=1)


def hand_angle_deg(result: SimulationResult) -> FloatArray:
    """Measured rotation of each hand since the start (degrees), (T, H); zeros if unrecorded."""
    if "hand_angle" not in result.telemetry:
        return np.zeros((len(result.time), len(result.hand_object)))
    return np.degrees(result["hand_angle"])


def object_rotation_deg(result: SimulationResult) -> FloatArray:
    """Rotation of each object since the start, from its own angle θ (degrees), (T, O)."""
    theta = np.unwrap(result["theta"], axis=0)
    return np.degrees(theta - theta[0])


def grasp_drift_um(result: SimulationResult) -> FloatArray:
    """Largest drift of each hand's object within the hand's formation over the run, (H,).

    The offset of the object from the centroid of the hand's fingertips, turned back by the
    hand's measured angle, against that offset at t = 0.
    """
    y, x = result["y"], result["x"]
    angles = np.radians(hand_angle_deg(result))
    drift = np.zeros(len(result.hand_object))
    for k, obj in enumerate(result.hand_object):
        members = result.fingertip_hand == k
        offset = x[:, obj] - y[:, members].mean(axis=1)
        c, s = np.cos(angles[:, k]), np.sin(angles[:, k])
        back = np.stack(
            [c * offset[:, 0] + s * offset[:, 1], -s * offset[:, 0] + c * offset[:, 1]], axis=1
        )
        drift[k] = np.linalg.norm(back - offset[0], axis=1).max()
    return drift


def _scenario_controller(result: SimulationResult) -> object | None:
    """The controller of the result's own scenario, freshly built (``None`` if there is none)."""
    from microhands.errors import ScenarioError
    from microhands.scenario import parse_scenario

    text = str(result.attrs.get("scenario", ""))
    if not text:
        return None
    try:
        scenario = parse_scenario(text)
        return scenario.make_controller(scenario.to_setup())
    except ScenarioError:
        return None


def region_shapes(result: SimulationResult) -> list[Region] | None:
    """Region shapes the result's own scenario starts with, one for all hands or one per hand.

    From the scenario text in ``result.attrs["scenario"]``, whose controller (the paper's, or a
    task timeline around it) is built and asked for its ``initial_regions``. ``None`` when the
    result has no scenario, it no longer validates, or its controller has no regions.
    """
    regions = getattr(_scenario_controller(result), "initial_regions", None)
    return None if regions is None else [region.shape for region in regions]


@dataclass(frozen=True)
class ShapeSchedule:
    """The region shape of each hand, frame by frame (``None``: the hand has no region).

    Parameters
    ----------
    initial
        Shape of each hand at frame 0.
    changes
        ``(frame, hand, shape)`` in frame order: from ``frame`` on, ``hand`` has ``shape``.
    merges
        ``(frame, keep, other)``: from ``frame`` on, hand ``keep`` holds the objects of both.
    """

    initial: tuple[Region | None, ...]
    changes: tuple[tuple[int, int, Region | None], ...] = ()
    merges: tuple[tuple[int, int, int], ...] = ()

    def at(self, frame: int) -> list[Region | None]:
        """Each hand's shape at ``frame``."""
        shapes = list(self.initial)
        for start, hand, shape in self.changes:
            if start > frame:
                break
            shapes[hand] = shape
        return shapes


def region_shapes_over_time(result: SimulationResult) -> ShapeSchedule | None:
    """Each hand's region shape over the run, following the scenario's task timeline.

    Phases start at the first frame their ``phase_started`` telemetry is 1; an action with a
    ``region`` (set the region) gives its ``hands`` (``None``: all) that region's shape, an action
    with ``keep`` and ``other`` (merge) leaves ``other`` without a region. Without a timeline:
    the initial shapes throughout. ``None`` as for :func:`region_shapes`.
    """
    controller = _scenario_controller(result)
    regions = getattr(controller, "initial_regions", None)
    if regions is None:
        return None
    n_hands = len(result.hand_object)
    initial = [r.shape for r in regions] * (n_hands if len(regions) == 1 else 1)
    started = result.telemetry.get("phase_started")
    changes: list[tuple[int, int, Region | None]] = []
    merges: list[tuple[int, int, int]] = []
    for i, phase in enumerate(getattr(controller, "phases", ())):
        hits = np.flatnonzero(started[:, i] > 0) if started is not None else ()
        if not len(hits):
            continue
        for action in getattr(phase, "actions", ()):
            if getattr(action, "region", None) is not None:
                hands = getattr(action, "hands", None)
                hands = range(n_hands) if hands is None else hands
                changes += [(int(hits[0]), int(k), action.region.shape) for k in hands]
            elif hasattr(action, "keep") and hasattr(action, "other"):
                changes.append((int(hits[0]), int(action.other), None))
                merges.append((int(hits[0]), int(action.keep), int(action.other)))
    changes.sort(key=lambda change: change[0])
    return ShapeSchedule(initial=tuple(initial), changes=tuple(changes), merges=tuple(merges))


def region_excess_um(result: SimulationResult, shapes: Sequence[Region]) -> FloatArray:
    """How far each hand's object lies outside the hand's region per frame (µm), (T, H).

    To first order in the scaled coordinates ΔX = S⁻¹(x − x_o) of (9), from the recorded
    ``region_reference`` and ``region_scaling``: ``max_l max(0, h_l)/‖∇h_l‖`` times the mean
    scaling (for a circle, ``|ΔX| − R``). ``shapes``: one per hand, or one for all.
    """
    x, reference = result["x"], result["region_reference"]
    scaling = result["region_scaling"]
    excess = np.zeros(reference.shape[:2])
    for k, obj in enumerate(result.hand_object):
        shape = shapes[k] if len(shapes) > 1 else shapes[0]
        h, grad = shape.constraints((x[:, obj] - reference[:, k]) / scaling[:, k])
        norm = np.maximum(np.linalg.norm(grad, axis=-1), 1e-12)
        excess[:, k] = (np.maximum(h, 0.0) / norm).max(axis=1) * scaling[:, k].mean(axis=1)
    return excess


def region_distance_um(result: SimulationResult, schedule: ShapeSchedule) -> FloatArray:
    """Signed distance of each hand's object to its region's boundary per frame (µm), (T, H):
    > 0 outside, < 0 inside, NaN while the hand has no region (merged away). A hand that holds
    several objects after a merge is represented by their mean position, as the controller
    does.

    Exact for circles (``(|ΔX| − R)`` times the scaling); for other shapes to first order,
    ``max_l h_l/‖∇h_l‖`` times the mean scaling (exact on the boundary). Follows the shape
    ``schedule`` frame by frame.
    """
    x, reference, scaling = result["x"], result["region_reference"], result["region_scaling"]
    n_frames, n_hands = reference.shape[:2]
    held = np.zeros((n_frames, n_hands, x.shape[1]))  # which objects each hand holds, per frame
    held[:, np.arange(n_hands), result.hand_object] = 1.0
    for frame, keep, other in schedule.merges:
        held[frame:, keep] += held[frame:, other]
        held[frame:, other] = 0.0
    point = np.einsum("tho,toa->tha", held, x) / np.maximum(held.sum(axis=2), 1.0)[..., None]
    distance = np.full((n_frames, n_hands), np.nan)
    boundaries = sorted({0, *(frame for frame, _, _ in schedule.changes)})
    for start, stop in zip(boundaries, [*boundaries[1:], n_frames], strict=True):
        shapes = schedule.at(start)
        for k in range(n_hands):
            shape = shapes[k] if k < len(shapes) else None
            if shape is None or stop <= start:
                continue
            s = scaling[start:stop, k]
            dX = (point[start:stop, k] - reference[start:stop, k]) / s
            if isinstance(shape, Circle):
                d = np.linalg.norm(dX, axis=1) - shape.radius_um
            else:
                h, grad = shape.constraints(dX)
                d = (h / np.maximum(np.linalg.norm(grad, axis=-1), 1e-12)).max(axis=1)
            distance[start:stop, k] = d * s.mean(axis=1)
    return distance


def phase_starts(result: SimulationResult) -> list[tuple[float, str]]:
    """(time, name) of every task phase that started, from the ``phase_started`` telemetry and
    the phase names of the result's scenario."""
    started = result.telemetry.get("phase_started")
    if started is None:
        return []
    names = [str(p.get("name", f"phase {i}")) for i, p in
             enumerate(scenario_data(result).get("timeline") or [])]  # fmt: skip
    found = []
    for i in range(started.shape[1]):
        hits = np.flatnonzero(started[:, i] > 0)
        if len(hits):
            found.append(
                (float(result.time[hits[0]]), names[i] if i < len(names) else f"phase {i}")
            )
    return found


def escapes(result: SimulationResult) -> int:
    """Number of ``bead_escape`` events."""
    return len(result.events_of("bead_escape"))


def scenario_data(result: SimulationResult) -> dict:
    """The scenario stored in the result, as plain YAML data (``{}`` if none)."""
    data = yaml.safe_load(str(result.attrs.get("scenario", "")) or "{}")
    return data if isinstance(data, dict) else {}


def theorem_frames(
    result: SimulationResult, phase_starts_s: Sequence[float] = ()
) -> NDArray[np.bool_]:
    """Which steps n → n+1 the stability theorem covers, (T − 1,) bool (see module notes)."""
    n = len(result.time)
    covered = np.ones(max(n - 1, 0), dtype=bool)
    for name in ("saturated", "collision_guarded"):
        if name in result.telemetry:
            covered &= result[name][:-1] <= 0
    changes = np.zeros(n, dtype=bool)
    for name, values in result.telemetry.items():
        if name.startswith("phase"):
            flat = values.reshape(n, -1)
            changes[1:] |= np.any(flat[1:] != flat[:-1], axis=1)
    for t in phase_starts_s:
        changes[frame_at(result, t)] = True
    # a phase starting at frame m changes the command issued from m: step m → m+1, and the
    # region or formation may jump between m−1 and m
    covered &= ~changes[1:] & ~changes[:-1]
    return covered


def released_distance_gain_um(result: SimulationResult, released: Sequence[int]) -> float:
    """Smallest increase, start to end, of a released fingertip's distance to its object."""
    y, x = result["y"], result["x"]
    gains = []
    for tip in released:
        obj = result.hand_object[result.fingertip_hand[tip]]
        distance = np.linalg.norm(y[:, tip] - x[:, obj], axis=1)
        gains.append(distance[-1] - distance[0])
    return float(min(gains)) if gains else float("nan")


def cage_gap_um(result: SimulationResult, released: Sequence[int]) -> float:
    """Largest surface gap, over frames and objects, to the nearest grasping fingertip (µm).

    Grasping fingertips: those of any hand that are not in ``released``.
    """
    grasping = (result.fingertip_hand >= 0) & ~np.isin(
        np.arange(len(result.fingertip_hand)), list(released)
    )
    y = result["y"][:, grasping]  # (T, G, 2)
    bead = result.fingertip_radius_um[grasping]
    x, theta, axes = result["x"], result["theta"], result.object_semi_axes_um
    n_t, n_g, n_o = y.shape[0], y.shape[1], x.shape[1]
    if n_g == 0 or n_o == 0:
        return float("nan")
    shape = (n_t, n_o, n_g)
    gaps = surface_gaps(
        np.broadcast_to(y[:, None], (*shape, 2)).reshape(-1, 2).copy(),
        np.zeros(n_t * n_o * n_g),
        np.broadcast_to(bead[None, None, :, None], (*shape, 2)).reshape(-1, 2).copy(),
        np.broadcast_to(x[:, :, None], (*shape, 2)).reshape(-1, 2).copy(),
        np.broadcast_to(theta[:, :, None], shape).reshape(-1).copy(),
        np.broadcast_to(axes[None, :, None], (*shape, 2)).reshape(-1, 2).copy(),
    ).reshape(shape)
    return float(gaps.min(axis=2).max())
