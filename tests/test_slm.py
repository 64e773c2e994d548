"""The SLM trap device: the separable superposition against the direct sum, the far field it
makes, and slmsuite's weighted Gerchberg–Saxton beside it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from microhands.rig.devices import DeviceError, TrapDevice
from microhands.rig.slm import (
    SLMSpec,
    SLMTrapDevice,
    far_field_intensity,
    illumination,
    relative_stiffness,
    spot_powers,
    superposition_phase,
    wgs_phase,
)


def _direct_phase(uv: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """The sum of full n × n gratings, term by term (the slow way)."""
    theta = np.random.default_rng(seed).uniform(0, 2 * np.pi, len(uv))
    y, x = np.mgrid[0:n, 0:n]
    field = sum(np.exp(1j * (2 * np.pi * (u * x + v * y) / n + t))
                for (u, v), t in zip(uv, theta, strict=True))  # fmt: skip
    return np.angle(field)


def test_the_separable_superposition_is_the_direct_sum() -> None:
    uv = np.array([[5.0, 3.0], [-7.0, 11.0], [20.0, -4.0], [0.5, 9.25], [-13.0, -13.0]])
    fast = superposition_phase(uv, 64)
    slow = _direct_phase(uv, 64)
    difference = np.angle(np.exp(1j * (fast - slow)))  # modulo 2π
    assert np.abs(difference).max() < 1e-4


def test_a_grating_puts_its_light_on_its_spot_and_the_far_field_keeps_the_power() -> None:
    spec = SLMSpec(pixels=128)
    amplitude = illumination(spec)
    phase = superposition_phase(np.array([[17.0, -9.0]]), 128)
    intensity = far_field_intensity(phase, amplitude)
    assert intensity.sum() == pytest.approx(1.0, rel=1e-5)  # Parseval
    peak = np.unravel_index(np.argmax(intensity), intensity.shape)
    assert peak == ((-9) % 128, 17)  # (row v, column u)
    assert spot_powers(intensity, np.array([[17.0, -9.0]]))[0] > 0.9


def test_several_traps_share_the_light_and_the_device_reports_it() -> None:
    sent = []
    spec = SLMSpec(pixels=256)
    device = SLMTrapDevice(spec, sent.append)
    assert isinstance(device, TrapDevice)
    q = np.array([[5.0, 5.0], [12.0, 7.0], [20.0, 15.0], [8.0, 25.0], [30.0, 30.0], [40.0, 10.0]])
    device.set_positions(q)
    assert sent[-1].shape == (256, 256)
    powers, ghost = device.far_field()
    assert 0.5 < powers.sum() < 1.0  # most light in the traps, some lost to ghosts and between
    assert powers.min() > 0.3 * powers.max()
    assert 0 < ghost < 1
    np.testing.assert_allclose(relative_stiffness(powers).mean(), 1.0)
    assert device.latency_s == pytest.approx(1 / 60)
    with pytest.raises(DeviceError, match="beyond"):
        device.set_positions(np.array([[5.0, 5.0], [200.0, 5.0]]))  # 440 px: past ±128
    assert len(sent) == 1
    device.hold()
    device.set_positions(q + 1)
    assert len(sent) == 1


def test_weighted_gerchberg_saxton_evens_the_spots_out() -> None:
    n = 128
    amplitude = illumination(SLMSpec(pixels=n))
    uv = np.array([[10.0, 4.0], [-12.0, 9.0], [22.0, -15.0], [-6.0, -20.0], [15.0, 18.0],
                   [-25.0, 2.0], [3.0, 25.0], [28.0, 12.0]])  # fmt: skip

    def spread(phase: np.ndarray) -> float:
        p = spot_powers(far_field_intensity(phase, amplitude), uv)
        return float((p.max() - p.min()) / (p.max() + p.min()))

    assert spread(wgs_phase(uv, n, iterations=30)) < 0.5 * spread(superposition_phase(uv, n))


def test_a_trap_gain_sets_each_traps_stiffness_in_the_simulator() -> None:
    """A trap whose gain is 0 lets its bead diffuse off; the others hold theirs."""
    import dataclasses

    from microhands.control.simple import HoldController
    from microhands.experiments import load_experiment
    from microhands.simulator import simulate

    setup = load_experiment("exp1").to_setup()
    setup = dataclasses.replace(setup, timing=dataclasses.replace(setup.timing, duration_s=2.0))
    n = len(setup.layout.fingertips)
    gain = np.ones(n)
    gain[0] = 0.0
    result = simulate(setup, HoldController(), trap_gain=lambda q: gain)
    z = result["z"][:, None, :]
    off = np.linalg.norm(result["y"] - z - result["q_actual"], axis=2)  # bead from its trap
    assert np.sqrt(np.mean(off[:, 0] ** 2)) > 10 * np.sqrt(np.mean(off[:, 1:] ** 2))


def test_the_hologram_light_is_each_traps_share_and_its_ghosts() -> None:
    from microhands.rig.slm import GHOSTS_FROM, hologram_light

    spec = SLMSpec(pixels=256, farfield_px_per_um=((1.5, 0.0), (0.0, 1.5)))
    q = np.array([[5.0, 5.0], [15.0, 8.0], [25.0, 12.0], [35.0, 30.0]])
    light = hologram_light(spec)(q)
    assert light.gain.shape == (4,) and light.gain.mean() == pytest.approx(1.0)
    assert np.all(np.abs(light.gain - 1) < 0.2)
    # ghosts: as strong as stated, none on a trap or the zero order, each at a far-field peak
    assert len(light.ghost_gain) > 0 and np.all(light.ghost_gain >= GHOSTS_FROM)
    gap = np.linalg.norm(light.ghost_fov_um[:, None] - np.vstack([q, spec.zero_order_fov_um]),
                         axis=2)  # fmt: skip
    assert gap.min() > 3 / 1.5  # beyond the excluded 3 far-field px (1.5 px per µm)
    device = SLMTrapDevice(spec, lambda phase: None)
    device.set_positions(q)
    intensity = device.far_field_intensity()
    uv = np.rint(device.farfield_px(light.ghost_fov_um)).astype(int) % spec.pixels
    local_max = ndimage.maximum_filter(intensity, size=3, mode="wrap")
    assert np.all(intensity[uv[:, 1], uv[:, 0]] == local_max[uv[:, 1], uv[:, 0]])
    assert hologram_light(spec, ghosts_from=None)(q).ghost_gain.size == 0


def test_a_ghost_spot_pulls_a_bead_in_the_contact_plant() -> None:
    """A bead of no trap next to a ghost well of 1 pN/µm is drawn in and held there (the well
    is 1 pN/µm × w² deep, 1500 kT); without the ghost it diffuses."""
    from microhands.config import SimulationSetup, TimingSpec
    from microhands.control.simple import HoldController
    from microhands.physics.layout import FingertipSpec, Layout
    from microhands.physics.parameters import RigSpec
    from microhands.physics.plant import TrapLight
    from microhands.simulator import simulate

    tips = (FingertipSpec(position_um=(20.0, 18.0)), FingertipSpec(position_um=(31.0, 18.0)))
    setup = SimulationSetup(rig=RigSpec(), layout=Layout(fingertips=tips),
                            timing=TimingSpec(duration_s=2.0), seed=3)  # fmt: skip
    z0 = np.asarray(setup.rig.stage.initial_position_um)
    ghost = np.array([[32.0, 18.0]]) - z0  # FOV frame, 1 µm from bead 1

    def light(q):
        return TrapLight(gain=np.array([1.0, 0.0]), ghost_fov_um=ghost,
                         ghost_gain=np.array([0.05]))  # fmt: skip

    pulled = simulate(setup, HoldController(), trap_gain=light)
    free = simulate(setup, HoldController(), trap_gain=lambda q: np.array([1.0, 0.0]))
    z = pulled["z"][-1]
    assert np.linalg.norm(pulled["y"][-1, 1] - z - ghost[0]) < 0.2  # in the well (kT/κ: 0.064 µm)
    assert np.linalg.norm(free["y"][-1, 1] - free["z"][-1] - ghost[0]) > 0.3


def test_the_hologram_reaches_a_micromanager_slm_device() -> None:
    """Through UniMMCore's SLM calls into a Python ``SLMDevice``, the phase survives to 1/256
    of a wave and still makes its spots."""
    from pymmcore_plus.experimental.unicore import UniMMCore

    from microhands.rig.slm_device import MMSLM, PhaseSLM, grey_to_phase

    core = UniMMCore()
    slm = PhaseSLM(256)
    core.loadPyDevice("SLM", slm)
    core.initializeDevice("SLM")
    spec = SLMSpec(pixels=256)
    device = SLMTrapDevice(spec, MMSLM(core, "SLM"))
    q = np.array([[5.0, 5.0], [20.0, 10.0], [30.0, 25.0]])
    device.set_positions(q)
    assert slm.displays == 1
    shown = grey_to_phase(slm.displayed)
    error = np.angle(np.exp(1j * (shown - device.last_phase)))
    assert np.abs(error).max() <= np.pi / 256 + 1e-6
    uv = device.farfield_px(q)
    powers = spot_powers(far_field_intensity(shown, illumination(spec)), uv)
    ideal = spot_powers(far_field_intensity(device.last_phase, illumination(spec)), uv)
    np.testing.assert_allclose(powers, ideal, rtol=0.02)


def test_slmsuites_simulated_slm_and_camera_see_the_spots_the_far_field_predicts() -> None:
    """The hologram shown on slmsuite's ``SimulatedSLM`` under the same illumination, imaged by
    its ``SimulatedCamera`` in the Fourier plane (camera pixel = far-field pixel, zero order at
    the centre): the traps are where the far field puts them, with its relative powers."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # cupy is not installed: numpy is meant
        from slmsuite.hardware.cameras.simulated import SimulatedCamera
        from slmsuite.hardware.slms.simulated import SimulatedSLM

    n = 128
    amplitude = np.asarray(illumination(SLMSpec(pixels=n)), dtype=float)
    slm = SimulatedSLM((n, n), pitch_um=(8, 8), source={
        "amplitude_sim": amplitude / amplitude.max(), "phase_sim": np.zeros((n, n))})  # fmt: skip
    scale = n * np.asarray(slm.pitch_um) / slm.wav_um  # normalised k → far-field pixels
    camera = SimulatedCamera(slm, resolution=(n, n), M=np.diag(scale),
                             b=np.array([[n / 2], [n / 2]]), bitdepth=12)  # fmt: skip
    uv = np.array([[10.0, 4.0], [-12.0, 9.0], [22.0, -15.0], [-6.0, -20.0], [17.0, 21.0],
                   [-25.0, -3.0]])  # fmt: skip
    phase = superposition_phase(uv, n)
    slm.set_phase(phase, settle=False)
    camera.set_exposure(5.0)  # the brightest spot near 2000 of the 12 bits' 4095
    image = camera.get_image().astype(float)
    assert 1000 < image.max() < 4095
    pixels = np.rint(uv + n / 2).astype(int)
    seen = np.array([image[y - 1 : y + 2, x - 1 : x + 2].sum() for x, y in pixels])
    brightest = {np.unravel_index(i, image.shape) for i in np.argsort(image.ravel())[-40:]}
    assert all((y, x) in brightest for x, y in pixels)
    predicted = spot_powers(far_field_intensity(phase, amplitude), uv)
    np.testing.assert_allclose(seen / seen.mean(), predicted / predicted.mean(), rtol=0.01)


def test_the_compiled_argument_is_atan2_to_ten_microradians() -> None:
    from microhands.rig.slm import _field_phase

    rng = np.random.default_rng(0)
    z = (rng.standard_normal(100_000) + 1j * rng.standard_normal(100_000)).astype(np.complex64)
    z[:8] = [1, -1, 1j, -1j, 1 + 1j, -1 - 1j, 0, -2 + 0j]  # the axes, diagonals and zero
    out = np.empty(z.shape, dtype=np.float32)
    _field_phase(z, out)
    expected = np.angle(z.astype(np.complex128))
    difference = np.angle(np.exp(1j * (out - expected)))  # modulo 2π (−π and π agree)
    assert np.abs(difference).max() < 1e-5
