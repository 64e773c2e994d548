"""Discrete events of a run (escapes, contacts, limits), recorded next to the time series."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

EventKind = Literal[
    "bead_escape",
    "bead_recaptured",
    "contact_begin",
    "contact_end",
    "stage_limit",
    "trap_outside_fov",
    "contact_unresolved",
    "detection_missed",
    "identity_lost",
]

EVENT_KINDS: tuple[str, ...] = EventKind.__args__  # type: ignore[attr-defined]

EVENT_VALUE_UNITS: dict[str, tuple[str, str]] = {
    "bead_escape": ("um", "largest trap–bead distance during the frame"),
    "bead_recaptured": ("um", "trap–bead distance at the end of the frame"),
    "contact_begin": ("um", "overlap depth of the pair (< 0: gap)"),
    "contact_end": ("um", "overlap depth of the pair (< 0: gap)"),
    "contact_unresolved": ("um", "largest overlap the contact solver left"),
    "stage_limit": ("", "no value (NaN)"),
    "trap_outside_fov": ("", "no value (NaN)"),
    "detection_missed": ("frames", "frames since the body was last detected"),
    "identity_lost": ("frames", "frames since the body was last detected"),
}
"""Unit and meaning of :attr:`Event.value` for each kind (written per event into result files)."""


@dataclass(frozen=True, kw_only=True, slots=True)
class Event:
    """Something that happened at one frame.

    Parameters
    ----------
    time_s
        Time of the frame at whose end it was detected.
    kind
        One of :data:`EVENT_KINDS`.
    body
        Scenario-style name of the (first) body involved, e.g. ``"fingertips[3]"``, or ``""``.
    other
        Name of the second body of a contact, or ``""``.
    value
        A number that qualifies the event (trap–bead distance in µm for an escape, depth for a
        contact, position for a stage limit), NaN when none applies.
    """

    time_s: float
    kind: EventKind
    body: str = ""
    other: str = ""
    value: float = float("nan")
