"""Closed loop: the paper's controller fed from the synthetic camera pipeline."""

from __future__ import annotations

import dataclasses
from importlib import resources

import numpy as np
import pytest

from microhands.control.simple import HoldController
from microhands.experiments import EXPERIMENTS, measure
from microhands.scenario import parse_scenario
from microhands.simulator import simulate
from microhands.vision.measurement import CameraFeedbackSpec

EXP1 = resources.files("microhands") / "scenarios" / "exp1.yaml"


@pytest.fixture(scope="module")
def camera_exp1():
    """exp1's first 10 s with camera feedback, 10 % of frames dropped, ≈ 1 missed bead per s."""
    text = EXP1.read_text().replace(
        "timing:\n  duration_s: 20.0",
        "measurement:\n  camera: {drop_probability: 0.1, miss_probability: 0.0006}\n"
        "timing:\n  duration_s: 10.0",
    )
    scenario = parse_scenario(text)
    setup = scenario.to_setup()
    assert setup.measurement.camera is not None
    return simulate(setup, scenario.make_controller(setup), scenario_text=scenario.to_yaml())


def test_exp1_reaches_its_outcome_from_camera_feedback(camera_exp1) -> None:
    claims = {c.name: c for c in measure(camera_exp1, EXPERIMENTS["exp1"])}
    for name in ("objects inside the region by 17 s", "fingertips of different hands ≥ r apart",
                 "no bead escaped", "hands turned by themselves"):  # fmt: skip
        assert claims[name].passed, claims[name]
    assert claims["objects inside the region by 17 s"].measured <= 10.0  # within this run


def test_identities_survive_drops_and_misses(camera_exp1) -> None:
    assert not camera_exp1.events_of("identity_lost")
    assert camera_exp1.events_of("detection_missed")  # misses did happen
    error = np.linalg.norm(camera_exp1["y_measured"] - camera_exp1["y"], axis=-1)
    # measured next to true: one frame of latency and predicted dropped frames included
    assert np.sqrt((error**2).mean()) < 0.1
    object_error = np.linalg.norm(camera_exp1["x_measured"] - camera_exp1["x"], axis=-1)
    assert np.sqrt((object_error**2).mean()) < 0.2


def test_a_truly_lost_identity_is_reported() -> None:
    text = EXP1.read_text().replace("timing:\n  duration_s: 20.0", "timing:\n  duration_s: 0.5")
    scenario = parse_scenario(text)
    setup = scenario.to_setup()
    feedback = CameraFeedbackSpec(miss_probability=0.9)  # beads almost never detected
    setup = dataclasses.replace(
        setup, measurement=dataclasses.replace(setup.measurement, camera=feedback)
    )
    result = simulate(setup, HoldController())
    lost = result.events_of("identity_lost")
    assert lost and all(e.body.startswith("fingertips[") for e in lost)
