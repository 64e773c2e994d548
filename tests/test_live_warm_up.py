"""The live loop's warm-ups load every compiled kernel a run reaches, so nothing compiles on the
clock: collision avoidance (reached only when hands come within r, ~6 s into exp1) and the local
detector on the frames a camera hands over. A kernel compiled on the clock stalled the first
live exp1 of a fresh installation by 0.77 s at its first frame and by ~0.5 s at 6.05 s, where
the tracker lost a fingertip's identity and the run stopped.

The check runs in a fresh interpreter: in this one other tests may have loaded the signatures
already, and it would pass without the warm-ups."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

EXP1 = Path(__file__).resolve().parents[1] / "src" / "microhands" / "scenarios" / "exp1.yaml"

_SIGNATURES = r"""
import json, sys
import numba

def signatures():
    # every compiled signature of every numba dispatcher in microhands' loaded modules
    out = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("microhands"):
            for value in list(vars(module).values()):
                if isinstance(value, numba.core.registry.CPUDispatcher):
                    key = value.py_func.__module__ + "." + value.py_func.__name__
                    out[key] = [str(s) for s in value.signatures]
    return out
"""

_SCRIPT = r"""
import numpy as np
from microhands.rig.live import _warm_up, warm_up_detection
from microhands.rig.session import first_measurement, rig_description
from microhands.scenario import load_scenario
from microhands.vision.background import fit_background
from microhands.vision.camera import CameraSpec, render
from microhands.vision.detection import DetectorSpec, detect
from microhands.vision.local_detection import detect_near

scenario = load_scenario(sys.argv[1])
setup = scenario.to_setup()
controller = scenario.make_controller(setup)
first = first_measurement(setup)
controller.reset(rig_description(setup), first)
frames = []  # rendered first: the renderer is the virtual rig's, warmed by it
for bits in (8, 12):
    camera = CameraSpec(fov_um=setup.rig.fov_um, bit_depth=bits)
    z = first.stage_position_um
    axes = np.array([o.semi_axes_um for o in setup.layout.objects])
    frames.append((render(camera, first.fingertip_position_um - z, setup.rig.bead.radius_um,
                          first.object_position_um - z, axes, first.object_angle_rad,
                          np.random.default_rng(bits)), camera))
_warm_up(controller, first)          # as run_live does, before its clock
warm_up_detection()
before = signatures()

# hands brought within r of each other: collision avoidance runs
hand = np.asarray(setup.layout.fingertip_hand)
y = first.fingertip_position_um.copy()
centre = [y[hand == k].mean(axis=0) for k in (0, 1)]
y[hand == 1] += centre[0] - centre[1] + np.array([6.0, 0.0])
crowded = type(first)(time_s=first.time_s + setup.timing.control_period_s,
                      fingertip_position_um=y, object_position_um=first.object_position_um,
                      object_angle_rad=first.object_angle_rad,
                      stage_position_um=first.stage_position_um,
                      stage_velocity_um_s=first.stage_velocity_um_s)
pairs = float(controller.step(crowded).telemetry["collision_pairs"])

# the local detector on frames of an 8-bit and a 12-bit camera
found = []
for frame, camera in frames:
    detector = DetectorSpec(pixel_size_um=camera.pixel_size_um,
                            bead_radius_um=setup.rig.bead.radius_um)
    background = fit_background(frame, detector.background_block_px)
    whole = detect(frame, detector, background)
    near = detect_near(frame, detector, background, whole.bead_positions_px,
                       whole.object_positions_px, whole.object_angles_rad,
                       whole.object_axes_px, 2.0)
    found.append(len(near.bead_positions_px))

after = signatures()
grown = {k: v for k, v in after.items() if len(v) > len(before.get(k, []))}
print(json.dumps({"pairs": pairs, "found": found, "grown": grown}))
"""


def test_nothing_compiles_after_the_live_loops_warm_ups() -> None:
    run = subprocess.run([sys.executable, "-c", _SIGNATURES + _SCRIPT, str(EXP1)],
                         capture_output=True, text=True, timeout=600, check=False)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["pairs"] > 0  # the avoidance path was reached
    assert result["found"] == [8, 8]  # and the detector saw every bead, both cameras
    assert result["grown"] == {}


_SCRIPT_CONTACTS = r"""
from microhands.rig.live import _warm_up
from microhands.rig.session import first_measurement, rig_description, virtual_session
from microhands.scenario import load_scenario
from microhands.simulator import simulate

scenario = load_scenario(sys.argv[1])
setup = scenario.to_setup()
controller = scenario.make_controller(setup)
session = virtual_session(setup)  # the virtual rig's warm-up
session.virtual.close()
first = first_measurement(setup)
controller.reset(rig_description(setup), first)
_warm_up(controller, first)  # the loop's, before its clock
before = signatures()
result = simulate(setup, controller)  # the objects come into contact, the hands merge
after = signatures()
grown = {k: v for k, v in after.items() if len(v) > len(before.get(k, []))
         and k.startswith(("microhands.physics", "microhands.control"))}
contacts = sum(e.kind == "contact_begin" and e.body.startswith("objects")
               and e.other.startswith("objects") for e in result.events)
print(json.dumps({"contacts": contacts, "grown": grown}))
"""

EXP3 = EXP1.with_name("exp3.yaml")


def test_the_plant_and_the_task_controller_compile_nothing_when_objects_touch() -> None:
    """exp3 (objects brought into contact, merged): after the virtual rig's and the loop's
    warm-ups, the plant's contact kernels and the timeline's surface gap are loaded (before,
    the first object contact compiled them on the rig's clock and the loop's)."""
    run = subprocess.run([sys.executable, "-c", _SIGNATURES + _SCRIPT_CONTACTS, str(EXP3)],
                         capture_output=True, text=True, timeout=600, check=False)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["contacts"] > 0  # the contact paths were reached
    assert result["grown"] == {}
