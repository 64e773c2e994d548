"""A whole sweep: run the tasks (:mod:`~microhands.sweeps.engine`), then write ``sweep.nc``,
the figures and ``report.md`` into the output folder."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import xarray as xr

from microhands.figures.sweeps import sweep_figures
from microhands.sweeps.engine import SweepRun, run_sweep, sweep_tasks
from microhands.sweeps.results import assemble, save_dataset, write_report
from microhands.sweeps.spec import SweepPlan
from microhands.sweeps.task import SweepTask, TaskOutcome, run_task


@dataclass(frozen=True, kw_only=True)
class SweepOutcome:
    """What :func:`execute_sweep` produced."""

    dataset: xr.Dataset
    run: SweepRun
    files: dict[str, Path]
    wall_time_s: float


def execute_sweep(
    plan: SweepPlan,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    task_function: Callable[[SweepTask], TaskOutcome] = run_task,
    on_client: Callable[[Any], None] | None = None,
    client: Any = None,
) -> SweepOutcome:
    """Run ``plan`` into ``out_dir`` (resuming what is done) and write its data and report.

    See :func:`microhands.sweeps.engine.run_sweep` for the parameters.
    """
    start = time.perf_counter()
    out = Path(out_dir)
    run = run_sweep(plan, out, workers=workers, scheduler=scheduler, progress=progress,
                    task_function=task_function, on_client=on_client, client=client)  # fmt: skip
    dataset = assemble(plan, sweep_tasks(plan), run.records)
    files = {"data": save_dataset(dataset, out / "sweep.nc")}
    figures = sweep_figures(dataset, out)
    wall = time.perf_counter() - start
    files["report"] = write_report(dataset, plan, out / "report.md", wall_time_s=wall,
                                   figures=figures)  # fmt: skip
    files.update({path.stem: path for path in figures})
    return SweepOutcome(dataset=dataset, run=run, files=files, wall_time_s=wall)
