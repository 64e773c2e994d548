"""Scenario files: parsing, defaults, conversion to the simulator's set-up, round-trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microhands.config import TimingSpec
from microhands.control.simple import HoldController, OpenLoopController
from microhands.errors import ScenarioError
from microhands.interface import Measurement, RigDescription
from microhands.physics.parameters import RigSpec
from microhands.scenario import Scenario, load_scenario, parse_scenario
from microhands.vision.measurement import MeasurementSpec

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").glob("*.yaml"))

MINIMAL = """
fingertips:
  - {position_um: [10.0, 10.0]}
timing: {duration_s: 1.0}
"""

FULL = """
physics: {temperature_K: 300, viscosity_pN_s_per_um2: 1.0e-3, brownian: false,
          contact_tolerance_um: 0.01}
rig:
  trap: {power_W: 0.05, stiffness_per_power_pN_per_um_per_W: 300, profile: linear,
         speed_limit_um_s: 50, escape_distance_factor: 3}
  stage: {mass_pN_s2_per_um: [0.2, 0.3], damping_pN_s_per_um: [2, 3],
          range_um: [[-100, 100], [-50, 50]], resolution_um: 0.02, quantize: true,
          initial_position_um: [1.5, -2.5], initial_velocity_um_s: [0.1, 0.2]}
  fov_um: [40, 30]
bead: {radius_um: 1.0, density_kg_per_m3: 1050, refractive_index: 1.59, height_um: 5}
objects:
  - {shape: ellipse, semi_axes_um: [5, 3], position_um: [20, 15], angle_rad: 0.5,
     height_um: 8, density_kg_per_m3: 1400}
  - {shape: circle, radius_um: 2, position_um: [35, 5]}
hands:
  - {object: 0, name: left}
  - {object: 1}
fingertips:
  - {position_um: [12, 15], hand: 0, trap_power_W: 0.08}
  - {position_um: [28, 15], hand: 0}
  - {position_um: [35, 9], hand: 1}
  - {position_um: [5, 25], hand: null, trap_power_W: 0}
controller:
  kind: open_loop
  trap_velocity_um_s: [[1, 0], [-1, 0], [0, 0.5], [0, 0]]
  stage_input_pN: [0.5, -0.5]
timing: {duration_s: 0.5, control_rate_Hz: 100, substeps: 7, record_every: 2}
measurement: {position_noise_um: 0.01, angle_noise_rad: 0.02, latency_frames: 3}
plant: rigid
seed: 42
output: {path: out.nc}
"""


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_examples_round_trip(path: Path) -> None:
    scenario = load_scenario(path)
    text = scenario.to_yaml()
    again = parse_scenario(text)
    assert again == scenario
    assert again.to_yaml() == text
    scenario.to_setup()  # admissible layout


def test_examples_exist() -> None:
    assert {p.name for p in EXAMPLES} >= {"push.yaml", "grasp.yaml"}


@pytest.mark.parametrize("text", [MINIMAL, FULL], ids=["minimal", "full"])
def test_round_trip(text: str) -> None:
    scenario = parse_scenario(text)
    assert parse_scenario(scenario.to_yaml()) == scenario
    assert scenario.model_copy(update={"seed": scenario.seed + 1}) != scenario


def test_defaults_are_the_dataclass_defaults() -> None:
    setup = parse_scenario(MINIMAL).to_setup()
    assert setup.rig == RigSpec()
    assert setup.timing == TimingSpec(duration_s=1.0)
    assert setup.measurement == MeasurementSpec()
    assert setup.plant == "contact"
    assert setup.seed == 0
    assert setup.layout.fingertips[0].position_um == (10.0, 10.0)
    assert isinstance(parse_scenario(MINIMAL).make_controller(setup), HoldController)


def test_every_field_reaches_the_setup() -> None:
    setup = parse_scenario(FULL).to_setup()
    rig, layout = setup.rig, setup.layout
    assert rig.medium.temperature_K == 300.0
    assert rig.medium.viscosity == 1e-3
    assert rig.brownian is False
    assert rig.contact_tolerance_um == 0.01
    assert rig.trap.stiffness_pN_per_um == pytest.approx(15.0)
    assert rig.trap.profile == "linear"
    assert rig.trap.speed_limit_um_s == 50.0
    assert rig.trap.escape_distance_factor == 3.0
    assert rig.stage.mass_pN_s2_per_um == (0.2, 0.3)
    assert rig.stage.damping_pN_s_per_um == (2.0, 3.0)
    assert rig.stage.range_um == ((-100.0, 100.0), (-50.0, 50.0))
    assert rig.stage.resolution_um == 0.02
    assert rig.stage.quantize is True
    assert rig.stage.initial_position_um == (1.5, -2.5)
    assert rig.stage.initial_velocity_um_s == (0.1, 0.2)
    assert rig.fov_um == (40.0, 30.0)
    assert (rig.bead.radius_um, rig.bead.height_um) == (1.0, 5.0)
    assert (rig.bead.density_kg_per_m3, rig.bead.refractive_index) == (1050.0, 1.59)
    ellipse, circle = layout.objects
    assert ellipse.shape == "ellipse" and ellipse.semi_axes_um == (5.0, 3.0)
    assert (ellipse.angle_rad, ellipse.height_um, ellipse.density_kg_per_m3) == (0.5, 8.0, 1400.0)
    assert circle.semi_axes_um == (2.0, 2.0) and circle.position_um == (35.0, 5.0)
    assert layout.fingertip_hand.tolist() == [0, 0, 1, -1]
    assert [t.trap_power_W for t in layout.fingertips] == [0.08, None, None, 0.0]
    assert [h.name for h in layout.hands] == ["left", ""]
    assert setup.timing == TimingSpec(
        duration_s=0.5, control_rate_Hz=100.0, substeps=7, record_every=2
    )
    assert setup.measurement == MeasurementSpec(
        position_noise_um=0.01, angle_noise_rad=0.02, latency_frames=3
    )
    assert (setup.plant, setup.seed) == ("rigid", 42)
    assert parse_scenario(FULL).output.path == "out.nc"


def _measurement(tips: np.ndarray, time_s: float) -> Measurement:
    return Measurement(
        time_s=time_s,
        fingertip_position_um=tips,
        object_position_um=np.zeros((0, 2)),
        object_angle_rad=np.zeros(0),
        stage_position_um=np.zeros(2),
        stage_velocity_um_s=np.zeros(2),
    )


@pytest.mark.parametrize(
    ("velocity", "expected"),
    [
        ("[2, -1]", [[2.0, -1.0], [2.0, -1.0]]),
        ("[[2, -1], [0, 3]]", [[2.0, -1.0], [0.0, 3.0]]),
    ],
    ids=["one-for-all", "per-fingertip"],
)
def test_open_loop_velocities(velocity: str, expected: list[list[float]]) -> None:
    text = f"""
fingertips:
  - {{position_um: [10, 10]}}
  - {{position_um: [20, 10]}}
controller: {{kind: open_loop, trap_velocity_um_s: {velocity}, stage_input_pN: [1, 2]}}
timing: {{duration_s: 1}}
"""
    scenario = parse_scenario(text)
    assert parse_scenario(scenario.to_yaml()) == scenario
    setup = scenario.to_setup()
    controller = scenario.make_controller(setup)
    assert isinstance(controller, OpenLoopController)
    tips = setup.layout.fingertip_position_um
    rig = RigDescription(
        control_period_s=0.01,
        fingertip_hand=setup.layout.fingertip_hand,
        hand_object=setup.layout.hand_object,
        fov_um=setup.rig.fov_um,
    )
    controller.reset(rig, _measurement(tips, 0.0))
    command = controller.step(_measurement(tips, 0.5))
    np.testing.assert_allclose(command.trap_position_fov_um, tips + 0.5 * np.array(expected))
    np.testing.assert_allclose(command.stage_input_pN, [1.0, 2.0])


def test_yaml_12_floats() -> None:
    scenario = parse_scenario(MINIMAL + "physics: {viscosity_pN_s_per_um2: 1e-3}\n")
    assert scenario.physics.viscosity_pN_s_per_um2 == 1e-3


def test_ints_are_accepted_for_floats() -> None:
    scenario = parse_scenario(MINIMAL.replace("duration_s: 1.0", "duration_s: 2"))
    assert scenario.timing.duration_s == 2.0


def test_load_error_names_file_field_and_value(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(
        MINIMAL
        + """objects:
  - {radius_um: 1.0, position_um: [30, 30]}
  - {radius_um: -1.0, position_um: [40, 30]}
""",
        encoding="utf-8",
    )
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == f"{path}: objects.1.radius_um: must be > 0 (got -1.0)"
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("rig: {trap: {power_W: -0.1}}", "rig.trap.power_W: must be > 0 (got -0.1)"),
        ("bead: {radius: 2}", "bead.radius: unknown key"),
        ("bead: {radius_um: '2'}", "bead.radius_um: must be a number (got '2')"),
        ("bead: {radius_um: .nan}", "bead.radius_um: must be finite (got nan)"),
        ("bead: {height_um: 2}", "bead.height_um: must exceed radius_um (got 2.0)"),
        ("physics: {brownian: 1}", "physics.brownian: must be true or false (got 1)"),
        ("seed: -1", "seed: must be >= 0 (got -1)"),
        ("plant: stiff", "plant: must be 'contact' or 'rigid' (got 'stiff')"),
        ("rig: {fov_um: [40]}", "rig.fov_um: must have exactly 2 items (got [40])"),
        (
            "rig: {stage: {range_um: [[1, -1], [0, 1]], initial_position_um: [0, 0.5]}}",
            "rig.stage.range_um.0: min must be < max (got [1.0, -1.0])",
        ),
        (
            "rig: {stage: {initial_position_um: [0, 6.0e4]}}",
            "rig.stage.initial_position_um.1: outside the stage range [-50000.0, 50000.0]"
            " (got 60000.0)",
        ),
        (
            "controller: {kind: pid}",
            "controller.kind: unknown kind, expected one of 'hold', 'open_loop', 'paper'"
            " (got 'pid')",
        ),
        (
            "controller: {kind: open_loop, trap_velocity_um_s: [[1, 0], [0, 1]]}",
            "controller.trap_velocity_um_s: needs one [vx, vy] for all or one per fingertip (1)"
            " (got [[1.0, 0.0], [0.0, 1.0]])",
        ),
        (
            "objects: [{shape: ellipse, radius_um: 3, position_um: [0, 0]}]",
            "objects.0.semi_axes_um: required when shape is ellipse",
        ),
        (
            "hands: [{object: 0}]\nobjects: [{radius_um: 3, position_um: [30, 30]}]",
            "hands.0: no fingertip belongs to this hand",
        ),
        ("hands: [{object: 2}]", "hands.0.object: no such object, 0 defined (got 2)"),
    ],
)
def test_error_messages(extra: str, message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(MINIMAL + extra + "\n", source="s.yaml")
    assert str(info.value).split(" [and ")[0] == f"s.yaml: {message}"


def test_hand_that_does_not_exist() -> None:
    with pytest.raises(ScenarioError, match=r"fingertips\.0\.hand: no such hand, 0 defined"):
        parse_scenario(MINIMAL.replace("[10.0, 10.0]}", "[10.0, 10.0], hand: 1}"))


def test_duplicate_key_is_an_error() -> None:
    with pytest.raises(ScenarioError, match="duplicate key 'timing'"):
        parse_scenario(MINIMAL + "timing: {duration_s: 2.0}\n")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("fingertips: [unclosed", "not valid YAML"),
        ("- 1\n- 2\n", "not a scenario"),
        ("", "empty file"),
    ],
)
def test_not_a_scenario(text: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(text)


def test_initial_overlap_is_rejected_by_to_setup() -> None:
    scenario = parse_scenario(MINIMAL + "objects: [{radius_um: 4, position_um: [14, 10]}]\n")
    with pytest.raises(ScenarioError, match=r"initial overlap: fingertips\[0\] and objects\[0\]"):
        scenario.to_setup()


def test_scenario_is_immutable() -> None:
    scenario = parse_scenario(MINIMAL)
    with pytest.raises(ValueError, match="frozen"):
        scenario.seed = 3  # type: ignore[misc]
    assert isinstance(scenario, Scenario)
