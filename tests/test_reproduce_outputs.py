"""`microhands reproduce`: figures, animation, report and summary, and the paper's claims.

The shipped experiment scenarios are checked elsewhere; here a short run of the paper's
controller stands in for them (the registry is pointed at a scenario file in a temporary
folder), and the claim functions are checked on fabricated results whose answers are known,
each perturbed until its verdict flips.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from typer.testing import CliRunner

from microhands.cli import app
from microhands.control.region_shapes import Circle
from microhands.experiments import EXPERIMENTS, Claim, measures, run_experiment, write_report
from microhands.experiments.registry import (
    experiment1_claims,
    experiment2_claims,
    experiment3_claims,
    lyapunov_claim,
)
from microhands.figures import plotting
from microhands.figures.animation import animate, animation_frames
from microhands.scenario import parse_scenario
from microhands.simulator import simulate
from microhands.storage.events import Event
from microhands.storage.result import SimulationResult, describe

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PNG = b"\x89PNG\r\n\x1a\n"


def _stand_in_text(duration_s: float = 1.0, plant: str = "rigid") -> str:
    text = (EXAMPLES / "two_hands_circle.yaml").read_text()
    text = text.replace("duration_s: 20.0", f"duration_s: {duration_s}")
    return text.replace("plant: rigid", f"plant: {plant}")


@pytest.fixture(scope="module")
def short_run() -> SimulationResult:
    """1 s of two hands driven by the paper's controller towards a circle region."""
    scenario = parse_scenario(_stand_in_text())
    setup = scenario.to_setup()
    return simulate(setup, scenario.make_controller(setup), scenario_text=scenario.to_yaml())


@pytest.fixture
def stand_in_registry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Point every registered experiment at a 1 s stand-in scenario file."""
    scenario = tmp_path / "stand_in.yaml"
    scenario.write_text(_stand_in_text())
    for name, experiment in EXPERIMENTS.items():
        monkeypatch.setitem(
            EXPERIMENTS, name, dataclasses.replace(experiment, resource=str(scenario))
        )
    return scenario


# --- figures and animation --------------------------------------------------------------------


def test_experiment_figures_are_drawn(short_run: SimulationResult, tmp_path: Path) -> None:
    paths = [
        plotting.region_error_figure(short_run, tmp_path / "errors.png"),
        plotting.region_error_figure(short_run, tmp_path / "errors_linear.png", log_y=False),
        plotting.stage_figure(short_run, tmp_path / "stage.png"),
        plotting.lyapunov_figure(short_run, tmp_path / "v.png"),
    ]
    for path in paths:
        assert path.read_bytes()[:8] == PNG
        assert path.stat().st_size > 20_000  # drawn, not blank


def test_snapshot_panels_wrap_into_rows(short_run: SimulationResult, tmp_path: Path) -> None:
    shapes = measures.region_shapes(short_run)
    assert shapes == [Circle(radius_um=10.5)]
    times = (0.0, 0.1, 0.2, 0.3, 0.5, 0.6, 0.8, 0.9)
    one_row = plotting.snapshot_panels(short_run, times[:4], tmp_path / "a.png", shapes)
    two_rows = plotting.snapshot_panels(short_run, times, tmp_path / "b.png", shapes, columns=4)
    with Image.open(one_row) as a, Image.open(two_rows) as b:
        (w1, h1), (w2, h2) = a.size, b.size
    assert w1 == w2 and h2 == 2 * h1


TIMELINE = """
timeline:
  - name: shrink
    start: {at_time_s: 0.2}
    actions:
      - {set_region: {hands: [1], region: {shape: {kind: circle, radius_um: 3.0},
                      reference: {position_um: [24.0, 18.0], frame: fov}, strengths: 1.0e-4}}}
  - name: merge
    start: {at_time_s: 0.4}
    actions:
      - {merge: {keep: 0, other: 1}}
"""


def test_drawn_regions_follow_the_timeline(tmp_path: Path) -> None:
    scenario = parse_scenario(_stand_in_text(0.5) + TIMELINE)
    setup = scenario.to_setup()
    result = simulate(setup, scenario.make_controller(setup), scenario_text=scenario.to_yaml())
    schedule = measures.region_shapes_over_time(result)
    assert schedule is not None
    big, small = Circle(radius_um=10.5), Circle(radius_um=3.0)
    frame = {t: measures.frame_at(result, t) for t in (0.1, 0.3, 0.45)}
    assert schedule.at(frame[0.1]) == [big, big]
    assert schedule.at(frame[0.3]) == [big, small]
    assert schedule.at(frame[0.45]) == [big, None]  # merged away: no region of its own
    assert measures.region_shapes(result) == [big]
    path = plotting.snapshot_panels(result, (0.1, 0.3, 0.45), tmp_path / "s.png", schedule)
    assert path.stat().st_size > 20_000


def test_animation_frames_are_spread_evenly() -> None:
    frames = animation_frames(5250, 150)
    assert len(frames) == 150 and frames[0] == 0 and frames[-1] == 5249
    assert np.ptp(np.diff(frames)) <= 1  # evenly spaced
    assert list(animation_frames(7, 150)) == list(range(7))
    with pytest.raises(ValueError):
        animation_frames(0, 10)


def test_animation_is_a_gif_with_the_decimated_frames(
    short_run: SimulationResult, tmp_path: Path
) -> None:
    path = animate(short_run, tmp_path / "run.gif", measures.region_shapes(short_run), fps=10,
                   max_frames=12)  # fmt: skip
    assert path.read_bytes()[:6] == b"GIF89a"
    with Image.open(path) as gif:
        assert gif.n_frames == 12
        gif.seek(11)
        colours = np.asarray(gif.convert("RGB")).reshape(-1, 3)
        assert len(np.unique(colours, axis=0)) > 10  # something is drawn


# --- run_experiment, report, summary, CLI ---------------------------------------------------------


def test_run_experiment_writes_everything_and_the_report(
    stand_in_registry: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    contact = run_experiment("exp2", out, "contact", progress=False, animation=False)
    rigid = run_experiment("exp1", out, "rigid", progress=False, max_frames=8)
    # the stand-ins' stage holds still: no stage figure of empty panels (exp1/exp3's own runs
    # in test_experiments.py have one)
    assert set(contact.files) == {"result", "region_errors", "region_distance", "snapshots"}
    assert set(rigid.files) == {"result", "region_errors", "region_distance", "snapshots",
                                "lyapunov", "animation"}  # fmt: skip
    assert rigid.stem == "exp1_rigid" and (out / "exp1_rigid_animation.gif").is_file()
    v_claim, coverage = rigid.claims[-2:]
    assert v_claim.name == "V non-increasing" and v_claim.passed  # noise-free rigid plant
    assert coverage.name == "steps the theorem covers" and coverage.measured == 1.0
    assert "V non-increasing" not in [c.name for c in contact.claims]

    report, summary = write_report([contact, rigid], out)
    text = report.read_text()
    assert "| claim | paper | our reading | measured | threshold | result |" in text
    for outcome in (contact, rigid):
        for claim in outcome.claims:
            assert claim.name in text
        for path in outcome.files.values():
            assert f"({path.name})" in text  # linked by relative path
    assert "**FAIL**" in text  # the stand-in does not reach the region in 1 s
    data = json.loads(summary.read_text())
    assert set(data) == {"generated", "versions", "experiments", "not_applicable"}
    assert data["not_applicable"] == {}
    assert {"microhands", "numpy", "python"} <= set(data["versions"])
    first = data["experiments"][0]
    assert {"name", "stem", "plant", "seed", "wall_time_s", "command", "passed", "claims_passed",
            "claims_total", "files", "claims"} <= set(first)  # fmt: skip
    assert first["seed"] == 1 and first["plant"] == "contact"
    assert all((out / f).is_file() for f in first["files"].values())
    claim = first["claims"][0]
    assert set(claim) == {"name", "paper_says", "measured", "threshold", "passed", "unit", "note",
                          "op", "limit", "reading"}  # fmt: skip
    assert [c["passed"] for c in first["claims"]] == [c.passed for c in contact.claims]


def test_reproduce_command_runs_and_prints_the_verdicts(
    stand_in_registry: Path, tmp_path: Path
) -> None:
    out = tmp_path / "new"  # created by the command
    ran = CliRunner().invoke(app, ["reproduce", "exp1", "--out", str(out), "--no-animation"])
    assert ran.exit_code == 0, ran.output
    assert "FAIL" in ran.output and "PASS" in ran.output
    assert "claims pass" in ran.output
    names = {p.name for p in out.iterdir()}
    assert {"exp1.nc", "exp1_snapshots.png", "report.md", "summary.json"} <= names
    assert "exp1_animation.gif" not in names


@pytest.mark.parametrize(
    ("args", "out", "message"),
    [
        (["exp9"], "out", "unknown experiment 'exp9'"),
        (["exp1", "--plant", "soft"], "out", "--plant soft"),
        (["all"], "missing/deeper", "parent folder"),
        (["all"], "a_file", "is not a folder"),
    ],
)
def test_reproduce_rejects_bad_input_cleanly(
    stand_in_registry: Path, tmp_path: Path, args: list[str], out: str, message: str
) -> None:
    target = tmp_path / out
    if out == "a_file":
        target.write_text("not a folder")
    before = set(tmp_path.rglob("*"))
    outcome = CliRunner().invoke(app, ["reproduce", *args, "--out", str(target)])
    assert outcome.exit_code == 2, outcome.output
    lines = outcome.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
    assert set(tmp_path.rglob("*")) == before  # nothing written


def test_reproduce_reports_a_missing_scenario(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    missing = dataclasses.replace(EXPERIMENTS["exp3"], resource=str(tmp_path / "none.yaml"))
    monkeypatch.setitem(EXPERIMENTS, "exp3", missing)
    outcome = CliRunner().invoke(app, ["reproduce", "exp3", "--out", str(tmp_path / "o")])
    assert outcome.exit_code == 2
    assert "none.yaml" in outcome.output and "not found" in outcome.output
    assert not (tmp_path / "o").exists()


# --- the registry against the shipped scenarios ----------------------------------------------


def _actions(name: str) -> list[dict]:
    """Every action of the shipped scenario's timeline, as plain YAML data."""
    text = EXPERIMENTS[name].scenario_text()
    phases = yaml.safe_load(text).get("timeline") or []
    return [action for phase in phases for action in phase.get("actions", [])]


@pytest.mark.parametrize("name", ["exp2", "exp3"])
def test_registry_numbers_match_the_shipped_timelines(name: str) -> None:
    experiment = EXPERIMENTS[name]
    actions = _actions(name)
    rotations = {a["rotate_to"]["hand"]: np.degrees(a["rotate_to"]["angle_rad"])
                 for a in actions if "rotate_to" in a}  # fmt: skip
    commanded = dict(experiment.commanded_angles_deg)
    assert commanded.keys() == rotations.keys()
    for hand, angle in rotations.items():
        assert commanded[hand] == pytest.approx(angle, abs=1e-3)
    released = [t for a in actions if "release" in a for t in a["release"]["fingertips"]]
    assert sorted(experiment.released_fingertips) == sorted(released)
    merges = [a["merge"]["keep"] for a in actions if "merge" in a]
    assert merges == ([] if experiment.merged_hand is None else [experiment.merged_hand])


# --- claims on fabricated results -------------------------------------------------------------

DT = 0.05
TIME = np.arange(0.0, 26.0 + DT / 2, DT)
OFFSETS = np.array([[6.55, 0.0], [0.0, 6.55], [-6.55, 0.0], [0.0, -6.55]])


def _rotate(v: np.ndarray, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return np.concatenate([c * v[..., :1] - s * v[..., 1:], s * v[..., :1] + c * v[..., 1:]],
                          axis=-1)  # fmt: skip


def fabricate(
    gap: np.ndarray | float = 5.0,
    angle_deg: np.ndarray | None = None,
    events: tuple[Event, ...] = (),
    telemetry: dict[str, np.ndarray] | None = None,
    r_um: float = 3.25,
) -> SimulationResult:
    """Two circular objects (radius 4 µm) on a line, surface gap ``gap`` (T,) apart, each caged
    by 4 fingertips that turn with the hand's angle; stage on z_d exactly."""
    n = len(TIME)
    gap = np.broadcast_to(np.asarray(gap, dtype=float), (n,))
    angle = np.zeros((n, 2)) if angle_deg is None else np.radians(angle_deg)
    x = np.zeros((n, 2, 2))
    x[:, 1] = (40.0, 20.0)
    x[:, 0, 0], x[:, 0, 1] = 40.0 - 8.0 - gap, 20.0
    y = np.concatenate([x[:, k, None] + _rotate(OFFSETS[None], angle[:, k, None])
                        for k in range(2)], axis=1)  # fmt: skip
    sizes = {"axis": 2, "fingertip": 8, "object": 2}
    series = {name: np.zeros((n, *(sizes[d] for d in dims)))
              for name, (dims, _, _) in describe().items()}  # fmt: skip
    series |= {"x": x, "y": y}
    tele = {"region_error": np.zeros((n, 2)), "hand_angle": angle}
    return SimulationResult(
        time=TIME.copy(), series=series, telemetry=tele | (telemetry or {}),
        fingertip_hand=np.repeat([0, 1], 4), hand_object=np.array([0, 1]),
        fingertip_radius_um=np.full(8, 2.5), object_semi_axes_um=np.full((2, 2), 4.0),
        events=list(events), attrs={"scenario": f"controller: {{collision_distance_um: {r_um}}}"},
    )  # fmt: skip


def _claim(claims: list[Claim], start: str) -> Claim:
    (found,) = [c for c in claims if c.name.startswith(start)]
    return found


def _approach(touch_at_s: float) -> np.ndarray:
    """A surface gap closing at 0.5 µm/s that reaches 0.05 µm at ``touch_at_s`` and stays."""
    return np.maximum(0.05, 0.05 + 0.5 * (touch_at_s - TIME))


def test_touch_time_and_staying_in_touch_are_measured() -> None:
    exp2 = EXPERIMENTS["exp2"]
    claims = experiment2_claims(fabricate(_approach(8.0)), exp2)
    touch = _claim(claims, "objects touch by")
    assert touch.passed and touch.measured == pytest.approx(7.9, abs=DT)  # gap 0.1 at 7.9 s
    assert _claim(claims, "objects stay in touch").measured == 1.0
    late = experiment2_claims(fabricate(_approach(10.5)), exp2)
    assert not _claim(late, "objects touch by").passed
    apart = _approach(8.0)
    apart[TIME > 23.0] = 0.3  # 3 of the 18 s after the touch apart: 83 %
    stay = _claim(experiment2_claims(fabricate(apart), exp2), "objects stay in touch")
    assert not stay.passed and stay.measured == pytest.approx(0.83, abs=0.01)
    never = _claim(experiment2_claims(fabricate(1.0), exp2), "objects touch by")
    assert never.measured == "never" and not never.passed


def test_grasp_holds_through_a_rotation_and_fails_when_an_object_slips() -> None:
    exp2 = dataclasses.replace(EXPERIMENTS["exp2"], commanded_angles_deg=((0, 30.0), (1, -45.0)))
    turning = np.stack([np.linspace(0, 30, len(TIME)), np.linspace(0, -45, len(TIME))], axis=1)
    result = fabricate(_approach(8.0), angle_deg=turning)
    # object 1 sits 1.5 µm off its cage's centre and turns with it: still grasped
    result.series["x"][:, 1] += _rotate(np.array([1.5, 0.0]), np.radians(turning[:, 1]))
    claims = experiment2_claims(result, exp2)
    assert _claim(claims, "each object stays grasped").measured == pytest.approx(0.0, abs=1e-9)
    assert _claim(claims, "hand 0 rotates").passed and _claim(claims, "hand 1 rotates").passed
    result.series["x"][TIME > 12.0, 1, 1] += 1.5  # object 1 slips 1.5 µm out of its cage
    assert not _claim(experiment2_claims(result, exp2), "each object stays grasped").passed
    wrong = dataclasses.replace(exp2, commanded_angles_deg=((0, 33.0),))
    assert not _claim(experiment2_claims(result, wrong), "hand 0 rotates").passed
    unset = _claim(experiment2_claims(result, dataclasses.replace(exp2, commanded_angles_deg=())),
                   "hands rotate")  # fmt: skip
    assert unset.measured == "not set" and not unset.passed


def test_an_escape_fails_the_no_escape_claim() -> None:
    escape = Event(time_s=4.0, kind="bead_escape", body="fingertips[2]", value=3.1)
    assert _claim(experiment2_claims(fabricate(), EXPERIMENTS["exp2"]), "no bead").passed
    failed = _claim(experiment2_claims(fabricate(events=(escape,)), EXPERIMENTS["exp2"]),
                    "no bead")  # fmt: skip
    assert failed.measured == 1.0 and not failed.passed


def test_experiment1_claims_flip_with_their_thresholds() -> None:
    exp1 = EXPERIMENTS["exp1"]
    error = np.ones((len(TIME), 2))
    error[TIME >= 12.0] = 0.0
    turned = np.zeros((len(TIME), 2))
    turned[:, 1] = np.linspace(0.0, 1.0, len(TIME))
    result = fabricate(12.0, angle_deg=turned, telemetry={"region_error": error})
    claims = experiment1_claims(result, exp1)
    entered = _claim(claims, "objects inside the region")
    assert entered.passed and entered.measured == pytest.approx(12.0)
    assert _claim(claims, "objects stay inside").measured == 1.0
    assert _claim(claims, "hands turned").measured == pytest.approx(1.0)
    closest = _claim(claims, "fingertips of different hands")
    assert closest.measured == pytest.approx(12.0 + 8.0 - 13.1) and closest.passed  # 6.9 µm
    assert _claim(claims, "stage tracking").passed  # z = z_d
    error[TIME >= 12.0] = 1.0
    error[TIME >= 18.0] = 0.0
    assert not _claim(experiment1_claims(result, exp1), "objects inside the region").passed
    error[(TIME > 20.0) & (TIME < 22.0)] = 1.0  # out again for 2 of 8 s
    assert not _claim(experiment1_claims(result, exp1), "objects stay inside").passed
    # fingertips 3.16 µm apart: within 0.1 µm of r = 3.25 µm, 3.14 µm is not
    assert _claim(experiment1_claims(fabricate(3.16 - 8.0 + 13.1), exp1), "fingertips").passed
    assert not _claim(experiment1_claims(fabricate(3.14 - 8.0 + 13.1), exp1), "fingertips").passed
    result.series["z_desired"][:] = 0.03  # ‖z − z_d‖ = 0.042 µm
    result.series["z_desired"][TIME < 10.0] = 3.0  # large errors before 10 s do not count
    assert _claim(experiment1_claims(result, exp1), "stage tracking").passed
    result.series["z_desired"][TIME > 20.0] = 0.06
    tracking = _claim(experiment1_claims(result, exp1), "stage tracking")
    assert not tracking.passed and tracking.measured == pytest.approx(0.06 * np.sqrt(2))
    still = _claim(experiment1_claims(fabricate(12.0, angle_deg=0.1 * turned), exp1), "hands")
    assert not still.passed


def test_region_excess_is_the_distance_outside_the_region() -> None:
    result = fabricate(12.0)
    n = len(TIME)
    reference = np.zeros((n, 2, 2))
    reference[:, 0] = result["x"][:, 0] - (10.5, 0.0)  # object 0: 0.5 µm outside R = 5 × 2
    reference[:, 1] = result["x"][:, 1] - (0.0, 9.0)  # object 1: inside
    scaling = np.full((n, 2, 2), 2.0)
    result.telemetry |= {"region_reference": reference, "region_scaling": scaling}
    excess = measures.region_excess_um(result, [Circle(radius_um=5.0)])
    assert excess[:, 0] == pytest.approx(0.49, abs=0.02)  # first order in ΔX
    assert (excess[:, 1] == 0.0).all()


def test_experiment3_claims_flip_with_their_thresholds() -> None:
    exp3 = dataclasses.replace(EXPERIMENTS["exp3"], released_fingertips=(0, 6),
                               commanded_angles_deg=((0, 90.0),))  # fmt: skip
    angle = np.zeros((len(TIME), 2))
    angle[:, 0] = np.clip((TIME - 14.0) * 30.0, 0.0, 90.0)
    result = fabricate(_approach(11.0), angle_deg=angle)
    z = np.zeros((len(TIME), 2))
    z[:] = np.array([7.4, 40.2]) + np.clip(TIME / 20.0, 0, 1)[:, None] * np.array([14.3, -20.3])
    result.series["z"] = z
    y, x = result.series["y"], result.series["x"]
    ramp = np.clip(TIME - 4.0, 0.0, 1.0)[:, None]  # the released fingertips move out after 4 s
    outward = {tip: (y[:, tip] - x[:, obj]) / 6.55 for tip, obj in ((0, 0), (6, 1))}
    for tip, direction in outward.items():
        y[:, tip] += 4.0 * ramp * direction
    claims = experiment3_claims(result, exp3)
    assert _claim(claims, "blocking fingertips").measured == pytest.approx(4.0)
    touch = _claim(claims, "objects touch by")
    assert touch.passed and "in touch in 100% of the frames after it" in touch.note
    assert "objects stay in touch" not in [c.name for c in claims]  # not claimed for exp3
    assert _claim(claims, "merged pair rotated").measured == pytest.approx(90.0)
    assert _claim(claims, "stage starts at z0").passed and _claim(claims, "stage reaches").passed
    assert _claim(claims, "objects stay caged").passed
    assert all(c.passed for c in claims), [c for c in claims if not c.passed]
    y[:, 0] -= 2.0 * ramp * outward[0]  # only 2 µm out
    assert not _claim(experiment3_claims(result, exp3), "blocking fingertips").passed
    z[TIME > 24.0] += (0.0, 0.06)
    assert not _claim(experiment3_claims(result, exp3), "stage reaches").passed
    x[TIME > 15.0, 1] += (0.0, 20.0)  # object 1 dropped and carried off
    assert not _claim(experiment3_claims(result, exp3), "objects stay caged").passed
    unset = dataclasses.replace(exp3, released_fingertips=())
    assert _claim(experiment3_claims(result, unset), "blocking").measured == "not set"


def test_lyapunov_claim_skips_saturated_and_phase_start_steps() -> None:
    v = np.exp(-TIME)
    saturated = np.zeros(len(TIME))
    result = fabricate(telemetry={"lyapunov": v, "saturated": saturated})
    exp = EXPERIMENTS["exp3"]
    assert lyapunov_claim(result, exp).passed
    v[100] += 1e-3  # a rise at step 99 → 100
    assert not lyapunov_claim(result, exp).passed
    saturated[99] = 2.0  # the command of frame 99 was saturated: not covered by the theorem
    claim = lyapunov_claim(result, exp)
    assert claim.passed and f"{len(TIME) - 2} of {len(TIME) - 1} steps" in claim.note
    saturated[99] = 0.0
    assert lyapunov_claim(result, dataclasses.replace(exp, phase_starts_s=(TIME[100],))).passed
    phase = np.zeros(len(TIME))
    phase[100:] = 1.0
    result.telemetry["phase"] = phase
    assert lyapunov_claim(result, exp).passed  # a change of phase telemetry counts too


def test_claims_are_json_ready() -> None:
    claim = measures.check("x", "y", float("nan"), "≤", 1.0, "µm")
    assert not claim.passed
    data = claim.as_dict()
    assert data["measured"] == "nan" and data["threshold"] == "≤ 1 µm"
    json.dumps(data, allow_nan=False)
    assert measures.check("x", "y", "never", "≤", 1.0).passed is False
    assert measures.check("x", "y", np.float64(0.5), "<", 1.0).as_dict()["passed"] is True
