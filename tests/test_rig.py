"""The rig layer: stage drive, virtual rig behind Micro-Manager (UniMMCore), the live loop and its
safe stops."""

from __future__ import annotations

import dataclasses
import gc
import itertools
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from microhands.control.simple import HoldController
from microhands.rig.devices import Camera, DeviceError, DeviceTimeoutError, Stage, TrapDevice
from microhands.rig.live import LiveSpec, run_live
from microhands.rig.record import record_dataset
from microhands.rig.session import virtual_session
from microhands.rig.stage_drive import StageDrive
from microhands.rig.unicore import INDEX_TAG, format_positions, parse_positions
from microhands.scenario import load_scenario

EXP1 = Path(__file__).resolve().parents[1] / "src" / "microhands" / "scenarios" / "exp1.yaml"


def test_the_stage_drive_is_the_exact_response_of_the_model() -> None:
    """Constant u from rest: v(t) = (u/B)(1 − e^(−tB/M)), z(t) = (u/B)(t − τ(1 − e^(−t/τ)))."""
    drive = StageDrive(mass_pN_s2_per_um=(0.1, 0.2), damping_pN_s_per_um=(1.0, 2.0))
    u, dt, steps = np.array([1.0, -3.0]), 1 / 210, 210
    v, z = np.zeros(2), np.zeros(2)
    for _ in range(steps):
        v, z = drive.velocity_setpoint(u, v, dt), drive.position_setpoint(u, z, v, dt)
    t, tau, terminal = steps * dt, drive.time_constant_s, u / np.array([1.0, 2.0])
    np.testing.assert_allclose(v, terminal * -np.expm1(-t / tau), rtol=1e-12)
    np.testing.assert_allclose(z, terminal * (t - tau * -np.expm1(-t / tau)), rtol=1e-9)
    with pytest.raises(ValueError, match="finite and > 0"):
        StageDrive(mass_pN_s2_per_um=(0.0, 1.0), damping_pN_s_per_um=(1.0, 1.0))


def test_trap_positions_round_trip_through_the_property_text() -> None:
    q = np.array([[1.5, 2.25], [30.0, 0.0001]])
    np.testing.assert_allclose(parse_positions(format_positions(q)), q, atol=1e-4)
    with pytest.raises(ValueError, match="expected"):
        parse_positions("1,2;3")


@pytest.fixture()
def session():
    setup = load_scenario(EXP1).to_setup()
    made = virtual_session(setup)
    yield made
    made.virtual.close()


@pytest.fixture()
def position_session():
    """A virtual rig whose stage takes position set-points (``setXYPosition``)."""
    from microhands.rig.virtual import VirtualRigSpec

    made = virtual_session(load_scenario(EXP1).to_setup(), VirtualRigSpec(stage_mode="position"))
    yield made
    made.virtual.close()


def test_the_virtual_devices_stand_behind_the_protocols_and_micromanager(session) -> None:
    live = session.live
    assert isinstance(live.camera, Camera) and isinstance(live.stage, Stage)
    assert isinstance(live.traps, TrapDevice)
    live.camera.start()  # a continuous sequence acquisition on UniMMCore
    frames = [live.camera.next_frame(2.0) for _ in range(5)]
    assert frames[0].image.shape == (480, 640) and frames[0].image.dtype == np.uint8
    assert all(b.index > a.index for a, b in itertools.pairwise(frames))
    assert all(b.timestamp_s > a.timestamp_s for a, b in itertools.pairwise(frames))
    time.sleep(0.1)  # ~21 frames come meanwhile: the next one is the newest, the rest dropped
    _, metadata = live.camera._core.getLastImageAndMD()  # the newest in the core's buffer now
    newest = live.camera.next_frame(2.0)
    assert newest.index > frames[-1].index + 1 and newest.index >= int(metadata[INDEX_TAG])
    live.camera.stop()
    # a trap command moves the beads (after the device's latency), through setProperty
    setup = session.virtual.setup
    z0 = np.asarray(setup.rig.stage.initial_position_um)
    q = setup.layout.fingertip_position_um - z0 + [1.0, 0.0]
    live.traps.set_positions(q)
    time.sleep(0.3)
    moved = session.virtual.truth[-1].fingertip_position_um - setup.layout.fingertip_position_um
    stage_moved = session.virtual.truth[-1].stage_position_um - z0
    np.testing.assert_allclose(moved.mean(axis=0) - stage_moved, [1.0, 0.0], atol=0.1)


def test_a_host_too_slow_to_render_every_frame_drops_frames_and_keeps_the_clock(session) -> None:
    """Renders that take over 1.5 periods: the physics still ticks on the wall clock, once a
    period (the camera renders on its own thread, so no tick waits for a render), the ticks
    the camera is too late for are dropped frames (counted), and a frame shows a state no
    older than the half-period slack plus its own render; rendering every tick would fall a
    third of the run behind."""
    from microhands.rig.virtual import RENDER_SLACK_PERIODS

    virtual, period = session.virtual, session.virtual.period_s
    fast, took = virtual._render, {}

    def slow(truth):
        began = time.monotonic()
        time.sleep(1.5 * period)
        image = fast(truth)
        took[round(truth.time_s / period)] = time.monotonic() - began  # this render's tick
        return image

    plant, advanced, starts = virtual._plant, [], []
    step = plant.advance

    def timed_advance(command, time_s):
        began = time.monotonic()
        starts.append(began)
        report = step(command, time_s)
        advanced.append(time.monotonic() - began)
        return report

    virtual._render = slow
    plant.advance = timed_advance
    camera = session.live.camera
    camera.start()
    began = time.monotonic()
    frames = [camera.next_frame(2.0) for _ in range(40)]
    elapsed = time.monotonic() - began
    camera.stop()
    ticks = frames[-1].index - frames[0].index
    assert ticks >= 0.8 * elapsed / period  # the clock kept (rendering each: 1/1.5 of it)
    # the physics once a period: no tick waited for a render (in line, every rendered tick
    # would take a render and a physics step, over 1.5 periods)
    spacing = np.diff(starts[len(starts) // 4 :])
    assert 0.9 * period < np.median(spacing) < 1.1 * period
    assert np.percentile(spacing, 90) < 1.5 * period
    assert virtual.unrendered_frames >= ticks / 3
    # shown at its tick's instant, arrived after the slack and its render, and two hand-offs of
    # the interpreter between threads (before the render, to queue it), each up to a switch
    # interval on a busy host
    handoffs = 2 * sys.getswitchinterval()
    # a tick's physics starts late by at most the physics step before it, a render by at most
    # the render before it (the camera busy with an older tick)
    worst = max(max(took.values()), max(advanced))
    assert virtual.worst_lateness_s < worst + handoffs
    for frame in frames:
        age = frame.timestamp_s - frame.shows_s
        assert age <= RENDER_SLACK_PERIODS * period + took[frame.index] + handoffs, frame.index
    gaps = np.diff([f.index for f in frames])
    # a render took over 1.5 periods: when the camera is free, the tick after the one it
    # rendered is more than the half-period slack old
    assert gaps.min() >= 2
    # the rig times its renders (each delivered frame's before it is queued), each at least
    # the 1.5 periods slept
    assert len(virtual.render_s) >= len(frames)
    assert min(virtual.render_s) >= 1.5 * period


@pytest.mark.parametrize("part", ["the physics", "the camera"])
def test_a_failing_thread_of_the_virtual_rig_stops_it_and_the_camera_says_which(
    session, part
) -> None:
    """A render or a physics step that raises: both threads stop, and the camera's next call
    raises a device error naming the part and the cause (the loop then stops safely)."""
    virtual = session.virtual

    def broken(*args):
        raise RuntimeError("out of cheese")

    if part == "the camera":
        virtual._render = broken
    else:
        virtual._plant.advance = broken
    camera = virtual.camera()
    camera.start()
    with pytest.raises(DeviceError, match=f"virtual rig: {part} failed: out of cheese"):
        for _ in range(5):
            camera.next_frame(1.0)
    deadline = time.monotonic() + 2.0
    while virtual.running and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not virtual.running and virtual.failed_part == part


def test_a_short_live_run_records_every_frame_and_stops_safely(session) -> None:
    record = run_live(session.live, HoldController(), LiveSpec(duration_s=0.5))
    n = len(record.frame_index)
    assert n >= 5 and record.stop_reason == ""
    assert all(lat > 0 for lat in record.latency_s)
    _assert_traps_hold(session)
    ds = record_dataset(record, session.virtual.truth)
    assert ds.sizes["time"] == n and ds["latency"].attrs["units"] == "s"
    # the measurement is the camera's: within a pixel of the truth at the same frame
    error = np.abs(ds["y_measured"].values - ds["y"].values).max()
    assert error < 47.95 / 640


def _assert_traps_hold(session) -> None:
    """After a stop, a new trap command changes nothing: the traps hold, no bead is dropped."""
    time.sleep(0.1)  # the command sent just before the stop is the last one to take effect
    before = session.virtual.trap_command_fov_um
    session.live.traps.set_positions(before + 5.0)
    time.sleep(0.05)
    np.testing.assert_array_equal(session.virtual.trap_command_fov_um, before)


class _WrappedCamera:
    """A camera in front of another: start and stop go through, ``next_frame`` is the fault."""

    _inner: Camera

    def start(self) -> None:
        self._inner.start()

    def stop(self) -> None:
        self._inner.stop()


class _FailingCamera(_WrappedCamera):
    """A camera that delivers ``good`` frames and then times out."""

    def __init__(self, inner: Camera, good: int) -> None:
        self._inner, self._good = inner, good

    def next_frame(self, timeout_s: float):
        if self._good == 0:
            raise DeviceTimeoutError("camera: no frame within 0.5 s")
        self._good -= 1
        return self._inner.next_frame(timeout_s)


class _FailingStage:
    def __init__(self, inner: Stage) -> None:
        self._inner = inner
        self.stopped = False

    def position_um(self):
        raise DeviceError("stage: encoder read failed")

    def velocity_um_s(self):
        return self._inner.velocity_um_s()

    def set_velocity_um_s(self, velocity) -> None:
        self._inner.set_velocity_um_s(velocity)

    def stop(self) -> None:
        self.stopped = True
        self._inner.stop()


@pytest.mark.parametrize("fault", ["camera timeout", "stage error"])
def test_a_device_fault_brings_the_rig_to_its_safe_state(session, fault) -> None:
    live = session.live
    if fault == "camera timeout":
        live = dataclasses.replace(live, camera=_FailingCamera(live.camera, good=3))
        expected = DeviceTimeoutError
    else:
        live = dataclasses.replace(live, stage=_FailingStage(live.stage))
        expected = DeviceError
    from microhands.rig.record import LiveRecord

    record = LiveRecord()
    with pytest.raises(expected):
        run_live(live, HoldController(), LiveSpec(duration_s=5.0), record)
    assert record.stop_reason.startswith(expected.__name__)
    _assert_traps_hold(session)
    if fault == "stage error":
        assert live.stage.stopped
    # the camera's three good frames: the set-up frame (no command), then two recorded ones
    assert len(record.frame_index) == (2 if fault == "camera timeout" else 0)
    record_dataset(record, session.virtual.truth)  # what was recorded is still a dataset


class _LateCamera(_WrappedCamera):
    """A camera whose frame number ``late`` reaches the loop three periods after it was taken."""

    def __init__(self, inner: Camera, late: int, period_s: float) -> None:
        self._inner, self._late, self._period = inner, late, period_s
        self.count = 0

    def next_frame(self, timeout_s: float):
        frame = self._inner.next_frame(timeout_s)
        self.count += 1
        if self.count == self._late:
            time.sleep(3 * self._period)
        return frame


class _CountingTraps:
    def __init__(self, inner: TrapDevice) -> None:
        self._inner = inner
        self.latency_s, self.max_update_rate_Hz = inner.latency_s, inner.max_update_rate_Hz
        self.commands = 0

    def set_positions(self, positions) -> None:
        self.commands += 1
        self._inner.set_positions(positions)

    def hold(self) -> None:
        self._inner.hold()


def test_a_late_frame_holds_the_last_command_and_is_counted(session) -> None:
    live = session.live
    period = live.description.control_period_s
    camera, traps = _LateCamera(live.camera, late=20, period_s=period), _CountingTraps(live.traps)
    live = dataclasses.replace(live, camera=camera, traps=traps)
    record = run_live(live, HoldController(), LiveSpec(duration_s=1.0))
    assert record.stop_reason == ""
    k = 20 - 2  # the 20th frame taken; the first is the set-up frame, not recorded
    late = record.missed[k]
    assert late and record.latency_s[k] > 3 * period  # the late frame: missed, its latency kept
    assert traps.commands == len(record.missed) - int(np.sum(record.missed))  # no command for it
    # the frames the loop could not process meanwhile are dropped (the next one taken is the
    # newest: two to three came during the three periods, as fast as the rig's thread kept
    # time on a loaded machine), every one counted, and counted as missed too
    gaps = np.diff(record.frame_index)
    assert gaps[k] >= 2
    assert record.frames_dropped == int(np.sum(gaps - 1)) >= gaps[k] - 1
    assert record.missed_fraction * (len(record.missed) + record.frames_dropped) == pytest.approx(
        int(np.sum(record.missed)) + record.frames_dropped
    )
    ds = record_dataset(record, session.virtual.truth)
    assert int(ds["deadline_missed"][k]) == 1
    assert ds.attrs["frames_dropped"] == record.frames_dropped >= 1


class _BlindCamera(_WrappedCamera):
    """A camera that, after ``good`` frames, shows only empty medium (every body vanished)."""

    def __init__(self, inner: Camera, good: int) -> None:
        self._inner, self._good = inner, good

    def next_frame(self, timeout_s: float):
        frame = self._inner.next_frame(timeout_s)
        self._good -= 1
        if self._good >= 0:
            return frame
        empty = np.full_like(frame.image, int(np.median(frame.image)))
        return dataclasses.replace(frame, image=empty)


def test_a_lost_identity_brings_the_rig_to_its_safe_state(session) -> None:
    from microhands.rig.record import LiveRecord

    live = dataclasses.replace(session.live, camera=_BlindCamera(session.live.camera, good=5))
    record = LiveRecord()
    with pytest.raises(DeviceError, match="identity"):
        run_live(live, HoldController(), LiveSpec(duration_s=5.0), record)
    assert "identity" in record.stop_reason
    # the blind frames before it were recorded: the tracker waits max_missed_frames (10) frame
    # numbers after the last good frame (dropped frames count) before it gives an identity up
    assert len(record.frame_index) > 4  # 5 good frames: the set-up frame and 4 recorded
    assert record.frame_index[-1] - record.frame_index[3] <= 10
    _assert_traps_hold(session)


def _live_process(out: Path) -> subprocess.Popen[str]:
    """``microhands live`` on exp1's layout with traps held still: nothing moves fast, so the
    run cannot stop by itself (a lost identity) before the signal comes."""
    import yaml

    data = yaml.safe_load(EXP1.read_text())
    data.pop("controller")  # the default: hold every trap where it is
    scenario = out.with_name("still.yaml")
    scenario.write_text(yaml.safe_dump(data), encoding="utf-8")
    return subprocess.Popen(
        [sys.executable, "-m", "microhands.cli", "live", str(scenario), "--out", str(out),
         "--duration-s", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _wait_for_parts(process: subprocess.Popen[str], out: Path, count: int) -> None:
    """Until the run has written ``count`` parts (a second of frames each, written atomically):
    a signal then lands mid-run however long the start-up took on this host."""
    from microhands.rig.recording import parts_folder

    deadline = time.monotonic() + 300.0
    while len(list(parts_folder(out).glob("part-*.nc"))) < count:
        if process.poll() is not None:
            pytest.fail(f"the run ended before writing {count} parts: {process.stderr.read()}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"no {count} parts within 300 s")
        time.sleep(0.1)


def test_sigterm_mid_run_reaches_the_safe_state_and_leaves_a_valid_file(tmp_path: Path) -> None:
    import signal

    import xarray as xr

    out = tmp_path / "live.nc"
    process = _live_process(out)
    _wait_for_parts(process, out, 2)
    process.send_signal(signal.SIGTERM)
    try:
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()  # never leave it running, whatever happened
        process.communicate()
    assert process.returncode == 143, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted (SIGTERM)" in lines[0]
    with xr.open_dataset(out) as data:  # plain xarray
        assert data.sizes["time"] > 10
        assert data.attrs["stop_reason"] == "Interrupted: SIGTERM"
        assert np.all(np.diff(data["time"].values) > 0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live.nc", "still.yaml"]  # no parts


def test_a_killed_run_leaves_its_parts_readable_and_mergeable(tmp_path: Path) -> None:
    import xarray as xr

    from microhands.rig.recording import merge_parts, parts_folder

    out = tmp_path / "live.nc"
    process = _live_process(out)
    _wait_for_parts(process, out, 2)
    process.kill()  # SIGKILL: no clean-up at all
    process.communicate(timeout=60)
    parts = sorted(parts_folder(out).glob("part-*.nc"))
    assert parts and not out.exists()
    for part in parts:
        with xr.open_dataset(part) as piece:
            assert piece.sizes["time"] > 0
    assert merge_parts(out) == len(parts)
    with xr.open_dataset(out) as data:
        assert data.sizes["time"] > 10 and np.all(np.diff(data["time"].values) > 0)


def test_the_position_servo_follows_the_set_point_ramp_with_its_identified_lag(
    position_session,
) -> None:
    """A constant velocity command: the stage moves at it (set-points on a ramp, not re-anchored
    on the encoder, which would move it at a third of it), and leading the ramp by the servo's
    identified lag keeps the stage on the ramp instead of a lag behind it."""
    stage, period = position_session.live.stage, position_session.virtual.period_s
    v = np.array([3.0, -2.0])
    position_session.virtual.start()
    gc.disable()  # as in the live loop: a collector pause here is a stall (the ramp waits)
    try:
        behind = _ramps(stage, period, v)
    finally:
        gc.enable()
    lag_free, compensated = behind.values()
    assert compensated < 0.5 * lag_free  # 3 frames × |v| = 0.05 µm behind without the lead


def _ramps(stage, period: float, v: np.ndarray) -> dict[float, float]:
    """Command ``v`` for 120 frames without and with the lag lead; the mean distance of the
    stage behind the ramp in each case."""
    behind = {}
    for lag in (0.0, stage.lag_s):
        stage.stop()
        time.sleep(0.05)
        stage.lag_s = lag
        start, distances, began = stage.position_um(), [], time.monotonic()
        last_sent = began
        for k in range(120):
            ramp = stage.ramp_um  # where the stage should have been at the last command
            if k >= 60 and ramp is not None:
                here, now = stage.position_um(), time.monotonic()
                on_ramp = ramp + v * (now - last_sent)  # where it should be now
                distances.append(np.linalg.norm(on_ramp - here))
            stage.set_velocity_um_s(v)
            last_sent = time.monotonic()
            time.sleep(period)
        time.sleep(5 * period)  # the servo settles on the last set-point
        # the ramp covers the time the commands span (a frame that got none still counts)
        travelled = v * (last_sent - began + period)
        np.testing.assert_allclose(stage.position_um() - start, travelled, rtol=0.1)
        behind[lag] = float(np.mean(distances))
    return behind


def test_the_velocity_mode_goes_through_a_device_property() -> None:
    from microhands.rig.virtual import VirtualRigSpec

    setup = load_scenario(EXP1).to_setup()
    made = virtual_session(setup, VirtualRigSpec(stage_mode="velocity"))
    try:
        made.virtual.start()
        made.live.stage.set_velocity_um_s(np.array([4.0, 0.0]))
        time.sleep(0.25)
        np.testing.assert_allclose(made.virtual.truth[-1].stage_velocity_um_s, [4.0, 0.0],
                                   atol=0.05)  # fmt: skip
        made.live.stage.stop()
        time.sleep(0.05)
        np.testing.assert_allclose(made.virtual.truth[-1].stage_velocity_um_s, 0.0, atol=0.05)
    finally:
        made.virtual.close()
    with pytest.raises(ValueError, match="stage_mode"):
        VirtualRigSpec(stage_mode="sideways")  # type: ignore[arg-type]


def test_a_frame_and_the_encoder_place_the_state_at_the_exposure_not_the_arrival() -> None:
    """The image shows its tick's state; it arrives a render later. The encoder read after the
    arrival, back-projected to the exposure as the loop does, is the stage at that tick."""
    from microhands.rig.live import stage_at
    from microhands.rig.virtual import VirtualRigSpec

    setup = load_scenario(EXP1).to_setup()
    made = virtual_session(setup, VirtualRigSpec(stage_mode="velocity"))
    live = made.live
    try:
        live.stage.set_velocity_um_s(np.array([4.0, -3.0]))
        live.camera.start()
        live.camera.next_frame(2.0)
        time.sleep(0.2)  # the stage at its set-point velocity
        live.stage.velocity_um_s()  # a first encoder read to differentiate against
        errors, delays = [], []
        for _ in range(20):
            frame = live.camera.next_frame(2.0)
            z, _ = stage_at(live.stage, frame.shows_s)  # as the loop does
            truth = made.virtual.truth[frame.index].stage_position_um
            errors.append(np.abs(z - truth).max())
            delays.append(frame.timestamp_s - frame.shows_s)
        live.camera.stop()
    finally:
        made.virtual.close()
    assert min(delays) > 0  # a frame arrives after the instant it shows (the render)
    assert max(errors) < 1e-3  # µm; at the arrival instant it would be 5 µm/s × the delay
    assert 5.0 * np.median(delays) > 3e-3  # which is larger than the bound above


def test_a_camera_without_exposure_metadata_is_placed_by_its_delay() -> None:
    from microhands.rig.unicore import MMCamera

    class Core:
        def getRemainingImageCount(self) -> int:
            self.calls = getattr(self, "calls", 0) + 1
            return 1 if self.calls == 1 else 0

        def popNextImageAndMD(self):
            return np.zeros((2, 2), np.uint8), {"ImageNumber": "7"}

        def getCameraDevice(self) -> str:
            return "Cam"

    frame = MMCamera(Core(), exposure_delay_s=0.004).next_frame(1.0)
    assert frame.index == 7
    assert frame.shows_s == pytest.approx(frame.timestamp_s - 0.004)


def test_the_same_controller_object_runs_in_simulation_and_live(session) -> None:
    from microhands.simulator import simulate

    scenario = load_scenario(EXP1)
    setup = dataclasses.replace(
        scenario.to_setup(),
        timing=dataclasses.replace(scenario.to_setup().timing, duration_s=0.3),
    )
    controller = scenario.make_controller(setup)
    simulated = simulate(setup, controller)
    record = run_live(session.live, controller, LiveSpec(duration_s=0.5))
    assert record.stop_reason == "" and len(record.command) >= 5
    # the very object, reset by each: the same telemetry, finite commands in both
    assert set(record.command[-1].telemetry) == set(simulated.telemetry) - {
        name for name in simulated.telemetry if name.startswith("lyapunov")
    }
    assert all(np.isfinite(c.trap_position_fov_um).all() for c in record.command)


def test_trap_steps_and_stage_travel_are_limited_before_a_command_leaves() -> None:
    from microhands.rig.live import limit_stage, limit_trap_steps

    last = np.zeros((3, 2))
    traps = np.array([[1.0, 0.0], [0.0, 5.0], [3.0, 4.0]])
    cut, count = limit_trap_steps(traps, last, 2.0)
    assert count == 2
    np.testing.assert_allclose(cut, [[1.0, 0.0], [0.0, 2.0], [1.2, 1.6]])  # along each step
    velocity, stopped = limit_stage(np.array([10.0, -10.0]), np.array([0.95, 0.0]),
                                    ((-1.0, 1.0), (-1.0, 1.0)), 0.01)  # fmt: skip
    assert stopped
    np.testing.assert_array_equal(velocity, [0.0, -10.0])  # only the axis at its end


class _JumpController:
    """Commands every trap 6 µm up (y) at once, then holds it there (inside the FOV)."""

    def reset(self, rig, first) -> None:
        self._target = first.fingertip_position_um - first.stage_position_um + [0.0, 6.0]

    def step(self, measurement):
        from microhands.interface import Command

        return Command(trap_position_fov_um=self._target, stage_input_pN=np.zeros(2))


def test_a_trap_jump_faster_than_the_loop_can_follow_is_cut_back(session) -> None:
    from microhands.rig.live import trap_step_limit_um

    live, rig = session.live, session.virtual.setup.rig
    escape = rig.trap.escape_speed_um_s(rig.bead, rig.medium)
    assert live.max_trap_speed_um_s == pytest.approx(escape)  # F_max/γ ≈ 640 µm/s here
    step = trap_step_limit_um(live, LiveSpec(duration_s=0.5))
    assert step == pytest.approx(0.5)  # 3.0 µm from the escape speed, 0.5 from the 1 µm margin
    start = session.virtual.trap_command_fov_um.copy()
    # 12 commands sent in time reach 6 µm: 0.06 s at 210 frames/s, but a slow host sends few
    # (measured on one with 4 ms renders: 2 of 33 processed frames in time in 0.6 s); 2 s
    # gives such a host the time to send the 12
    record = run_live(live, _JumpController(), LiveSpec(duration_s=2.0))
    assert record.stop_reason == ""
    # the first command sent moved each trap by one step, not 6 µm; later ones caught up
    first_sent = next(c for c, late in zip(record.command, record.missed, strict=True) if not late)
    np.testing.assert_allclose(first_sent.trap_position_fov_um - start, [[0.0, step]] * 8)
    assert record.speed_limited_traps >= 8 * (int(6.0 // step) - 1)
    np.testing.assert_allclose(session.virtual.trap_command_fov_um - start, [[0.0, 6.0]] * 8,
                               atol=1e-3)  # fmt: skip
    moved = np.diff(np.array([t.fingertip_position_um for t in session.virtual.truth]), axis=0)
    assert np.abs(moved).max() < 2 * step  # no bead was yanked much further than a trap step


def test_the_stage_stops_at_its_end_of_travel() -> None:
    from microhands.control.simple import OpenLoopController

    setup = load_scenario(EXP1).to_setup()
    x0, y0 = setup.rig.stage.initial_position_um
    stage = dataclasses.replace(setup.rig.stage, range_um=((x0 - 5.0, x0 + 1.0), (y0 - 5, y0 + 5)))
    setup = dataclasses.replace(setup, rig=dataclasses.replace(setup.rig, stage=stage))
    made = virtual_session(setup)
    try:
        controller = OpenLoopController(trap_velocity_um_s=np.zeros(2),
                                        stage_input_pN=np.array([20.0, 0.0]))  # fmt: skip
        record = run_live(made.live, controller, LiveSpec(duration_s=0.6))
        x = np.array([t.stage_position_um[0] for t in made.virtual.truth])
    finally:
        made.virtual.close()
    assert record.stage_limited_frames > 10
    assert x.max() <= x0 + 1.0 + 0.02  # 20 µm/s would have taken it 12 µm further


def test_a_body_not_found_near_its_last_position_sends_the_frame_to_the_whole_detector(
    session,
) -> None:
    from microhands.rig.live import _detect
    from microhands.vision.background import fit_background
    from microhands.vision.camera import render

    live, virtual = session.live, session.virtual
    setup = virtual.setup
    z = np.asarray(setup.rig.stage.initial_position_um)
    beads = setup.layout.fingertip_position_um - z
    beads[0] += [0.0, 4.0]  # moved 4 µm since the last frame: its spot is outside its window
    axes = np.array([o.semi_axes_um for o in setup.layout.objects], dtype=float)
    image = render(virtual.camera_spec, beads, setup.rig.bead.radius_um,
                   setup.layout.object_position_um - z, axes, setup.layout.object_angle_rad,
                   np.random.default_rng(4))  # fmt: skip
    background = fit_background(image)
    args = (live, LiveSpec(duration_s=1.0), image, background, live.first, 4.0)
    assert len(_detect(*args).bead_positions_px) == 7  # near its last position: not there
    found = _detect(*args, fallback=True).to_fov_um(live.detector.pixel_size_um)
    assert len(found.bead_position_um) == 8
    assert np.linalg.norm(found.bead_position_um - beads[0], axis=1).min() < 0.02
