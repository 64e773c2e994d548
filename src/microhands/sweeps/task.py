"""One run of a sweep: what a Dask worker executes, and what it sends back.

:func:`run_task` is a plain function of a :class:`SweepTask` (picklable data only), so it runs
the same in a local process, a LocalCluster worker or a worker on a cluster node.
"""

from __future__ import annotations

import hashlib
import json
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from microhands.experiments.registry import get_experiment
from microhands.experiments.runner import measure
from microhands.scenario.loading import validate_scenario
from microhands.simulator import simulate
from microhands.sweeps.measures import MEASURES


@dataclass(frozen=True, kw_only=True)
class SweepTask:
    """One (grid point, seed) of a sweep.

    Attributes
    ----------
    key
        Unique name of the task, also its Dask key and its file name: ``p<point>-s<seed>-<hash>``
        with a hash of everything that determines the outcome (so a changed sweep file never
        reuses a stale task file).
    point, seed_index
        Where the task sits in the grid.
    scenario
        The run's scenario as plain YAML data, its seed included.
    experiment
        The base experiment (its claims), or ``None``.
    measures
        Named measures to compute.
    keep_result
        Send the run's result file back as NetCDF bytes.
    """

    key: str
    point: int
    seed_index: int
    scenario: dict[str, Any]
    experiment: str | None
    measures: tuple[str, ...]
    keep_result: bool = False


def task_key(point: int, seed_index: int, content: dict[str, Any]) -> str:
    """The key of a task: its grid position and a hash of ``content``."""
    text = json.dumps(content, sort_keys=True, default=repr)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return f"p{point}-s{seed_index}-{digest}"


@dataclass(frozen=True, kw_only=True)
class TaskOutcome:
    """What a finished task sends back.

    Attributes
    ----------
    key, point, seed_index
        As in the task.
    measures
        Named measure → value (floats; NaN where a measure has no value).
    claims
        The experiment's claims (:meth:`~microhands.experiments.measures.Claim.as_dict`).
    wall_time_s
        Wall time of the run and its measures in the worker.
    result_netcdf
        The result file (with ``keep_result``), else ``None``.
    """

    key: str
    point: int
    seed_index: int
    measures: dict[str, float]
    claims: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = 0.0
    result_netcdf: bytes | None = None


def run_task(task: SweepTask) -> TaskOutcome:
    """Run one task: build the scenario, simulate it, compute its measures."""
    start = time.perf_counter()
    scenario = validate_scenario(task.scenario, source=task.key)
    setup = scenario.to_setup()
    controller = scenario.make_controller(setup)
    result = simulate(setup, controller, progress=False, scenario_text=scenario.to_yaml())
    claims = []
    if task.experiment is not None and {"claims", "success"} & set(task.measures):
        claims = measure(result, get_experiment(task.experiment))
    values: dict[str, float] = {}
    for name in task.measures:
        if name == "claims":
            continue
        if name == "success" and task.experiment is not None:
            values[name] = float(all(claim.passed for claim in claims))
        else:
            function = MEASURES[name]
            assert function is not None
            values[name] = float(function(result))
    netcdf = None
    if task.keep_result:
        # through a file: in-memory NetCDF asks for a Dask lock on the buffer inside a worker
        with tempfile.TemporaryDirectory(prefix="microhands-") as folder:
            netcdf = result.save(Path(folder) / "result.nc").read_bytes()
    return TaskOutcome(
        key=task.key,
        point=task.point,
        seed_index=task.seed_index,
        measures=values,
        claims=[claim.as_dict() for claim in claims] if "claims" in task.measures else [],
        wall_time_s=time.perf_counter() - start,
        result_netcdf=netcdf,
    )
