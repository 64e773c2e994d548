"""Whether this host's cores slow each other down (not a test; prints a table).

A live run keeps both cores of the development machine busy: the loop on one, the virtual
rig's camera on the other. If the two are independent cores, the loop's code runs as fast as
it does alone; if they share a physical core (two hardware threads of one core, as a virtual
machine's two CPUs may be on the host), each runs slower whenever the other is busy. This times
the loop's own work alone and with a busy process pinned to the other core:

* ``python``: a plain Python loop (the tracker's and controller's kind of code);
* ``detection``: the local detector on an exp1 frame (:func:`microhands.vision.local_detection.
  detect_near`, compiled, scalar);
* ``render``: the virtual camera's render of that frame (compiled, vectorised).

    python benchmarks/core_sharing.py [--repeats 400]

Pinned with ``os.sched_setaffinity``: the measuring process to the first CPU, the busy one to
the second; the calls alone and beside the busy CPU in alternating blocks, so that the host's
own changes of speed (within seconds) fall on both sides. Figures: median [interquartile range]
in ms, and the ratio busy / alone.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time
from collections.abc import Callable
from multiprocessing.synchronize import Event
from pathlib import Path

import numpy as np

from microhands.scenario import load_scenario
from microhands.vision.background import fit_background
from microhands.vision.camera import CameraSpec, render
from microhands.vision.detection import DetectorSpec
from microhands.vision.local_detection import detect_near

EXP1 = Path(__file__).resolve().parents[1] / "src" / "microhands" / "scenarios" / "exp1.yaml"


def _busy(cpu: int, go: Event, stop: Event) -> None:
    """Keep ``cpu`` busy with plain Python while ``go`` is set, until ``stop`` is."""
    os.sched_setaffinity(0, {cpu})
    x = 0
    while not stop.is_set():
        if not go.wait(0.01):
            continue
        for k in range(10_000):
            x = (x + k) % 1_000_003


def _python_loop() -> None:
    x = 0
    for k in range(20_000):
        x = (x + k * k) % 1_000_003


def _workloads() -> dict[str, Callable[[], object]]:
    setup = load_scenario(EXP1).to_setup()
    layout, rig = setup.layout, setup.rig
    camera = CameraSpec(fov_um=rig.fov_um)
    z = np.asarray(rig.stage.initial_position_um)
    axes = np.array([o.semi_axes_um for o in layout.objects], dtype=float)
    bodies = (layout.fingertip_position_um - z, rig.bead.radius_um,
              layout.object_position_um - z, axes, layout.object_angle_rad)  # fmt: skip
    rng = np.random.default_rng(1)
    image = render(camera, *bodies, rng)
    image.flags.writeable = False
    detector = DetectorSpec(pixel_size_um=camera.pixel_size_um, bead_radius_um=rig.bead.radius_um)
    background = fit_background(image, detector.background_block_px)
    scale = np.asarray(camera.pixel_size_um)
    beads = (layout.fingertip_position_um - z) / scale - 0.5
    objects = (layout.object_position_um - z) / scale - 0.5
    reach = np.full((len(objects), 2), float(axes.max()) / scale.min())
    margin = 1.0 / scale.min()  # the live loop's 1 µm

    def detection() -> object:
        return detect_near(image, detector, background, beads, objects, np.zeros(len(objects)),
                           reach, margin)  # fmt: skip

    return {
        "python": _python_loop,
        "detection": detection,
        "render": lambda: render(camera, *bodies, rng),
    }


def _times_ms(function: Callable[[], object], repeats: int) -> np.ndarray:
    function()
    out = np.empty(repeats)
    for k in range(repeats):
        began = time.perf_counter()
        function()
        out[k] = time.perf_counter() - began
    return 1e3 * out


def _summary(times: np.ndarray) -> str:
    q1, median, q3 = np.percentile(times, [25, 50, 75])
    return f"{median:6.3f} [{q1:.3f}–{q3:.3f}]"


def slowdown(
    function: Callable[[], object], repeats: int, cpus: list[int], blocks: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """Times (ms) of ``function`` on ``cpus[0]`` alone and beside a busy ``cpus[1]``, in
    ``blocks`` alternating blocks of ``repeats // blocks`` calls each (the host's state changes
    within seconds: alternation keeps a change from landing on one side). The caller's
    affinity is restored."""
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpus[0]})
    context = multiprocessing.get_context("spawn")
    go, stop = context.Event(), context.Event()
    busy = context.Process(target=_busy, args=(cpus[1], go, stop), daemon=True)
    busy.start()
    function()  # compiled, warm
    per_block = max(repeats // blocks, 1)
    alone, beside = [], []
    try:
        for _ in range(blocks):
            for flag, into in ((False, alone), (True, beside)):
                go.set() if flag else go.clear()
                time.sleep(0.05)  # the other CPU busy, or idle again
                into.append(_times_ms(function, per_block))
    finally:
        stop.set()
        go.set()
        busy.join(timeout=5)
        os.sched_setaffinity(0, before)
    return np.concatenate(alone), np.concatenate(beside)


def ratio(alone: np.ndarray, beside: np.ndarray) -> float:
    """Median beside a busy CPU over the median alone."""
    return float(np.median(beside) / np.median(alone))


def python_slowdown(repeats: int = 200) -> tuple[float, float] | None:
    """The plain Python loop's median alone (ms) and :func:`ratio` (``None`` with fewer than two
    CPUs)."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None
    alone, beside = slowdown(_python_loop, repeats, cpus)
    return float(np.median(alone)), ratio(alone, beside)


def main() -> None:
    """Alone, beside a busy core, alone again; per workload."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=400)
    repeats = parser.parse_args().repeats
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        raise SystemExit("error: needs two CPUs (this process may use one)")
    workloads = _workloads()
    print(f"CPU {cpus[0]} measures, CPU {cpus[1]} idle or busy with plain Python; "
          f"{repeats} calls each, ms: median [interquartile range]")  # fmt: skip
    print(f"{'workload':10s}  {'alone':>22s}  {'other CPU busy':>22s}  ratio")
    for name, function in workloads.items():
        alone, beside = slowdown(function, repeats, cpus)
        print(f"{name:10s}  {_summary(alone):>22s}  {_summary(beside):>22s}  "
              f"{ratio(alone, beside):5.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
