"""Whether this host's cores slow each other down (not a test; prints a table).

A live run keeps both cores of the development machine busy: the loop on one, the virtual
rig's camera on the other. If the two are independent cores, the loop's code runs as fast as
it does alone; if they share a physical core (two hardware threads of one core, as a virtual
machine's two CPUs may be on the host), each runs slower whenever the other is busy. This times
the loop's own work alone and with a busy process pinned to the other core, and again alone:

* ``python``: a plain Python loop (the tracker's and controller's kind of code);
* ``detection``: the local detector on an exp1 frame (:func:`microhands.vision.local_detection.
  detect_near`, compiled, scalar);
* ``render``: the virtual camera's render of that frame (compiled, vectorised).

    python benchmarks/core_sharing.py [--repeats 400]

Pinned with ``os.sched_setaffinity``: the measuring process to the first CPU, the busy one to
the second. Figures: median [interquartile range] in ms, and the ratio busy / alone (the
second "alone" brackets a drift of the host during the measurement).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from microhands.scenario import load_scenario
from microhands.vision.background import fit_background
from microhands.vision.camera import CameraSpec, render
from microhands.vision.detection import DetectorSpec
from microhands.vision.local_detection import detect_near

EXP1 = Path(__file__).resolve().parents[1] / "src" / "microhands" / "scenarios" / "exp1.yaml"


def _busy(cpu: int, stop: multiprocessing.synchronize.Event) -> None:
    """Keep ``cpu`` busy with plain Python until ``stop`` is set."""
    os.sched_setaffinity(0, {cpu})
    x = 0
    while not stop.is_set():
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


def main() -> None:
    """Alone, beside a busy core, alone again; per workload."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=400)
    repeats = parser.parse_args().repeats
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        raise SystemExit("error: needs two CPUs (this process may use one)")
    os.sched_setaffinity(0, {cpus[0]})
    workloads = _workloads()
    context = multiprocessing.get_context("spawn")
    print(f"CPU {cpus[0]} measures, CPU {cpus[1]} idle or busy with plain Python; "
          f"{repeats} calls each, ms: median [interquartile range]")  # fmt: skip
    print(f"{'workload':10s}  {'alone':>22s}  {'other CPU busy':>22s}  {'alone again':>22s}  ratio")
    for name, function in workloads.items():
        alone = _times_ms(function, repeats)
        stop = context.Event()
        busy = context.Process(target=_busy, args=(cpus[1], stop), daemon=True)
        busy.start()
        time.sleep(0.3)  # the busy process running
        try:
            beside = _times_ms(function, repeats)
        finally:
            stop.set()
            busy.join(timeout=5)
        again = _times_ms(function, repeats)
        ratio = np.median(beside) / np.median(np.concatenate([alone, again]))
        print(f"{name:10s}  {_summary(alone):>22s}  {_summary(beside):>22s}  "
              f"{_summary(again):>22s}  {ratio:5.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
