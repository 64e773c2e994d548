"""Dynamic regions (9)–(15) and the reference velocity (34) (docs/model.md §3).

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
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microhands.control.region_scaling import ConstantScaling, Scaling, scaling_state
from microhands.control.region_shapes import Region, points_array

FloatArray = NDArray[np.float64]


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
        ``"fov"``: attached to the field of view (a choice: docs/model.md §3),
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
        un-normalised shapes, docs/model.md §3).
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
        x = points_array(x_um)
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
