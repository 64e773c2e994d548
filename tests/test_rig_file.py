"""Rig files: validation with one-line errors, the virtual kind, and a Micro-Manager configuration
of Python devices loaded by UniMMCore (the path real adapters take)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from microhands.control.simple import HoldController
from microhands.errors import ScenarioError
from microhands.rig.live import LiveSpec, run_live
from microhands.rig.micromanager import MicroManagerRigSpec, open_micromanager
from microhands.rig.unicore import format_positions, parse_positions
from microhands.scenario import load_scenario
from microhands.scenario.rig_file import parse_rig_file

EXP1 = Path(__file__).resolve().parents[1] / "src" / "microhands" / "scenarios" / "exp1.yaml"

DEVICES = '''
"""Python devices for a Micro-Manager configuration: a camera showing exp1's first frame at
210 frames/s, an XY stage that is where it is told, a trap device with a pattern property."""
import time
from pathlib import Path

import numpy as np
from pymmcore_plus.experimental.unicore import GenericDevice, SimpleCameraDevice, XYStageDevice

from microhands.scenario import load_scenario
from microhands.vision.camera import CameraSpec, render

EXP1 = Path({exp1!r})


class StillCamera(SimpleCameraDevice):
    def __init__(self):
        super().__init__()
        setup = load_scenario(EXP1).to_setup()
        layout, rig = setup.layout, setup.rig
        z = np.asarray(rig.stage.initial_position_um)
        axes = np.array([o.semi_axes_um for o in layout.objects], float)
        self._image = render(CameraSpec(fov_um=rig.fov_um), layout.fingertip_position_um - z,
                             rig.bead.radius_um, layout.object_position_um - z, axes,
                             layout.object_angle_rad, np.random.default_rng(1))
        self._next = time.monotonic()

    def sensor_shape(self):
        return self._image.shape

    def dtype(self):
        return self._image.dtype

    def get_exposure(self):
        return 2.0

    def set_exposure(self, exposure):
        pass

    def snap(self, buffer):
        self._next = max(self._next + 1 / 210, time.monotonic())
        time.sleep(max(self._next - time.monotonic(), 0.0))
        buffer[:] = self._image
        return {{}}


class Stage(XYStageDevice):
    def __init__(self):
        super().__init__()
        self._xy = (24.495, 24.3)

    def get_position_um(self):
        return self._xy

    def set_position_um(self, x, y):
        self._xy = (x, y)

    def set_origin_x(self):
        pass

    def set_origin_y(self):
        pass

    def home(self):
        pass

    def stop(self):
        pass


class Traps(GenericDevice):
    def __init__(self):
        super().__init__()
        self.text = ""
        self.register_property("TrapPositionsUm", default_value="",
                               getter=type(self)._get, setter=type(self)._set)

    def _get(self):
        return self.text

    def _set(self, value):
        self.text = str(value)
'''

CONFIG = """\
#py pyDevice,Cam,labdevices,StillCamera
#py pyDevice,XY,labdevices,Stage
#py pyDevice,Traps,labdevices,Traps
Property,Core,Initialize,1
#py Property,Core,Camera,Cam
#py Property,Core,XYStage,XY
"""


@pytest.fixture()
def lab(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "labdevices.py").write_text(DEVICES.format(exp1=str(EXP1)), encoding="utf-8")
    (tmp_path / "lab.cfg").write_text(CONFIG, encoding="utf-8")
    (tmp_path / "rig.yaml").write_text(textwrap.dedent("""\
        kind: micromanager
        micromanager:
          config: lab.cfg
          traps: {device: Traps, latency_s: 0.001}
          stage_lag_s: 0.0
          pixel_size_um: [0.07492, 0.07523]
        """), encoding="utf-8")  # fmt: skip
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_a_micromanager_configuration_of_python_devices_drives_the_loop(lab: Path) -> None:
    rig = parse_rig_file((lab / "rig.yaml").read_text(), source="rig.yaml", folder=lab)
    assert rig.config_path == lab / "lab.cfg"
    setup = load_scenario(EXP1).to_setup()
    spec = rig.micromanager_spec()
    live, core = open_micromanager(spec, setup)
    try:
        assert core.getCameraDevice() == "Cam" and core.getXYStageDevice() == "XY"
        record = run_live(live, HoldController(), LiveSpec(duration_s=0.5))
        shown = core.getProperty("Traps", "TrapPositionsUm")
    finally:
        core.unloadAllDevices()
    assert record.stop_reason == "" and len(record.frame_index) > 20
    # the last trap command sent reached the Python device through setProperty
    sent = [c for c, late in zip(record.command, record.missed, strict=True) if not late][-1]
    assert shown == format_positions(sent.trap_position_fov_um) and shown.count(";") == 7
    # the camera sees exp1's beads where the layout puts them (FOV frame + encoder)
    z = np.asarray(setup.rig.stage.initial_position_um)
    np.testing.assert_allclose(record.measurement[-1].fingertip_position_um,
                               setup.layout.fingertip_position_um, atol=0.05)  # fmt: skip
    np.testing.assert_allclose(record.measurement[-1].stage_position_um, z, atol=1e-9)


def test_a_trap_calibration_file_makes_the_trap_property_take_device_coordinates(
    lab: Path,
) -> None:
    from microhands.calibration.affine import calibrate_traps

    pixel = np.array([0.07492, 0.07523])
    px = np.array([(x, y) for x in np.linspace(40, 600, 4) for y in np.linspace(40, 440, 4)])
    device = (px + 0.5) * pixel * 4.0 + [60.0, 62.0]  # e.g. an AOD's MHz: 4 MHz per µm
    calibrate_traps(px, device).save(lab / "traps.json")
    text = (lab / "rig.yaml").read_text() + "  trap_calibration: traps.json\n"
    rig = parse_rig_file(text, source="rig.yaml", folder=lab)
    assert rig.trap_calibration_path == lab / "traps.json"
    setup = load_scenario(EXP1).to_setup()
    spec = rig.micromanager_spec()
    live, core = open_micromanager(spec, setup)
    try:
        q = np.array([[10.0, 12.0], [30.0, 20.0]])
        live.traps.set_positions(q)
        shown = core.getProperty("Traps", "TrapPositionsUm")
    finally:
        core.unloadAllDevices()
    np.testing.assert_allclose(parse_positions(shown), q * 4.0 + [60.0, 62.0], atol=2e-3)
    bad = text.replace("traps.json", "missing.json")
    with pytest.raises(ScenarioError, match=r"trap_calibration: .*not a regular file"):
        parse_rig_file(bad, source="rig.yaml", folder=lab)


def test_live_runs_on_a_rig_file_from_the_command_line(lab: Path) -> None:
    import os

    import xarray as xr

    out = lab / "live.nc"
    env = {**os.environ, "PYTHONPATH": f"{lab}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    done = subprocess.run(
        [sys.executable, "-m", "microhands.cli", "live", str(EXP1), "--rig", str(lab / "rig.yaml"),
         "--out", str(out), "--duration-s", "1"],
        capture_output=True, text=True, timeout=120, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("the loop runs at ")  # real-time or normal, and why
    with xr.open_dataset(out) as data:
        assert data.sizes["time"] > 50 and "q" in data and "y" not in data  # no truth on a lab rig


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("kind: robot\n", "kind"),
        ("kind: virtual\nvirtual: {jitter_s: -1}\n", "jitter_s"),
        ("kind: virtual\nvirtual: {stage_mode: sideways}\n", "stage_mode"),
        ("kind: virtual\nvirtual: {colour: red}\n", "colour"),
        ("kind: micromanager\n", "micromanager section"),
        (
            "kind: micromanager\nmicromanager: {config: lab.cfg, traps: {device: T},\n"
            "  pixel_size_um: [0.07, 0.07], stage_mode: velocity}\n",
            "stage_velocity_property",
        ),
        (
            "kind: micromanager\nmicromanager: {config: missing.cfg, traps: {device: T},\n"
            "  pixel_size_um: [0.07, 0.07]}\n",
            "no such file",
        ),
        (
            "kind: micromanager\nmicromanager: {config: lab.cfg, traps: {device: T},\n"
            "  pixel_size_um: [0, 0.07]}\n",
            "pixel_size_um",
        ),
        ("- a list\n", "mapping"),
    ],
)
def test_bad_rig_files_get_one_line_naming_the_field(lab: Path, text: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message) as caught:
        parse_rig_file(text, source="rig.yaml", folder=lab)
    assert "\n" not in str(caught.value) and str(caught.value).startswith("rig.yaml: ")


def test_a_configuration_without_the_named_trap_device_is_refused(lab: Path) -> None:
    from microhands.rig.devices import DeviceError

    setup = load_scenario(EXP1).to_setup()
    spec = MicroManagerRigSpec(
        config=lab / "lab.cfg",
        camera=None,
        stage=None,
        trap_device="Lasers",
        trap_property="TrapPositionsUm",
        trap_latency_s=0.0,
        trap_max_update_rate_Hz=1e3,
        stage_lag_s=0.0,
        stage_velocity_property=None,
        pixel_size_um=(0.07, 0.07),
    )
    with pytest.raises(DeviceError, match="no trap device 'Lasers'"):
        open_micromanager(spec, setup)
