"""Scenario files for the paper's controller: fields, defaults, region variants, errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from microhands.control.paper_config import PaperControllerConfig
from microhands.control.paper_controller import PaperController
from microhands.control.region_scaling import ConstantScaling, PiecewisePolynomialScaling
from microhands.control.region_shapes import Circle, Ellipse, Intersection, Rectangle, Ring
from microhands.control.regions import DynamicRegion, ReferencePoint
from microhands.control.stage_control import (
    CircleTrajectory,
    HoldTrajectory,
    LineTrajectory,
    StageGains,
)
from microhands.errors import ScenarioError
from microhands.interface import Measurement, RigDescription
from microhands.lyapunov import true_omega_per_s
from microhands.scenario import (
    PaperControllerSection,
    RegionSection,
    StageGainsSection,
    parse_scenario,
)

EXAMPLE = Path(__file__).parents[1] / "examples" / "two_hands_circle.yaml"

LAYOUT = """
rig: {stage: {initial_position_um: [3.0, -4.0]}}
objects:
  - {radius_um: 4, position_um: [12, 12]}
  - {radius_um: 4, position_um: [36, 24]}
hands: [{object: 0}, {object: 1}]
fingertips:
  - {position_um: [18.55, 12], hand: 0}
  - {position_um: [5.45, 12], hand: 0}
  - {position_um: [42.55, 24], hand: 1}
  - {position_um: [29.45, 24], hand: 1}
timing: {duration_s: 1}
plant: rigid
"""

CIRCLE = "{shape: {kind: circle, radius_um: 10}, reference: {position_um: [24, 18]}}"
MINIMAL = LAYOUT + f"controller: {{kind: paper, region: {CIRCLE}}}\n"

FULL = (
    LAYOUT
    + """
controller:
  kind: paper
  k_q: 2.0e-3
  L_k: [3.0e-5, 4.0e-5]
  nominal_omega_per_s: [[100, 110], [120, 130]]
  nominal_bead_relaxation_s: 3.0e-3
  chi: 3
  formation_strength: 2.0e-3
  alpha: 0.5
  collision_distance_um: 4.0
  collision_beta: 6
  collision_strength: 3.0e-3
  collision_weight: 0.25
  collision_guard_fraction: 0.8
  release_speed_ratio: 2
  rotation_gain_per_s: 1.5
  max_rotation_rate_rad_s: 0.3
  max_hand_speed_um_s: null
  max_trap_offset_um: 2.0
  max_trap_speed_um_s: 20
  sampled_data: false
  compiled: false
  stage: {sigma_per_s: 2, K_s: [0.7, 0.8], L_s: [1.0e-4, 2.0e-4, 3.0e-4, 4.0e-4],
          initial_estimate: [0.2, 0.3, 2, 3]}
  regions:
    - shape: {kind: ellipse, semi_axes_um: [8, 5]}
      reference: {position_um: [20, 15], frame: fov, velocity_um_s: [0.5, -0.5]}
      scaling: {kind: constant, sx: 1.5, sy: 0.5}
      strengths: 3.0e-7
      beta: 5
    - shape: {kind: rectangle, half_widths_um: [6, 4]}
      reference: {position_um: [30, 20], frame: stage}
      scaling: {kind: paper_59}
      strengths: [1.0e-7, 2.0e-7]
      beta: 3
  stage_trajectory: {kind: circle, centre_um: [1, 2], radius_um: 5, angular_rate_rad_s: 0.4,
                     phase_rad: 0.1}
"""
)

EXPECTED_FULL = PaperControllerConfig(
    k_q=2e-3,
    L_k=(3e-5, 4e-5),
    nominal_omega_per_s=((100.0, 110.0), (120.0, 130.0)),
    nominal_bead_relaxation_s=3e-3,
    chi=3,
    formation_strength=2e-3,
    alpha=0.5,
    collision_distance_um=4.0,
    collision_beta=6,
    collision_strength=3e-3,
    collision_weight=0.25,
    collision_guard_fraction=0.8,
    release_speed_ratio=2,
    rotation_gain_per_s=1.5,
    max_rotation_rate_rad_s=0.3,
    max_hand_speed_um_s=None,
    max_trap_offset_um=2.0,
    max_trap_speed_um_s=20.0,
    sampled_data=False,
    compiled=False,
    stage=StageGains(
        sigma_per_s=2.0,
        K_s=(0.7, 0.8),
        L_s=(1e-4, 2e-4, 3e-4, 4e-4),
        initial_estimate=(0.2, 0.3, 2.0, 3.0),
    ),
)


def _build(text: str) -> PaperController:
    scenario = parse_scenario(text)
    controller = scenario.make_controller(scenario.to_setup())
    assert isinstance(controller, PaperController)
    return controller


def _regions_after_reset(text: str) -> list[DynamicRegion]:
    """The per-hand regions the controller uses, after a reset on the initial layout."""
    scenario = parse_scenario(text)
    setup = scenario.to_setup()
    controller = scenario.make_controller(setup)
    layout = setup.layout
    rig = RigDescription(
        control_period_s=setup.timing.control_period_s,
        fingertip_hand=layout.fingertip_hand,
        hand_object=layout.hand_object,
        fov_um=setup.rig.fov_um,
    )
    first = Measurement(
        time_s=0.0,
        fingertip_position_um=layout.fingertip_position_um,
        object_position_um=np.array([o.position_um for o in layout.objects]),
        object_angle_rad=np.zeros(len(layout.objects)),
        stage_position_um=np.array(setup.rig.stage.initial_position_um),
        stage_velocity_um_s=np.zeros(2),
    )
    controller.reset(rig, first)
    return list(controller.regions)


def _region(text: str) -> DynamicRegion:
    import yaml

    return RegionSection.model_validate(yaml.safe_load(text)).build()


# --- round trips and fields ----------------------------------------------------------------


@pytest.mark.parametrize("text", [MINIMAL, FULL, EXAMPLE.read_text()], ids=["min", "full", "ex"])
def test_round_trip(text: str) -> None:
    scenario = parse_scenario(text)
    yaml_text = scenario.to_yaml()
    assert parse_scenario(yaml_text) == scenario
    assert parse_scenario(yaml_text).to_yaml() == yaml_text


def test_every_config_field_is_a_scenario_field() -> None:
    config_fields = {f.name for f in dataclasses.fields(PaperControllerConfig)}
    section_fields = set(PaperControllerSection.model_fields)
    assert config_fields <= section_fields
    assert section_fields - config_fields == {"kind", "region", "regions", "stage_trajectory"}
    stage_fields = {f.name for f in dataclasses.fields(StageGains)}
    assert set(StageGainsSection.model_fields) == (stage_fields)


def test_every_field_reaches_the_controller() -> None:
    controller = _build(FULL)
    assert controller.config == EXPECTED_FULL
    for f in dataclasses.fields(PaperControllerConfig):  # every value differs from its default
        default = f.default_factory() if f.default is dataclasses.MISSING else f.default  # type: ignore[misc]
        assert getattr(controller.config, f.name) != default, f.name
    assert controller.stage.trajectory == CircleTrajectory(
        centre_um=(1.0, 2.0), radius_um=5.0, angular_rate_rad_s=0.4, phase_rad=0.1
    )
    ellipse, rectangle = _regions_after_reset(FULL)
    assert ellipse == DynamicRegion(
        shape=Ellipse(a1_um=8.0, a2_um=5.0),
        reference=ReferencePoint(position_um=(20.0, 15.0), frame="fov", velocity_um_s=(0.5, -0.5)),
        scaling=ConstantScaling(sx=1.5, sy=0.5),
        strengths=3e-7,
        beta=5,
    )
    assert rectangle == DynamicRegion(
        shape=Rectangle(b1_um=6.0, b2_um=4.0),
        reference=ReferencePoint(position_um=(30.0, 20.0)),
        scaling=PiecewisePolynomialScaling.paper_59(radius_um=1.0),
        strengths=(1e-7, 2e-7),
        beta=3,
    )


def test_defaults_are_the_dataclass_defaults() -> None:
    scenario = parse_scenario(MINIMAL)
    setup = scenario.to_setup()
    controller = scenario.make_controller(setup)
    assert isinstance(controller, PaperController)
    omega = tuple(tuple(row) for row in true_omega_per_s(setup).tolist())
    rig = setup.rig
    relaxation = rig.bead.drag_pN_s_per_um(rig.medium) / rig.trap.stiffness_pN_per_um
    assert controller.config == PaperControllerConfig(
        nominal_omega_per_s=omega, nominal_bead_relaxation_s=relaxation
    )
    assert controller.config.stage == StageGains()
    # no stage trajectory: hold at the rig's initial stage position
    assert controller.stage.trajectory == HoldTrajectory(position_um=(3.0, -4.0))
    shared = DynamicRegion(
        shape=Circle(radius_um=10.0), reference=ReferencePoint(position_um=(24.0, 18.0))
    )
    regions = _regions_after_reset(MINIMAL)
    assert regions == [shared, shared]
    assert regions[0] is regions[1]  # one region for every hand


def test_nominal_omega_default_is_the_scenarios_physics() -> None:
    scenario = parse_scenario(
        MINIMAL.replace("radius_um: 4, position_um: [36", "radius_um: 3, position_um: [36")
    )
    setup = scenario.to_setup()
    expected = true_omega_per_s(setup)
    assert expected.shape == (2, 2) and not np.allclose(expected[0], expected[1])
    controller = scenario.make_controller(setup)
    np.testing.assert_array_equal(np.array(controller.config.nominal_omega_per_s), expected)


def test_nominal_omega_one_for_all_hands() -> None:
    text = MINIMAL.replace("kind: paper,", "kind: paper, nominal_omega_per_s: [50, 60],")
    assert _build(text).config.nominal_omega_per_s == ((50.0, 60.0),)


# --- region and trajectory variants --------------------------------------------------------

REFERENCE = "reference: {position_um: [1, 2]}"


@pytest.mark.parametrize(
    ("shape", "expected"),
    [
        ("{kind: circle, radius_um: 3}", Circle(radius_um=3.0)),
        ("{kind: ellipse, semi_axes_um: [3, 2]}", Ellipse(a1_um=3.0, a2_um=2.0)),
        ("{kind: rectangle, half_widths_um: [3, 2]}", Rectangle(b1_um=3.0, b2_um=2.0)),
        (
            "{kind: ring, outer_radius_um: 5, inner_radius_um: 2}",
            Ring(outer_radius_um=5.0, inner_radius_um=2.0),
        ),
        (
            "{kind: intersection, parts: [{kind: circle, radius_um: 4},"
            " {kind: intersection, parts: [{kind: rectangle, half_widths_um: [3, 1]}]}]}",
            Intersection(
                parts=(
                    Circle(radius_um=4.0),
                    Intersection(parts=(Rectangle(b1_um=3.0, b2_um=1.0),)),
                )
            ),
        ),
    ],
    ids=["circle", "ellipse", "rectangle", "ring", "intersection"],
)
def test_region_shapes(shape: str, expected: object) -> None:
    region = _region(f"{{shape: {shape}, {REFERENCE}}}")
    assert region.shape == expected


@pytest.mark.parametrize(
    ("scaling", "expected"),
    [
        ("{kind: constant}", ConstantScaling()),
        ("{kind: constant, sx: 2, sy: 0.5}", ConstantScaling(sx=2.0, sy=0.5)),
        ("{kind: paper_59}", PiecewisePolynomialScaling.paper_59(radius_um=10.0)),
        (
            "{kind: piecewise, breakpoints_s: [1, 2], coefficients: [[1], [1, 0.5], [1.5]]}",
            PiecewisePolynomialScaling(
                breakpoints_s=(1.0, 2.0), coefficients=((1.0,), (1.0, 0.5), (1.5,))
            ),
        ),
        (
            "{kind: piecewise, coefficients: [[1, 0.1]]}",
            PiecewisePolynomialScaling(breakpoints_s=(), coefficients=((1.0, 0.1),)),
        ),
    ],
    ids=["identity", "constant", "paper_59", "piecewise", "one-piece"],
)
def test_region_scalings(scaling: str, expected: object) -> None:
    region = _region(f"{{shape: {{kind: circle, radius_um: 3}}, {REFERENCE}, scaling: {scaling}}}")
    assert region.scaling == expected


@pytest.mark.parametrize("frame", ["stage", "fov"])
def test_region_reference_frames(frame: str) -> None:
    text = "{shape: {kind: circle, radius_um: 3}, reference: {position_um: [1, 2], frame: %s}}"
    region = _region(text % frame)
    assert region.reference == ReferencePoint(position_um=(1.0, 2.0), frame=frame)  # type: ignore[arg-type]
    x_o = region.reference.position(0.0, np.array([10.0, 20.0]))
    np.testing.assert_array_equal(x_o, [11.0, 22.0] if frame == "fov" else [1.0, 2.0])


@pytest.mark.parametrize(
    ("trajectory", "expected"),
    [
        ("{kind: hold}", HoldTrajectory(position_um=(3.0, -4.0))),
        ("{kind: hold, position_um: [5, 6]}", HoldTrajectory(position_um=(5.0, 6.0))),
        (
            "{kind: circle, centre_um: [0, 0], radius_um: 2, angular_rate_rad_s: -0.4}",
            CircleTrajectory(centre_um=(0.0, 0.0), radius_um=2.0, angular_rate_rad_s=-0.4),
        ),
        (
            "{kind: line, start_um: [3, -4], velocity_um_s: [1, 0], start_time_s: 0.5}",
            LineTrajectory(start_um=(3.0, -4.0), velocity_um_s=(1.0, 0.0), start_time_s=0.5),
        ),
    ],
    ids=["hold-start", "hold", "circle", "line"],
)
def test_stage_trajectories(trajectory: str, expected: object) -> None:
    text = MINIMAL.replace("kind: paper,", f"kind: paper, stage_trajectory: {trajectory},")
    assert _build(text).stage.trajectory == expected


def test_one_region_per_hand() -> None:
    text = MINIMAL.replace(
        f"region: {CIRCLE}",
        "regions: [" + CIRCLE + ", " + CIRCLE.replace("radius_um: 10", "radius_um: 5") + "]",
    )
    first, second = _regions_after_reset(text)
    assert first.shape == Circle(radius_um=10.0) and second.shape == Circle(radius_um=5.0)


def test_example_builds() -> None:
    from microhands.scenario import load_scenario

    scenario = load_scenario(EXAMPLE)
    setup = scenario.to_setup()
    controller = scenario.make_controller(setup)
    assert isinstance(controller, PaperController)
    assert len(setup.layout.hands) == 2 and len(setup.layout.fingertips) == 8
    np.testing.assert_array_equal(
        np.array(controller.config.nominal_omega_per_s), true_omega_per_s(setup)
    )


# --- errors --------------------------------------------------------------------------------


def _paper(fields: str, region: str = CIRCLE) -> str:
    return LAYOUT + f"controller: {{kind: paper, region: {region}, {fields}}}\n"


def _shape(shape: str, extra: str = "") -> str:
    return LAYOUT + (
        f"controller: {{kind: paper, region: {{shape: {shape}, "
        f"reference: {{position_um: [24, 18]}}{extra}}}}}\n"
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (_paper("k_q: -1"), "controller.k_q: must be > 0 (got -1)"),
        (_paper("k_q: .nan"), "controller.k_q: must be finite (got nan)"),
        (_paper("L_k: [1, .inf]"), "controller.L_k.1: must be finite (got inf)"),
        (_paper("chi: 2.0"), "controller.chi: must be an integer (got 2.0)"),
        (_paper("collision_beta: 1"), "controller.collision_beta: must be >= 2 (got 1)"),
        (_paper("release_speed_ratio: 0"), "controller.release_speed_ratio: must be >= 1 (got 0)"),
        (_paper("max_trap_offset_um: 0"), "controller.max_trap_offset_um: must be > 0 (got 0)"),
        (_paper("max_hand_speed_um_s: -1"), "controller.max_hand_speed_um_s: must be > 0 (got -1)"),
        (_paper("sampled_data: 1"), "controller.sampled_data: must be true or false (got 1)"),
        (
            _paper("stage: {L_s: [1, 1, 1]}"),
            "controller.stage.L_s: must have exactly 4 items (got [1, 1, 1])",
        ),
        (_paper("stage: {sigma_per_s: 0}"), "controller.stage.sigma_per_s: must be > 0 (got 0)"),
        (_paper("gain: 1"), "controller.gain: unknown key"),
        (
            _paper("nominal_omega_per_s: [[1, 2], [3, 4], [5, 6]]"),
            "controller.nominal_omega_per_s: needs one [Ωx, Ωy] for all or one per hand (2)"
            " (got [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])",
        ),
        (
            _paper("nominal_omega_per_s: [1, -2]"),
            "controller.nominal_omega_per_s.0.1: must be > 0 (got -2)",
        ),
        (
            _shape("{kind: circle, radius_um: 10}", ", beta: 2"),
            "controller.region.beta: must be > 2 (got 2)",
        ),
        (
            _shape("{kind: circle, radius_um: 10}", ", beta: 4.0"),
            "controller.region.beta: must be an integer (got 4.0)",
        ),
        (
            _shape("{kind: ring, outer_radius_um: 3, inner_radius_um: 3}"),
            "controller.region.shape.inner_radius_um: must be < outer_radius_um (3.0) (got 3.0)",
        ),
        (
            _shape(
                "{kind: intersection, parts: [{kind: circle, radius_um: 3},"
                " {kind: ring, outer_radius_um: 3, inner_radius_um: 5}]}"
            ),
            "controller.region.shape.parts.1.inner_radius_um: must be < outer_radius_um (3.0)"
            " (got 5.0)",
        ),
        (
            _shape("{kind: intersection, parts: []}"),
            "controller.region.shape.parts: must have at least 1 item(s) (got [])",
        ),
        (
            _shape("{kind: circle, radius_um: 10}", ", colour: red"),
            "controller.region.colour: unknown key",
        ),
        (
            _shape("{kind: circle, radius_um: 10, centre_um: [0, 0]}"),
            "controller.region.shape.centre_um: unknown key",
        ),
        (
            _shape("{kind: square, side_um: 1}"),
            "controller.region.shape.kind: unknown kind, expected one of 'circle', 'ellipse',"
            " 'rectangle', 'ring', 'intersection' (got 'square')",
        ),
        (
            _shape("{kind: ellipse, semi_axes_um: [3, .nan]}"),
            "controller.region.shape.semi_axes_um.1: must be finite (got nan)",
        ),
        (
            _shape("{kind: rectangle, half_widths_um: [1, 2]}", ", strengths: [1, 2, 3]"),
            "controller.region.strengths: needs one value for all or one per constraint of the"
            " shape (2) (got [1.0, 2.0, 3.0])",
        ),
        (
            _shape("{kind: circle, radius_um: 10}", ", strengths: 0"),
            "controller.region.strengths.0: must be > 0 (got 0)",
        ),
        (
            _paper(
                "",
                region="{shape: {kind: circle, radius_um: 3},"
                " reference: {position_um: [1, 2], frame: lab}}",
            ),
            "controller.region.reference.frame: must be 'stage' or 'fov' (got 'lab')",
        ),
        (
            _shape(
                "{kind: circle, radius_um: 10}",
                ", scaling: {kind: piecewise, breakpoints_s: [1, 1],"
                " coefficients: [[1], [1], [1]]}",
            ),
            "controller.region.scaling.breakpoints_s.1: must be strictly increasing (got 1.0)",
        ),
        (
            _shape(
                "{kind: circle, radius_um: 10}",
                ", scaling: {kind: piecewise, breakpoints_s: [1], coefficients: [[1]]}",
            ),
            "controller.region.scaling.coefficients: needs len(breakpoints_s) + 1 = 2 pieces,"
            " got 1",
        ),
        (
            _shape("{kind: circle, radius_um: 10}", ", scaling: {kind: constant, sx: -1}"),
            "controller.region.scaling.sx: must be > 0 (got -1)",
        ),
        (
            _paper("regions: [" + CIRCLE + ", " + CIRCLE + "]"),
            "controller.regions: not allowed together with region",
        ),
        (
            LAYOUT + "controller: {kind: paper}\n",
            "controller.region: required: give region (for every hand) or regions (one per hand)",
        ),
        (
            LAYOUT + f"controller: {{kind: paper, regions: [{CIRCLE}]}}\n",
            "controller.regions: needs one region per hand: 1 given for 2 hand(s)",
        ),
        (
            LAYOUT + f"controller: {{kind: paper, regions: [{CIRCLE}, {CIRCLE}, {CIRCLE}]}}\n",
            "controller.regions: needs one region per hand: 3 given for 2 hand(s)",
        ),
        (
            _paper("stage_trajectory: {kind: spiral}"),
            "controller.stage_trajectory.kind: unknown kind, expected one of 'hold', 'circle',"
            " 'line' (got 'spiral')",
        ),
        (
            _paper(
                "stage_trajectory: {kind: circle, centre_um: [0, 0], radius_um: -1,"
                " angular_rate_rad_s: 0.4}"
            ),
            "controller.stage_trajectory.radius_um: must be > 0 (got -1)",
        ),
        (
            _paper("stage_trajectory: {kind: line, start_um: [0, 0]}"),
            "controller.stage_trajectory.velocity_um_s: required key is missing",
        ),
    ],
)
def test_error_messages(text: str, message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="s.yaml")
    assert str(info.value).split(" [and ")[0] == f"s.yaml: {message}"


def test_scaling_must_stay_positive_during_the_run() -> None:
    text = _shape(
        "{kind: circle, radius_um: 10}", ", scaling: {kind: piecewise, coefficients: [[1, -1.5]]}"
    )
    scenario = parse_scenario(text)  # S(0) = 1 is fine; S(1 s) = -0.5 is not
    with pytest.raises(ScenarioError) as info:
        scenario.make_controller(scenario.to_setup())
    assert str(info.value).startswith(
        "controller.region.scaling: S(t) must stay > 0 during the run"
    )
    shorter = parse_scenario(text.replace("duration_s: 1", "duration_s: 0.5"))
    assert isinstance(shorter.make_controller(shorter.to_setup()), PaperController)


def test_build_checks_the_hand_count_of_another_setup() -> None:
    one_hand = parse_scenario(
        MINIMAL.replace("region: " + CIRCLE, f"regions: [{CIRCLE}, {CIRCLE}]")
    )
    other = parse_scenario(
        """
objects: [{radius_um: 4, position_um: [12, 12]}]
hands: [{object: 0}]
fingertips: [{position_um: [18.55, 12], hand: 0}]
timing: {duration_s: 1}
"""
    ).to_setup()
    with pytest.raises(
        ScenarioError, match=r"controller\.regions: needs one region per hand: 2 given for 1"
    ):
        one_hand.make_controller(other)
