"""Benchmarks of microhands: controller step, full-physics runs, solve_ivp peer, memory.

Usage::

    python benchmarks/bench.py [--repeats 30] [--only controller|exp1|compile|gather|peer|memory]

Prints one table with the machine described (medians of repeated runs; ``timeit`` for the
controller step):

* one step of the paper's controller (every term; collision search and active collision pairs
  included) for hands × fingertips = 2 × 4, 10 × 5, 100 × 5, 1000 × 5;
* exp1 in the full contact + Brownian plant: wall time and real-time factor, with the numba
  compile time of a first run measured separately in a fresh process with an empty cache;
* the 100-hand gather of ``microhands scenario grid --hands 100`` in the same plant: wall time,
  real-time factor, and whether it succeeded (``microhands.experiments.gather``);
* exp1 in the rigid-grasp plant against the same closed loop written with solve_ivp at equal
  accuracy (:mod:`peer_solve_ivp`), as a ratio;
* peak memory of long exp1 runs with and without decimated recording.

About 12 minutes on the 2-core development machine."""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import subprocess
import sys
import tempfile
import time
import timeit
from importlib import resources

import numpy as np
from peer_solve_ivp import peer_comparison, table_rows

from microhands.control.paper_config import PaperControllerConfig
from microhands.control.paper_controller import PaperController
from microhands.control.region_shapes import Circle
from microhands.control.regions import DynamicRegion, ReferencePoint
from microhands.control.stage_control import HoldTrajectory
from microhands.experiments.gather import GatherOutcome, measure_gather
from microhands.experiments.gather_scenario import grid_scenario_yaml
from microhands.interface import Measurement, RigDescription
from microhands.scenario import parse_scenario
from microhands.simulator import simulate


def _grid_controller(hands: int, fingers: int) -> tuple[PaperController, Measurement]:
    """``hands`` caged objects on a square grid 20 µm apart, a region in the middle."""
    side = int(np.ceil(np.sqrt(hands)))
    centres = np.array([(20.0 * (k % side), 20.0 * (k // side)) for k in range(hands)])
    angle = 2 * np.pi * np.arange(fingers) / fingers
    ring = 6.55 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    y = (centres[:, None, :] + ring[None]).reshape(-1, 2)
    rig = RigDescription(
        control_period_s=1 / 210, fingertip_hand=np.repeat(np.arange(hands), fingers),
        hand_object=np.arange(hands), fov_um=(1e4, 1e4),
    )  # fmt: skip
    first = Measurement(
        time_s=0.0, fingertip_position_um=y, object_position_um=centres,
        object_angle_rad=np.zeros(hands), stage_position_um=np.zeros(2),
        stage_velocity_um_s=np.zeros(2),
    )  # fmt: skip
    middle = (10.0 * side, 10.0 * side)
    region = DynamicRegion(
        shape=Circle(radius_um=10.0), reference=ReferencePoint(position_um=middle, frame="fov"),
        strengths=1e-4,
    )  # fmt: skip
    # exp1's r = 8.25 µm: fingertips of neighbouring hands (6.9 µm apart) are collision pairs
    config = PaperControllerConfig(collision_distance_um=8.25)
    controller = PaperController(config, [region], HoldTrajectory(position_um=(0, 0)))
    controller.reset(rig, first)
    return controller, first


def controller_step_ms(hands: int, fingers: int, repeats: int) -> tuple[float, int]:
    """Median wall time (ms) of one controller step (``timeit``, one step per sample), and the
    number of collision pairs it handled."""
    controller, measurement = _grid_controller(hands, fingers)
    command = controller.step(measurement)
    times = timeit.repeat(lambda: controller.step(measurement), number=1, repeat=repeats)
    return 1e3 * float(np.median(times)), int(command.telemetry["collision_pairs"])


def exp1_run() -> tuple[float, float]:
    """(wall time s, simulated s) of exp1 in the contact plant, after compilation."""
    text = (resources.files("microhands") / "scenarios" / "exp1.yaml").read_text()
    scenario = parse_scenario(text)
    setup = scenario.to_setup()
    start = time.perf_counter()
    simulate(setup, scenario.make_controller(setup))
    return time.perf_counter() - start, setup.timing.duration_s


_MEMORY_RUN = """
import dataclasses, sys
from importlib import resources
from microhands.scenario import parse_scenario
from microhands.simulator import simulate


def status_mib(key):  # this process's own memory; ru_maxrss would include the parent's (fork)
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024


duration, every = float(sys.argv[1]), int(sys.argv[2])
text = (resources.files("microhands") / "scenarios" / "exp1.yaml").read_text()
scenario = parse_scenario(text)
setup = scenario.to_setup()
short = dataclasses.replace(setup, timing=dataclasses.replace(setup.timing, duration_s=0.05))
simulate(short, scenario.make_controller(short))  # imports and compiled code loaded
before = status_mib("VmRSS")
timing = dataclasses.replace(setup.timing, duration_s=duration, record_every=every)
setup = dataclasses.replace(setup, timing=timing)
result = simulate(setup, scenario.make_controller(setup))
peak = status_mib("VmHWM")
stored = sum(a.nbytes for a in (*result.series.values(), *result.telemetry.values()))
print(peak, peak - before, stored / 2**20)
"""


def peak_memory_mib(duration_s: float, record_every: int) -> tuple[float, float, float]:
    """Peak resident memory of a fresh process running exp1 (MiB, Linux ``VmHWM``), its growth
    over the resident memory before the run (MiB), and the size of the recorded arrays (MiB), for
    ``duration_s`` simulated and one frame in ``record_every`` recorded."""
    out = subprocess.run([sys.executable, "-c", _MEMORY_RUN, str(duration_s), str(record_every)],
                         capture_output=True, text=True, check=True)  # fmt: skip
    peak, growth, stored = (float(v) for v in out.stdout.split())
    return peak, growth, stored


def gather_run(hands: int) -> tuple[float, float, GatherOutcome]:
    """(wall time s, simulated s, outcome) of the ``hands``-hand gather of
    ``microhands scenario grid`` in the contact + Brownian plant (recording 1 frame in 5)."""
    text = grid_scenario_yaml(hands)
    scenario = parse_scenario(text)
    setup = scenario.to_setup()
    setup = dataclasses.replace(setup, timing=dataclasses.replace(setup.timing, record_every=5))
    start = time.perf_counter()
    result = simulate(setup, scenario.make_controller(setup), scenario_text=text)
    wall = time.perf_counter() - start
    return wall, setup.timing.duration_s, measure_gather(result)


def exp1_split() -> dict[str, float]:
    """Per-frame µs of one exp1 run (contact plant) spent in the controller's step, the plant's
    advance, the compiled physics kernel inside it, and the whole loop; plus the time to draw
    one frame's thermal noise."""
    import microhands.physics.contact_plant as contact_plant
    import microhands.simulator as simulator

    spent = dict.fromkeys(("controller", "plant", "kernel"), 0.0)

    def timed(function, key):
        def call(*args, **kwargs):
            start = time.perf_counter()
            out = function(*args, **kwargs)
            spent[key] += time.perf_counter() - start
            return out

        return call

    text = (resources.files("microhands") / "scenarios" / "exp1.yaml").read_text()
    scenario = parse_scenario(text)
    setup = scenario.to_setup()
    controller = scenario.make_controller(setup)
    controller.step = timed(controller.step, "controller")
    make_plant, kernel = simulator.make_plant, contact_plant._advance_substeps

    def make_timed_plant(*args, **kwargs):
        plant = make_plant(*args, **kwargs)
        plant.advance = timed(plant.advance, "plant")
        return plant

    simulator.make_plant = make_timed_plant
    contact_plant._advance_substeps = timed(kernel, "kernel")
    try:
        start = time.perf_counter()
        simulate(setup, controller)
        total = time.perf_counter() - start
    finally:
        simulator.make_plant, contact_plant._advance_substeps = make_plant, kernel
    frames = setup.timing.n_frames
    rng = np.random.default_rng(0)
    noise = timeit.repeat(lambda: rng.standard_normal((91, 10, 3)), number=100, repeat=20)
    per_frame = {key: 1e6 * value / frames for key, value in spent.items()}
    return {**per_frame, "loop": 1e6 * total / frames, "noise": 1e4 * float(np.median(noise))}


def compile_time_s() -> float:
    """Wall time of a 0.05 s contact-plant run in a fresh process with an empty numba cache,
    minus the same run once compiled: the JIT cost a first run on a new machine pays."""
    code = (
        "import time, numpy as np\n"
        "from microhands import FingertipSpec, Layout, RigSpec, SimulationSetup, TimingSpec\n"
        "from microhands import HoldController, simulate\n"
        "s = SimulationSetup(rig=RigSpec(), layout=Layout(fingertips=(FingertipSpec("
        "position_um=(10.0, 10.0)), FingertipSpec(position_um=(16.0, 10.0)))),"
        " timing=TimingSpec(duration_s=0.05))\n"
        "t = time.perf_counter(); simulate(s, HoldController()); a = time.perf_counter() - t\n"
        "t = time.perf_counter(); simulate(s, HoldController()); b = time.perf_counter() - t\n"
        "print(a - b)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, check=True)  # fmt: skip
    return float(out.stdout.strip().splitlines()[-1])


SECTIONS = ("controller", "exp1", "split", "compile", "gather", "peer", "memory")


def _controller_rows(repeats: int) -> None:
    for hands, fingers in ((2, 4), (10, 5), (100, 5), (1000, 5)):
        samples = repeats if hands < 1000 else max(3, repeats // 3)
        ms, pairs = controller_step_ms(hands, fingers, samples)
        per_tip = 1e3 * ms / (hands * fingers)
        label = f"controller step, {hands} × {fingers}"
        print(f"{label:44s} {ms:9.3f} ms  ({per_tip:.1f} µs per fingertip, {pairs} pairs)")


def _exp1_rows() -> None:
    walls = [exp1_run() for _ in range(3)]
    wall = float(np.median([w for w, _ in walls]))
    simulated = walls[0][1]
    print(f"{'exp1, contact + Brownian plant, wall time':44s} {wall:9.2f} s")
    print(f"{'exp1 real-time factor (simulated s / wall s)':44s} {simulated / wall:9.2f} ×")


def _gather_rows() -> None:
    gathers = [gather_run(100) for _ in range(3)]
    wall = float(np.median([w for w, _, _ in gathers]))
    simulated, outcome = gathers[0][1], gathers[0][2]
    print(f"{f'100-hand gather, {simulated:g} s simulated, wall':44s} {wall:9.2f} s")
    print(f"{'100-hand gather real-time factor':44s} {simulated / wall:9.2f} ×")
    print(
        f"{'  all inside from / closest fingertips':44s} {outcome.all_inside_s:7.2f} s  "
        f"{outcome.closest_fingertips_um:.3f} µm (r = {outcome.collision_distance_um} µm)"
    )
    print(f"{'  escapes, cross-hand contacts, success':44s} {outcome.escapes}, "
          f"{outcome.cross_hand_contacts}, {all(g[2].success for g in gathers)}")  # fmt: skip


def _memory_rows() -> None:
    for duration, every in ((20.0, 1), (200.0, 1), (200.0, 21)):
        peak, growth, stored = peak_memory_mib(duration, every)
        label = f"peak RSS, exp1 {duration:g} s, record 1/{every}"
        print(f"{label:44s} {peak:9.0f} MiB  (run +{growth:.0f} MiB, recorded {stored:.1f} MiB)")


def _say(what: str) -> None:
    """Progress on stderr, so that the table on stdout stays clean."""
    print(f"[running] {what}", file=sys.stderr, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="controller-step samples")
    parser.add_argument("--only", choices=SECTIONS, action="append",
                        help="run only these sections (repeatable); default: all")  # fmt: skip
    args = parser.parse_args()
    chosen = args.only or SECTIONS
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, NumPy {np.__version__}")  # fmt: skip
    print(f"{'benchmark':44s} {'median':>12s}")
    if "controller" in chosen:
        _say("controller steps (a few seconds)")
        _controller_rows(args.repeats)
    if "exp1" in chosen:
        _say("exp1, 3 runs of 20 s simulated (about 5 s)")
        _exp1_rows()
    if "split" in chosen:
        _say("exp1 with timers (about 2 s)")
        split = exp1_split()
        print(f"{'exp1 per frame: whole loop':44s} {split['loop']:9.0f} µs")
        for key, label in (("controller", "controller step"), ("plant", "plant advance"),
                           ("kernel", "  of which the compiled physics kernel"),
                           ("noise", "  drawing its thermal noise (timed alone)")):  # fmt: skip
            print(f"{'  ' + label:44s} {split[key]:9.0f} µs")
    if "compile" in chosen:
        _say("compile time in a fresh process with an empty numba cache (about 10 s)")
        print(f"{'numba compile time of a first run':44s} {compile_time_s():9.2f} s")
    if "gather" in chosen:
        _say("100-hand gather, 3 runs of 82 s simulated (about 2 min)")
        _gather_rows()
    if "peer" in chosen:
        _say("solve_ivp peer: tolerance scan and 3 timed runs per method (about 5 min)")
        for label, value in table_rows(peer_comparison(repeats=3)):
            print(f"{label:44s} {value}")
    if "memory" in chosen:
        _say("memory: exp1 for 20 s and twice 200 s in fresh processes (about 40 s)")
        _memory_rows()


if __name__ == "__main__":
    main()
