"""Task timelines: phases that start on conditions and send task commands to the paper's controller.

A :class:`Phase` has a start :class:`Condition`, a tuple of actions and an optional ``done``
condition. :class:`TaskController` wraps a
:class:`~microhands.control.paper_controller.PaperController`
and, every control step, before the inner controller computes its command:

1. starts every phase that has not started yet and whose start condition holds, applying its
   actions in order (each phase starts at most once);
2. marks as finished every started phase whose ``done`` condition holds (``done=None``: finished
   in the step it started).

Phases are independent of their order in the list; order them with :class:`PhaseFinished`. Steps
1–2 are repeated within the frame until nothing changes, so a chain of phases waiting on each
other with no delay runs in one frame. Conditions read the measurement and the inner
controller's public state (its regions, stage trajectory and active hands); actions call the
inner controller's task methods. Times are the measurement's time stamps: absolute simulation
(or rig) time, also inside a scaling or trajectory an action installs.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microhands.control.formation import RELEASE_SIDES, ReleaseSide
from microhands.control.paper_controller import PaperController
from microhands.control.region_scaling import Scaling
from microhands.control.regions import DynamicRegion
from microhands.control.stage_control import StageTrajectory
from microhands.interface import Command, Measurement, RigDescription
from microhands.physics.surface_distance import surface_gap

FloatArray = NDArray[np.float64]

TIME_TOLERANCE_S = 1e-9
"""Slack on time comparisons, so that ``AtTime(0.5)`` holds at the frame stamped 0.5 s."""


def _finite(owner: str, name: str, value: float, *, low: float | None = None) -> None:
    if not math.isfinite(value) or (low is not None and value < low):
        bound = "" if low is None else f" >= {low:g}"
        raise ValueError(f"{owner}.{name} must be a finite number{bound} (got {value!r})")


def _ints(values: Sequence[int] | None) -> tuple[int, ...] | None:
    return None if values is None else tuple(int(v) for v in values)


# --------------------------------------------------------------------------- conditions


class Condition(Protocol):
    """Something that holds or not at a frame."""

    def holds(self, task: TaskController, measurement: Measurement) -> bool:
        """Whether the condition holds for ``measurement``, given the task's state."""
        ...


@dataclass(frozen=True, slots=True)
class AtTime:
    """Holds from ``time_s`` on (``t ≥ time_s``, within :data:`TIME_TOLERANCE_S`)."""

    time_s: float

    def __post_init__(self) -> None:
        _finite("AtTime", "time_s", self.time_s)

    def holds(self, task: TaskController, measurement: Measurement) -> bool:
        """``t ≥ time_s``."""
        return measurement.time_s >= self.time_s - TIME_TOLERANCE_S


def object_gap_um(
    measurement: Measurement, semi_axes_um: FloatArray, first: int, second: int
) -> float:
    """True surface gap between two measured objects (µm, < 0: overlap).

    The shortest distance between the two outlines (ellipses or circles) at the measured centres
    and angles (:func:`microhands.physics.surface_distance.surface_gap`).
    """
    x = np.asarray(measurement.object_position_um, dtype=float)
    angle = np.asarray(measurement.object_angle_rad, dtype=float)
    axes = np.asarray(semi_axes_um, dtype=float)
    return float(surface_gap(
        np.ascontiguousarray(x[first]), axes[first, 0], axes[first, 1], float(angle[first]),
        np.ascontiguousarray(x[second]), axes[second, 0], axes[second, 1], float(angle[second]),
    ))  # fmt: skip


@dataclass(frozen=True, slots=True)
class ObjectsInContact:
    """Holds while objects ``first`` and ``second`` are at most ``gap_um`` apart (surfaces)."""

    first: int
    second: int
    gap_um: float = 0.1

    def __post_init__(self) -> None:
        if self.first == self.second:
            raise ValueError(f"ObjectsInContact needs two different objects (got {self.first})")
        _finite("ObjectsInContact", "gap_um", self.gap_um)

    def holds(self, task: TaskController, measurement: Measurement) -> bool:
        """``gap ≤ gap_um``, the gap from :func:`object_gap_um`."""
        gap = object_gap_um(measurement, task.object_semi_axes_um, self.first, self.second)
        return gap <= self.gap_um


@dataclass(frozen=True, slots=True)
class InsideRegion:
    """Holds while every listed hand's object is in that hand's current region.

    Each hand's region (the inner controller's ``regions[k]``, as set by the timeline so far) is
    evaluated at the measured position of its object; a merged hand's object is the mean of the
    objects it holds (as the controller does). Hands merged away are skipped.

    Parameters
    ----------
    hands
        The hands to check; ``None``: every active hand.
    max_region_error
        Largest ‖Δξ_k‖ (15) counted as zero (units of the recorded ``region_error``). With β > 2
        a noise-free object approaches the boundary only asymptotically, so ``0`` (strictly
        inside) may never hold there; a small tolerance makes the condition reachable.
    """

    hands: tuple[int, ...] | None = None
    max_region_error: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hands", _ints(self.hands))
        _finite("InsideRegion", "max_region_error", self.max_region_error, low=0.0)

    def holds(self, task: TaskController, measurement: Measurement) -> bool:
        """Every listed active hand has ‖Δξ_k‖ ≤ ``max_region_error``."""
        m, inner = measurement, task.inner
        active = inner.active_hands
        x = task.hand_positions_um(m)
        hands = range(len(active)) if self.hands is None else self.hands
        for k in hands:
            if not active[k]:
                continue
            ev = inner.regions[k].evaluate(
                m.time_s, x[k : k + 1], m.stage_position_um, m.stage_velocity_um_s
            )
            if ev.error_norm[0] > self.max_region_error:
                return False
        return True


@dataclass(frozen=True, slots=True)
class StageReached:
    """Holds while ``‖z − z_d(t)‖ ≤ tolerance_um``, z_d from the controller's stage trajectory."""

    tolerance_um: float

    def __post_init__(self) -> None:
        _finite("StageReached", "tolerance_um", self.tolerance_um, low=0.0)

    def holds(self, task: TaskController, measurement: Measurement) -> bool:
        """Distance of the measured stage from the current trajectory's z_d(t)."""
        z_d = task.inner.stage.trajectory.at(measurement.time_s)[0]
        return float(np.linalg.norm(measurement.stage_position_um - z_d)) <= self.tolerance_um


@dataclass(frozen=True, slots=True)
class PhaseFinished:
    """Holds from ``delay_s`` after the phase called ``name`` finished."""

    name: str
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        _finite("PhaseFinished", "delay_s", self.delay_s, low=0.0)

    def holds(self, task: TaskController, measurement: Measurement) -> bool:
        """``t ≥ t_finished + delay_s``."""
        finished = task.phase_times[self.name][1]
        return finished is not None and (
            measurement.time_s >= finished + self.delay_s - TIME_TOLERANCE_S
        )


@dataclass(frozen=True, slots=True)
class AllOf:
    """Holds while every one of ``conditions`` holds."""

    conditions: tuple[Condition, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "conditions", tuple(self.conditions))
        if not self.conditions:
            raise ValueError("AllOf needs at least one condition")

    def holds(self, task: TaskController, measurement: Measurement) -> bool:
        """All of them."""
        return all(c.holds(task, measurement) for c in self.conditions)


def _conditions(condition: Condition) -> Iterator[Condition]:
    """The condition and, for :class:`AllOf`, every condition inside it."""
    yield condition
    if isinstance(condition, AllOf):
        for part in condition.conditions:
            yield from _conditions(part)


# --------------------------------------------------------------------------- actions


class Action(Protocol):
    """A task command, applied once when its phase starts."""

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """Send the command to ``task.inner``."""
        ...


def _hands_of(task: TaskController, hands: tuple[int, ...] | None) -> Sequence[int]:
    return range(len(task.inner.regions)) if hands is None else hands


@dataclass(frozen=True, slots=True)
class SetRegion:
    """Give the listed hands (``None``: every hand) ``region``."""

    hands: tuple[int, ...] | None
    region: DynamicRegion

    def __post_init__(self) -> None:
        object.__setattr__(self, "hands", _ints(self.hands))

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """:meth:`PaperController.set_region` for each hand."""
        for k in _hands_of(task, self.hands):
            task.inner.set_region(k, self.region)


@dataclass(frozen=True, slots=True)
class SetScaling:
    """Replace S(t) of the listed hands' current regions (``None``: every hand).

    Shape, reference, strengths and β are kept (:func:`dataclasses.replace`). The new scaling
    reads absolute time: (59) installed at t = 5 s is already shrinking.
    """

    hands: tuple[int, ...] | None
    scaling: Scaling

    def __post_init__(self) -> None:
        object.__setattr__(self, "hands", _ints(self.hands))

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """One new region per distinct old region (hands sharing a region keep sharing it)."""
        replaced: dict[int, DynamicRegion] = {}
        for k in _hands_of(task, self.hands):
            old = task.inner.regions[k]
            if id(old) not in replaced:
                replaced[id(old)] = dataclasses.replace(old, scaling=self.scaling)
            task.inner.set_region(k, replaced[id(old)])


@dataclass(frozen=True, slots=True)
class Release:
    """Start repositioning ``fingertips`` (indices of the rig's fingertips), leaving to ``side``
    of their formations' motion (``"own"``, ``"left"``, ``"right"``:
    :meth:`PaperController.release`)."""

    fingertips: tuple[int, ...]
    side: ReleaseSide = "own"

    def __post_init__(self) -> None:
        object.__setattr__(self, "fingertips", _ints(self.fingertips))
        if self.side not in RELEASE_SIDES:
            raise ValueError(f"Release.side must be one of {', '.join(RELEASE_SIDES)}")

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """:meth:`PaperController.release`."""
        task.inner.release(self.fingertips, measurement, self.side)


@dataclass(frozen=True, slots=True)
class Merge:
    """Make hands ``keep`` and ``other`` one hand (``keep``) holding both objects."""

    keep: int
    other: int

    def __post_init__(self) -> None:
        if self.keep == self.other:
            raise ValueError(f"Merge needs two different hands (got {self.keep})")

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """:meth:`TaskController.merge_hands`."""
        task.merge_hands(self.keep, self.other, measurement)


@dataclass(frozen=True, slots=True)
class RotateTo:
    """Turn ``hand`` to ``angle_rad`` from its start (from the merge, for a merged hand)."""

    hand: int
    angle_rad: float

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """:meth:`PaperController.rotate_to`."""
        task.inner.rotate_to(self.hand, self.angle_rad)


@dataclass(frozen=True, slots=True)
class RotateAt:
    """Turn ``hand`` at ``rate_rad_s`` (``0`` stops it)."""

    hand: int
    rate_rad_s: float

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """:meth:`PaperController.rotate_at`."""
        task.inner.rotate_at(self.hand, self.rate_rad_s)


@dataclass(frozen=True, slots=True)
class SetStageTrajectory:
    """Give the stage a new desired trajectory (read in absolute time)."""

    trajectory: StageTrajectory

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """:meth:`PaperController.set_stage_trajectory`."""
        task.inner.set_stage_trajectory(self.trajectory)


@dataclass(frozen=True, slots=True)
class ScaleFormation:
    """Scale every desired fingertip offset of ``hand`` by ``factor`` (S_ij = factor·I, (16))."""

    hand: int
    factor: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.factor) and self.factor > 0):
            raise ValueError(f"ScaleFormation.factor must be finite and > 0 (got {self.factor!r})")

    def apply(self, task: TaskController, measurement: Measurement) -> None:
        """:meth:`PaperController.set_formation_scaling`."""
        task.inner.set_formation_scaling(self.hand, self.factor * np.eye(2))


# --------------------------------------------------------------------------- phases


@dataclass(frozen=True, slots=True)
class Phase:
    """A named step of a task.

    Parameters
    ----------
    name
        Unique within the timeline (:class:`PhaseFinished` refers to it).
    start
        The phase starts (its actions are applied) the first frame this holds.
    actions
        Applied in order when the phase starts.
    done
        The phase is finished the first frame this holds at or after its start; ``None``:
        finished when it starts.
    """

    name: str
    start: Condition
    actions: tuple[Action, ...] = ()
    done: Condition | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "actions", tuple(self.actions))

    def conditions(self) -> Iterator[Condition]:
        """Every condition of the phase, nested ones included."""
        yield from _conditions(self.start)
        if self.done is not None:
            yield from _conditions(self.done)


def _check_phases(phases: tuple[Phase, ...]) -> None:
    names = [p.name for p in phases]
    for name in names:
        if names.count(name) > 1:
            raise ValueError(f"phase name {name!r} used more than once")
    for phase in phases:
        for condition in phase.conditions():
            if isinstance(condition, PhaseFinished) and condition.name not in names:
                raise ValueError(f"phase {phase.name!r} waits for no such phase {condition.name!r}")


class TaskController:
    """The paper's controller driven by a task timeline.

    Implements :class:`~microhands.interface.AdaptiveController` (V is evaluated for it as for
    the inner controller). Each step adds the telemetry ``phase_started`` and
    ``phase_finished``, (n_phases,): 1 from the frame a phase started (finished) on, else 0.

    Parameters
    ----------
    inner
        The controller the actions command.
    phases
        The timeline.
    object_semi_axes_um
        Semi-axes (a, b) of every object, (O, 2), for :class:`ObjectsInContact`.
    """

    def __init__(
        self, inner: PaperController, phases: Sequence[Phase], object_semi_axes_um: ArrayLike
    ) -> None:
        self.inner = inner
        self.phases = tuple(phases)
        _check_phases(self.phases)
        self.object_semi_axes_um = np.asarray(object_semi_axes_um, dtype=float).reshape(-1, 2)
        self._initial_trajectory = inner.stage.trajectory
        self._hand_objects: list[tuple[int, ...]] = []
        self._started: list[float | None] = [None] * len(self.phases)
        self._finished: list[float | None] = [None] * len(self.phases)

    @property
    def initial_regions(self) -> tuple[DynamicRegion, ...]:
        """The inner controller's initial regions."""
        return self.inner.initial_regions

    def adaptation_gains(self) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
        """The inner controller's L_k and L_s diagonals."""
        return self.inner.adaptation_gains()

    @property
    def phase_times(self) -> dict[str, tuple[float | None, float | None]]:
        """Name → (start time, finish time) of every phase; ``None`` where not (yet) reached."""
        return {
            p.name: (s, f)
            for p, s, f in zip(self.phases, self._started, self._finished, strict=True)
        }

    @property
    def hand_objects(self) -> tuple[tuple[int, ...], ...]:
        """The objects each hand holds (several after a merge, none for a merged-away hand)."""
        return tuple(self._hand_objects)

    def hand_positions_um(self, measurement: Measurement) -> FloatArray:
        """Each hand's object position x_k, (H, 2): the mean of the objects it holds."""
        x = measurement.object_position_um
        return np.array([x[list(o)].mean(axis=0) if o else np.full(2, np.nan)
                         for o in self._hand_objects])  # fmt: skip

    def merge_hands(self, keep: int, other: int, measurement: Measurement) -> None:
        """:meth:`PaperController.merge_hands`, keeping track of which hand holds which object."""
        self.inner.merge_hands(keep, other, measurement)
        self._hand_objects[keep] = tuple(sorted({*self._hand_objects[keep],
                                                 *self._hand_objects[other]}))  # fmt: skip
        self._hand_objects[other] = ()

    def warm_up(self) -> None:
        """The inner controller's warm-up and the surface gap of :class:`ObjectsInContact`
        (first evaluated when a phase waits for a contact), before a real-time clock starts."""
        self.inner.warm_up()
        disc = np.zeros(2)
        surface_gap(disc, 1.0, 1.0, 0.0, disc + 3.0, 1.0, 1.0, 0.0)

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        """Reset the inner controller (and its stage trajectory) and every phase."""
        self.inner.set_stage_trajectory(self._initial_trajectory)
        self.inner.reset(rig, first)
        self._hand_objects = [(int(o),) for o in rig.hand_object]
        self._started = [None] * len(self.phases)
        self._finished = [None] * len(self.phases)

    def _advance(self, measurement: Measurement) -> None:
        t = measurement.time_s
        changed = True
        while changed:
            changed = False
            for i, phase in enumerate(self.phases):
                if self._started[i] is None and phase.start.holds(self, measurement):
                    self._started[i] = t
                    for action in phase.actions:
                        action.apply(self, measurement)
                    changed = True
                running = self._started[i] is not None and self._finished[i] is None
                if running and (phase.done is None or phase.done.holds(self, measurement)):
                    self._finished[i] = t
                    changed = True

    def step(self, measurement: Measurement) -> Command:
        """Advance the timeline, then the inner controller's command with the phase telemetry."""
        self._advance(measurement)
        command = self.inner.step(measurement)
        flags = {
            "phase_started": np.array([s is not None for s in self._started], dtype=float),
            "phase_finished": np.array([f is not None for f in self._finished], dtype=float),
        }
        return dataclasses.replace(command, telemetry={**command.telemetry, **flags})
