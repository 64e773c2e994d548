"""The synthetic camera's fast path against its reference implementation.

``render``/``transmission``/``expose`` (compiled, ``vision/camera_kernels.py``,
``vision/noise_kernels.py``) must give the noise-free image of ``transmission_reference`` to
floating-point tolerance on varied scenes (random poses, bodies on and beyond the FOV edges,
overlapping bodies that engage the clip, another blur radius, non-square pixels, 12 bit), the
reference's frames when both draw NumPy's normals, and noise of the reference's law when the
normals are drawn in compiled code."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from microhands.vision import camera, noise_kernels
from microhands.vision.camera import (
    RENDER_T_TOLERANCE,
    CameraSpec,
    expose,
    expose_reference,
    render,
    render_reference,
    transmission,
    transmission_reference,
)

ROOT = Path(__file__).resolve().parents[1]
CAMERA = CameraSpec()
RADIUS = 2.5


def _cage(centres, axes, angles, clearance=0.05):
    """Four beads per object on its body axes, ``clearance`` off its outline."""
    beads = []
    for c, (a, b), theta in zip(centres, axes, angles, strict=True):
        for k in range(4):
            reach = (a if k % 2 == 0 else b) + RADIUS + clearance
            phi = theta + k * np.pi / 2
            beads.append(c + reach * np.array([np.cos(phi), np.sin(phi)]))
    return np.array(beads)


def _scene(name: str):
    """(spec, beads, radius, centres, axes, angles) of a test scene."""
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    if name == "discs":
        centres = np.array([[14.0, 18.0], [34.0, 18.0]]) + rng.uniform(-1, 1, (2, 2))
        axes, angles = np.full((2, 2), 4.0), rng.uniform(-np.pi, np.pi, 2)
        return CAMERA, _cage(centres, axes, angles), RADIUS, centres, axes, angles
    if name == "ellipses":
        centres = np.array([[12.0, 18.0], [36.0, 18.0]]) + rng.uniform(-1, 1, (2, 2))
        axes, angles = np.array([[5.0, 3.2], [5.0, 3.2]]), rng.uniform(-np.pi, np.pi, 2)
        return CAMERA, _cage(centres, axes, angles), RADIUS, centres, axes, angles
    if name == "edges":  # across all four edges, an object centred outside, a bead far out
        centres = np.array([[-2.0, 10.0], [47.0, 35.5]])
        axes, angles = np.array([[5.0, 3.2], [4.0, 4.0]]), np.array([0.4, -1.1])
        beads = np.array([[1.0, 1.0], [24.0, -1.5], [47.5, 12.0], [20.0, 36.5], [-9.0, 30.0],
                          [60.0, 60.0], [0.2, 35.9]])  # fmt: skip
        radii = rng.uniform(2.0, 3.0, len(beads))
        return CAMERA, beads, radii, centres, axes, angles
    if name == "overlaps":  # dark bodies on top of each other: the clip at 0.02 engages
        spec = CameraSpec(bead_contrast=0.9, object_contrast=0.9)
        centres = np.array([[20.0, 18.0], [24.5, 19.0]])
        axes, angles = np.array([[5.0, 3.2], [4.0, 4.0]]), np.array([0.3, 0.0])
        beads = np.array([[22.0, 18.5], [23.0, 18.0], [16.5, 17.0], [30.0, 20.0]])
        return spec, beads, RADIUS, centres, axes, angles
    if name == "defocus":  # wider blur (another kernel radius), non-square pixels
        spec = CameraSpec(defocus_um=2.0, fov_um=(40.0, 36.11))
        centres = np.array([[13.0, 17.0], [29.0, 19.0]]) + rng.uniform(-1, 1, (2, 2))
        axes, angles = np.array([[5.0, 3.2], [4.0, 4.0]]), rng.uniform(-np.pi, np.pi, 2)
        return spec, _cage(centres, axes, angles), RADIUS, centres, axes, angles
    if name == "small-12bit":
        spec = CameraSpec(resolution_px=(200, 150), fov_um=(15.0, 11.25), bit_depth=12)
        centres, axes, angles = np.array([[7.0, 5.5]]), np.array([[4.0, 2.5]]), np.array([2.0])
        return spec, _cage(centres, axes, angles), RADIUS, centres, axes, angles
    raise KeyError(name)


SCENES = ["discs", "ellipses", "edges", "overlaps", "defocus", "small-12bit"]


@pytest.mark.parametrize("name", SCENES)
def test_transmission_matches_the_reference(name: str) -> None:
    spec, *args = _scene(name)
    fast = transmission(spec, *args)
    reference = transmission_reference(spec, *args)
    assert fast.shape == reference.shape == spec.shape
    assert np.abs(fast - reference).max() < 1e-12
    assert np.abs(reference - 1.0).max() > 0.3  # the bodies are in the picture


@pytest.mark.parametrize("name", SCENES)
def test_the_single_precision_image_render_exposes_is_the_reference_within_its_tolerance(
    name: str,
) -> None:
    """float32 bodies and blur (``camera_kernels32``) within ``RENDER_T_TOLERANCE`` (a
    hundredth of a grey level at 12 bits), and really computed in float32."""
    spec, *args = _scene(name)
    single = transmission(spec, *args, single=True)
    reference = transmission_reference(spec, *args)
    assert single.shape == reference.shape == spec.shape
    assert np.abs(single - reference).max() < RENDER_T_TOLERANCE
    assert np.abs(single - transmission(spec, *args)).max() > 1e-9  # not the float64 path
    assert np.abs(reference - 1.0).max() > 0.3


def test_the_single_precision_exp_is_within_two_ulp() -> None:
    """``camera_kernels32.exp32`` against the exact e^x, in units of float32's last place
    (2 ulp: what single-precision vector libraries guarantee); 0 below its floor."""
    from microhands.vision import camera_kernels32

    rng = np.random.default_rng(4)
    x = np.concatenate([-rng.uniform(0.0, 86.99, 200_000), -rng.uniform(0.0, 1.0, 50_000),
                        [0.0, -1e-30, -np.log(2.0) / 2, -86.99]]).astype(np.float32)  # fmt: skip
    out = _evaluate(camera_kernels32.exp32, x)
    exact = np.exp(x.astype(np.float64))
    ulp = np.spacing(exact.astype(np.float32)).astype(np.float64)
    assert np.max(np.abs(out - exact) / ulp) <= 2.0
    below = np.array([-87.0, -88.0, -1e6, -np.inf], dtype=np.float32)
    np.testing.assert_array_equal(_evaluate(camera_kernels32.exp32, below), 0.0)


def _evaluate(function, x: np.ndarray) -> np.ndarray:
    """A compiled scalar ``function`` of the kernels applied to each element of ``x``."""
    import numba

    @numba.njit
    def evaluate(values, out):
        for i in range(values.shape[0]):
            out[i] = function(values[i])

    out = np.empty_like(x)
    evaluate(x, out)
    return out


def test_the_kernels_exp_is_the_c_librarys_within_one_ulp() -> None:
    from microhands.vision import camera_kernels

    rng = np.random.default_rng(3)
    x = np.concatenate([-rng.uniform(0.0, 707.99, 200_000), -rng.uniform(0.0, 1.0, 50_000),
                        [0.0, -1e-300, -np.log(2.0) / 2, -707.99]])  # fmt: skip
    out = _evaluate(camera_kernels._exp, x)
    exact = np.exp(x)
    assert np.max(np.abs(out - exact) / np.spacing(exact)) <= 1.0
    below = np.array([-708.0, -709.0, -1e6, -np.inf])
    np.testing.assert_array_equal(_evaluate(camera_kernels._exp, below), 0.0)  # the floor


def test_the_overlap_scene_engages_the_clip() -> None:
    """The clip is part of what ``overlaps`` compares (the unblurred sum goes below 0.02)."""
    spec, beads, radius, centres, axes, angles = _scene("overlaps")
    raw = np.ones(spec.shape)
    for index, (c, semi, angle) in enumerate(zip(centres, axes, angles, strict=True)):
        camera._add_object(spec, raw, index, c, semi, float(angle))
    for c in beads:
        camera._add_bead(spec, raw, c, radius)
    assert raw.min() < camera._MIN_TRANSMISSION - 0.1


def test_a_frame_without_bodies_is_the_empty_medium() -> None:
    empty = transmission(CAMERA, np.zeros((0, 2)), RADIUS, [], [], [])
    np.testing.assert_array_equal(empty, 1.0)
    far = transmission(CAMERA, [[500.0, -300.0]], RADIUS, [[-80.0, 20.0]], [[4.0, 4.0]], [0.0])
    np.testing.assert_array_equal(far, transmission_reference(CAMERA, [[500.0, -300.0]],
                                                              RADIUS, [[-80.0, 20.0]],
                                                              [[4.0, 4.0]], [0.0]))  # fmt: skip


@pytest.mark.parametrize("name", ["discs", "edges", "overlaps", "small-12bit"])
def test_frames_match_the_reference_given_numpys_normals(name: str) -> None:
    """With a non-PCG64 generator both draw ``standard_normal(float32)``: the same frame."""
    spec, *args = _scene(name)
    fast_rng = np.random.Generator(np.random.Philox(7))
    reference_rng = np.random.Generator(np.random.Philox(7))
    fast = render(spec, *args, fast_rng)
    reference = render_reference(spec, *args, reference_rng)
    assert fast.dtype == reference.dtype == spec.dtype
    differ = fast != reference
    assert differ.mean() < 1e-3  # float32 rounding: about one pixel in 10⁴ (8 bit: 10⁵)
    assert np.abs(fast.astype(int) - reference.astype(int)).max(initial=0) <= 1
    np.testing.assert_equal(fast_rng.bit_generator.state, reference_rng.bit_generator.state)


def test_dim_pixels_take_the_exact_poisson_law_as_in_the_reference() -> None:
    spec = CameraSpec(illumination_electrons_per_s=3.0e5, bit_depth=12)  # ≈ 600 electrons
    _, *args = _scene("discs")
    fast_rng = np.random.Generator(np.random.Philox(3))
    reference_rng = np.random.Generator(np.random.Philox(3))
    fast = render(spec, *args, fast_rng)
    reference = render_reference(spec, *args, reference_rng)
    assert (fast != reference).mean() < 1e-3
    np.testing.assert_equal(fast_rng.bit_generator.state, reference_rng.bit_generator.state)


def test_render_is_expose_of_transmission() -> None:
    spec, *args = _scene("ellipses")
    a = render(spec, *args, np.random.default_rng(11))
    b = expose(spec, transmission(spec, *args), np.random.default_rng(11))
    assert (a != b).mean() < 1e-3  # the same normals; the noise sd tabulated or computed


def _normals(seed: int, rows: int, nx: int) -> tuple[np.ndarray, int]:
    chains = camera._generator_chains(np.random.default_rng(seed))
    assert chains is not None
    out = np.empty((rows, nx), dtype=np.float32)
    return out, noise_kernels.draw_normals(out, chains)


def test_the_compiled_ziggurat_is_numpys() -> None:
    """Fed the 32-bit draws NumPy's PCG64 gives ``standard_normal(float32)`` (the low half of
    each word first), ``_ziggurat`` returns NumPy's normals, wedges and tails included."""
    n = 300_000
    words = np.random.default_rng(21).bit_generator.random_raw(n // 2 + 10_000)
    halves = np.ascontiguousarray(words).view(np.uint32)  # little-endian: low half first
    expected = np.random.default_rng(21).standard_normal(n, dtype=np.float32)
    got, p = np.empty(n, dtype=np.float32), 0
    for i in range(n):
        got[i], p = noise_kernels._ziggurat(-1, halves, p, halves.size)
    np.testing.assert_array_equal(got.view(np.uint32), expected.view(np.uint32))
    assert (np.abs(expected) > noise_kernels._R_F).sum() > 30  # the tail was exercised
    # out of draws: -1, whatever the path
    assert noise_kernels._ziggurat(-1, halves, 5, 5)[1] == -1
    rejected = ((halves >> 9) & 0x7FFFFF) >= noise_kernels._KI[halves & 0xFF]
    wedge = int(halves[rejected & ((halves & 0xFF) != 0)][0])  # needs one more draw
    tail = int(halves[rejected & ((halves & 0xFF) == 0)][0])  # needs two more
    assert noise_kernels._ziggurat(wedge, halves, 0, 0)[1] == -1
    assert noise_kernels._ziggurat(tail, halves, 0, 1)[1] == -1


def _numpys_first_step(draws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """NumPy's float32 ziggurat's first try on each draw: its value, and whether it is kept."""
    r = draws.astype(np.int64)
    rabs, idx = (r >> 9) & 0x7FFFFF, r & 0xFF
    value = rabs.astype(np.float32) * noise_kernels._WI[idx]
    return np.where((r >> 8) & 1, -value, value).astype(np.float32), rabs < noise_kernels._KI[idx]


@pytest.mark.parametrize("gathers", [True, False])
@pytest.mark.parametrize(("a", "b"), [(0, 640), (3, 620), (5, 12), (7, 7)])
def test_the_first_tries_are_the_ziggurats_first_step(gathers: bool, a: int, b: int) -> None:
    """``_first_tries`` (eight at a time with AVX2 gathers where numba compiles for AVX2, as
    here if ``AVX2_GATHERS``) and ``_first_tries_one_by_one`` on draws [a, b): the first step
    of NumPy's float32 ziggurat bit for bit; ``_collect`` finds the rejected ones."""
    halves = np.random.default_rng(22).integers(0, 2**32, 700, dtype=np.uint64).astype(np.uint32)
    values = np.full(700, np.nan, dtype=np.float32)
    flags = np.full(708, 7, dtype=np.uint8)
    tries = noise_kernels._first_tries if gathers else noise_kernels._first_tries_one_by_one
    tries(halves, values, flags, a, b)
    value, kept = _numpys_first_step(halves[a:b])
    np.testing.assert_array_equal(values[a:b].view(np.uint32), value.view(np.uint32))
    np.testing.assert_array_equal(flags[a:b], kept.astype(np.uint8))
    assert np.isnan(values[:a]).all() and np.isnan(values[b:]).all()  # nothing else written
    assert (flags[:a] == 7).all() and (flags[b:] == 7).all()
    rejects = np.full(b - a + 1, -1, dtype=np.int64)
    count = noise_kernels._collect(flags, a, b, rejects, 0)
    np.testing.assert_array_equal(rejects[:count], a + np.flatnonzero(~kept))
    if b - a > 600:
        assert count > 0  # there were rejected draws to find


def test_compiled_normals_have_numpys_law() -> None:
    """NumPy's float32 ziggurat, pixel by pixel: the law of ``standard_normal(float32)``."""
    z, _ = _normals(5, 6250, 640)
    z = z.ravel().astype(np.float64)  # 4 000 000 normals
    n = z.size
    assert abs(z.mean()) < 5 / np.sqrt(n)
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2 / n)
    assert stats.kstest(z, "norm").statistic < 1.95 / np.sqrt(n)  # α = 1e-4
    # 400 equiprobable bins: sensitive to the wedges and the tail of the ziggurat; handing out
    # rejected first tries as they are gives 635 here
    edges = stats.norm.ppf(np.linspace(0.0, 1.0, 401))
    counts, _ = np.histogram(z, edges)
    chi2 = ((counts - n / 400) ** 2 / (n / 400)).sum()
    assert chi2 < 399 + 5 * np.sqrt(2 * 399), chi2
    tail = 2 * stats.norm.sf(float(noise_kernels._R_F)) * n  # beyond the ziggurat's last layer
    assert abs((np.abs(z) > noise_kernels._R_F).sum() - tail) < 5 * np.sqrt(tail)
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 5 / np.sqrt(n)
    numpy = np.random.default_rng(6).standard_normal(n, dtype=np.float32).astype(np.float64)
    assert stats.ks_2samp(z, numpy).statistic < 1.95 * np.sqrt(2 / n)


def test_compiled_normals_advance_the_generator_past_the_words_they_use() -> None:
    z, words = _normals(8, 480, 640)
    rng = np.random.default_rng(8)
    rng.bit_generator.random_raw(words)
    assert 480 * 320 < words < 480 * 340  # half a word a normal, and the rejections' draws
    # the chains' first word is the generator's next output: the stream continues there
    follow = camera._generator_chains(rng)
    assert follow is not None
    again = np.empty((1, 640), dtype=np.float32)
    noise_kernels.draw_normals(again, follow)
    assert not np.array_equal(again[0], z[0])
    # render leaves rng as random_raw(words) would, NumPy's buffered 32-bit half included
    rng = np.random.default_rng(9)
    rng.integers(0, 2**32, dtype=np.uint32)  # buffers a half
    before = rng.bit_generator.state
    frame = render(CAMERA, *_scene("discs")[1:], rng)
    after = rng.bit_generator.state
    assert after["has_uint32"] == before["has_uint32"] == 1
    assert after["uinteger"] == before["uinteger"]
    replay = np.random.default_rng(9)
    replay.integers(0, 2**32, dtype=np.uint32)
    np.testing.assert_array_equal(render(CAMERA, *_scene("discs")[1:], replay), frame)
    assert replay.bit_generator.state == after
    assert not np.array_equal(render(CAMERA, *_scene("discs")[1:], rng), frame)


@pytest.mark.parametrize("mean_electrons", [600.0, 1200.0, 12000.0])
def test_shot_noise_has_the_poisson_law(mean_electrons: float) -> None:
    """12-bit frames of a flat field against exact Poisson + read noise, on either side of
    POISSON_EXACT_BELOW: the Gaussian law above it is within 0.0016 (Kolmogorov distance)."""
    spec = CameraSpec(
        bit_depth=12,
        illumination_nonuniformity=0.0,
        illumination_electrons_per_s=mean_electrons / CAMERA.exposure_s,
    )
    frame = expose(spec, np.ones(spec.shape), np.random.default_rng(4)).ravel().astype(float)
    draw = np.random.default_rng(5)
    electrons = draw.poisson(mean_electrons, frame.size) + spec.read_noise_electrons * (
        draw.standard_normal(frame.size)
    )
    exact = np.clip(np.rint(spec.gain * electrons), 0, spec.max_adu)
    assert stats.ks_2samp(frame, exact).statistic < 0.0016 + 1.95 * np.sqrt(2 / frame.size)
    variance = (mean_electrons + spec.read_noise_electrons**2) * spec.gain**2 + 1 / 12
    assert frame.var() == pytest.approx(variance, rel=0.02)


def test_inputs_the_fast_path_does_not_take_go_to_the_reference() -> None:
    with pytest.raises(ValueError, match="NaN"):
        render(CAMERA, [[np.nan, 3.0]], RADIUS, [], [], [], np.random.default_rng(0))
    with pytest.raises(ValueError):  # three centres, two semi-axes: zip(strict=True)
        transmission(CAMERA, [], RADIUS, np.zeros((3, 2)), np.ones((2, 2)), np.zeros(3))
    assert camera._bodies([[1.0, 1.0]], -2.5, [], [], []) is None
    assert camera._bodies([[1.0, 1.0]], [2.5, 2.5], [], [], []) is None
    bodies = camera._bodies([[1.0, 1.0], [2.0, 2.0]], 2.5, [[5.0, 5.0]], [[4.0, 3.0]], 0.5)
    assert bodies is not None and bodies[1].tolist() == [2.5, 2.5] and bodies[4].tolist() == [0.5]


def test_expose_of_a_foreign_image_falls_back_to_the_reference() -> None:
    image = np.ones(CAMERA.shape, dtype=np.float32)  # not float64: the reference path
    a = expose(CAMERA, image, np.random.default_rng(2))
    b = expose_reference(CAMERA, image, np.random.default_rng(2))
    np.testing.assert_array_equal(a, b)


def test_benchmark_script_prints_its_table() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "camera_bench.py"), "--repeats", "3"],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("machine: ")
    rows = [line.split() for line in lines if line.startswith(("exp1", "exp2"))]
    assert [row[0] for row in rows] == ["exp1", "exp2"]
    assert all(row[-1].endswith("×") and float(row[-1][:-1]) > 1.0 for row in rows)
    verdict = lines[-1]
    assert verdict.startswith("target ≤ 2 ms per frame")
    assert ": met (" in verdict or ": NOT met (" in verdict
