"""The benchmark scripts still run (smoke tests: what they print, never how fast)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench.py"


def test_bench_controller_section_prints_its_table() -> None:
    done = subprocess.run(
        [sys.executable, str(BENCH), "--only", "controller", "--repeats", "3"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = [line for line in done.stdout.splitlines() if line.startswith("controller step")]
    assert [row.split(",")[1].split()[0:3] for row in rows] == [
        ["2", "×", "4"], ["10", "×", "5"], ["100", "×", "5"], ["1000", "×", "5"]
    ]  # fmt: skip
    assert all(" ms " in row and "pairs)" in row for row in rows)
    assert done.stdout.startswith("machine: ")
    assert "[running] controller steps" in done.stderr


def test_bench_refuses_an_unknown_section() -> None:
    done = subprocess.run(
        [sys.executable, str(BENCH), "--only", "everything"], capture_output=True, text=True
    )
    assert done.returncode == 2
    assert "invalid choice: 'everything'" in done.stderr


def test_the_information_bound_script_prints_where_the_drag_is_lost() -> None:
    script = BENCH.parent / "calibration_information.py"
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = [line.split("|") for line in done.stdout.splitlines() if line.startswith("| ")][1:]
    verdict = {(row[1].strip(), row[3].strip()): row[6].strip() for row in rows}
    assert verdict[("5", "210/s, 2 ms")] == "yes" and verdict[("50", "210/s, 2 ms")] == "**no**"
    assert verdict[("50", "1000/s, 0.5 ms")] == "yes"


def test_the_host_jitter_script_counts_a_stalled_thread() -> None:
    """``spin`` sees the time its thread does not run: a second thread that keeps the
    interpreter busy takes the GIL from it for the 5 ms switch interval at a time."""
    import threading
    import time

    sys.path.insert(0, str(BENCH.parent))
    try:
        from host_jitter import spin
    finally:
        sys.path.remove(str(BENCH.parent))
    result: list = []
    spinner = threading.Thread(target=lambda: result.append(spin(0.4)))
    spinner.start()
    end = time.monotonic() + 0.2
    while time.monotonic() < end:  # pure Python: holds the GIL until it is asked for it
        pass
    spinner.join()
    (over_1, over_2, over_4), worst = result[0]
    assert over_4 >= 1 and over_1 >= over_2 >= over_4 and worst > 4e-3
    done = subprocess.run(
        [sys.executable, str(BENCH.parent / "host_jitter.py"), "--seconds", "0.2", "--threads",
         "1", "2"], capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = [line.split() for line in done.stdout.splitlines()[2:]]
    assert [row[0] for row in rows] == ["1", "2", "2"]
    assert all(len(row) == 5 and int(row[1]) >= int(row[2]) >= int(row[3]) for row in rows)
