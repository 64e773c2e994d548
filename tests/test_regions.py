"""Dynamic regions (9)–(15) and the reference velocity (34): gradients, interior, scaling."""

from __future__ import annotations

import numpy as np
import pytest

from microhands.control.region_scaling import (
    ConstantScaling,
    PiecewisePolynomialScaling,
    UserScaling,
    inverse_scaling,
)
from microhands.control.region_shapes import (
    Circle,
    Ellipse,
    Intersection,
    Rectangle,
    Region,
    Ring,
    UserRegion,
)
from microhands.control.regions import DynamicRegion, ReferencePoint

HALF_PLANE_NORMAL = np.array([0.6, -0.8])
HALF_PLANE_OFFSET = 2.0


def _half_plane() -> UserRegion:
    """``n·ΔX − c ≤ 0`` with a unit normal n."""
    return UserRegion(
        function=lambda p: (p @ HALF_PLANE_NORMAL - HALF_PLANE_OFFSET)[:, None],
        gradient=lambda p: np.broadcast_to(HALF_PLANE_NORMAL, (p.shape[0], 1, 2)).copy(),
        n_constraints=1,
    )


SHAPES: dict[str, Region] = {
    "ellipse": Ellipse(a1_um=8.0, a2_um=4.0),
    "rectangle": Rectangle(b1_um=6.0, b2_um=3.0),
    "ring": Ring(outer_radius_um=9.0, inner_radius_um=4.0),
    "circle": Circle(radius_um=10.5),
    "circle+rectangle": Intersection(
        parts=(Circle(radius_um=7.0), Rectangle(b1_um=10.0, b2_um=3.0))
    ),
    "half-plane": _half_plane(),
}

# A scaled, shifted, FOV-attached region, so that ΔX differs from x.
SCALING = ConstantScaling(sx=1.3, sy=0.7)
REFERENCE = ReferencePoint(position_um=(4.0, -2.0), frame="fov", velocity_um_s=(0.3, 0.1))
TIME_S = 1.7
Z_UM = np.array([10.0, 5.0])
Z_VELOCITY = np.array([0.5, -0.2])


def _region(shape: Region, seed: int) -> DynamicRegion:
    rng = np.random.default_rng(seed)
    strengths = tuple(rng.uniform(0.5, 2.0, shape.n_constraints) * 1e-6)
    return DynamicRegion(
        shape=shape, scaling=SCALING, reference=REFERENCE, strengths=strengths, beta=4
    )


def _x_from_delta(delta_X: np.ndarray) -> np.ndarray:
    """Invert (9) for the test region: x = x_o + S ΔX."""
    x_o = REFERENCE.position(TIME_S, Z_UM)
    return x_o + SCALING.value(TIME_S) * delta_X


def _random_points(shape: Region, seed: int, *, outside: bool, n: int = 400) -> np.ndarray:
    """Random ΔX clearly outside (some h_l > 1) or strictly inside (all h_l < −0.1)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-15.0, 15.0, (n, 2))
    h, _ = shape.constraints(p)
    keep = np.max(h, axis=1) > 1.0 if outside else np.max(h, axis=1) < -0.1
    assert keep.sum() >= 20, "too few sample points; widen the box"
    return p[keep]


@pytest.mark.parametrize("name", SHAPES)
def test_region_error_is_gradient_of_potential(name: str) -> None:
    shape = SHAPES[name]
    region = _region(shape, seed=1)
    delta = _random_points(shape, seed=2, outside=True)

    def potential(d: np.ndarray) -> np.ndarray:
        return region.evaluate(TIME_S, _x_from_delta(d), Z_UM, Z_VELOCITY).potential

    ev = region.evaluate(TIME_S, _x_from_delta(delta), Z_UM, Z_VELOCITY)
    np.testing.assert_allclose(ev.delta_X, delta, rtol=1e-12, atol=1e-12)
    assert np.all(ev.potential > 0)
    step = 1e-5 * (1.0 + np.abs(delta))
    fd = np.empty_like(delta)
    for axis in range(2):
        e = np.zeros_like(delta)
        e[:, axis] = step[:, axis]
        fd[:, axis] = (potential(delta + e) - potential(delta - e)) / (2 * step[:, axis])
    scale = np.linalg.norm(ev.region_error, axis=1, keepdims=True)
    np.testing.assert_allclose(ev.region_error / scale, fd / scale, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ev.error_norm, scale[:, 0], rtol=1e-14)


@pytest.mark.parametrize("name", SHAPES)
def test_constraint_gradient_matches_finite_differences(name: str) -> None:
    shape = SHAPES[name]
    p = np.random.default_rng(3).uniform(-15.0, 15.0, (50, 2))
    h, grad = shape.constraints(p)
    assert h.shape == (50, shape.n_constraints)
    assert grad.shape == (50, shape.n_constraints, 2)
    step = 1e-6
    for axis in range(2):
        e = np.zeros(2)
        e[axis] = step
        fd = (shape.constraints(p + e)[0] - shape.constraints(p - e)[0]) / (2 * step)
        np.testing.assert_allclose(grad[:, :, axis], fd, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("name", SHAPES)
def test_no_potential_and_no_error_strictly_inside(name: str) -> None:
    shape = SHAPES[name]
    region = _region(shape, seed=4)
    delta = _random_points(shape, seed=5, outside=False)
    ev = region.evaluate(TIME_S, _x_from_delta(delta), Z_UM, Z_VELOCITY)
    assert np.all(ev.inside)
    assert np.all(ev.potential == 0.0)
    assert np.all(ev.region_error == 0.0)
    outside = _random_points(shape, seed=6, outside=True)
    ev_out = region.evaluate(TIME_S, _x_from_delta(outside), Z_UM, Z_VELOCITY)
    assert not np.any(ev_out.inside)
    assert np.all(ev_out.error_norm > 0)


def test_strengths_weight_each_constraint() -> None:
    """Q of an intersection is the λ-weighted sum of its parts' potentials (14)."""
    circle, rect = Circle(radius_um=7.0), Rectangle(b1_um=10.0, b2_um=3.0)
    both = Intersection(parts=(circle, rect))
    ref = ReferencePoint(position_um=(0.0, 0.0))
    x = np.random.default_rng(7).uniform(-15.0, 15.0, (30, 2))
    zero = np.zeros(2)
    total = DynamicRegion(shape=both, reference=ref, strengths=(2.0, 3.0, 5.0)).evaluate(
        0.0, x, zero, zero
    )
    parts = [
        DynamicRegion(shape=circle, reference=ref, strengths=2.0).evaluate(0.0, x, zero, zero),
        DynamicRegion(shape=rect, reference=ref, strengths=(3.0, 5.0)).evaluate(0.0, x, zero, zero),
    ]
    np.testing.assert_allclose(total.potential, sum(p.potential for p in parts), rtol=1e-12)
    np.testing.assert_allclose(total.region_error, sum(p.region_error for p in parts), rtol=1e-12)


def test_reference_point_frames() -> None:
    z, z_dot = np.array([3.0, -1.0]), np.array([0.4, 0.2])
    stage = ReferencePoint(position_um=(1.0, 2.0), velocity_um_s=(0.5, -0.5))
    fov = ReferencePoint(position_um=(1.0, 2.0), frame="fov", velocity_um_s=(0.5, -0.5))
    np.testing.assert_allclose(stage.position(2.0, z), [2.0, 1.0])
    np.testing.assert_allclose(stage.velocity(z_dot), [0.5, -0.5])
    np.testing.assert_allclose(fov.position(2.0, z), [5.0, 0.0])
    np.testing.assert_allclose(fov.velocity(z_dot), [0.9, -0.3])


ANISOTROPIC = UserScaling(
    function=lambda t: np.array([1.0 + 0.5 * np.sin(t), 2.0 + 0.1 * t**2]),
    derivative_function=lambda t: np.array([0.5 * np.cos(t), 0.2 * t]),
)
SCALINGS = {
    "paper_59": PiecewisePolynomialScaling.paper_59(radius_um=10.5),
    "anisotropic": ANISOTROPIC,
}


@pytest.mark.parametrize("name", SCALINGS)
def test_inverse_scaling_rate_matches_finite_differences(name: str) -> None:
    scaling = SCALINGS[name]
    step = 1e-6
    for t in np.random.default_rng(8).uniform(3.1, 7.9, 20):
        inverse, rate = inverse_scaling(scaling, t)
        np.testing.assert_allclose(inverse, 1.0 / scaling.value(t), rtol=1e-14)
        fd_inverse = inverse_scaling(scaling, t + step)[0] - inverse_scaling(scaling, t - step)[0]
        np.testing.assert_allclose(rate, fd_inverse / (2 * step), rtol=1e-6, atol=1e-9)
        fd_value = (scaling.value(t + step) - scaling.value(t - step)) / (2 * step)
        np.testing.assert_allclose(scaling.derivative(t), fd_value, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("name", SCALINGS)
def test_following_reference_velocity_keeps_delta_X(name: str) -> None:
    """(34): an object moving with ẋ = ẋ_r keeps its ΔX while the region scales and moves.

    The reference is attached to a FOV that moves as z(t) = z0 + v t, and drifts in it.
    RK4 with dt = 1 ms over 4.6 s; the drift of ΔX must be at integration-error level.
    """
    region = DynamicRegion(
        shape=Circle(radius_um=10.5),
        scaling=SCALINGS[name],
        reference=ReferencePoint(position_um=(24.0, 18.0), frame="fov", velocity_um_s=(0.2, -0.1)),
    )
    z0, v = np.array([15.8, 24.3]), np.array([1.5, -0.8])

    def evaluate(t: float, x: np.ndarray):
        return region.evaluate(t, x, z0 + v * t, v)

    rng = np.random.default_rng(9)
    t0, t1, dt = 3.2, 7.8, 1e-3
    x = evaluate(t0, np.zeros((6, 2))).reference_um + rng.uniform(-20.0, 20.0, (6, 2))
    delta0 = evaluate(t0, x).delta_X
    t = t0
    for _ in range(round((t1 - t0) / dt)):
        k1 = evaluate(t, x).xr_dot
        k2 = evaluate(t + dt / 2, x + dt / 2 * k1).xr_dot
        k3 = evaluate(t + dt / 2, x + dt / 2 * k2).xr_dot
        k4 = evaluate(t + dt, x + dt * k3).xr_dot
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
    end = evaluate(t, x)
    moved = np.abs(x - evaluate(t0, x).reference_um).max()
    assert moved > 1.0  # the objects really travelled with the region
    np.testing.assert_allclose(end.delta_X, delta0, rtol=0, atol=1e-9)


def test_paper_59_end_values_and_continuity() -> None:
    R = 10.5
    scaling = PiecewisePolynomialScaling.paper_59(radius_um=R)
    s = lambda t: scaling.value(t)[0]  # noqa: E731
    ds = lambda t: scaling.derivative(t)[0]  # noqa: E731
    for t in (-1.0, 0.0, 3.0):
        assert R * s(t) == pytest.approx(7 * R / 6, rel=1e-14)
    for t in (8.0, 9.0, 100.0):
        assert R * s(t) == pytest.approx(5 * R / 6, rel=1e-14)
    eps = 1e-9
    for tb in (3.0, 8.0):
        assert abs(s(tb + eps) - s(tb - eps)) < 1e-12
        assert abs(ds(tb + eps) - ds(tb - eps)) < 1e-8
        assert abs(ds(tb)) < 1e-12
    grid = np.linspace(3.0, 8.0, 501)
    values = np.array([s(t) for t in grid])
    assert np.all(np.diff(values) < 0)
    # The physical radius of the paired circle is R s(t): a point there lies on the boundary.
    region = DynamicRegion(
        shape=Circle(radius_um=R), scaling=scaling, reference=ReferencePoint(position_um=(0, 0))
    )
    zero = np.zeros(2)
    for t in (0.0, 5.0, 10.0):
        ev = region.evaluate(t, np.array([[R * s(t), 0.0], [0.0, -R * s(t)]]), zero, zero)
        np.testing.assert_allclose(ev.constraint_values, 0.0, atol=1e-12 * R * R)


def test_non_positive_scaling_raises() -> None:
    with pytest.raises(ValueError, match="sx"):
        ConstantScaling(sx=0.0)
    with pytest.raises(ValueError, match="sy"):
        ConstantScaling(sy=-1.0)
    falling = PiecewisePolynomialScaling(breakpoints_s=(1.0,), coefficients=((1.0,), (1.0, -1.0)))
    region = DynamicRegion(
        shape=Circle(radius_um=1.0), scaling=falling, reference=ReferencePoint(position_um=(0, 0))
    )
    x, zero = np.zeros((3, 2)), np.zeros(2)
    region.evaluate(1.5, x, zero, zero)  # s = 0.5: fine
    with pytest.raises(ValueError, match="> 0"):
        region.evaluate(2.0, x, zero, zero)  # s = 0
    with pytest.raises(ValueError, match="> 0"):
        region.evaluate(2.5, x, zero, zero)  # s < 0
    user = UserScaling(function=lambda t: (1.0, -t), derivative_function=lambda t: (0.0, -1.0))
    with pytest.raises(ValueError, match="> 0"):
        inverse_scaling(user, 1.0)


@pytest.mark.parametrize(
    "build",
    [
        lambda: Circle(radius_um=-1.0),
        lambda: Circle(radius_um=float("nan")),
        lambda: Ellipse(a1_um=0.0, a2_um=1.0),
        lambda: Rectangle(b1_um=1.0, b2_um=-2.0),
        lambda: Ring(outer_radius_um=3.0, inner_radius_um=3.0),
        lambda: Ring(outer_radius_um=3.0, inner_radius_um=4.0),
        lambda: Ring(outer_radius_um=3.0, inner_radius_um=-1.0),
        lambda: Intersection(parts=()),
        lambda: UserRegion(function=np.sum, gradient=np.sum, n_constraints=0),
        lambda: ReferencePoint(position_um=(0.0, 0.0), frame="camera"),
        lambda: PiecewisePolynomialScaling(breakpoints_s=(2.0, 1.0), coefficients=((1,),) * 3),
        lambda: PiecewisePolynomialScaling(breakpoints_s=(1.0,), coefficients=((1.0,),)),
        lambda: PiecewisePolynomialScaling.paper_59(radius_um=0.0),
        lambda: _dynamic(beta=2),
        lambda: _dynamic(beta=4.0),
        lambda: _dynamic(beta=True),
        lambda: _dynamic(strengths=(1.0, 2.0)),
        lambda: _dynamic(strengths=-1.0),
    ],
)
def test_invalid_parameters_raise(build) -> None:
    with pytest.raises(ValueError):
        build()


def _dynamic(**kw) -> DynamicRegion:
    return DynamicRegion(
        shape=Circle(radius_um=1.0), reference=ReferencePoint(position_um=(0, 0)), **kw
    )


def test_user_region_with_wrong_shapes_raises() -> None:
    bad = UserRegion(function=lambda p: p[:, 0], gradient=lambda p: p[:, None, :], n_constraints=1)
    with pytest.raises(ValueError, match="UserRegion"):
        bad.constraints(np.zeros((4, 2)))
