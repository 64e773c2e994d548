"""Success of a gather (or sort) task, measured from a result file alone.

For the scenarios of :mod:`microhands.experiments.gather_scenario`: each hand's region is a circle
that the controller aims at, ``margin_um`` smaller than the circle the task asks for (exp1's
convention). :func:`measure_gather` reports

* when every object first lies inside its task circle (strictly: centre distance ≤ R, no
  tolerance), the fraction of recorded frames from then on on which they all still do, and the
  time from which they all stay inside to the end (the last hand to arrive can hover at the
  edge, pressed by the others, for a moment after its first entry): success needs at least
  :data:`STAY_S` of staying;
* the smallest centre distance between fingertips of different hands over the run, against the
  task's r (exp1's reading, 8.25 µm between centres; the controller keeps a larger one, see
  :mod:`microhands.experiments.gather_scenario`), :data:`~.measures.DISTANCE_TOLERANCE_UM` below it
  allowed;
* ``bead_escape`` events, and contacts (``contact_begin`` events) between bodies of different
  hands: a bead and a bead or object of another hand, or two objects;
* the smallest surface gap between objects (of different hands, as each hand holds one).

Distances come from k-d trees per recorded frame (the (T, F, F) distance array of
:func:`~.measures.inter_hand_distance_um` does not fit in memory for hundreds of fingertips);
pairs farther apart than twice the largest distance of interest are not looked at, and a frame
without any nearer pair counts as that cutoff.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from microhands.control.region_shapes import Circle
from microhands.experiments import measures as m
from microhands.experiments.gather_scenario import AIM_MARGIN_UM, COLLISION_DISTANCE_UM
from microhands.storage.result import SimulationResult

STAY_S = 5.0
"""Shortest time at the end of a run for which every object must stay inside."""

_LABEL = re.compile(r"^(fingertips|objects)\[(\d+)\]$")


@dataclass(frozen=True, kw_only=True, slots=True)
class GatherOutcome:
    """Measured outcome of a gather task; distances in µm, times in s.

    Attributes
    ----------
    all_inside_s
        First recorded time at which every object is inside its task circle (NaN: never).
    inside_fraction_after
        Fraction of recorded frames from ``all_inside_s`` on with every object inside (0: never).
    settled_s
        Time from which every object stays inside to the end (NaN: not all inside at the end).
    outside_at_end
        Objects outside their task circle at the last recorded frame.
    closest_fingertips_um, closest_fingertips_s
        Smallest centre distance between fingertips of different hands, and when.
    collision_distance_um, controller_distance_um
        The task's r, and the one the scenario's controller keeps.
    escapes
        ``bead_escape`` events.
    cross_hand_contacts
        ``contact_begin`` events between bodies of different hands.
    closest_object_gap_um
        Smallest surface gap between two objects.
    success
        All inside and staying inside for the last :data:`STAY_S` at least, closest fingertips
        ≥ r − 0.1 µm, no escape, no contact between hands.
    """

    all_inside_s: float
    inside_fraction_after: float
    settled_s: float
    outside_at_end: int
    closest_fingertips_um: float
    closest_fingertips_s: float
    collision_distance_um: float
    controller_distance_um: float
    escapes: int
    cross_hand_contacts: int
    closest_object_gap_um: float
    success: bool

    def as_dict(self) -> dict[str, float | int | bool]:
        """The outcome as plain values."""
        return asdict(self)


def task_circles(result: SimulationResult, margin_um: float = AIM_MARGIN_UM) -> list[Circle]:
    """Each hand's task circle: the circle its controller aims at, ``margin_um`` larger.

    Raises
    ------
    ValueError
        If the result has no readable scenario or a region is not a circle.
    """
    shapes = m.region_shapes(result)
    if shapes is None:
        raise ValueError("the result holds no scenario with regions")
    if not all(isinstance(s, Circle) for s in shapes):
        raise ValueError("gather regions must be circles")
    return [Circle(radius_um=s.radius_um + margin_um) for s in shapes]  # type: ignore[attr-defined]


def closest_gaps_um(
    points: np.ndarray, owner: np.ndarray, radius: np.ndarray, cutoff_um: float
) -> np.ndarray:
    """Per frame, the smallest surface gap between discs of different owners, (T,).

    ``points`` (T, P, 2) centres, ``owner`` and ``radius`` (P,); only centres at most
    ``cutoff_um`` apart are compared, a frame without such a pair gets ``cutoff_um − 2 max
    radius``.
    """
    closest = np.full(points.shape[0], cutoff_um - 2.0 * float(radius.max(initial=0.0)))
    for t, frame in enumerate(points):
        pairs = cKDTree(frame).query_pairs(cutoff_um, output_type="ndarray")
        pairs = pairs[owner[pairs[:, 0]] != owner[pairs[:, 1]]]
        if len(pairs):
            d = np.linalg.norm(frame[pairs[:, 0]] - frame[pairs[:, 1]], axis=1)
            closest[t] = min(closest[t], float((d - radius[pairs].sum(axis=1)).min()))
    return closest


def _hand_of_body(result: SimulationResult, label: str) -> int | None:
    match = _LABEL.match(label)
    if match is None:
        return None
    index = int(match.group(2))
    if match.group(1) == "fingertips":
        hand = int(result.fingertip_hand[index])
        return hand if hand >= 0 else None
    owners = np.flatnonzero(result.hand_object == index)
    return int(owners[0]) if len(owners) else None


def cross_hand_contacts(result: SimulationResult) -> int:
    """Number of ``contact_begin`` events between bodies of two different hands."""
    count = 0
    for event in result.events_of("contact_begin"):
        a, b = _hand_of_body(result, event.body), _hand_of_body(result, event.other)
        count += a is not None and b is not None and a != b
    return count


def measure_gather(
    result: SimulationResult,
    margin_um: float = AIM_MARGIN_UM,
    r_um: float = COLLISION_DISTANCE_UM,
) -> GatherOutcome:
    """Measure a gather (or sort) run; see the module notes.

    Parameters
    ----------
    result
        The run, e.g. from :func:`~microhands.storage.result.load_result`.
    margin_um
        How much larger each task circle is than the controller's.
    r_um
        The task's collision distance between fingertip centres.

    Returns
    -------
    GatherOutcome
        Every measure and the verdict.
    """
    excess = m.region_excess_um(result, task_circles(result, margin_um))
    inside = np.all(excess <= 0.0, axis=1)
    first = m.first_time(result, inside)
    after = m.fraction_after(inside, int(np.argmax(inside))) if inside.any() else 0.0
    outside = np.flatnonzero(~inside)
    settled = (
        float("nan") if not inside[-1]
        else float(result.time[outside[-1] + 1]) if len(outside) else float(result.time[0])
    )  # fmt: skip
    controller = m.scenario_data(result).get("controller", {})
    r_c = float(controller.get("collision_distance_um", np.nan))
    r = r_um
    tips = result.fingertip_hand >= 0
    hand = result.fingertip_hand[tips]
    cutoff_tips = 2.0 * max(r, r_c) if np.isfinite(r_c) else 2.0 * r
    tip_d = closest_gaps_um(result["y"][:, tips], hand, np.zeros(len(hand)), cutoff_tips)
    radius = m.object_radius_um(result)
    cutoff = 2.0 * float(radius.max(initial=0.0)) + r
    object_gap = closest_gaps_um(result["x"], np.arange(len(radius)), radius, cutoff)
    escapes, contacts = m.escapes(result), cross_hand_contacts(result)
    closest = float(tip_d.min())
    success = bool(
        np.isfinite(settled)
        and result.time[-1] - settled >= STAY_S
        and closest >= r - m.DISTANCE_TOLERANCE_UM
        and escapes == 0
        and contacts == 0
    )
    return GatherOutcome(
        all_inside_s=first,
        inside_fraction_after=float(after),
        settled_s=settled,
        outside_at_end=int((excess[-1] > 0.0).sum()),
        closest_fingertips_um=closest,
        closest_fingertips_s=float(result.time[int(np.argmin(tip_d))]),
        collision_distance_um=r,
        controller_distance_um=r_c,
        escapes=escapes,
        cross_hand_contacts=contacts,
        closest_object_gap_um=float(object_gap.min()) if len(radius) > 1 else float("inf"),
        success=success,
    )
