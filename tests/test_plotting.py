"""Figures from result files, through the CLI."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from microhands.cli import app

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_run_then_plot_writes_figures(tmp_path: Path) -> None:
    runner = CliRunner()
    result_file = tmp_path / "push.nc"
    ran = runner.invoke(app, ["run", str(EXAMPLES / "push.yaml"), "--out", str(result_file),
                              "--no-progress"])  # fmt: skip
    assert ran.exit_code == 0, ran.output
    plotted = runner.invoke(app, ["plot", str(result_file), "--out", str(tmp_path),
                                  "--times", "0,1.5,3"])  # fmt: skip
    assert plotted.exit_code == 0, plotted.output
    for name in ("push_snapshots.png", "push_overview.png"):
        figure = tmp_path / name
        assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert figure.stat().st_size > 20_000  # drawn, not blank


def test_plot_of_missing_file_is_a_clean_error(tmp_path: Path) -> None:
    outcome = CliRunner().invoke(app, ["plot", str(tmp_path / "nope.nc"), "--out", str(tmp_path)])
    assert outcome.exit_code == 2
    assert "nope.nc" in outcome.output and "Traceback" not in outcome.output
    assert list(tmp_path.iterdir()) == []


def test_plot_finds_the_regions_of_a_paper_controller_run(tmp_path: Path) -> None:
    from microhands.cli import _region_shapes
    from microhands.control.region_shapes import Circle
    from microhands.storage.result import load_result

    scenario = tmp_path / "short.yaml"
    text = (EXAMPLES / "two_hands_circle.yaml").read_text()
    scenario.write_text(text.replace("duration_s: 20.0", "duration_s: 0.5"))
    result_file = tmp_path / "two.nc"
    runner = CliRunner()
    ran = runner.invoke(app, ["run", str(scenario), "--out", str(result_file), "--no-progress"])
    assert ran.exit_code == 0, ran.output
    shapes = _region_shapes(load_result(result_file))
    assert shapes == [Circle(radius_um=10.5)]
    plotted = runner.invoke(app, ["plot", str(result_file), "--out", str(tmp_path)])
    assert plotted.exit_code == 0, plotted.output
    assert (tmp_path / "two_snapshots.png").stat().st_size > 20_000
