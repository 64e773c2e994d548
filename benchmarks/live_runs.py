"""Repeated real-time runs of ``microhands live EXPERIMENT --rig virtual`` (not a test; prints a
table): per run the frames processed, the camera's frames that missed their deadline (late or
dropped), the latency from a frame's arrival to its command (median, 99th percentile), the
virtual rig's unrendered ticks and the experiment's claims on the recorded truth; then the pass
rate of the issue's budget (fewer than 1 % of frames missed) and of every claim.

    python benchmarks/live_runs.py [--runs 10] [--experiment exp1] [--out DIR] [--cpu N]

``--cpu N`` pins each run (the loop, the virtual rig's threads, the recording process) to CPU N
alone: whether a frame's whole work fits one core's period, as it must when the host lets the
two CPUs take turns on one core.

Each run is the command a lab types, in its own process, one after another (two at once would
share the two cores). The figures come from the result file (``missed_fraction``, ``latency``)
and from the command's own report (claims, unrendered ticks). Before the first run and after the
last, the host's state: a plain Python loop's time alone and how much slower it runs beside a
busy other CPU (``benchmarks/core_sharing.py``: 1.4–1.5 ms alone on this machine at its fastest,
2.7–6.6 ms in its slow spells; the ratio about 1 with two cores, over 2 when the two CPUs take
turns on one core).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr
from core_sharing import python_slowdown

MISSED_BUDGET = 0.01
"""The issue's budget: fewer than 1 % of the camera's frames miss their deadline."""

_UNRENDERED = re.compile(r"render (\d+) of its (\d+) frames")
_RENDERS = re.compile(r"renders took ([0-9.]+) ms median, ([0-9.]+) ms at the 99th")
_CLAIM = re.compile(r"^\s+(PASS|FAIL)\s+(.+?):\s+(-?[0-9.]+(?:e-?\d+)?)")


def one_run(experiment: str, path: Path, cpu: int | None = None) -> dict:
    """Run the command once (on CPU ``cpu`` alone if given); its figures."""
    pin = None if cpu is None else (lambda: os.sched_setaffinity(0, {cpu}))
    done = subprocess.run(
        [sys.executable, "-m", "microhands", "live", experiment, "--rig", "virtual", "--out",
         str(path)],
        capture_output=True, text=True, timeout=600, check=False, preexec_fn=pin,
    )  # fmt: skip
    text = done.stdout + done.stderr
    matches = [m for m in map(_CLAIM.match, text.splitlines()) if m]
    claims = {m.group(2): m.group(1) == "PASS" for m in matches}
    values = {m.group(2): float(m.group(3)) for m in matches}
    unrendered = _UNRENDERED.search(text)
    renders = _RENDERS.search(text)
    with xr.open_dataset(path) as result:
        latency_ms = 1e3 * result["latency"].values
        return {
            "exit": done.returncode,
            "frames": int(latency_ms.size),
            "missed": float(result.attrs["missed_fraction"]),
            "median_ms": float(np.median(latency_ms)),
            "p99_ms": float(np.percentile(latency_ms, 99)),
            "unrendered": int(unrendered.group(1)) if unrendered else 0,
            "render_ms": (float(renders.group(1)), float(renders.group(2))) if renders else None,
            "stop": str(result.attrs.get("stop_reason", "")),
            "claims": claims,
            "values": values,
        }


def main() -> None:
    """Run, print a line per run, then the pass rates."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--experiment", default="exp1")
    parser.add_argument("--out", type=Path, default=None, help="keep the result files here")
    parser.add_argument("--cpu", type=int, default=None, help="pin each run to this CPU alone")
    args = parser.parse_args()
    if args.cpu is not None and args.cpu not in os.sched_getaffinity(0):
        parser.error(f"--cpu: CPU {args.cpu} is not one this process may use")
    folder = args.out or Path(tempfile.mkdtemp(prefix="live_runs_"))
    folder.mkdir(parents=True, exist_ok=True)
    _print_host("before")
    if args.cpu is not None:
        print(f"each run pinned to CPU {args.cpu} alone")
    print(f"run  frames  missed  latency median  p99 (ms)  unrendered  render median  p99 (ms)"
          f"  claims   [{folder}]")  # fmt: skip
    runs = []
    for k in range(max(args.runs, 1)):
        run = one_run(args.experiment, folder / f"{args.experiment}_{k}.nc", args.cpu)
        runs.append(run)
        met = sum(run["claims"].values())
        stop = f"  stopped: {run['stop']}" if run["stop"] else ""
        render = "{:13.2f}  {:8.2f}".format(*run["render_ms"]) if run["render_ms"] else " " * 23
        print(f"{k:3d}  {run['frames']:6d}  {100 * run['missed']:5.1f}%  {run['median_ms']:14.2f}"
              f"  {run['p99_ms']:8.2f}  {run['unrendered']:10d}  {render}"
              f"  {met}/{len(run['claims'])}{stop}", flush=True)  # fmt: skip
    missed = np.array([r["missed"] for r in runs])
    under = int((missed < MISSED_BUDGET).sum())
    medians = [r["median_ms"] for r in runs]
    p99s = [r["p99_ms"] for r in runs]
    print(f"under {100 * MISSED_BUDGET:g} % missed: {under}/{len(runs)} runs "
          f"(median run {100 * np.median(missed):.1f} %, worst {100 * missed.max():.1f} %); "
          f"latency median {min(medians):.2f}–{max(medians):.2f} ms, "
          f"99th percentile {min(p99s):.2f}–{max(p99s):.2f} ms")  # fmt: skip
    names = sorted({name for r in runs for name in r["claims"]})
    for name in names:
        held = sum(r["claims"].get(name, False) for r in runs)
        seen = [r["values"][name] for r in runs if name in r["values"]]
        print(f"  {name}: {held}/{len(runs)} ({min(seen):.4g} to {max(seen):.4g})")
    every = sum(all(r["claims"].values()) and r["claims"] != {} for r in runs)
    print(f"all claims in {every}/{len(runs)} runs")
    _print_host("after")


def _print_host(when: str) -> None:
    measured = python_slowdown()
    if measured is not None:
        alone_ms, slower = measured
        print(f"host {when}: a plain Python loop {alone_ms:.2f} ms alone, {slower:.2f}x that "
              f"beside a busy other CPU (benchmarks/core_sharing.py)", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
