"""Sections of the paper's dynamic regions: shapes, reference point, scalings, regions.

Region shapes and scalings are discriminated on ``kind`` like the controllers; each section's
``build`` returns the object of :mod:`microhands.control.regions` it describes.
"""

# Field names carry their units (power_W, control_rate_Hz), see microhands.units.

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from microhands.config import TimingSpec
from microhands.control.region_scaling import ConstantScaling, PiecewisePolynomialScaling, Scaling
from microhands.control.region_shapes import Circle, Ellipse, Intersection, Rectangle, Region, Ring
from microhands.control.regions import DynamicRegion, ReferencePoint
from microhands.errors import ScenarioError
from microhands.scenario._base import (
    Positive,
    PositiveVec2,
    Vec2,
    _default,
    _FieldError,
    _Section,
    _show,
    _tupled,
)


def _rebuilt(make: Any, path: str) -> Any:
    """``make()``, its ValueError (a check of microhands.control.regions) turned into a
    _FieldError."""
    try:
        return make()
    except ValueError as error:
        raise _FieldError(path, str(error)) from None


class _ShapeSection(_Section):
    """Base of the region shapes (9)–(12), (58), in the scaled coordinates ΔX (µm)."""

    def build(self) -> Region:
        """The region shape of :mod:`microhands.control.regions`."""
        raise NotImplementedError


class CircleShapeSection(_ShapeSection):
    """Circle (58): ``‖ΔX‖² ≤ R²``."""

    kind: Literal["circle"] = "circle"
    radius_um: Positive

    def build(self) -> Region:
        return Circle(radius_um=self.radius_um)


class EllipseShapeSection(_ShapeSection):
    """Ellipse (10) with semi-axes ``[a1, a2]`` along x and y."""

    kind: Literal["ellipse"] = "ellipse"
    semi_axes_um: PositiveVec2

    def build(self) -> Region:
        a1, a2 = self.semi_axes_um
        return Ellipse(a1_um=a1, a2_um=a2)


class RectangleShapeSection(_ShapeSection):
    """Rectangle (11) with half-widths ``[b1, b2]`` along x and y."""

    kind: Literal["rectangle"] = "rectangle"
    half_widths_um: PositiveVec2

    def build(self) -> Region:
        b1, b2 = self.half_widths_um
        return Rectangle(b1_um=b1, b2_um=b2)


class RingShapeSection(_ShapeSection):
    """Ring (12) between ``inner_radius_um`` and ``outer_radius_um``."""

    kind: Literal["ring"] = "ring"
    outer_radius_um: Positive
    inner_radius_um: Positive

    @model_validator(mode="after")
    def _radii(self) -> RingShapeSection:
        if self.inner_radius_um >= self.outer_radius_um:
            raise _FieldError(
                "inner_radius_um",
                f"must be < outer_radius_um ({self.outer_radius_um})",
                self.inner_radius_um,
            )
        return self

    def build(self) -> Region:
        return Ring(outer_radius_um=self.outer_radius_um, inner_radius_um=self.inner_radius_um)


class IntersectionShapeSection(_ShapeSection):
    """Intersection of ``parts`` (at least one shape): all their constraints at once."""

    kind: Literal["intersection"] = "intersection"
    parts: Annotated[list[RegionShapeSection], Field(min_length=1)]

    def build(self) -> Region:
        return Intersection(parts=tuple(part.build() for part in self.parts))


RegionShapeSection = Annotated[
    CircleShapeSection
    | EllipseShapeSection
    | RectangleShapeSection
    | RingShapeSection
    | IntersectionShapeSection,
    Field(discriminator="kind"),
]
IntersectionShapeSection.model_rebuild()


class ReferenceSection(_Section):
    """Reference point ``x_o(t)``, :class:`~microhands.control.regions.ReferencePoint`.

    ``frame: stage`` fixes it on the sample (``x_o = position + v t``); ``frame: fov`` attaches it
    to the field of view (``x_o = z + position + v t``, position relative to the FOV origin).
    """

    position_um: Vec2
    frame: Literal["stage", "fov"] = _default(ReferencePoint, "frame")
    velocity_um_s: Vec2 = _default(ReferencePoint, "velocity_um_s")

    def build(self) -> ReferencePoint:
        """The reference point."""
        return ReferencePoint(**_tupled(self.model_dump()))


class _ScalingSection(_Section):
    """Base of the scalings ``S(t) = diag(sx, sy)`` (13)."""

    def build(self) -> Scaling:
        """The scaling of :mod:`microhands.control.regions`."""
        raise NotImplementedError


class ConstantScalingSection(_ScalingSection):
    """Constant ``S = diag(sx, sy)`` (the identity by default)."""

    kind: Literal["constant"] = "constant"
    sx: Positive = _default(ConstantScaling, "sx")
    sy: Positive = _default(ConstantScaling, "sy")

    def build(self) -> Scaling:
        return ConstantScaling(sx=self.sx, sy=self.sy)


class Paper59ScalingSection(_ScalingSection):
    """The shrinking factor (59)/R of the paper's experiment 2: 7/6 → 5/6 between 3 s and 8 s."""

    kind: Literal["paper_59"] = "paper_59"

    def build(self) -> Scaling:
        # (59)/R does not depend on R; the argument only names the circle it pairs with.
        return PiecewisePolynomialScaling.paper_59(radius_um=1.0)


class PiecewiseScalingSection(_ScalingSection):
    """Isotropic piecewise polynomial,
    :class:`~microhands.control.region_scaling.PiecewisePolynomialScaling`.

    ``coefficients`` holds ``len(breakpoints_s) + 1`` pieces, each in increasing powers of the
    time since the piece's left breakpoint. S must stay > 0 at every control frame of the run
    (checked when the controller is built).
    """

    kind: Literal["piecewise"] = "piecewise"
    breakpoints_s: list[float] = []  # noqa: RUF012
    coefficients: Annotated[list[Annotated[list[float], Field(min_length=1)]], Field(min_length=1)]

    @model_validator(mode="after")
    def _pieces(self) -> PiecewiseScalingSection:
        breaks = self.breakpoints_s
        for i in range(1, len(breaks)):
            if breaks[i] <= breaks[i - 1]:
                raise _FieldError(f"breakpoints_s.{i}", "must be strictly increasing", breaks[i])
        if len(self.coefficients) != len(breaks) + 1:
            raise _FieldError(
                "coefficients",
                f"needs len(breakpoints_s) + 1 = {len(breaks) + 1} pieces,"
                f" got {len(self.coefficients)}",
            )
        return self

    def build(self) -> Scaling:
        return PiecewisePolynomialScaling(
            breakpoints_s=tuple(self.breakpoints_s),
            coefficients=_tupled(self.coefficients),
        )


ScalingSection = Annotated[
    ConstantScalingSection | Paper59ScalingSection | PiecewiseScalingSection,
    Field(discriminator="kind"),
]


class RegionSection(_Section):
    """A dynamic region (9)–(15), :class:`~microhands.control.regions.DynamicRegion`.

    ``strengths`` (λ_l, > 0) is one value for every constraint or one per constraint of the
    shape; ``beta`` is the integer exponent β > 2 of (14).
    """

    shape: RegionShapeSection
    reference: ReferenceSection
    scaling: ScalingSection = Field(default_factory=ConstantScalingSection)
    strengths: Annotated[list[Positive], Field(min_length=1)] = [  # noqa: RUF012
        _default(DynamicRegion, "strengths")
    ]
    beta: Annotated[int, Field(gt=2)] = _default(DynamicRegion, "beta")

    @field_validator("strengths", mode="before")
    @classmethod
    def _one_strength(cls, value: Any) -> Any:
        return value if isinstance(value, list) else [value]

    @model_validator(mode="after")
    def _buildable(self) -> RegionSection:
        m = _rebuilt(self.shape.build, "shape").n_constraints
        if len(self.strengths) not in (1, m):
            raise _FieldError(
                "strengths",
                f"needs one value for all or one per constraint of the shape ({m})",
                self.strengths,
            )
        _rebuilt(self.scaling.build, "scaling")
        _rebuilt(self.build, "")
        return self

    def build(self) -> DynamicRegion:
        """The dynamic region."""
        strengths = self.strengths
        return DynamicRegion(
            shape=self.shape.build(),
            reference=self.reference.build(),
            scaling=self.scaling.build(),
            strengths=strengths[0] if len(strengths) == 1 else tuple(strengths),
            beta=self.beta,
        )


def _check_scaling_during(scaling: Scaling, timing: TimingSpec, path: str) -> None:
    """Raise :class:`ScenarioError` unless S(t) is finite and > 0 at every control frame."""
    if isinstance(scaling, ConstantScaling):
        return  # validated > 0 once
    period = timing.control_period_s
    for n in range(timing.n_frames + 1):
        t = n * period
        s = np.asarray(scaling.value(t), dtype=float)
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ScenarioError(
                f"{path}: S(t) must stay > 0 during the run (got {_show(s.tolist())} at t={t:g} s)"
            )
