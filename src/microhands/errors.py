"""Exceptions raised at the package's edges.

Both carry a one-line, human-readable message; the CLI prints it as ``error: <message>`` and
exits with code 2 (:class:`ScenarioError`) or 1 (:class:`SimulationError`).
"""

from __future__ import annotations


class ScenarioError(ValueError):
    """Bad input: a scenario that cannot be read or is physically inadmissible.

    The message is one line naming the file, the field and the offending value, e.g.
    ``"bad.yaml: objects.1.radius_um: must be > 0 (got -1.0)"``.
    """


class SimulationError(RuntimeError):
    """A run that was admissible on paper but failed while it ran (e.g. the state blew up)."""
