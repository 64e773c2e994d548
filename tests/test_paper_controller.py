"""The paper's controller in closed loop: the stability theorem, collisions, grasps, releases.

Noise-free rigid-grasp runs check the theorem of Section 3 (V never increases, region errors and
the stage's sliding vector go to zero); contact-plant runs with Brownian motion check that grasps
hold. Numerical tolerances are stated where they are used.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from microhands.config import SimulationSetup, TimingSpec
from microhands.control.paper_config import PaperControllerConfig
from microhands.control.paper_controller import PaperController
from microhands.control.region_shapes import Circle
from microhands.control.regions import DynamicRegion, ReferencePoint
from microhands.control.stage_control import CircleTrajectory, HoldTrajectory
from microhands.interface import Command, Measurement, RigDescription
from microhands.lyapunov import lyapunov_parts, true_omega_per_s
from microhands.physics.layout import FingertipSpec, HandSpec, Layout
from microhands.physics.parameters import ObjectSpec, RigSpec
from microhands.simulator import simulate

BIG_FOV = (80.0, 60.0)


def _hands(centres, n_fingers: int = 4, reach_um: float = 6.55) -> Layout:
    """Circular objects (radius 4 µm) at ``centres``, each caged by ``n_fingers`` beads."""
    objects, tips = [], []
    for k, (cx, cy) in enumerate(centres):
        objects.append(ObjectSpec(shape="circle", semi_axes_um=(4.0, 4.0), position_um=(cx, cy)))
        for a in 2 * np.pi * np.arange(n_fingers) / n_fingers:
            tips.append(
                FingertipSpec(position_um=(cx + reach_um * np.cos(a), cy + reach_um * np.sin(a)),
                              hand=k)
            )  # fmt: skip
    hands = tuple(HandSpec(object=k) for k in range(len(centres)))
    return Layout(fingertips=tuple(tips), objects=tuple(objects), hands=hands)


def _run(layout, *, plant, duration_s, regions, trajectory=None, brownian=False, wrap=None, **cfg):
    rig = RigSpec(brownian=brownian, fov_um=BIG_FOV)
    setup = SimulationSetup(
        rig=rig, layout=layout, timing=TimingSpec(duration_s=duration_s), plant=plant, seed=5
    )
    omega = tuple(map(tuple, true_omega_per_s(setup)))
    config = PaperControllerConfig(nominal_omega_per_s=omega, **cfg)
    controller = PaperController(config, regions, trajectory or HoldTrajectory(position_um=(0, 0)))
    result = simulate(setup, wrap(controller) if wrap else controller)
    return setup, config, controller, result


def _circle(centre, radius_um, strength=1e-5, frame="fov"):
    return DynamicRegion(
        shape=Circle(radius_um=radius_um),
        reference=ReferencePoint(position_um=centre, frame=frame),
        strengths=strength,
        beta=4,
    )


def _inter_hand_distance(result) -> np.ndarray:
    """Smallest distance between fingertips of different hands, per frame."""
    y, hand = result["y"], result.fingertip_hand
    d = np.linalg.norm(y[:, :, None] - y[:, None, :], axis=-1)
    d[:, hand[:, None] == hand[None, :]] = np.inf
    return d.min(axis=(1, 2))


@pytest.fixture(scope="module")
def rigid_two_hands():
    """Two hands, a circle region attached to the FOV, the stage on a circle: 20 s.

    The region moves with the FOV, so ẋ_r ≠ 0 and the adaptive law (37) is at work."""
    layout = _hands([(27.0, 24.0), (53.0, 36.0)])
    return _run(
        layout,
        plant="rigid",
        duration_s=20.0,
        regions=[_circle((40.0, 30.0), 10.5, 1e-4, frame="fov")],
        trajectory=CircleTrajectory(centre_um=(0.0, 0.0), radius_um=3.0, angular_rate_rad_s=0.4),
    )


def test_lyapunov_function_never_increases(rigid_two_hands) -> None:
    setup, config, _, result = rigid_two_hands
    parts = lyapunov_parts(result, setup, config.L_k, config.stage.L_s)
    v = parts["lyapunov"]
    # tolerance: the sampled-data realisation is exact to O(Δt²); 1e-9 of V(0) per frame
    assert np.diff(v).max() <= 1e-9 * v[0]
    assert result["speed_limited_hands"].max() > 0  # ... including while the hand-speed cap acts
    assert parts["lyapunov_region"][-1] <= 1e-9 * v[0]  # the region part vanishes


def test_region_errors_and_stage_errors_go_to_zero(rigid_two_hands) -> None:
    _, _, _, result = rigid_two_hands
    error = result["region_error"]
    assert (error[-1] < 1e-5 * error[0]).all()
    late = result.time > 15.0
    assert np.diff(error[late], axis=0).max() <= 0.0  # still decreasing
    assert np.abs(result["stage_sliding"][late]).max() < 2e-3
    tracking = np.linalg.norm(result["z"] - result["z_desired"], axis=1)
    assert tracking[late].max() < 2e-3


def test_adaptive_estimates_stay_bounded(rigid_two_hands) -> None:
    setup, _, _, result = rigid_two_hands
    phi = result["phi_hat"]
    assert np.isfinite(phi).all()
    ideal = 1.0 / true_omega_per_s(setup) - 1.0
    assert np.abs(phi - ideal[None]).max() < 1e-2  # measured 9e-4
    assert np.abs(np.diff(phi, axis=0)).max() > 0  # and it did adapt
    theta_z = result["theta_hat_z"]
    stage = setup.rig.stage
    truth = np.array([*stage.mass_pN_s2_per_um, *stage.damping_pN_s_per_um])
    assert np.abs(theta_z - truth).max() < 1e-2


def test_hands_on_a_colliding_course_slide_around_each_other() -> None:
    """Hand 0 must cross the place where hand 1 sits to reach its own region."""
    layout = _hands([(18.0, 30.3), (42.0, 30.0)])
    r = 6.0
    setup, config, _, result = _run(
        layout,
        plant="rigid",
        duration_s=30.0,
        regions=[_circle((64.0, 30.0), 2.0, 1e-4), _circle((42.0, 30.0), 2.0, 1e-4)],
        collision_distance_um=r,
        collision_strength=0.1,
        max_trap_offset_um=0.25,
        max_hand_speed_um_s=2.0,
    )
    gap = _inter_hand_distance(result)
    assert result["collision_pairs"].max() > 0  # they did meet
    # stated tolerance: the work-free avoidance of (55) lets fingertips come to 0.7 r
    assert gap.min() >= 0.7 * r
    x = result["x"]
    assert x[-1, 0, 0] > x[-1, 1, 0] + 10.0  # hand 0 got past hand 1
    error = result["region_error"]
    assert error[-1, 0] < 1e-6 * error[0, 0]
    assert np.abs(result["hand_angle"][-1]).min() > 0.1  # the hands turned to let each other by
    v = lyapunov_parts(result, setup, config.L_k, config.stage.L_s)["lyapunov"]
    assert np.diff(v).max() <= 1e-9 * v[0]  # (55): avoidance does no work against V


def test_grasped_objects_reach_region_with_brownian_contacts() -> None:
    layout = _hands([(20.0, 20.0), (60.0, 40.0)])
    radius = 10.5
    centre = np.array([40.0, 30.0])
    _, _, _, result = _run(
        layout, plant="contact", duration_s=20.0, brownian=True,
        regions=[_circle(tuple(centre), radius, 1e-4)],
    )  # fmt: skip
    outside = np.linalg.norm(result["x"] - centre, axis=-1) - radius
    late = result.time > 10.0
    # reached: within 0.5 µm of the boundary (the β-potential vanishes there), from 10 s on
    assert outside[late].max() < 0.5
    assert outside[0].min() > 10.0
    y, hand = result["y"], result.fingertip_hand
    centroid = np.stack([y[:, hand == k].mean(axis=1) for k in range(2)], axis=1)
    assert np.linalg.norm(result["x"] - centroid, axis=-1).max() < 1.0  # still caged
    assert not result.events_of("bead_escape")


class _ReleaseAt:
    """Wraps the paper's controller: releases fingertips at a given time (a task timeline)."""

    def __init__(self, controller: PaperController, time_s: float, fingertips) -> None:
        self.inner, self.time_s, self.fingertips, self.done = controller, time_s, fingertips, False

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        self.inner.reset(rig, first)

    def step(self, measurement: Measurement) -> Command:
        if not self.done and measurement.time_s >= self.time_s:
            self.inner.release(self.fingertips, measurement)
            self.done = True
        return self.inner.step(measurement)


def test_released_fingertip_leaves_while_the_grasp_holds() -> None:
    layout = _hands([(20.0, 30.0)], n_fingers=6)
    released = 1  # at 60°: to the side of the motion (+x)
    _, _, _, result = _run(
        layout, plant="contact", duration_s=12.0, brownian=True,
        regions=[_circle((45.0, 30.0), 2.0, 1e-4)], max_hand_speed_um_s=3.0,
        wrap=lambda c: _ReleaseAt(c, 1.0, [released]),
    )  # fmt: skip
    y, x = result["y"], result["x"][:, 0]
    start, end = result.time <= 1.0, -1
    distance = np.linalg.norm(y[:, released] - x, axis=-1)
    assert distance[end] > distance[start].max() + 3.0  # it left the object
    keep = [i for i in range(6) if i != released]
    pair = np.linalg.norm(y[:, keep, None] - y[:, None, keep], axis=-1)
    drift = np.abs(pair - pair[0]).max()
    assert drift < 0.5  # stated tolerance for the remaining formation, µm
    reach = np.linalg.norm(y[:, keep] - x[:, None], axis=-1)
    assert (reach - reach[0]).max() < 0.6  # still caged: no remaining fingertip drifted off
    assert x[end, 0] - x[0, 0] > 15.0  # and it was carried
    assert not result.events_of("bead_escape")


def test_saturation_bounds_the_commands() -> None:
    layout = _hands([(20.0, 20.0)])
    limit_offset, limit_speed = 0.4, 30.0
    _, _, _, result = _run(
        layout, plant="contact", duration_s=3.0, brownian=True,
        regions=[_circle((60.0, 40.0), 3.0, 1.0)],  # absurdly strong region
        max_hand_speed_um_s=None, max_trap_offset_um=limit_offset, max_trap_speed_um_s=limit_speed,
    )  # fmt: skip
    offset = result["q"] - (result["y"] - result["z"][:, None])
    assert np.linalg.norm(offset, axis=-1).max() <= limit_offset + 1e-9
    speed = np.linalg.norm(np.diff(result["q"], axis=0), axis=-1) * 210.0
    assert speed.max() <= limit_speed + 1e-6
    assert result["saturated"].max() > 0  # the limits were active
    assert not result.events_of("bead_escape")


def test_hand_turns_to_a_target_angle_while_it_moves() -> None:
    layout = _hands([(20.0, 20.0)])
    target = 0.6

    class _Turn(_ReleaseAt):
        def step(self, measurement: Measurement) -> Command:
            if not self.done:
                self.inner.rotate_to(0, target)
                self.done = True
            return self.inner.step(measurement)

    _, _, _, result = _run(
        layout, plant="rigid", duration_s=8.0,
        regions=[_circle((40.0, 30.0), 5.0)], wrap=lambda c: _Turn(c, 0.0, []),
    )  # fmt: skip
    angle = result["hand_angle"][:, 0]
    assert angle[-1] == pytest.approx(target, abs=0.01)
    assert result["theta"][-1, 0] == pytest.approx(target, abs=0.01)  # the object turned with it
    error = result["region_error"][:, 0]
    assert error[-1] < 1e-3 * error[0]  # and kept going to its region


def test_controller_sees_only_measurements() -> None:
    """The seam: the controller module imports nothing of the simulator or plants."""
    import microhands.control.paper_controller as module

    source = Path(module.__file__).read_text(encoding="utf-8")
    for internal in ("simulator", "contact_plant", "rigid_plant", "actuators", "plant import"):
        assert internal not in source, internal
    assert dataclasses.is_dataclass(PaperControllerConfig)


def test_result_file_records_the_controller_signals(tmp_path) -> None:
    import xarray as xr
    from typer.testing import CliRunner

    from microhands.cli import app

    example = Path(__file__).resolve().parents[1] / "examples" / "two_hands_circle.yaml"
    scenario = tmp_path / "short.yaml"
    scenario.write_text(example.read_text().replace("duration_s: 20.0", "duration_s: 2.0"))
    out = tmp_path / "run.nc"
    ran = CliRunner().invoke(app, ["run", str(scenario), "--out", str(out), "--no-progress"])
    assert ran.exit_code == 0, ran.output
    with xr.open_dataset(out) as ds:
        assert ds["region_error"].dims == ("time", "hand")
        assert ds["phi_hat"].dims == ("time", "hand", "axis")
        assert ds["theta_hat_z"].dims == ("time", "stage_parameter")
        assert ds["stage_sliding"].dims == ("time", "axis")
        assert ds["lyapunov"].dims == ("time",)
        v = ds["lyapunov"].values
        parts = sum(ds[f"lyapunov_{p}"].values for p in
                    ("region", "hand_adaptation", "stage_sliding", "stage_adaptation"))  # fmt: skip
        np.testing.assert_allclose(v, parts)
        assert np.diff(v).max() <= 1e-9 * v[0]
        assert (ds["region_error"].values[-1] < ds["region_error"].values[0]).all()


def test_formation_scaling_opens_a_hand() -> None:
    """S_ij of (16): scaling a hand's desired offsets by 1.3 spreads its fingertips by 1.3."""
    layout = _hands([(40.0, 30.0)])

    class _Open(_ReleaseAt):
        def step(self, measurement: Measurement) -> Command:
            if not self.done and measurement.time_s >= self.time_s:
                self.inner.set_formation_scaling(0, 1.3 * np.eye(2))
                self.done = True
            return self.inner.step(measurement)

    _, _, _, result = _run(
        layout, plant="contact", duration_s=6.0, brownian=True,
        regions=[_circle((40.0, 30.0), 10.0)], wrap=lambda c: _Open(c, 0.5, []),
    )  # fmt: skip
    y = result["y"]
    pair = np.linalg.norm(y[:, :, None] - y[:, None, :], axis=-1)
    ratio = pair[-1][np.triu_indices(4, 1)] / pair[0][np.triu_indices(4, 1)]
    np.testing.assert_allclose(ratio, 1.3, rtol=0.03)


def test_a_reused_controller_starts_afresh() -> None:
    """reset() restores every state, the stage estimate included: two runs agree bit for bit."""
    layout = _hands([(30.0, 24.0), (50.0, 36.0)])
    rig = RigSpec(brownian=False, fov_um=BIG_FOV)
    setup = SimulationSetup(
        rig=rig, layout=layout, timing=TimingSpec(duration_s=1.0), plant="rigid"
    )
    config = PaperControllerConfig(nominal_omega_per_s=tuple(map(tuple, true_omega_per_s(setup))))
    trajectory = CircleTrajectory(centre_um=(0.0, 0.0), radius_um=3.0, angular_rate_rad_s=0.4)
    controller = PaperController(config, [_circle((40.0, 30.0), 10.5, 1e-4)], trajectory)
    first, second = simulate(setup, controller), simulate(setup, controller)
    for name in ("q", "u", "theta_hat_z", "phi_hat"):
        np.testing.assert_array_equal(first[name], second[name], err_msg=name)
