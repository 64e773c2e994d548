"""A sweep's task records as one xarray Dataset, its NetCDF file and its report.

The Dataset has one dimension per varied parameter (named by its dotted path, coordinates its
values) and ``seed`` (the seed index; ``seed_value`` holds the scenario seed), and:

* one variable per named measure (float64; NaN where the task failed or has no value);
* with claims: ``claim_value`` and ``claim_passed`` over an extra ``claim`` dimension (passed as
  1.0/0.0, NaN where not run), the claims' ``claim_threshold``, ``claim_unit``, ``claim_op`` and
  ``claim_limit`` as coordinates; a claim measured as a word ("never") has value NaN;
* ``status`` (``done``, ``failed``, ``missing``), ``error`` and ``wall_time_s`` per task.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from microhands.experiments.measures import CLAIM_PASS_RATE, worst_value
from microhands.storage.atomic import write_atomically
from microhands.sweeps.measures import UNITS
from microhands.sweeps.spec import SweepPlan
from microhands.sweeps.task import SweepTask


def _coordinate(values: Sequence[Any]) -> np.ndarray:
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    return np.asarray([str(v) for v in values], dtype=object)


def _claim_names(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    seen: dict[str, dict[str, Any]] = {}
    for record in records:
        for claim in record.get("claims", []):
            seen.setdefault(claim["name"], claim)
    return list(seen.values())


def _number(value: Any) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)  # "nan", "inf" as written by Claim.as_dict
        except ValueError:
            return math.nan  # a word such as "never"
    return math.nan


def assemble(
    plan: SweepPlan, tasks: Sequence[SweepTask], records: dict[str, dict[str, Any]]
) -> xr.Dataset:
    """The sweep's Dataset from its tasks and their records (see the module docstring)."""
    shape = (*plan.shape, len(plan.seeds))
    dims = (*plan.parameters, "seed")
    measures = [name for name in plan.measures if name != "claims"]
    values = {name: np.full(shape, np.nan) for name in measures}
    status = np.full(shape, "missing", dtype=object)
    error = np.full(shape, "", dtype=object)
    wall = np.full(shape, np.nan)
    claims = _claim_names(list(records.values())) if "claims" in plan.measures else []
    names = [c["name"] for c in claims]
    claim_value = np.full((*shape, len(claims)), np.nan)
    claim_passed = np.full((*shape, len(claims)), np.nan)
    for task in tasks:
        record = records.get(task.key)
        if record is None:
            continue
        where = (*(np.unravel_index(task.point, plan.shape) if plan.shape else ()), task.seed_index)
        status[where] = record["status"]
        error[where] = record.get("error", "")
        wall[where] = _number(record.get("wall_time_s"))
        for name in measures:
            values[name][where] = _number(record["measures"].get(name))
        for claim in record.get("claims", []):
            j = names.index(claim["name"])
            claim_value[(*where, j)] = _number(claim["measured"])
            claim_passed[(*where, j)] = 1.0 if claim["passed"] else 0.0
    coords: dict[str, Any] = {
        p: _coordinate(v) for p, v in zip(plan.parameters, plan.values, strict=True)
    }
    coords["seed"] = np.arange(len(plan.seeds))
    data_vars: dict[str, Any] = {
        "seed_value": (
            "seed",
            np.asarray(plan.seeds, dtype=np.uint64),
            {"long_name": "scenario seed"},
        ),
        "status": (dims, status.astype(str)),
        "error": (dims, error.astype(str)),
        "wall_time_s": (
            dims,
            wall,
            {"units": "s", "long_name": "wall time of the run in its worker"},
        ),
    }
    for name in measures:
        data_vars[name] = (dims, values[name], {"units": UNITS.get(name, "1")})
    if claims:
        coords["claim"] = np.asarray(names, dtype=object).astype(str)
        coords["claim_threshold"] = (
            "claim",
            np.asarray([c["threshold"] for c in claims]).astype(str),
        )
        coords["claim_unit"] = (
            "claim",
            np.asarray([c.get("unit", "") for c in claims]).astype(str),
        )
        coords["claim_op"] = ("claim", np.asarray([c.get("op", "") for c in claims]).astype(str))
        coords["claim_limit"] = ("claim", np.asarray([_number(c.get("limit")) for c in claims]))
        data_vars["claim_value"] = ((*dims, "claim"), claim_value)
        data_vars["claim_passed"] = ((*dims, "claim"), claim_passed,
                                     {"long_name": "1 passed, 0 failed, NaN not run"})  # fmt: skip
    attrs = {"title": "microhands sweep", "source": plan.source, "base": plan.base,
             "plant": plan.plant, "root_seed": plan.root_seed,
             "measures": " ".join(plan.measures)}  # fmt: skip
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def save_dataset(dataset: xr.Dataset, path: Path) -> Path:
    """Write the Dataset as NetCDF-4, atomically."""
    return write_atomically(path, lambda temporary: dataset.to_netcdf(temporary, engine="h5netcdf"))


def _point_label(plan: SweepPlan, point: int) -> str:
    values = plan.point_values(point)
    return ", ".join(f"{p} = {v!r}" for p, v in zip(plan.parameters, values, strict=True)) or "base"


def _format(value: float, unit: str = "") -> str:
    if not math.isfinite(value):
        return "—" if math.isnan(value) else f"{value}"
    return f"{value:.4g} {unit}".strip()


def claim_statistics(dataset: xr.Dataset, where: dict[str, int]) -> list[dict[str, Any]]:
    """Per claim at one grid point: runs, passes, pass rate, median, worst, and whether it is
    met (passes in at least :data:`~microhands.experiments.measures.CLAIM_PASS_RATE` of the
    seeds, every seed run)."""
    passed = dataset["claim_passed"].isel(where)
    value = dataset["claim_value"].isel(where)
    n_seeds = dataset.sizes["seed"]
    found = []
    for j, name in enumerate(dataset["claim"].values):
        runs = passed.isel(claim=j).values
        ran = runs[~np.isnan(runs)]
        values = value.isel(claim=j).values[~np.isnan(runs)]
        op, limit = str(dataset["claim_op"].values[j]), float(dataset["claim_limit"].values[j])
        rate = float(ran.mean()) if len(ran) else math.nan
        finite = values[np.isfinite(values)]
        found.append({
            "name": str(name),
            "threshold": str(dataset["claim_threshold"].values[j]),
            "unit": str(dataset["claim_unit"].values[j]),
            "runs": len(ran),
            "passed": int(ran.sum()),
            "pass_rate": rate,
            "median": float(np.median(finite)) if len(finite) else math.nan,
            "worst": worst_value(values, op, limit) if len(values) else math.nan,
            "worst_has_no_value": bool(len(values) and np.isnan(values).any()),
            "met": bool(len(ran) == n_seeds and rate >= CLAIM_PASS_RATE),
        })  # fmt: skip
    return found


def claim_table(dataset: xr.Dataset, where: dict[str, int]) -> list[str]:
    """Markdown rows: claim | threshold | pass rate | median | worst | met, at one grid point."""
    lines = [
        f"| claim | threshold | pass rate | median | worst | met (≥ {CLAIM_PASS_RATE:.0%}) |",
        "|---|---|---|---|---|---|",
    ]
    for s in claim_statistics(dataset, where):
        rate = f"{s['passed']}/{s['runs']} ({s['pass_rate']:.0%})" if s["runs"] else "—"
        median = _format(s["median"], s["unit"]) if math.isfinite(s["median"]) else "—"
        worst = "no value in a run" if s["worst_has_no_value"] else _format(s["worst"], s["unit"])
        met = "yes" if s["met"] else "**no**"
        cells = (s["name"], s["threshold"], rate, median, worst, met)
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return lines


def measure_table(dataset: xr.Dataset, plan: SweepPlan, where: dict[str, int]) -> list[str]:
    """Markdown rows: measure | runs | median | min | max, at one grid point."""
    lines = ["| measure | runs | median | min | max |", "|---|---|---|---|---|"]
    for name in plan.measures:
        if name == "claims":
            continue
        values = dataset[name].isel(where).values
        finite = values[np.isfinite(values)]
        unit = dataset[name].attrs.get("units", "")
        unit = "" if unit == "1" else unit
        cells = [_format(float(f(finite)), unit) if len(finite) else "—"
                 for f in (np.median, np.min, np.max)]  # fmt: skip
        lines.append(f"| {name} | {int(np.sum(~np.isnan(values)))} | " + " | ".join(cells) + " |")
    return lines


def write_report(
    dataset: xr.Dataset, plan: SweepPlan, path: Path, *, wall_time_s: float, figures: Sequence[Path]
) -> Path:
    """``report.md``: per grid point, each claim's pass rate, median and worst; each measure's
    median and range; failed tasks with their errors; the figures."""
    status = dataset["status"].values
    done, failed = int((status == "done").sum()), int((status == "failed").sum())
    lines = [
        f"# Sweep {plan.source}",
        "",
        f"Generated {time.strftime('%Y-%m-%d %H:%M:%S %Z')}. Base `{plan.base}` "
        f"({plan.plant} plant); {len(plan.points)} grid point(s) × {len(plan.seeds)} seed(s) "
        f"spawned from root seed {plan.root_seed}; {done} runs done, {failed} failed; "
        f"wall time {wall_time_s:.1f} s. Data: `sweep.nc`.",
        "",
    ]
    for point in range(len(plan.points)):
        where = (
            dict(zip(plan.parameters, np.unravel_index(point, plan.shape), strict=True))
            if plan.shape
            else {}
        )
        where = {k: int(v) for k, v in where.items()}
        lines += [f"## {_point_label(plan, point)}", ""]
        if "claim" in dataset.dims:
            lines += [*claim_table(dataset, where), ""]
        if any(name != "claims" for name in plan.measures):
            lines += [*measure_table(dataset, plan, where), ""]
    errors = sorted({e for e in dataset["error"].values.ravel() if e})
    if errors:
        lines += ["## Failed runs", ""] + [f"- {e}" for e in errors[:20]] + [""]
    lines += [f"![{p.stem}]({p.name})" for p in figures]
    text = "\n".join(lines) + "\n"
    return write_atomically(path, lambda temporary: Path(temporary).write_text(text, "utf-8"))
