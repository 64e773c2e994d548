"""How often this host stalls a running thread (not a test; prints a table).

A real-time loop at 210 frames/s has 4.76 ms a frame; a thread the host takes off its core for
a few ms misses a deadline whatever the loop does. This measures the host alone: each of
``--threads`` processes spins for ``--seconds`` reading ``time.monotonic`` and counts the gaps
between consecutive readings longer than 1, 2 and 4 ms (a reading takes ~0.1 µs: a gap is time
the process did not run). With one process the other core is idle; with as many processes as
cores every core is busy, as in a live run on the virtual rig (the loop, the rig's clock
thread). Run it beside ``benchmarks/live_runs.py`` figures: the missed frames a host's stalls
alone would cause are a floor no loop can go under.

    python benchmarks/host_jitter.py [--seconds 20] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time

GAPS_S = (1e-3, 2e-3, 4e-3)
"""The gap lengths counted."""


def spin(seconds: float) -> tuple[list[int], float]:
    """Spin for ``seconds``; gaps longer than each of :data:`GAPS_S`, and the longest (s)."""
    counts = [0] * len(GAPS_S)
    worst = 0.0
    end = time.monotonic() + seconds
    last = time.monotonic()
    while last < end:
        now = time.monotonic()
        gap = now - last
        last = now
        if gap > GAPS_S[0]:
            worst = max(worst, gap)
            for k, limit in enumerate(GAPS_S):
                counts[k] += gap > limit
    return counts, worst


def main() -> None:
    """Spin with 1 and with all cores; print the gaps per process."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, os.cpu_count() or 2])
    args = parser.parse_args()
    print(f"{os.cpu_count()} cores; each process spins {args.seconds:g} s")
    print("processes  gaps > 1 ms   > 2 ms   > 4 ms   longest (ms), per process")
    with multiprocessing.get_context("spawn").Pool(max(args.threads)) as pool:
        for n in args.threads:
            results = pool.map(spin, [args.seconds] * n)
            for counts, worst in results:
                print(f"{n:9d}{counts[0]:13d}{counts[1]:9d}{counts[2]:9d}{1e3 * worst:15.2f}")


if __name__ == "__main__":
    main()
