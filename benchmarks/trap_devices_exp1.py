"""exp1 with its eight traps made by one AOD-scanned beam, against ideal traps (not a test;
prints the claims per seed and their pass counts).

Five rigs, the same controller and seeds: *ideal* (eight independent 0.1 W traps, the
scenario's 20 pN/µm each); *AOD, 0.8 W* (one beam time-shared over the eight traps at 10 µs a
dwell, an 80 µs cycle: each trap lit 1/8 of the time, the same average stiffness); *AOD, 0.1 W*
(the same laser as one ideal trap, shared: 2.5 pN/µm each); *AOD, 0.8 W, slow cycle* (250 µs
dwells, a 2 ms cycle: the plant lights each trap only in its window, and the beads breathe with
the cycle, positional variance × 1.22); *SLM* (a 256² hologram of
superposed gratings recomputed every frame from the commanded traps, each trap's stiffness the
mean trap's 20 pN/µm times its share of the light in the computed far field, and the ghost spots
with at least 1 % of a mean trap's power added as wells pulling every bead). The ripple of the
80 µs cycle and the range of the SLM's per-trap gains are printed beside
(:func:`microhands.physics.time_sharing.ripple_variance_ratio`, :mod:`microhands.rig.slm`).

    python benchmarks/trap_devices_exp1.py [--seeds 5]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from microhands.experiments import get_experiment, load_experiment
from microhands.experiments.runner import format_measured, measure
from microhands.physics.plant import TrapLight
from microhands.physics.time_sharing import ripple_variance_ratio
from microhands.rig.aod import AODSpec, time_shared_setup
from microhands.rig.slm import GHOSTS_FROM, SLMSpec, hologram_light
from microhands.simulator import simulate

SLOW_DWELL_S = 250e-6
"""A dwell whose 2 ms cycle over eight traps is slow against the 0.26 ms lit relaxation time."""


def main() -> None:
    """Run the rigs over the seeds and print the claims."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    seeds = range(max(parser.parse_args().seeds, 1))
    scenario = load_experiment("exp1")
    base = scenario.to_setup()
    aod = AODSpec(dwell_s=10e-6)
    n = len(base.layout.fingertips)
    rig = base.rig
    gamma = rig.bead.drag_pN_s_per_um(rig.medium)
    slow = AODSpec(dwell_s=SLOW_DWELL_S)
    for beam, device in ((0.8, aod), (0.1, aod), (0.8, slow)):
        ratio = ripple_variance_ratio(beam * rig.trap.stiffness_per_power_pN_per_um_per_W, gamma,
                                      rig.medium.kT_pN_um, device.cycle_s(n), 1 / n)  # fmt: skip
        print(f"AOD {beam:g} W, {n} traps, {1e6 * device.cycle_s(n):.0f} µs cycle: each trap "
              f"{beam / n * rig.trap.stiffness_per_power_pN_per_um_per_W:.3g} pN/µm averaged; "
              f"ripple: variance × {ratio:.6f}")  # fmt: skip
    rigs = {"ideal": lambda s: s,
            "AOD 0.8 W": lambda s: time_shared_setup(s, 0.8, aod.dwell_s),
            "AOD 0.1 W": lambda s: time_shared_setup(s, 0.1, aod.dwell_s),
            "AOD 0.8 W, slow cycle": lambda s: time_shared_setup(s, 0.8, SLOW_DWELL_S)}  # fmt: skip
    rigs["SLM hologram"] = lambda s: s
    slm = SLMSpec(pixels=256, farfield_px_per_um=((1.5, 0.0), (0.0, 1.5)))
    gains: list[np.ndarray] = []
    ghosts: list[np.ndarray] = []
    slm_light = hologram_light(slm)

    def recorded_gain(positions: np.ndarray) -> TrapLight:
        value = slm_light(positions)
        gains.append(value.gain)
        inside = np.all((value.ghost_fov_um >= 0) & (value.ghost_fov_um <= base.rig.fov_um), 1)
        ghosts.append(value.ghost_gain[inside])
        return value

    experiment = get_experiment("exp1")
    for name, make in rigs.items():
        passes: dict[str, int] = {}
        values: dict[str, list[str]] = {}
        for seed in seeds:
            setup = make(dataclasses.replace(base, seed=seed))
            gain = recorded_gain if name == "SLM hologram" else None
            result = simulate(setup, scenario.make_controller(setup),
                              scenario_text=scenario.to_yaml(), trap_gain=gain)  # fmt: skip
            for claim in measure(result, experiment):
                passes[claim.name] = passes.get(claim.name, 0) + int(claim.passed)
                values.setdefault(claim.name, []).append(format_measured(claim))
        print(f"\n{name}: {len(seeds)} seeds")
        for claim_name, count in passes.items():
            print(f"  {count}/{len(seeds)}  {claim_name}: {', '.join(values[claim_name])}")
    every = np.concatenate(gains)
    print(
        f"\nSLM per-trap stiffness over the mean trap's, every frame of every seed: "
        f"{every.min():.4f} – {every.max():.4f} (sd {every.std():.4f})"
    )
    in_fov = np.array([len(g) for g in ghosts])
    strongest = max((g.max() for g in ghosts if len(g)), default=0.0)
    print(f"SLM ghost spots with ≥ {GHOSTS_FROM:.0%} of a mean trap's power inside the FOV, per "
          f"frame: median {np.median(in_fov):.0f}, at most {in_fov.max()}; the strongest "
          f"{strongest:.3f} of a mean trap's power (each a well pulling every bead)")  # fmt: skip


if __name__ == "__main__":
    main()
