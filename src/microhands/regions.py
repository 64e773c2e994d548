"""Dynamic regions (9)–(15) and the reference velocity (34) of SPEC §4 and §7.

A region is the set ``{ΔX : h_l(ΔX) ≤ 0 for every l}`` in the scaled, shifted coordinates

    ΔX = S⁻¹(t) (x − x_o(t))                                          (9)

with ``S(t) = diag(sx(t), sy(t))`` (13) and reference point ``x_o(t)``. An object at ``x`` has the
potential ``Q = Σ_l (λ_l/β) max(0, h_l)^β`` (14) and the region error
``Δξ = ∂Q/∂ΔX = Σ_l λ_l max(0, h_l)^(β−1) ∇h_l`` (15), both zero inside the region. The reference
velocity ``ẋ_r = ẋ_o − S (d/dt S⁻¹)(x − x_o)`` (34) is the velocity at which an object keeps its
``ΔX``: it follows the region as it moves and scales.

Units: positions µm, time s. ``S`` is dimensionless, so ``ΔX`` and every shape parameter are in
µm and ``h_l`` in µm². Arrays are vectorised over hands: ``H`` points (one per hand) of shape
``(H, 2)``, constraint values ``(H, m)`` and their gradients ``(H, m, 2)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Literal, Protocol, runtime_checkable

import numpy as np
import numpy.polynomial.polynomial as npoly
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _positive(owner: str, name: str, value: float) -> None:
    ok = isinstance(value, Real) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}.{name} must be a finite number > 0 (got {value!r})")


def _points(dX: ArrayLike) -> FloatArray:
    points = np.asarray(dX, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"points must have shape (H, 2) (got {points.shape})")
    return points


def _zero_gradient(points: FloatArray, m: int) -> FloatArray:
    return np.zeros((points.shape[0], m, 2))


# --------------------------------------------------------------------------- region shapes


@runtime_checkable
class Region(Protocol):
    """A region shape: constraints ``h_l(ΔX) ≤ 0``, l = 1..m, and their gradients."""

    @property
    def n_constraints(self) -> int:
        """Number m of constraints."""
        ...

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values ``h`` (H, m) and gradients ``∂h/∂ΔX`` (H, m, 2) at ``dX`` (H, 2)."""
        ...


@dataclass(frozen=True, kw_only=True, slots=True)
class Ellipse:
    """Ellipse (10): ``h = ΔX1²/a1² + ΔX2²/a2² − 1``.

    Parameters
    ----------
    a1_um, a2_um
        Semi-axes along x and y (µm, > 0).
    """

    a1_um: float
    a2_um: float

    def __post_init__(self) -> None:
        _positive("Ellipse", "a1_um", self.a1_um)
        _positive("Ellipse", "a2_um", self.a2_um)

    @property
    def n_constraints(self) -> int:
        """One constraint."""
        return 1

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, 1) and gradients (H, 1, 2); see :class:`Region`."""
        p = _points(dX)
        inv2 = 1.0 / np.array([self.a1_um, self.a2_um]) ** 2
        h = (p * p) @ inv2 - 1.0
        return h[:, None], (2.0 * p * inv2)[:, None, :]


@dataclass(frozen=True, kw_only=True, slots=True)
class Rectangle:
    """Rectangle (11): ``h1 = ΔX1² − b1²``, ``h2 = ΔX2² − b2²``.

    Parameters
    ----------
    b1_um, b2_um
        Half-widths along x and y (µm, > 0).
    """

    b1_um: float
    b2_um: float

    def __post_init__(self) -> None:
        _positive("Rectangle", "b1_um", self.b1_um)
        _positive("Rectangle", "b2_um", self.b2_um)

    @property
    def n_constraints(self) -> int:
        """Two constraints, one per axis."""
        return 2

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, 2) and gradients (H, 2, 2); see :class:`Region`."""
        p = _points(dX)
        h = p * p - np.array([self.b1_um, self.b2_um]) ** 2
        grad = _zero_gradient(p, 2)
        grad[:, 0, 0] = 2.0 * p[:, 0]
        grad[:, 1, 1] = 2.0 * p[:, 1]
        return h, grad


@dataclass(frozen=True, kw_only=True, slots=True)
class Ring:
    """Ring (12): ``h1 = ‖ΔX‖² − r1²`` and ``h2 = r2² − ‖ΔX‖²`` with r1 > r2.

    Parameters
    ----------
    outer_radius_um
        Outer radius r1 (µm).
    inner_radius_um
        Inner radius r2 (µm, 0 < r2 < r1).
    """

    outer_radius_um: float
    inner_radius_um: float

    def __post_init__(self) -> None:
        _positive("Ring", "outer_radius_um", self.outer_radius_um)
        _positive("Ring", "inner_radius_um", self.inner_radius_um)
        if self.inner_radius_um >= self.outer_radius_um:
            raise ValueError(
                f"Ring.inner_radius_um must be < outer_radius_um "
                f"(got {self.inner_radius_um!r} >= {self.outer_radius_um!r})"
            )

    @property
    def n_constraints(self) -> int:
        """Two constraints: outside the inner circle, inside the outer one."""
        return 2

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, 2) and gradients (H, 2, 2); see :class:`Region`."""
        p = _points(dX)
        rho2 = np.sum(p * p, axis=1)
        h = np.stack([rho2 - self.outer_radius_um**2, self.inner_radius_um**2 - rho2], axis=1)
        grad = np.stack([2.0 * p, -2.0 * p], axis=1)
        return h, grad


@dataclass(frozen=True, kw_only=True, slots=True)
class Circle:
    """Circle (58): ``h = ‖ΔX‖² − R²``.

    Parameters
    ----------
    radius_um
        Radius R (µm, > 0).
    """

    radius_um: float

    def __post_init__(self) -> None:
        _positive("Circle", "radius_um", self.radius_um)

    @property
    def n_constraints(self) -> int:
        """One constraint."""
        return 1

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, 1) and gradients (H, 1, 2); see :class:`Region`."""
        p = _points(dX)
        h = np.sum(p * p, axis=1) - self.radius_um**2
        return h[:, None], (2.0 * p)[:, None, :]


@dataclass(frozen=True, kw_only=True, slots=True)
class Intersection:
    """Intersection of regions: their constraints concatenated in the order of ``parts``.

    Parameters
    ----------
    parts
        The regions to intersect (at least one), all in the same ``ΔX`` coordinates.
    """

    parts: tuple[Region, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "parts", tuple(self.parts))
        if not self.parts:
            raise ValueError("Intersection.parts must contain at least one region")
        for i, part in enumerate(self.parts):
            if not isinstance(part, Region):
                raise ValueError(f"Intersection.parts[{i}] is not a region (got {part!r})")

    @property
    def n_constraints(self) -> int:
        """Sum of the parts' constraint counts."""
        return sum(part.n_constraints for part in self.parts)

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, m) and gradients (H, m, 2) of all parts; see :class:`Region`."""
        p = _points(dX)
        values, grads = zip(*(part.constraints(p) for part in self.parts), strict=True)
        return np.concatenate(values, axis=1), np.concatenate(grads, axis=1)


@dataclass(frozen=True, kw_only=True, slots=True)
class UserRegion:
    """A region given by user functions.

    Parameters
    ----------
    function
        ``h(dX)``: maps ΔX (H, 2) in µm to constraint values (H, m); the region is ``h ≤ 0``.
    gradient
        ``∂h/∂ΔX(dX)``: maps ΔX (H, 2) to gradients (H, m, 2).
    n_constraints
        m (≥ 1); the returned shapes are checked against it.
    """

    function: Callable[[FloatArray], ArrayLike]
    gradient: Callable[[FloatArray], ArrayLike]
    n_constraints: int

    def __post_init__(self) -> None:
        if not callable(self.function) or not callable(self.gradient):
            raise ValueError("UserRegion.function and UserRegion.gradient must be callable")
        m = self.n_constraints
        if isinstance(m, bool) or not isinstance(m, Integral) or m < 1:
            raise ValueError(f"UserRegion.n_constraints must be an integer >= 1 (got {m!r})")

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, m) and gradients (H, m, 2) from the user functions."""
        p = _points(dX)
        shape = (p.shape[0], self.n_constraints)
        h = np.asarray(self.function(p), dtype=float)
        grad = np.asarray(self.gradient(p), dtype=float)
        if h.shape != shape or grad.shape != (*shape, 2):
            raise ValueError(
                f"UserRegion: expected h of shape {shape} and gradient of shape {(*shape, 2)} "
                f"(got {h.shape} and {grad.shape})"
            )
        return h, grad


# --------------------------------------------------------------------------- scaling S(t)


@runtime_checkable
class Scaling(Protocol):
    """Scaling ``S(t) = diag(sx(t), sy(t))`` (13), dimensionless and positive."""

    def value(self, time_s: float) -> FloatArray:
        """Diagonal ``(sx, sy)`` of S at ``time_s``, shape (2,)."""
        ...

    def derivative(self, time_s: float) -> FloatArray:
        """Diagonal ``(ṡx, ṡy)`` of dS/dt at ``time_s`` (1/s), shape (2,)."""
        ...


@dataclass(frozen=True, kw_only=True, slots=True)
class ConstantScaling:
    """Constant scaling ``S = diag(sx, sy)``.

    Parameters
    ----------
    sx, sy
        Diagonal entries (> 0); the default is the identity.
    """

    sx: float = 1.0
    sy: float = 1.0

    def __post_init__(self) -> None:
        _positive("ConstantScaling", "sx", self.sx)
        _positive("ConstantScaling", "sy", self.sy)

    def value(self, time_s: float) -> FloatArray:
        """``(sx, sy)``."""
        return np.array([self.sx, self.sy], dtype=float)

    def derivative(self, time_s: float) -> FloatArray:
        """Zero."""
        return np.zeros(2)


@dataclass(frozen=True, kw_only=True, slots=True)
class PiecewisePolynomialScaling:
    """Isotropic piecewise-polynomial scaling ``sx(t) = sy(t) = p_i(t − τ_i)``.

    With breakpoints ``t_0 < t_1 < … < t_{P−1}`` there are ``P + 1`` pieces: piece 0 for
    ``t < t_0``, piece i for ``t_{i−1} ≤ t < t_i`` and piece P for ``t ≥ t_{P−1}``. Piece i is a
    polynomial in the time since its left breakpoint, ``τ_i = t_{i−1}`` (the first piece, which
    has none, uses ``τ_0 = t_0``; with no breakpoints there is one piece and ``τ_0 = 0``). Its
    coefficients are in increasing powers, as in :mod:`numpy.polynomial`. Continuity across
    breakpoints is the caller's business (see :meth:`paper_59`); the derivative is analytic.

    Parameters
    ----------
    breakpoints_s
        Strictly increasing breakpoints (s).
    coefficients
        One coefficient tuple per piece, ``len(breakpoints_s) + 1`` of them.
    """

    breakpoints_s: tuple[float, ...]
    coefficients: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        breaks = tuple(float(b) for b in self.breakpoints_s)
        coeffs = tuple(tuple(float(c) for c in piece) for piece in self.coefficients)
        object.__setattr__(self, "breakpoints_s", breaks)
        object.__setattr__(self, "coefficients", coeffs)
        name = "PiecewisePolynomialScaling"
        if not all(math.isfinite(b) for b in breaks) or any(np.diff(breaks) <= 0):
            raise ValueError(f"{name}.breakpoints_s must be finite, strictly increasing")
        if len(coeffs) != len(breaks) + 1:
            raise ValueError(
                f"{name}.coefficients needs len(breakpoints_s) + 1 = {len(breaks) + 1} pieces "
                f"(got {len(coeffs)})"
            )
        if any(not piece or not all(math.isfinite(c) for c in piece) for piece in coeffs):
            raise ValueError(f"{name}.coefficients: every piece needs finite coefficients")

    @classmethod
    def paper_59(cls, radius_um: float) -> PiecewisePolynomialScaling:
        """The shrinking circle of the paper's experiment 2, (59), as a dimensionless factor.

        (59) gives ``s = 7R/6`` (t ≤ 3 s), ``7R/6 + 2R(t−3)³/375 − R(t−3)²/25`` (3 < t < 8),
        ``5R/6`` (t ≥ 8). Since the circle (58) already contains R, (59) is read as the
        *physical radius* (SPEC §10, Interpretation), and this returns the factor (59)/R:
        ``s(t) = 7/6 + 2(t−3)³/375 − (t−3)²/25``, going 7/6 → 5/6 with ``s`` and ``ṡ``
        continuous at 3 s and 8 s. Paired with ``Circle(radius_um=R)`` the region's radius is
        ``R·s(t)``: 7R/6 → 5R/6. R cancels in the factor; ``radius_um`` is only validated, so
        that the call names the circle it goes with.

        Parameters
        ----------
        radius_um
            R of the paired circle (µm, > 0).
        """
        _positive("PiecewisePolynomialScaling.paper_59", "radius_um", radius_um)
        return cls(
            breakpoints_s=(3.0, 8.0),
            coefficients=((7 / 6,), (7 / 6, 0.0, -1 / 25, 2 / 375), (5 / 6,)),
        )

    def _piece(self, time_s: float) -> tuple[float, tuple[float, ...]]:
        i = int(np.searchsorted(self.breakpoints_s, time_s, side="right"))
        origin = self.breakpoints_s[max(i - 1, 0)] if self.breakpoints_s else 0.0
        return time_s - origin, self.coefficients[i]

    def value(self, time_s: float) -> FloatArray:
        """``(s(t), s(t))``."""
        tau, coeffs = self._piece(time_s)
        return np.full(2, npoly.polyval(tau, coeffs))

    def derivative(self, time_s: float) -> FloatArray:
        """``(ṡ(t), ṡ(t))`` (1/s), from the differentiated piece."""
        tau, coeffs = self._piece(time_s)
        return np.full(2, npoly.polyval(tau, npoly.polyder(coeffs)))


@dataclass(frozen=True, kw_only=True, slots=True)
class UserScaling:
    """Scaling from user functions of time.

    Parameters
    ----------
    function
        ``t ↦ (sx, sy)`` (a scalar is used for both axes).
    derivative_function
        ``t ↦ (ṡx, ṡy)`` in 1/s (a scalar is used for both axes), the exact time derivative.
    """

    function: Callable[[float], ArrayLike]
    derivative_function: Callable[[float], ArrayLike]

    def __post_init__(self) -> None:
        if not callable(self.function) or not callable(self.derivative_function):
            raise ValueError("UserScaling.function and derivative_function must be callable")

    def value(self, time_s: float) -> FloatArray:
        """``function(time_s)`` as a (2,) array."""
        return _diagonal(self.function(time_s), "UserScaling.function")

    def derivative(self, time_s: float) -> FloatArray:
        """``derivative_function(time_s)`` as a (2,) array."""
        return _diagonal(self.derivative_function(time_s), "UserScaling.derivative_function")


def _diagonal(value: ArrayLike, what: str) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if arr.shape not in ((), (1,), (2,)):
        raise ValueError(f"{what} must give a scalar or shape (2,) (got {arr.shape})")
    return np.broadcast_to(arr, (2,)).copy()


def scaling_state(scaling: Scaling, time_s: float) -> tuple[FloatArray, FloatArray]:
    """Checked diagonals of S and dS/dt at ``time_s``.

    Parameters
    ----------
    scaling
        The scaling.
    time_s
        Time (s).

    Returns
    -------
    value, derivative
        ``(sx, sy)`` and ``(ṡx, ṡy)``, each shape (2,).

    Raises
    ------
    ValueError
        If S is not finite and > 0 (S must stay invertible and orientation-preserving), or
        dS/dt is not finite.
    """
    if isinstance(scaling, ConstantScaling):  # checked when it was made
        return scaling.value(time_s), scaling.derivative(time_s)
    s = _diagonal(scaling.value(time_s), "scaling value")
    s_dot = _diagonal(scaling.derivative(time_s), "scaling derivative")
    if not (np.all(np.isfinite(s)) and np.all(s > 0)):
        raise ValueError(f"scaling must stay finite and > 0 (got {s.tolist()} at t={time_s} s)")
    if not np.all(np.isfinite(s_dot)):
        raise ValueError(f"scaling derivative must be finite (got {s_dot.tolist()} at t={time_s})")
    return s, s_dot


def inverse_scaling(scaling: Scaling, time_s: float) -> tuple[FloatArray, FloatArray]:
    """Diagonals of ``S⁻¹`` and of its analytic rate ``d/dt S⁻¹ = −S⁻¹ Ṡ S⁻¹ = −ṡ/s²``.

    Parameters
    ----------
    scaling
        The scaling.
    time_s
        Time (s).

    Returns
    -------
    inverse, inverse_rate
        ``1/s`` and ``−ṡ/s²`` (1/s), each shape (2,).
    """
    s, s_dot = scaling_state(scaling, time_s)
    return 1.0 / s, -s_dot / (s * s)


# --------------------------------------------------------------------------- reference point


@dataclass(frozen=True, kw_only=True, slots=True)
class ReferencePoint:
    """Reference point ``x_o(t)`` of a region, in the stage frame S.

    Parameters
    ----------
    position_um
        Position at t = 0: in S for ``frame="stage"``, relative to the FOV origin for
        ``frame="fov"`` (µm).
    frame
        ``"stage"``: a place on the sample, ``x_o = position + v t``, ``ẋ_o = v``.
        ``"fov"``: attached to the field of view (SPEC §4, Interpretation),
        ``x_o = z + position + v t``, ``ẋ_o = ż + v``, with z the stage position.
    velocity_um_s
        Constant drift v of the point in its frame (µm/s).
    """

    position_um: tuple[float, float]
    frame: Literal["stage", "fov"] = "stage"
    velocity_um_s: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("position_um", "velocity_um_s"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 2 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"ReferencePoint.{name} must be 2 finite numbers")
            object.__setattr__(self, name, value)
        if self.frame not in ("stage", "fov"):
            raise ValueError(f"ReferencePoint.frame must be 'stage' or 'fov' (got {self.frame!r})")

    def position(self, time_s: float, z_um: ArrayLike) -> FloatArray:
        """``x_o(t)`` in S (µm), shape (2,); ``z_um`` is the stage position z (2,)."""
        x_o = np.asarray(self.position_um) + np.asarray(self.velocity_um_s) * time_s
        return x_o + np.asarray(z_um, dtype=float) if self.frame == "fov" else x_o

    def velocity(self, z_velocity_um_s: ArrayLike) -> FloatArray:
        """``ẋ_o`` in S (µm/s), shape (2,); ``z_velocity_um_s`` is ż (2,)."""
        v = np.asarray(self.velocity_um_s, dtype=float)
        return v + np.asarray(z_velocity_um_s, dtype=float) if self.frame == "fov" else v


# --------------------------------------------------------------------------- dynamic region


@dataclass(frozen=True, kw_only=True, slots=True)
class RegionEvaluation:
    """A dynamic region evaluated at one time for H objects (one per hand).

    Parameters
    ----------
    delta_X
        ``ΔX = S⁻¹(x − x_o)`` (9), (H, 2), µm.
    constraint_values
        ``h_l(ΔX)``, (H, m), µm².
    potential
        ``Q = Σ_l (λ_l/β) max(0, h_l)^β`` (14), (H,).
    region_error
        ``Δξ = ∂Q/∂ΔX = Σ_l λ_l max(0, h_l)^(β−1) ∇h_l`` (15), (H, 2).
    scaling
        Diagonal of S, (2,).
    scaling_inverse
        Diagonal of S⁻¹, (2,).
    scaling_inverse_rate
        Diagonal of d/dt S⁻¹ = −ṡ/s², (2,), 1/s.
    reference_um
        ``x_o``, (2,), µm.
    reference_velocity_um_s
        ``ẋ_o``, (2,), µm/s.
    xr_dot
        Reference velocity ``ẋ_r = ẋ_o − S (d/dt S⁻¹)(x − x_o)`` (34), (H, 2), µm/s.
    """

    delta_X: FloatArray
    constraint_values: FloatArray
    potential: FloatArray
    region_error: FloatArray
    scaling: FloatArray
    scaling_inverse: FloatArray
    scaling_inverse_rate: FloatArray
    reference_um: FloatArray
    reference_velocity_um_s: FloatArray
    xr_dot: FloatArray

    @property
    def error_norm(self) -> FloatArray:
        """``‖Δξ‖`` per object, (H,)."""
        return np.linalg.norm(self.region_error, axis=1)

    @property
    def inside(self) -> NDArray[np.bool_]:
        """Whether each object is in the region (every ``h_l ≤ 0``), (H,) bool."""
        return np.all(self.constraint_values <= 0.0, axis=1)


@dataclass(frozen=True, kw_only=True, slots=True)
class DynamicRegion:
    """A region shape moved by ``x_o(t)`` and scaled by ``S(t)``, with potential (14).

    Parameters
    ----------
    shape
        The region in ΔX coordinates.
    reference
        The reference point ``x_o(t)``.
    scaling
        ``S(t)``; default the identity.
    strengths
        λ_l (> 0): one per constraint of ``shape``, or one value for all. Units: Q has units
        λ·µm^(2β), so λ sets how fast the region error grows (like distance^(2β−1) for the
        un-normalised shapes, SPEC §4 Interpretation).
    beta
        Integer exponent β > 2 (the paper uses 4).
    """

    shape: Region
    reference: ReferencePoint
    scaling: Scaling = ConstantScaling()
    strengths: tuple[float, ...] | float = 1.0
    beta: int = 4

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Region):
            raise ValueError(f"DynamicRegion.shape is not a region (got {self.shape!r})")
        if not isinstance(self.scaling, Scaling):
            raise ValueError(f"DynamicRegion.scaling is not a scaling (got {self.scaling!r})")
        if not isinstance(self.reference, ReferencePoint):
            raise ValueError("DynamicRegion.reference must be a ReferencePoint")
        b = self.beta
        if isinstance(b, bool) or not isinstance(b, Integral) or b <= 2:
            raise ValueError(f"DynamicRegion.beta must be an integer > 2 (got {b!r})")
        m = self.shape.n_constraints
        if isinstance(self.strengths, Real):
            lam = (float(self.strengths),)
        else:
            lam = tuple(float(v) for v in self.strengths)
            if len(lam) != m:
                raise ValueError(
                    f"DynamicRegion.strengths needs {m} values, one per constraint (got {len(lam)})"
                )
            object.__setattr__(self, "strengths", lam)
        if not all(math.isfinite(v) and v > 0 for v in lam):
            raise ValueError(f"DynamicRegion.strengths must be finite and > 0 (got {lam})")

    def evaluate(
        self,
        time_s: float,
        x_um: ArrayLike,
        z_um: ArrayLike,
        z_velocity_um_s: ArrayLike,
    ) -> RegionEvaluation:
        """Evaluate (9), (14), (15) and (34) for H objects.

        Parameters
        ----------
        time_s
            Time t (s).
        x_um
            Object positions x_k in S, (H, 2), µm.
        z_um
            Stage position z (FOV in S), (2,), µm; used by FOV-attached references.
        z_velocity_um_s
            Stage velocity ż, (2,), µm/s; used by FOV-attached references.

        Returns
        -------
        RegionEvaluation
            Every quantity of the region at ``time_s``.

        Raises
        ------
        ValueError
            If S(t) is not > 0, or an input has the wrong shape.
        """
        x = _points(x_um)
        s, s_dot = scaling_state(self.scaling, time_s)
        s_inv, s_inv_rate = 1.0 / s, -s_dot / (s * s)
        x_o = self.reference.position(time_s, z_um)
        x_o_dot = self.reference.velocity(z_velocity_um_s)
        if x_o.shape != (2,) or x_o_dot.shape != (2,):
            raise ValueError("z_um and z_velocity_um_s must have shape (2,)")
        offset = x - x_o
        delta_X = offset * s_inv
        h, grad_h = self.shape.constraints(delta_X)
        lam = np.asarray(self.strengths, dtype=float)  # (1,) or (m,): broadcasts over h
        active = np.maximum(h, 0.0)
        weight = lam * active ** (self.beta - 1)
        return RegionEvaluation(
            delta_X=delta_X,
            constraint_values=h,
            potential=np.sum(weight * active, axis=1) / self.beta,
            region_error=np.einsum("hm,hmk->hk", weight, grad_h),
            scaling=s,
            scaling_inverse=s_inv,
            scaling_inverse_rate=s_inv_rate,
            reference_um=x_o,
            reference_velocity_um_s=x_o_dot,
            xr_dot=x_o_dot - s * s_inv_rate * offset,
        )
