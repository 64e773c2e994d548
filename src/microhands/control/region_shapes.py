"""Region shapes: the sets ``{ΔX : h_l(ΔX) ≤ 0 for every l}`` of the dynamic regions (9)–(15).

Each shape gives its constraint values ``h_l(ΔX)`` and their gradients ``∇h_l`` in the scaled,
shifted coordinates ΔX of :mod:`microhands.control.regions` (µm; ``h_l`` in µm²). Arrays are
vectorised over hands: ``H`` points of shape ``(H, 2)``, values ``(H, m)``, gradients
``(H, m, 2)``. The equations are in ``docs/model.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def require_positive(owner: str, name: str, value: float) -> None:
    ok = isinstance(value, Real) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}.{name} must be a finite number > 0 (got {value!r})")


def points_array(dX: ArrayLike) -> FloatArray:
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
        require_positive("Ellipse", "a1_um", self.a1_um)
        require_positive("Ellipse", "a2_um", self.a2_um)

    @property
    def n_constraints(self) -> int:
        """One constraint."""
        return 1

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, 1) and gradients (H, 1, 2); see :class:`Region`."""
        p = points_array(dX)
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
        require_positive("Rectangle", "b1_um", self.b1_um)
        require_positive("Rectangle", "b2_um", self.b2_um)

    @property
    def n_constraints(self) -> int:
        """Two constraints, one per axis."""
        return 2

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, 2) and gradients (H, 2, 2); see :class:`Region`."""
        p = points_array(dX)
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
        require_positive("Ring", "outer_radius_um", self.outer_radius_um)
        require_positive("Ring", "inner_radius_um", self.inner_radius_um)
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
        p = points_array(dX)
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
        require_positive("Circle", "radius_um", self.radius_um)

    @property
    def n_constraints(self) -> int:
        """One constraint."""
        return 1

    def constraints(self, dX: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Constraint values (H, 1) and gradients (H, 1, 2); see :class:`Region`."""
        p = points_array(dX)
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
        p = points_array(dX)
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
        p = points_array(dX)
        shape = (p.shape[0], self.n_constraints)
        h = np.asarray(self.function(p), dtype=float)
        grad = np.asarray(self.gradient(p), dtype=float)
        if h.shape != shape or grad.shape != (*shape, 2):
            raise ValueError(
                f"UserRegion: expected h of shape {shape} and gradient of shape {(*shape, 2)} "
                f"(got {h.shape} and {grad.shape})"
            )
        return h, grad
