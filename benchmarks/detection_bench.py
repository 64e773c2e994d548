"""Time per frame of the camera pipeline on the paper's scene (not a test; prints a table).

Experiment 1's scene (two objects of radius 4 µm, each caged by four 2.5 µm beads) is simulated
in the contact plant with the paper's controller fed by the camera pipeline for ``--frames``
frames. For every frame it times, separately: rendering the synthetic frame (only needed in
simulation), detection, tracking and the controller's step. The budget at 210 frames/s is
4.76 ms for detection + tracking + control.

    python benchmarks/detection_bench.py [--frames 200]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from microhands.experiments import load_experiment
from microhands.interface import RigDescription
from microhands.simulator import make_plant
from microhands.vision.background import fit_background
from microhands.vision.camera import CameraSpec, render
from microhands.vision.detection import DetectorSpec, detect
from microhands.vision.tracking import Tracker, TrackerSpec


def main() -> None:
    """Run the closed loop and print median and 90th-percentile times per frame."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames to time (>= 50)")
    frames = max(parser.parse_args().frames, 50)

    setup = load_experiment("exp1").to_setup()
    controller = load_experiment("exp1").make_controller(setup)
    plant = make_plant(setup, np.random.default_rng(1))
    camera = CameraSpec(fov_um=setup.rig.fov_um)
    detector = DetectorSpec(
        pixel_size_um=camera.pixel_size_um, bead_radius_um=setup.rig.bead.radius_um
    )
    layout = setup.layout
    axes = np.array([o.semi_axes_um for o in layout.objects])
    rng = np.random.default_rng(2)
    truth = plant.truth(0.0)
    tracker = Tracker(
        TrackerSpec(),
        fingertip_position_um=truth.fingertip_position_um,
        object_position_um=truth.object_position_um,
        object_angle_rad=truth.object_angle_rad,
        fingertip_hand=layout.fingertip_hand,
    )
    rig = RigDescription(
        control_period_s=setup.timing.control_period_s,
        fingertip_hand=layout.fingertip_hand,
        hand_object=layout.hand_object,
        fov_um=setup.rig.fov_um,
    )
    background = None
    times: dict[str, list[float]] = {"render": [], "detect": [], "track": [], "control": []}
    errors = []
    for n in range(frames):
        t = n * setup.timing.control_period_s
        truth = plant.truth(t)
        z = truth.stage_position_um
        start = time.perf_counter()
        image = render(
            camera,
            truth.fingertip_position_um - z,
            setup.rig.bead.radius_um,
            truth.object_position_um - z,
            axes,
            truth.object_angle_rad,
            rng,
        )
        rendered = time.perf_counter()
        if background is None:
            background = fit_background(image, detector.background_block_px)
        seen = detect(image, detector, background).to_fov_um(camera)
        detected = time.perf_counter()
        tracked = tracker.update(n, t, seen, z, truth.stage_velocity_um_s)
        measurement = tracked.to_measurement()
        done_tracking = time.perf_counter()
        if n == 0:
            controller.reset(rig, measurement)
        command = controller.step(measurement)
        controlled = time.perf_counter()
        plant.advance(command, t)
        times["render"].append(rendered - start)
        times["detect"].append(detected - rendered)
        times["track"].append(done_tracking - detected)
        times["control"].append(controlled - done_tracking)
        errors.append(np.abs(measurement.fingertip_position_um - truth.fingertip_position_um).max())
    pipeline = np.add(np.add(times["detect"], times["track"]), times["control"])
    print(
        f"{frames} frames of exp1's scene, {camera.resolution_px[0]}x{camera.resolution_px[1]} px"
    )
    print(f"{'stage':<28}{'median ms':>10}{'p90 ms':>10}")
    for name, values in times.items():
        ms = 1e3 * np.asarray(values)
        print(f"{name:<28}{np.median(ms):>10.3f}{np.percentile(ms, 90):>10.3f}")
    ms = 1e3 * pipeline
    print(f"{'detect + track + control':<28}{np.median(ms):>10.3f}{np.percentile(ms, 90):>10.3f}")
    budget = 1e3 * camera.frame_period_s
    verdict = "within" if np.median(ms) < budget else "over"
    print(f"budget at {camera.frame_rate_Hz:g} frames/s: {budget:.2f} ms ({verdict})")
    print(f"largest bead measurement error: {max(errors):.4f} µm; events: {len(tracker.events)}")


if __name__ == "__main__":
    main()
