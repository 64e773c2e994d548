"""Many-hands gather scenarios: the generator, its CLI command and a gather that succeeds."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from microhands.cli import app
from microhands.experiments import measures as m
from microhands.experiments.gather import closest_gaps_um, measure_gather
from microhands.experiments.gather_scenario import (
    AIM_MARGIN_UM,
    COLLISION_DISTANCE_UM,
    collision_strength,
    controller_collision_distance_um,
    gather_radius_um,
    grid_scenario,
    grid_scenario_yaml,
    hand_diameter_um,
)
from microhands.scenario import load_scenario, parse_scenario
from microhands.simulator import simulate
from microhands.storage.result import load_result


@pytest.mark.parametrize(("hands", "fingers"), [(1, 4), (2, 3), (7, 5), (16, 4), (100, 4)])
def test_generator_gives_a_valid_scenario(hands: int, fingers: int) -> None:
    scenario = parse_scenario(grid_scenario_yaml(hands, fingers))
    setup = scenario.to_setup()  # no initial overlap
    assert len(setup.layout.hands) == len(setup.layout.objects) == hands
    assert np.array_equal(np.bincount(setup.layout.fingertip_hand), np.full(hands, fingers))
    controller = scenario.controller
    assert controller.kind == "paper" and controller.region is not None
    # the controller keeps the task's r plus the pressing depth and the Brownian jitter
    assert controller.collision_distance_um == controller_collision_distance_um(fingers, 1.0)
    assert controller.collision_distance_um > COLLISION_DISTANCE_UM
    # every bead starts inside the field of view, so no trap is clamped at its edge
    y = setup.layout.fingertip_position_um
    assert np.all(y > 0) and np.all(y < np.array(setup.rig.fov_um))
    # the aim circle is the packing circle less the margin; the farthest object starts outside
    aim = controller.region.shape.radius_um
    assert aim == pytest.approx(gather_radius_um(hands) - AIM_MARGIN_UM, abs=1e-4)
    centre = np.array(controller.region.reference.position_um)
    distance = np.linalg.norm(setup.layout.object_position_um - centre, axis=1)
    assert hands == 1 or distance.max() > aim + AIM_MARGIN_UM
    # the YAML text and the data are the same scenario
    assert parse_scenario(yaml.safe_dump(grid_scenario(hands, fingers))) == scenario


def test_collision_loop_gain_is_one() -> None:
    # per frame a pair's distance error is multiplied by 1 − 2 g a_b k_q λ_c |∂ψ/∂d|
    r_c = controller_collision_distance_um(4, 1.0)
    omega = 20.0 / (4 * 0.0420015 + 0.0672024)  # κ/(nγ_b + γ_o) on the default rig
    rate = 4 * omega / 210
    g, a_b = rate / (1 - math.exp(-rate)), 1 - math.exp(-20.0 / 0.0420015 / 210)
    gain = 2 * g * a_b * 5e-4 * collision_strength(4, r_c) * 4 * r_c**2
    assert gain == pytest.approx(1.0, rel=1e-3)


def test_packing_formula() -> None:
    d = hand_diameter_um()
    assert d == pytest.approx(2 * (6.55 + 2.5) + 3.25)
    for hands in (1, 9, 100):
        radius = gather_radius_um(hands, 0.5)
        # N discs of diameter D cover half of the circle that holds them
        assert hands * (d / 2) ** 2 / (radius + d / 2) ** 2 == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--hands", "0"], "--hands: must be >= 1 (got 0)"),
        (["--hands", "-3"], "--hands: must be >= 1"),
        (["--hands", "4", "--spacing-um", "-5"], "--spacing-um: must be > 0 (got -5.0)"),
        (["--hands", "4", "--spacing-um", "20"], "--spacing-um: fingertips of neighbouring"),
        (["--hands", "4", "--fingers", "2"], "--fingers: must be 3 to 8"),
        (["--hands", "4", "--fingers", "12"], "--fingers: must be 3 to 8"),
        (["--hands", "4", "--duration-s", "0"], "--duration-s: must be > 0"),
        (["--hands", "4", "--duration-s", "nan"], "--duration-s: must be > 0"),
        (["--hands", "4", "--seed", "-1"], "--seed: must be >= 0"),
    ],
)
def test_bad_cli_input_is_one_line_exit_2_and_writes_nothing(
    args: list[str], expected: str, tmp_path: Path
) -> None:
    out = tmp_path / "g.yaml"
    result = CliRunner().invoke(app, ["scenario", "grid", *args, "--out", str(out)])
    assert result.exit_code == 2, result.output
    (line,) = result.stderr.splitlines()
    assert line.startswith("error: ") and expected in line
    assert result.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_cli_output_folder_must_exist(tmp_path: Path) -> None:
    out = tmp_path / "missing" / "g.yaml"
    result = CliRunner().invoke(app, ["scenario", "grid", "--hands", "4", "--out", str(out)])
    assert result.exit_code == 2
    assert "does not exist" in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_writes_a_file_that_validates(tmp_path: Path) -> None:
    out = tmp_path / "g.yaml"
    args = ["scenario", "grid", "--hands", "9", "--fingers", "5", "--spacing-um", "40",
            "--seed", "3", "--duration-s", "12", "--out", str(out)]  # fmt: skip
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"wrote {out}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.yaml"]
    assert out.read_text(encoding="utf-8").startswith("# Gather task")
    scenario = load_scenario(out)
    assert (scenario.seed, scenario.timing.duration_s, len(scenario.fingertips)) == (3, 12.0, 45)
    check = CliRunner().invoke(app, ["validate", str(out)])
    assert check.exit_code == 0, check.output
    assert "45 fingertips, 9 hands, 9 objects" in check.stdout


def test_closest_gaps_match_the_full_distance_matrix() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 30, size=(20, 12, 2))
    owner = np.repeat(np.arange(4), 3)
    d = np.linalg.norm(points[:, :, None] - points[:, None], axis=-1)
    full = np.where(owner[:, None] != owner[None, :], d, np.inf).min(axis=(1, 2))
    cutoff = 8.0
    got = closest_gaps_um(points, owner, np.zeros(12), cutoff)
    assert np.allclose(got, np.minimum(full, cutoff))
    radius = np.full(12, 1.0)
    assert np.allclose(closest_gaps_um(points, owner, radius, cutoff),
                       np.minimum(full, cutoff) - 2.0)  # fmt: skip


@pytest.fixture(scope="module")
def small_gather(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four hands 40 µm apart gathered in the contact + Brownian plant, run through the CLI."""
    folder = tmp_path_factory.mktemp("gather")
    scenario, result = folder / "g4.yaml", folder / "g4.nc"
    made = CliRunner().invoke(
        app, ["scenario", "grid", "--hands", "4", "--spacing-um", "40", "--out", str(scenario)]
    )
    assert made.exit_code == 0, made.output
    ran = CliRunner().invoke(app, ["run", str(scenario), "--out", str(result), "--no-progress"])
    assert ran.exit_code == 0, ran.output
    return result


def test_small_gather_succeeds(small_gather: Path) -> None:
    result = load_result(small_gather)
    assert result.attrs["plant"] == "contact"
    assert "brownian: true" in str(result.attrs["scenario"])
    outcome = measure_gather(result)
    assert outcome.success, outcome
    assert math.isfinite(outcome.all_inside_s) and outcome.all_inside_s > 1.0
    assert outcome.inside_fraction_after == 1.0 and outcome.outside_at_end == 0
    assert outcome.closest_fingertips_um >= COLLISION_DISTANCE_UM - m.DISTANCE_TOLERANCE_UM
    assert outcome.escapes == 0 and outcome.cross_hand_contacts == 0
    # the k-d tree measure agrees with the full-matrix one of experiments.measures
    full = float(m.inter_hand_distance_um(result).min())
    assert outcome.closest_fingertips_um == pytest.approx(min(full, 2 * COLLISION_DISTANCE_UM))


def test_measure_fails_a_run_judged_against_a_smaller_circle(small_gather: Path) -> None:
    result = load_result(small_gather)
    # against a circle 1 µm smaller than the controller's, the hands at its edge are outside
    outcome = measure_gather(result, margin_um=-1.0)
    assert not outcome.success
    assert outcome.outside_at_end > 0


def test_crowded_gather_engages_the_avoidance_and_keeps_r() -> None:
    # four hands into a circle at packing fraction 0.75: they must meet, turn and slide
    scenario = parse_scenario(grid_scenario_yaml(4, packing_fraction=0.75))
    setup = scenario.to_setup()
    result = simulate(setup, scenario.make_controller(setup), scenario_text=scenario.to_yaml())
    assert np.nanmax(result["collision_pairs"]) > 0
    assert np.nansum(result["collision_guarded"] > 0) > 0
    outcome = measure_gather(result)
    assert outcome.success, outcome
    assert outcome.closest_fingertips_um < controller_collision_distance_um(4, 1.0)
