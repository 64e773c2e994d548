"""Real-time scheduling of the live loop (``rig/realtime.py``): the threads the loop starts run
under SCHED_FIFO, the policy is given back, and a host that does not allow it is said so."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from microhands.rig.realtime import REAL_TIME_PRIORITY, real_time_scheduling

EXP1 = Path(__file__).resolve().parents[1] / "src" / "microhands" / "scenarios" / "exp1.yaml"


def _allowed() -> bool:
    with real_time_scheduling(1) as line:
        return line.startswith("real-time")


@pytest.mark.skipif(not _allowed(), reason="this host does not allow SCHED_FIFO")
def test_the_loop_and_the_threads_it_starts_run_under_sched_fifo_until_the_end() -> None:
    from microhands.rig.session import virtual_session
    from microhands.scenario import load_scenario

    before = os.sched_getscheduler(0)
    made = virtual_session(load_scenario(EXP1).to_setup())  # its thread starts with the clock
    try:
        with real_time_scheduling() as line:
            assert line == f"real-time priority (SCHED_FIFO {REAL_TIME_PRIORITY})"
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == REAL_TIME_PRIORITY
            seen: dict[str, int] = {}
            helper = threading.Thread(target=lambda: seen.update(policy=os.sched_getscheduler(0)))
            helper.start()
            helper.join()
            assert seen["policy"] == os.SCHED_FIFO
            made.live.camera.start()  # Micro-Manager's acquisition thread starts the rig's clock
            made.live.camera.next_frame(2.0)
            clock = made.virtual._thread
            assert clock is not None and clock.native_id is not None
            assert os.sched_getscheduler(clock.native_id) == os.SCHED_FIFO
            made.live.camera.stop()
    finally:
        made.virtual.close()
    assert os.sched_getscheduler(0) == before


def test_a_host_that_refuses_real_time_scheduling_gets_a_normal_loop_and_a_reason(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    if not hasattr(os, "sched_setscheduler"):
        with real_time_scheduling() as line:
            assert line == "normal priority (this system has no SCHED_FIFO)"
        return
    before = os.sched_getscheduler(0)

    def refuse(pid: int, policy: int, parameters: os.sched_param) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with real_time_scheduling() as line:
        assert (
            line == "normal priority (real-time scheduling not permitted: Operation not permitted)"
        )
        assert os.sched_getscheduler(0) == before


def test_no_realtime_keeps_the_loop_at_normal_priority_and_says_so(tmp_path: Path) -> None:
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "microhands", "live", "exp1", "--duration-s", "0.3",
         "--no-realtime", "--out", str(tmp_path / "live.nc")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == "the loop runs at normal priority (--no-realtime)"
    assert (tmp_path / "live.nc").exists()


@pytest.mark.skipif(not _allowed(), reason="this host does not allow SCHED_FIFO")
def test_the_warm_ups_run_at_normal_priority_and_only_the_loop_in_real_time() -> None:
    """``run_live(scheduling=…)`` enters it after the controller's warm-up (which may compile
    for seconds) and before the camera starts; every step of the loop runs under SCHED_FIFO;
    normal priority after."""
    from microhands.control.simple import HoldController
    from microhands.rig.live import LiveSpec, run_live
    from microhands.rig.session import virtual_session
    from microhands.scenario import load_scenario

    class Watched(HoldController):
        def __init__(self) -> None:
            super().__init__()
            self.warm_up_policy: list[int] = []
            self.step_policies: list[int] = []

        def warm_up(self) -> None:
            self.warm_up_policy.append(os.sched_getscheduler(0))

        def step(self, measurement):  # type: ignore[no-untyped-def]
            self.step_policies.append(os.sched_getscheduler(0))
            return super().step(measurement)

    before = os.sched_getscheduler(0)
    controller = Watched()
    made = virtual_session(load_scenario(EXP1).to_setup())
    try:
        record = run_live(made.live, controller, LiveSpec(duration_s=0.3),
                          scheduling=real_time_scheduling())  # fmt: skip
    finally:
        made.virtual.close()
    assert controller.warm_up_policy == [before]
    assert before != os.SCHED_FIFO
    # the warm-up's twin step is a copy's; these are the loop's
    assert len(controller.step_policies) >= len(record.frame_index) >= 5
    assert set(controller.step_policies) == {os.SCHED_FIFO}
    assert os.sched_getscheduler(0) == before
