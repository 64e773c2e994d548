"""Run a sweep on Dask: every (grid point × seed) a task, finished tasks kept on disk at once.

The driver (this process) submits the tasks not yet done to a Dask cluster, a
``distributed.LocalCluster`` of single-threaded worker processes by default or an existing
cluster by its scheduler address, and writes each task's record atomically into
``<out>/tasks/<key>.json`` the moment it completes (its result file into
``<out>/results/<key>.nc`` with ``keep_results``). A rerun of the same sweep skips every task
whose record says ``done``; failed tasks are run again. A task whose worker dies is rescheduled
by Dask on another worker; one that raises is recorded as ``failed`` with its error, and the
sweep goes on. Only the driver writes, so workers need no access to ``<out>``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dask
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from microhands.storage.atomic import write_atomically
from microhands.sweeps.spec import SweepPlan
from microhands.sweeps.task import SweepTask, TaskOutcome, run_task, task_key
from microhands.sweeps.worker import NumbaWorkerSetup

TASKS_FOLDER = "tasks"
RESULTS_FOLDER = "results"
SCHEDULER_TIMEOUT_S = 30
"""How long to wait for an existing scheduler to answer."""
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings for the LocalCluster's workers. A worker's housekeeping in its own process (the
statistical profiler sampling the task's thread every 10 ms, the 20 ms event-loop tick, the
system monitor) takes the GIL from a task whose frames are mostly Python: measured here, exp1
ran 12 % slower inside a default worker than in a plain process, and as fast with these
settings (docs/sweeps.md gives them for the workers of a cluster too)."""


def sweep_tasks(plan: SweepPlan) -> list[SweepTask]:
    """Every task of ``plan``, point-major (point 0 seed 0, point 0 seed 1, …)."""
    tasks = []
    for point in range(len(plan.points)):
        for seed_index in range(len(plan.seeds)):
            scenario = plan.scenario_data(point, seed_index)
            content = {"scenario": scenario, "experiment": plan.experiment,
                       "measures": list(plan.measures), "keep": plan.keep_results}  # fmt: skip
            tasks.append(
                SweepTask(
                    key=task_key(point, seed_index, content),
                    point=point,
                    seed_index=seed_index,
                    scenario=scenario,
                    experiment=plan.experiment,
                    measures=plan.measures,
                    keep_result=plan.keep_results,
                )
            )
    return tasks


def _write_json(path: Path, record: dict[str, Any]) -> None:
    text = json.dumps(record, indent=1, ensure_ascii=False)

    def write(temporary: str) -> None:
        Path(temporary).write_text(text + "\n", encoding="utf-8")

    write_atomically(path, write)


def done_record(outcome: TaskOutcome) -> dict[str, Any]:
    """The record of a finished task (JSON; floats round-trip exactly, NaN as NaN)."""
    return {"key": outcome.key, "point": outcome.point, "seed_index": outcome.seed_index,
            "status": "done", "measures": outcome.measures, "claims": outcome.claims,
            "wall_time_s": outcome.wall_time_s, "error": ""}  # fmt: skip


def failed_record(task: SweepTask, error: BaseException) -> dict[str, Any]:
    """The record of a task that raised."""
    message = " ".join(f"{type(error).__name__}: {error}".split())
    return {"key": task.key, "point": task.point, "seed_index": task.seed_index,
            "status": "failed", "measures": {}, "claims": [], "wall_time_s": math.nan,
            "error": message}  # fmt: skip


def load_records(folder: Path, keys: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The task records in ``folder`` whose key is one of ``keys`` (unreadable ones skipped)."""
    records = {}
    for key in keys:
        path = folder / f"{key}.json"
        try:
            record = json.loads(path.read_text("utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and record.get("key") == key:
            records[key] = record
    return records


@dataclass(frozen=True, kw_only=True)
class SweepRun:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    records
        Every task's record, by key.
    ran, skipped
        Tasks run now, and tasks found done from an earlier run.
    failed
        Tasks whose record says ``failed``.
    """

    records: dict[str, dict[str, Any]]
    ran: int
    skipped: int
    failed: int


@contextlib.contextmanager
def open_client(
    workers: int | None, scheduler: str | None, warmup: dict[str, Any]
) -> Iterator[Any]:
    """A Dask client: to ``scheduler``, or to a new LocalCluster of ``workers`` processes.

    Every worker, present and future, gets :class:`~microhands.sweeps.worker.NumbaWorkerSetup`.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        cluster = None
    else:
        n = workers or os.cpu_count() or 1
        with dask.config.set(WORKER_CONFIG):
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.CRITICAL,
            )
        client = Client(cluster)
    try:
        client.register_plugin(NumbaWorkerSetup(warmup))
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _progress(console: Console | None) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("failed {task.fields[failed]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console or Console(stderr=True),
        disable=console is None,
    )


def run_sweep(
    plan: SweepPlan,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    task_function: Callable[[SweepTask], TaskOutcome] = run_task,
    on_client: Callable[[Any], None] | None = None,
    client: Any = None,
) -> SweepRun:
    """Run the tasks of ``plan`` not yet done in ``out_dir``; return every task's record.

    Parameters
    ----------
    plan
        The checked sweep.
    out_dir
        Existing folder; ``tasks/`` (and ``results/``) are made in it.
    workers
        Worker processes of the LocalCluster (default: one per core); ignored with
        ``scheduler``.
    scheduler
        Address of an existing Dask scheduler (``tcp://host:8786``).
    progress
        Show a progress bar (done, failed, ETA) on stderr.
    task_function
        What each task runs (tests substitute one).
    on_client
        Called with the client once the tasks are submitted (tests use it to kill a worker).
    client
        An open client (:func:`open_client`) to use instead of making one (several sweeps on
        one cluster).
    """
    out = Path(out_dir)
    tasks_dir = out / TASKS_FOLDER
    tasks_dir.mkdir(exist_ok=True)
    if plan.keep_results:
        (out / RESULTS_FOLDER).mkdir(exist_ok=True)
    tasks = sweep_tasks(plan)
    previous = load_records(tasks_dir, [t.key for t in tasks])
    todo = [t for t in tasks if previous.get(t.key, {}).get("status") != "done"]
    failed = 0
    if todo:
        opened = (contextlib.nullcontext(client) if client is not None
                  else open_client(workers, scheduler, tasks[0].scenario))  # fmt: skip
        with opened as client, _progress(Console(stderr=True) if progress else None) as bar:
            from distributed import as_completed

            bar_task = bar.add_task("sweep", total=len(tasks), failed=0,
                                    completed=len(tasks) - len(todo))  # fmt: skip
            by_key = {t.key: t for t in todo}
            futures = [client.submit(task_function, t, key=t.key, pure=False) for t in todo]
            if on_client is not None:
                on_client(client)
            for future in as_completed(futures):
                task = by_key[future.key]
                if future.status == "finished":
                    outcome = future.result()
                    if outcome.result_netcdf is not None:
                        _write_bytes(out / RESULTS_FOLDER / f"{task.key}.nc", outcome.result_netcdf)
                    _write_json(tasks_dir / f"{task.key}.json", done_record(outcome))
                else:
                    failed += 1
                    _write_json(
                        tasks_dir / f"{task.key}.json", failed_record(task, future.exception())
                    )
                future.release()
                bar.update(bar_task, advance=1, failed=failed)
    records = load_records(tasks_dir, [t.key for t in tasks])
    n_failed = sum(r.get("status") != "done" for r in records.values())
    return SweepRun(records=records, ran=len(todo), skipped=len(tasks) - len(todo), failed=n_failed)


def _write_bytes(path: Path, data: bytes) -> None:
    def write(temporary: str) -> None:
        Path(temporary).write_bytes(data)

    write_atomically(path, write)
