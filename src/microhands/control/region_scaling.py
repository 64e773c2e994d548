"""The scaling ``S(t) = diag(sx(t), sy(t))`` (13) of a dynamic region and its derivative.

``S`` is dimensionless and positive; its derivative is in 1/s. The equations are in
``docs/model.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.polynomial.polynomial as npoly
from numpy.typing import ArrayLike, NDArray

from microhands.control.region_shapes import require_positive

FloatArray = NDArray[np.float64]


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
        require_positive("ConstantScaling", "sx", self.sx)
        require_positive("ConstantScaling", "sy", self.sy)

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
        *physical radius* (a choice: docs/model.md §3), and this returns the factor (59)/R:
        ``s(t) = 7/6 + 2(t−3)³/375 − (t−3)²/25``, going 7/6 → 5/6 with ``s`` and ``ṡ``
        continuous at 3 s and 8 s. Paired with ``Circle(radius_um=R)`` the region's radius is
        ``R·s(t)``: 7R/6 → 5R/6. R cancels in the factor; ``radius_um`` is only validated, so
        that the call names the circle it goes with.

        Parameters
        ----------
        radius_um
            R of the paired circle (µm, > 0).
        """
        require_positive("PiecewisePolynomialScaling.paper_59", "radius_um", radius_um)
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
