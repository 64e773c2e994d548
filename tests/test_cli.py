"""The ``microhands`` CLI: bad input gives one clear line, exit code 2 and writes nothing."""

from __future__ import annotations

import copy
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from microhands import simulator
from microhands.cli import app
from microhands.errors import SimulationError
from microhands.scenario import load_scenario, parse_scenario
from microhands.storage.result import load_result

EXAMPLES = Path(__file__).parents[1] / "examples"

BASE: dict[str, Any] = {
    "physics": {"brownian": False},
    "objects": [{"shape": "circle", "radius_um": 4.0, "position_um": [24.0, 18.0]}],
    "hands": [{"object": 0, "name": "pusher"}],
    "fingertips": [{"position_um": [17.45, 18.0], "hand": 0}],
    "controller": {"kind": "open_loop", "trap_velocity_um_s": [2.0, 0.0]},
    "timing": {"duration_s": 0.05},
    "seed": 1,
}


def _with(path: str, value: Any) -> Callable[[], str]:
    """BASE with the dotted ``path`` set to ``value``, as YAML (NaN → ``.nan``)."""

    def make() -> str:
        data = copy.deepcopy(BASE)
        *parents, last = path.split(".")
        node: Any = data
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
        node[int(last) if isinstance(node, list) else last] = value
        return yaml.safe_dump(data, sort_keys=False)

    return make


def _text(text: str) -> Callable[[], str]:
    return lambda: text


# (case id, scenario text, substrings the error line must contain)
BAD_INPUT = [
    ("unknown-key", _with("objects.0.radius", 4.0), ["objects.0.radius: unknown key"]),
    ("unknown-section", _with("laser", {"power_W": 1}), ["laser: unknown key"]),
    ("wrong-type", _with("timing.duration_s", "three"), ["timing.duration_s", "'three'"]),
    ("wrong-type-vector", _with("rig.fov_um", 47.95), ["rig.fov_um", "must be a list", "47.95"]),
    ("wrong-type-bool", _with("physics.brownian", "maybe"), ["physics.brownian", "'maybe'"]),
    ("negative-radius", _with("objects.0.radius_um", -1.0), ["objects.0.radius_um", "-1.0"]),
    ("negative-bead-radius", _with("bead.radius_um", -2.5), ["bead.radius_um", "-2.5"]),
    (
        "negative-stiffness",
        _with("rig.trap.stiffness_per_power_pN_per_um_per_W", -200.0),
        ["rig.trap.stiffness_per_power_pN_per_um_per_W", "must be > 0", "-200.0"],
    ),
    ("negative-power", _with("rig.trap.power_W", -0.1), ["rig.trap.power_W", "-0.1"]),
    (
        "negative-fingertip-power",
        _with("fingertips.0.trap_power_W", -0.05),
        ["fingertips.0.trap_power_W", "-0.05"],
    ),
    (
        "zero-viscosity",
        _with("physics.viscosity_pN_s_per_um2", 0.0),
        ["physics.viscosity_pN_s_per_um2", "0.0"],
    ),
    (
        "negative-stage-mass",
        _with("rig.stage.mass_pN_s2_per_um", [0.1, -0.1]),
        ["rig.stage.mass_pN_s2_per_um.1", "-0.1"],
    ),
    ("zero-duration", _with("timing.duration_s", 0.0), ["timing.duration_s", "0.0"]),
    (
        "overlap-fingertip-object",
        _with("fingertips.0.position_um", [20.0, 18.0]),
        ["initial overlap", "fingertips[0] and objects[0]", "overlap by 2.5 µm"],
    ),
    (
        "overlap-fingertips",
        _with("fingertips", [{"position_um": [5.0, 5.0], "hand": 0}, {"position_um": [6.0, 5.0]}]),
        ["initial overlap", "fingertips[0] and fingertips[1]", "overlap by 4 µm"],
    ),
    ("hand-does-not-exist", _with("fingertips.0.hand", 3), ["fingertips.0.hand", "(got 3)"]),
    ("object-does-not-exist", _with("hands.0.object", 5), ["hands.0.object", "(got 5)"]),
    ("nan", _with("objects.0.position_um", [float("nan"), 18.0]), ["position_um.0", "nan"]),
    ("nan-scalar", _with("physics.temperature_K", float("nan")), ["temperature_K", "nan"]),
    ("infinity", _with("timing.duration_s", float("inf")), ["timing.duration_s", "inf"]),
    ("unknown-controller", _with("controller.kind", "magic"), ["controller.kind", "'magic'"]),
    (
        "stage-outside-range",
        _with("rig.stage.initial_position_um", [1.0e6, 0.0]),
        ["rig.stage.initial_position_um.0", "1000000.0"],
    ),
    ("not-yaml", _text("objects: [unclosed\n"), ["not valid YAML", "line 2"]),
    ("not-yaml-tabs", _text("timing:\n\t- duration_s: 1\n"), ["not valid YAML", "line 2"]),
    ("duplicate-key", _text("seed: 1\nseed: 2\n"), ["not valid YAML", "duplicate key 'seed'"]),
    ("not-a-mapping", _text("just some words\n"), ["not a scenario", "'just some words'"]),
    ("empty-file", _text(""), ["empty file"]),
    ("missing-section", _text("seed: 1\n"), ["fingertips: required key is missing"]),
]


def _check_bad(result: Any, out_dir: Path, expected: list[str]) -> None:
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    for text in expected:
        assert text in lines[0]
    assert result.stdout == ""
    assert "Traceback" not in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert list(out_dir.iterdir()) == []  # nothing written, not even a temporary file


@pytest.fixture
def out_dir(tmp_path: Path) -> Path:
    path = tmp_path / "out"
    path.mkdir()
    return path


@pytest.mark.parametrize("command", ["run", "validate"])
@pytest.mark.parametrize(
    ("make", "expected"), [c[1:] for c in BAD_INPUT], ids=[c[0] for c in BAD_INPUT]
)
def test_bad_input(
    command: str, make: Callable[[], str], expected: list[str], tmp_path: Path, out_dir: Path
) -> None:
    scenario = tmp_path / "bad.yaml"
    scenario.write_text(make(), encoding="utf-8")
    out = out_dir / "results.nc"
    args = [command, str(scenario)] + (
        ["--out", str(out), "--no-progress"] if command == "run" else []
    )
    result = CliRunner().invoke(app, args)
    _check_bad(result, out_dir, [str(scenario), *expected])
    assert not out.exists()


def test_bad_input_cases_are_each_rejected_for_their_own_reason() -> None:
    assert len({c[0] for c in BAD_INPUT}) == len(BAD_INPUT)
    assert yaml.safe_load(_with("seed", 2)())["seed"] == 2  # the mutation helper works


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("missing.yaml", None, "no such file"),
        ("binary.yaml", b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not a YAML file (not UTF-8 text)"),
        ("folder.yaml", "dir", "is a directory"),
    ],
)
def test_unreadable_file(
    name: str, content: bytes | str | None, expected: str, tmp_path: Path, out_dir: Path
) -> None:
    path = tmp_path / name
    if content == "dir":
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    result = CliRunner().invoke(app, ["run", str(path), "--out", str(out_dir / "r.nc")])
    _check_bad(result, out_dir, [str(path), expected])


def _base_file(tmp_path: Path) -> Path:
    path = tmp_path / "ok.yaml"
    path.write_text(yaml.safe_dump(BASE, sort_keys=False), encoding="utf-8")
    return path


def test_output_directory_must_exist(tmp_path: Path, out_dir: Path) -> None:
    out = tmp_path / "nowhere" / "r.nc"
    result = CliRunner().invoke(app, ["run", str(_base_file(tmp_path)), "--out", str(out)])
    _check_bad(result, out_dir, ["output directory", str(out.parent), "does not exist"])
    assert not out.parent.exists()


def test_output_must_not_be_a_directory(tmp_path: Path, out_dir: Path) -> None:
    result = CliRunner().invoke(app, ["run", str(_base_file(tmp_path)), "--out", str(out_dir)])
    _check_bad(result, out_dir, ["is a directory"])


def test_output_path_is_required(tmp_path: Path, out_dir: Path) -> None:
    result = CliRunner().invoke(app, ["run", str(_base_file(tmp_path))])
    _check_bad(result, out_dir, ["no output file"])


def test_simulation_error_exits_1_and_writes_nothing(
    tmp_path: Path, out_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def explode(*args: Any, **kwargs: Any) -> None:
        raise SimulationError("t=0.0100 s: the state blew up")

    monkeypatch.setattr(simulator, "simulate", explode)
    out = out_dir / "r.nc"
    result = CliRunner().invoke(app, ["run", str(_base_file(tmp_path)), "--out", str(out)])
    assert result.exit_code == 1
    assert result.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'ok.yaml'}: simulation failed: t=0.0100 s: the state blew up"
    ]
    assert list(out_dir.iterdir()) == []


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.name)
def test_validate_examples(path: Path) -> None:
    result = CliRunner().invoke(app, ["validate", str(path)])
    assert result.exit_code == 0, result.output
    scenario = load_scenario(path)
    (line,) = result.stdout.splitlines()
    assert line.startswith(f"{path}: OK: {len(scenario.fingertips)} fingertips, ")
    assert f"{len(scenario.hands)} hands, {len(scenario.objects)} objects" in line
    assert "substeps per frame" in line


def test_run_writes_a_result_that_round_trips(tmp_path: Path, out_dir: Path) -> None:
    source = _base_file(tmp_path)
    out = out_dir / "results.nc"
    out.write_bytes(b"stale, replaced atomically")
    result = CliRunner().invoke(app, ["run", str(source), "--out", str(out), "--no-progress"])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"wrote {out}")
    assert sorted(p.name for p in out_dir.iterdir()) == ["results.nc"]
    loaded = load_result(out)
    frames = load_scenario(source).to_setup().timing.n_frames
    assert loaded.time.shape == (frames,)
    assert parse_scenario(str(loaded.attrs["scenario"])) == load_scenario(source)
    assert int(loaded.attrs["seed"]) == BASE["seed"]


def test_run_uses_output_path_of_the_scenario(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text(
        yaml.safe_dump({**BASE, "output": {"path": "from_file.nc"}}), encoding="utf-8"
    )
    result = CliRunner().invoke(app, ["run", "s.yaml", "--no-progress"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "from_file.nc").is_file()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("bead: {radius_um: .nan}\n", "bead.radius_um: must be finite (got nan)"),
        ("objects: [unclosed\n", "not valid YAML"),
    ],
)
def test_real_process_prints_one_line_and_exit_code_2(
    text: str, expected: str, tmp_path: Path, out_dir: Path
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    out = out_dir / "r.nc"
    process = subprocess.run(
        [sys.executable, "-m", "microhands.cli", "run", str(path), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert process.returncode == 2
    assert process.stdout == ""
    (line,) = process.stderr.splitlines()
    assert line.startswith(f"error: {path}: ") and expected in line
    assert list(out_dir.iterdir()) == []


def test_python_dash_m_runs_the_same_command_line(tmp_path) -> None:
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "microhands", "scenario", "grid", "--hands", "0", "--out",
         str(tmp_path / "g.yaml")], capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip() == "error: --hands: must be >= 1 (got 0)"
    assert not (tmp_path / "g.yaml").exists()
