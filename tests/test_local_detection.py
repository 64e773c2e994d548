"""Detection near known bodies (the live loop's fast path) against whole-frame detection and the
truth, and the exact re-expression of the background on a window."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microhands.scenario import load_scenario
from microhands.vision.background import Background, fit_background
from microhands.vision.camera import CameraSpec, render
from microhands.vision.detection import DetectorSpec, detect, detect_window, search_window
from microhands.vision.local_detection import detect_near, objects_apart

EXP1 = Path(__file__).resolve().parents[1] / "src" / "microhands" / "scenarios" / "exp1.yaml"


@pytest.fixture(scope="module")
def scene():
    setup = load_scenario(EXP1).to_setup()
    layout, rig = setup.layout, setup.rig
    camera = CameraSpec(fov_um=rig.fov_um)
    detector = DetectorSpec(pixel_size_um=camera.pixel_size_um, bead_radius_um=rig.bead.radius_um)
    z = np.asarray(rig.stage.initial_position_um)
    axes = np.array([o.semi_axes_um for o in layout.objects], dtype=float)
    return layout, rig, camera, detector, z, axes


def _nearest_error(found: np.ndarray, true: np.ndarray) -> np.ndarray:
    return np.linalg.norm(found[:, None] - true[None], axis=2).min(axis=0)


def test_detection_near_the_last_positions_matches_the_whole_frame_and_the_truth(scene) -> None:
    layout, rig, camera, detector, z, axes = scene
    rng = np.random.default_rng(7)
    scale = np.asarray(camera.pixel_size_um)
    background = None
    for _ in range(12):
        shift = rng.normal(0.0, 0.5, 2)
        beads = layout.fingertip_position_um - z + shift + rng.normal(0.0, 0.05, (8, 2))
        objects = layout.object_position_um - z + shift
        image = render(camera, beads, rig.bead.radius_um, objects, axes, layout.object_angle_rad,
                       rng)  # fmt: skip
        background = background or fit_background(image, detector.background_block_px)
        full = detect(image, detector, background).to_fov_um(camera)
        moved = 0.7  # µm since the last frame, inside the 1 µm margin
        last_beads = (beads + rng.normal(0, moved / 2**0.5, beads.shape)) / scale - 0.5
        last_objects = (objects + moved * np.array([0.6, -0.8])) / scale - 0.5
        near = detect_near(image, detector, background, last_beads, last_objects, np.zeros(2),
                           axes / scale.min(), 1.0 / scale.min()).to_fov_um(camera)  # fmt: skip
        assert len(near.bead_position_um) == 8 and len(near.object_position_um) == 2
        # the same measurement as the whole-frame detector, to a nanometre
        assert _nearest_error(near.bead_position_um, full.bead_position_um).max() < 1e-3
        assert _nearest_error(near.object_position_um, full.object_position_um).max() < 1e-3
        # and as close to the truth: a small fraction of a 75 nm pixel
        assert _nearest_error(near.bead_position_um, beads).max() < 0.02
        assert _nearest_error(near.object_position_um, objects).max() < 0.03


def test_a_bead_farther_than_the_margin_is_not_found_and_the_margin_is_bounded(scene) -> None:
    layout, rig, camera, detector, z, axes = scene
    rng = np.random.default_rng(3)
    scale = np.asarray(camera.pixel_size_um)
    beads = layout.fingertip_position_um - z
    objects = layout.object_position_um - z
    image = render(camera, beads, rig.bead.radius_um, objects, axes, layout.object_angle_rad, rng)
    background = fit_background(image)
    # one bead's last position far away from any bead, in empty medium: nothing is made up
    last = beads.copy()
    last[0] = [24.0, 33.0]
    near = detect_near(image, detector, background, last / scale - 0.5, objects / scale - 0.5,
                       np.zeros(2), axes / scale.min(), 1.0 / scale.min())  # fmt: skip
    assert len(near.bead_positions_px) == 7
    with pytest.raises(ValueError, match="margin_px"):
        detect_near(image, detector, background, last / scale - 0.5, objects / scale - 0.5,
                    np.zeros(2), axes / scale.min(), 0.6 * detector.bead_radius_px)  # fmt: skip


def test_objects_apart_tells_when_the_grown_ellipses_may_meet() -> None:
    axes = np.array([[10.0, 5.0], [10.0, 5.0]])
    assert objects_apart(np.array([[0.0, 0.0], [30.0, 0.0]]), axes, 2.0)
    assert not objects_apart(np.array([[0.0, 0.0], [23.0, 0.0]]), axes, 2.0)
    assert objects_apart(np.array([[0.0, 0.0]]), axes[:1], 2.0)


def test_the_background_on_a_window_is_the_same_surface() -> None:
    whole = Background((1.0, 0.1, -0.2, 0.05, 0.03, -0.04), (480, 640))
    part = whole.cropped(100, 64, (200, 300))
    np.testing.assert_allclose(part.full(), whole.full()[100:300, 64:364], atol=2e-6)


def test_the_search_window_holds_every_body_with_an_even_corner(scene) -> None:
    layout, rig, camera, detector, z, axes = scene
    rows, cols = search_window(np.array([[101.3, 50.7], [300.2, 200.9]]), np.array([10.0, 20.0]),
                               (480, 640))  # fmt: skip
    assert rows.start % 2 == 0 and cols.start % 2 == 0
    assert rows.start <= 40.7 and rows.stop >= 220.9 and cols.start <= 91.3 and cols.stop >= 320
    rows, cols = search_window(np.array([[700.0, 600.0]]), np.array([5.0]), (480, 640))
    assert rows.stop - rows.start >= 4 and rows.stop <= 480 and cols.stop <= 640
    # a window detection gives the whole frame's positions
    rng = np.random.default_rng(5)
    beads, objects = layout.fingertip_position_um - z, layout.object_position_um - z
    image = render(camera, beads, rig.bead.radius_um, objects, axes, layout.object_angle_rad, rng)
    background = fit_background(image)
    full = detect(image, detector, background)
    window = detect_window(image, (slice(100, 400), slice(0, 640)), detector, background)
    assert _nearest_error(window.bead_positions_px, full.bead_positions_px).max() < 1e-6


def _dark_moments_in_the_square(image, surface, centre, angle, axes, margin, threshold, beads,
                                bead_r):  # fmt: skip
    """The kernel's definition over its whole bounding square, in NumPy: the dark pixels in the
    grown ellipse, outside every bead's disc; (count, centroid, covariance + 1/12)."""
    (cx, cy), (a, b) = centre, (axes[0] + margin, axes[1] + margin)
    ny, nx = image.shape
    x0, x1 = max(int(cx - a) - 1, 0), min(int(cx + a) + 2, nx)
    y0, y1 = max(int(cy - a) - 1, 0), min(int(cy + a) + 2, ny)
    j, i = np.mgrid[y0:y1, x0:x1].astype(float)
    dx, dy = i - cx, j - cy
    c, s = np.cos(angle), np.sin(angle)
    u, v = dx * c + dy * s, -dx * s + dy * c
    inside = (u / a) ** 2 + (v / b) ** 2 <= 1.0
    dark = image[y0:y1, x0:x1].astype(np.float32) / surface[y0:y1, x0:x1] < threshold
    masked = np.zeros_like(inside)
    for bx, by in beads:
        masked |= (i - bx) ** 2 + (j - by) ** 2 <= bead_r**2
    keep = inside & dark & ~masked
    x, y = i[keep], j[keep]
    count = float(keep.sum())
    if count == 0:
        return np.zeros(6)
    mx, my = x.mean(), y.mean()
    return np.array([count, mx, my, np.mean(x * x) - mx * mx + 1 / 12, np.mean(x * y) - mx * my,
                     np.mean(y * y) - my * my + 1 / 12])  # fmt: skip


def test_the_dark_moments_count_the_pixels_of_the_whole_square() -> None:
    """The kernel tests only the pixels of each row's interval of the grown ellipse (and the
    beads that reach its square): the same pixels as the whole bounding square, on elongated,
    turned, clipped and nearly round ellipses with beads in and around them."""
    from microhands.vision.local_detection import _dark_moments

    rng = np.random.default_rng(7)
    image = rng.integers(0, 4096, size=(240, 320)).astype(np.uint16)
    surface = rng.uniform(1500.0, 2500.0, size=image.shape).astype(np.float32)
    threshold = np.float32(1.2)
    cases = 0
    for _ in range(60):
        centre = rng.uniform([-20.0, -20.0], [340.0, 260.0])
        major = rng.uniform(3.0, 80.0)
        axes = np.array([major, major * rng.uniform(0.15, 1.0)])
        angle = rng.uniform(-np.pi, np.pi)
        margin = rng.uniform(0.0, 8.0)
        beads = centre + rng.uniform(-1.5, 1.5, size=(6, 2)) * major
        out = np.zeros((1, 6))
        _dark_moments(image, surface, centre[None], np.array([angle]), axes[None], margin,
                      threshold, beads, 9.0, out)  # fmt: skip
        expected = _dark_moments_in_the_square(image, surface, centre, angle, axes, margin,
                                               threshold, beads, 9.0)  # fmt: skip
        if expected[0] == 0:
            assert out[0, 0] == 0
            continue
        cases += 1
        assert out[0, 0] == expected[0]  # the same pixels
        np.testing.assert_allclose(out[0, 1:], expected[1:], rtol=1e-9, atol=1e-9)
    assert cases >= 40
