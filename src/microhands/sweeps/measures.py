"""The named measures a sweep can keep per run, each computed from the run's result alone.

=============================  ===============================================================
``claims``                     every claim of the base experiment: its measured value and
                               whether it passed (packaged experiments only)
``success``                    1 when the run succeeded, else 0: every claim passed (an
                               experiment), or no bead escaped and every hand's object is inside
                               its region at the last frame (any other scenario)
``escapes``                    number of ``bead_escape`` events
``time_to_region_s``           first time from which every hand's object stays inside its
                               region to the end of the run (NaN: never), judged against the
                               regions the hands have at the end
``min_inter_hand_distance_um`` smallest centre distance between fingertips of different hands
``max_grasp_drift_um``         largest drift of an object within its hand's formation
``final_region_error``         largest ‖Δξ_k‖ over the hands at the last frame
=============================  ===============================================================

"Inside its region" is :data:`microhands.experiments.measures.INSIDE_TOLERANCE_UM` at most
outside it, as for the experiments' claims (region shapes from the result's own scenario; when
they are unknown, a region error of exactly 0).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from microhands.experiments import measures as m
from microhands.storage.result import SimulationResult


def _inside(result: SimulationResult) -> np.ndarray:
    """Whether every hand with a region at the end has its object inside it, per frame, (T,).

    Judged against the shapes the hands have at the last frame (a task timeline may change
    them); without known shapes, by a region error of exactly 0.
    """
    if "region_error" not in result.telemetry:
        return np.zeros(len(result.time), dtype=bool)
    schedule = m.region_shapes_over_time(result)
    if schedule is None or "region_reference" not in result.telemetry:
        return np.all(result["region_error"] == 0.0, axis=1)
    shapes = schedule.at(len(result.time) - 1)
    active = np.array([shape is not None for shape in shapes])
    if not active.any():
        return np.zeros(len(result.time), dtype=bool)
    fill = next(shape for shape in shapes if shape is not None)
    excess = m.region_excess_um(result, [shape or fill for shape in shapes])
    return np.all(excess[:, active] <= m.INSIDE_TOLERANCE_UM, axis=1)


def time_to_region_s(result: SimulationResult) -> float:
    """First time from which every object stays inside its region to the end (NaN: never)."""
    return m.holds_from_s(result, _inside(result))


def scenario_success(result: SimulationResult) -> float:
    """1.0 when no bead escaped and every object is inside its region at the end, else 0.0."""
    return float(m.escapes(result) == 0 and bool(_inside(result)[-1]))


def final_region_error(result: SimulationResult) -> float:
    """Largest ‖Δξ_k‖ over the hands at the last frame (NaN without a region)."""
    if "region_error" not in result.telemetry:
        return float("nan")
    return float(np.max(result["region_error"][-1]))


MEASURES: dict[str, Callable[[SimulationResult], float] | None] = {
    "claims": None,
    "success": scenario_success,
    "escapes": lambda result: float(m.escapes(result)),
    "time_to_region_s": time_to_region_s,
    "min_inter_hand_distance_um": lambda result: float(m.inter_hand_distance_um(result).min()),
    "max_grasp_drift_um": lambda result: float(np.max(m.grasp_drift_um(result), initial=0.0)),
    "final_region_error": final_region_error,
}
"""Every named measure: a function of the result (``None``: computed from the claims)."""

UNITS = {
    "success": "1",
    "escapes": "1",
    "time_to_region_s": "s",
    "min_inter_hand_distance_um": "um",
    "max_grasp_drift_um": "um",
    "final_region_error": "um^(2beta-1)",
}
"""Unit of each named measure, for the result file."""
