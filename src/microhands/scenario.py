"""Scenario files: the YAML description of a whole run, validated before anything runs.

A scenario has the sections ``physics``, ``rig``, ``bead``, ``objects``, ``hands``,
``fingertips``, ``controller``, ``timing``, ``measurement``, ``plant``, ``seed``, ``output`` and
``timeline``;
only ``fingertips`` and ``timing`` are required, every other field defaults to the value of the
matching dataclass in :mod:`microhands.parameters`, :mod:`microhands.layout` or
:mod:`microhands.config`. Units are those of :mod:`microhands.units` and are part of the key
names. Example (see ``examples/`` for complete files)::

    objects:
      - {shape: circle, radius_um: 4.0, position_um: [24.0, 18.0]}
    hands:
      - {object: 0, name: pusher}
    fingertips:
      - {position_um: [17.45, 18.0], hand: 0}
    controller: {kind: open_loop, trap_velocity_um_s: [2.0, 0.0]}
    timing: {duration_s: 3.0}
    seed: 1

The controller is ``hold``, ``open_loop`` or ``paper``, the paper's cooperative controller
(:class:`PaperControllerSection`; every constant of
:class:`~microhands.paper_controller.PaperControllerConfig` is a field of the same name)::

    controller:
      kind: paper
      k_q: 5.0e-4
      region:                     # or `regions:`, a list with one region per hand
        shape: {kind: circle, radius_um: 10.5}
        reference: {position_um: [24.0, 18.0], frame: fov}
        scaling: {kind: constant, sx: 1.0, sy: 1.0}
        strengths: 2.0e-7
        beta: 4
      stage: {sigma_per_s: 1.0, K_s: [0.5, 0.5]}
      stage_trajectory: {kind: hold, position_um: [0.0, 0.0]}

``timeline`` (top level, only with ``controller.kind: paper``) is a list of phases run by
:class:`~microhands.timeline.TaskController`; each phase starts once, the first frame its
``start`` condition holds, applies its ``actions`` in order, and is finished the first frame its
``done`` condition holds (no ``done``: when it starts). Each condition and action is a mapping
with one key: conditions ``at_time_s``, ``objects_in_contact {first, second, gap_um}``,
``inside_region {hands, max_region_error}``, ``stage_reached {tolerance_um}``,
``phase_finished {name, delay_s}``, ``all_of [conditions]``; actions
``set_region {hands, region}``, ``set_scaling {hands, scaling}`` (absolute time),
``release {fingertips}``, ``merge {keep, other}``, ``rotate_to {hand, angle_rad}``,
``rotate_at {hand, rate_rad_s}``, ``set_stage_trajectory <trajectory>``,
``scale_formation {hand, factor}`` (``hands`` omitted: every hand). Regions, scalings and
trajectories are written as in the controller section::

    timeline:
      - name: shrink
        start: {at_time_s: 0}
        actions: [{set_scaling: {hands: [0, 1], scaling: {kind: paper_59}}}]
      - name: touch
        start: {objects_in_contact: {first: 0, second: 1, gap_um: 0.1}}
        actions: [{merge: {keep: 0, other: 1}}, {rotate_to: {hand: 0, angle_rad: 0.5}}]
      - name: transport
        start: {phase_finished: {name: touch, delay_s: 3.0}}
        actions: [{set_stage_trajectory: {kind: hold, position_um: [21.7, 19.9]}}]
        done: {stage_reached: {tolerance_um: 0.05}}

Validation is strict: unknown keys, wrong types (a string for a number; integers are accepted
for floats), NaN or infinity, non-positive sizes or stiffnesses, vectors that are not pairs,
references to hands or objects that do not exist and initially overlapping bodies are rejected
with a one-line :class:`~microhands.errors.ScenarioError` naming the field and the value, e.g.
``bad.yaml: objects.1.radius_um: must be > 0 (got -1.0)``.

YAML is read as YAML 1.2 reads numbers (``1e-5`` is a float, not a string) and a key repeated
within one mapping is an error.
"""

# Field names carry their units (power_W, control_rate_Hz), see microhands.units.

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)
from pydantic_core import ErrorDetails

from microhands import geometry
from microhands.config import MeasurementSpec, PlantKind, SimulationSetup, TimingSpec
from microhands.errors import ScenarioError
from microhands.interface import Controller
from microhands.layout import FingertipSpec, HandSpec, Layout
from microhands.paper_controller import PaperControllerConfig
from microhands.parameters import (
    BeadSpec,
    Medium,
    ObjectShape,
    ObjectSpec,
    RigSpec,
    StageSpec,
    TrapProfile,
    TrapSpec,
)
from microhands.regions import (
    Circle,
    ConstantScaling,
    DynamicRegion,
    Ellipse,
    Intersection,
    PiecewisePolynomialScaling,
    Rectangle,
    ReferencePoint,
    Region,
    Ring,
    Scaling,
)
from microhands.stage_control import (
    CircleTrajectory,
    HoldTrajectory,
    LineTrajectory,
    StageGains,
    StageTrajectory,
)

__all__ = ["Scenario", "load_scenario", "parse_scenario"]

WATER_RANGE_K = (273.15, 373.15)
"""Temperatures for which the water viscosity of :mod:`microhands.physics` is defined."""


# --- field types ---------------------------------------------------------------------------


_NO_VALUE: Any = object()
"""Marks a :class:`_FieldError` that has no offending value to show."""


class _FieldError(ValueError):
    """A validator's complaint about a field below the model being validated."""

    def __init__(self, path: str, message: str, value: Any = _NO_VALUE) -> None:
        super().__init__(message)
        self.path, self.message, self.value = path, message, value


def _pair(value: list[Any]) -> list[Any]:
    if len(value) != 2:
        raise ValueError("must have exactly 2 items")
    return value


Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec2 = Annotated[list[float], AfterValidator(_pair)]
PositiveVec2 = Annotated[list[Positive], AfterValidator(_pair)]
Count = Annotated[int, Field(ge=1)]
Index = Annotated[int, Field(ge=0)]


def _quad(value: list[Any]) -> list[Any]:
    if len(value) != 4:
        raise ValueError("must have exactly 4 items")
    return value


PositiveVec4 = Annotated[list[Positive], AfterValidator(_quad)]


def _pair_for_all(value: Any) -> Any:
    """A single ``[a, b]`` where a list of pairs is expected becomes ``[[a, b]]``."""
    if isinstance(value, list) and value and not any(isinstance(v, list) for v in value):
        return [value]
    return value


def _default(cls: type, name: str) -> Any:
    """Default of a dataclass field, tuples turned into lists (the scenario's vectors)."""

    def listed(value: Any) -> Any:
        return [listed(v) for v in value] if isinstance(value, tuple) else value

    return listed(next(f.default for f in dataclasses.fields(cls) if f.name == name))


def _tupled(value: Any) -> Any:
    """Lists turned into tuples, recursively (the dataclasses' vectors)."""
    if isinstance(value, dict):
        return {k: _tupled(v) for k, v in value.items()}
    return tuple(_tupled(v) for v in value) if isinstance(value, list) else value


class _Section(BaseModel):
    """Base of every section: no unknown keys, no type coercion, no NaN or infinity."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


# --- sections ------------------------------------------------------------------------------


class PhysicsSection(_Section):
    """Medium and physics switches (:class:`~microhands.parameters.Medium`, RigSpec flags)."""

    temperature_K: Positive = _default(Medium, "temperature_K")
    viscosity_pN_s_per_um2: Positive | None = None
    brownian: bool = _default(RigSpec, "brownian")
    contact_tolerance_um: Positive = _default(RigSpec, "contact_tolerance_um")

    @model_validator(mode="after")
    def _water(self) -> PhysicsSection:
        low, high = WATER_RANGE_K
        if self.viscosity_pN_s_per_um2 is None and not low <= self.temperature_K <= high:
            raise _FieldError(
                "temperature_K",
                f"water viscosity needs {low}–{high} K; give viscosity_pN_s_per_um2",
                self.temperature_K,
            )
        return self


class TrapSection(_Section):
    """Optical traps, :class:`~microhands.parameters.TrapSpec`."""

    power_W: Positive = _default(TrapSpec, "power_W")
    stiffness_per_power_pN_per_um_per_W: Positive = _default(
        TrapSpec, "stiffness_per_power_pN_per_um_per_W"
    )
    profile: TrapProfile = _default(TrapSpec, "profile")
    speed_limit_um_s: Positive | None = None
    escape_distance_factor: Positive = _default(TrapSpec, "escape_distance_factor")


class StageSection(_Section):
    """Motorised stage, :class:`~microhands.parameters.StageSpec`."""

    mass_pN_s2_per_um: PositiveVec2 = _default(StageSpec, "mass_pN_s2_per_um")
    damping_pN_s_per_um: PositiveVec2 = _default(StageSpec, "damping_pN_s_per_um")
    range_um: Annotated[list[Vec2], AfterValidator(_pair)] = _default(StageSpec, "range_um")
    resolution_um: Positive = _default(StageSpec, "resolution_um")
    quantize: bool = _default(StageSpec, "quantize")
    initial_position_um: Vec2 = _default(StageSpec, "initial_position_um")
    initial_velocity_um_s: Vec2 = _default(StageSpec, "initial_velocity_um_s")

    @model_validator(mode="after")
    def _in_range(self) -> StageSection:
        for axis, ((low, high), z) in enumerate(
            zip(self.range_um, self.initial_position_um, strict=True)
        ):
            if not low < high:
                raise _FieldError(f"range_um.{axis}", "min must be < max", [low, high])
            if not low <= z <= high:
                raise _FieldError(
                    f"initial_position_um.{axis}", f"outside the stage range [{low}, {high}]", z
                )
        return self


class RigSection(_Section):
    """Traps, stage and field of view."""

    trap: TrapSection = Field(default_factory=TrapSection)
    stage: StageSection = Field(default_factory=StageSection)
    fov_um: PositiveVec2 = _default(RigSpec, "fov_um")


class BeadSection(_Section):
    """The fingertips' beads, :class:`~microhands.parameters.BeadSpec`."""

    radius_um: Positive = _default(BeadSpec, "radius_um")
    density_kg_per_m3: Positive = _default(BeadSpec, "density_kg_per_m3")
    refractive_index: Positive = _default(BeadSpec, "refractive_index")
    height_um: Positive | None = None

    @model_validator(mode="after")
    def _above_wall(self) -> BeadSection:
        if self.height_um is not None and self.height_um <= self.radius_um:
            raise _FieldError("height_um", "must exceed radius_um", self.height_um)
        return self


class ObjectSection(_Section):
    """One target object: a circle of ``radius_um`` or an ellipse of ``semi_axes_um``."""

    shape: ObjectShape = _default(ObjectSpec, "shape")
    radius_um: Positive | None = None
    semi_axes_um: PositiveVec2 | None = None
    position_um: Vec2
    angle_rad: float = _default(ObjectSpec, "angle_rad")
    height_um: Positive | None = None
    density_kg_per_m3: Positive = _default(ObjectSpec, "density_kg_per_m3")

    @model_validator(mode="after")
    def _size(self) -> ObjectSection:
        needed, other = ("radius_um", "semi_axes_um")
        if self.shape == "ellipse":
            needed, other = other, needed
        if getattr(self, needed) is None:
            raise _FieldError(needed, f"required when shape is {self.shape}")
        if getattr(self, other) is not None:
            raise _FieldError(
                other, f"not allowed when shape is {self.shape}", getattr(self, other)
            )
        if self.height_um is not None and self.height_um <= min(self.semi_axes):
            raise _FieldError("height_um", "must exceed the smallest semi-axis", self.height_um)
        return self

    @property
    def semi_axes(self) -> tuple[float, float]:
        """(a, b) of the object, (r, r) for a circle."""
        if self.semi_axes_um is not None:
            return self.semi_axes_um[0], self.semi_axes_um[1]
        r = float(self.radius_um or 0.0)
        return r, r


class HandSection(_Section):
    """A micro-hand, :class:`~microhands.layout.HandSpec`."""

    object: Index
    name: str = ""


class FingertipSection(_Section):
    """A fingertip, :class:`~microhands.layout.FingertipSpec` (``hand: null`` for none)."""

    position_um: Vec2
    hand: Index | None = None
    trap_power_W: NonNegative | None = None


class _ControllerSection(_Section):
    """Base of the controller choices; a new ``kind`` subclasses it and joins the union below."""

    def check(self, n_fingertips: int, n_hands: int) -> None:
        """Raise :class:`_FieldError` if the controller does not fit the layout."""

    def build(self, setup: SimulationSetup) -> Controller:
        """Return a fresh controller for ``setup``."""
        raise NotImplementedError


class HoldControllerSection(_ControllerSection):
    """Traps stay where they start, no stage drive."""

    kind: Literal["hold"] = "hold"

    def build(self, setup: SimulationSetup) -> Controller:
        from microhands.controllers import HoldController

        return HoldController()


class OpenLoopControllerSection(_ControllerSection):
    """Traps move at constant velocities, constant stage drive.

    ``trap_velocity_um_s`` is one ``[vx, vy]`` for every fingertip or one per fingertip.
    """

    kind: Literal["open_loop"] = "open_loop"
    trap_velocity_um_s: list[Vec2]
    stage_input_pN: Vec2 = [0.0, 0.0]

    @field_validator("trap_velocity_um_s", mode="before")
    @classmethod
    def _one_for_all(cls, value: Any) -> Any:
        if isinstance(value, list) and not any(isinstance(v, list) for v in value):
            return [value]
        return value

    def check(self, n_fingertips: int, n_hands: int) -> None:
        if len(self.trap_velocity_um_s) not in (1, n_fingertips):
            raise _FieldError(
                "trap_velocity_um_s",
                f"needs one [vx, vy] for all or one per fingertip ({n_fingertips})",
                self.trap_velocity_um_s,
            )

    def build(self, setup: SimulationSetup) -> Controller:
        import numpy as np

        from microhands.controllers import OpenLoopController

        velocity = np.array(self.trap_velocity_um_s, dtype=float)
        return OpenLoopController(
            trap_velocity_um_s=np.broadcast_to(velocity, (len(setup.layout.fingertips), 2)).copy(),
            stage_input_pN=np.array(self.stage_input_pN, dtype=float),
        )


# --- the paper's controller ----------------------------------------------------------------
#
# Region shapes, scalings and stage trajectories are discriminated on ``kind`` like the
# controllers; each section's ``build`` returns the object of microhands.regions or
# microhands.stage_control it describes.


def _rebuilt(make: Any, path: str) -> Any:
    """``make()``, its ValueError (a check of microhands.regions) turned into a _FieldError."""
    try:
        return make()
    except ValueError as error:
        raise _FieldError(path, str(error)) from None


class _ShapeSection(_Section):
    """Base of the region shapes (9)–(12), (58), in the scaled coordinates ΔX (µm)."""

    def build(self) -> Region:
        """The region shape of :mod:`microhands.regions`."""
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
    """Reference point ``x_o(t)``, :class:`~microhands.regions.ReferencePoint`.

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
        """The scaling of :mod:`microhands.regions`."""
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
    """Isotropic piecewise polynomial, :class:`~microhands.regions.PiecewisePolynomialScaling`.

    ``coefficients`` holds ``len(breakpoints_s) + 1`` pieces, each in increasing powers of the
    time since the piece's left breakpoint. S must stay > 0 at every control frame of the run
    (checked when the controller is built).
    """

    kind: Literal["piecewise"] = "piecewise"
    breakpoints_s: list[float] = []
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
    """A dynamic region (9)–(15), :class:`~microhands.regions.DynamicRegion`.

    ``strengths`` (λ_l, > 0) is one value for every constraint or one per constraint of the
    shape; ``beta`` is the integer exponent β > 2 of (14).
    """

    shape: RegionShapeSection
    reference: ReferenceSection
    scaling: ScalingSection = Field(default_factory=ConstantScalingSection)
    strengths: Annotated[list[Positive], Field(min_length=1)] = [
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


class _TrajectorySection(_Section):
    """Base of the desired stage trajectories z_d(t) (stage frame, µm)."""

    def build(self, setup: SimulationSetup) -> StageTrajectory:
        """The trajectory of :mod:`microhands.stage_control`."""
        raise NotImplementedError


class HoldTrajectorySection(_TrajectorySection):
    """Stay at ``position_um`` (``null``: the rig's initial stage position)."""

    kind: Literal["hold"] = "hold"
    position_um: Vec2 | None = None

    def build(self, setup: SimulationSetup) -> StageTrajectory:
        position = self.position_um or setup.rig.stage.initial_position_um
        return HoldTrajectory(position_um=(float(position[0]), float(position[1])))


class CircleTrajectorySection(_TrajectorySection):
    """``z_d = centre + radius (cos(ωt + φ), sin(ωt + φ))`` (the paper's experiment 1)."""

    kind: Literal["circle"] = "circle"
    centre_um: Vec2
    radius_um: Positive
    angular_rate_rad_s: float
    phase_rad: float = _default(CircleTrajectory, "phase_rad")

    def build(self, setup: SimulationSetup) -> StageTrajectory:
        return CircleTrajectory(**_tupled(self.model_dump(exclude={"kind"})))


class LineTrajectorySection(_TrajectorySection):
    """``z_d = start + velocity (t − start_time)`` from ``start_time_s`` on, ``start`` before."""

    kind: Literal["line"] = "line"
    start_um: Vec2
    velocity_um_s: Vec2
    start_time_s: NonNegative = _default(LineTrajectory, "start_time_s")

    def build(self, setup: SimulationSetup) -> StageTrajectory:
        return LineTrajectory(**_tupled(self.model_dump(exclude={"kind"})))


StageTrajectorySection = Annotated[
    HoldTrajectorySection | CircleTrajectorySection | LineTrajectorySection,
    Field(discriminator="kind"),
]


class StageGainsSection(_Section):
    """Stage controller constants (39)–(43), :class:`~microhands.stage_control.StageGains`.

    ``initial_estimate`` is θ̂z(0) = (m̂₁, m̂₂, b̂₁, b̂₂); ``K_s``, ``L_s`` are diagonals.
    """

    sigma_per_s: Positive = _default(StageGains, "sigma_per_s")
    K_s: PositiveVec2 = _default(StageGains, "K_s")
    L_s: PositiveVec4 = _default(StageGains, "L_s")
    initial_estimate: PositiveVec4 = _default(StageGains, "initial_estimate")

    def build(self) -> StageGains:
        """The stage gains."""
        return StageGains(**_tupled(self.model_dump()))


_NOT_CONFIG = frozenset({"kind", "nominal_omega_per_s", "nominal_bead_relaxation_s", "stage",
                         "region", "regions", "stage_trajectory"})  # fmt: skip
"""Fields of :class:`PaperControllerSection` that are not copied to the config as they are."""


class PaperControllerSection(_ControllerSection):
    """The paper's cooperative controller, :class:`~microhands.paper_controller.PaperController`.

    Every constant of :class:`~microhands.paper_controller.PaperControllerConfig` is a field of
    the same name and default (see that class for the meaning of each). Besides them:

    ``nominal_omega_per_s``
        Nominal Ω_k (1/s) of Λ_k = S⁻¹ Ω_k S⁻ᵀ and of the start of φ̂_k: one ``[Ωx, Ωy]`` for
        every hand or one per hand; ``null`` (the default) takes the Ω_k that the scenario's own
        physics gives each hand, :func:`microhands.lyapunov.true_omega_per_s`.
    ``nominal_bead_relaxation_s``
        Nominal γ_b/κ of a fingertip (s), for the rotation term; ``null`` (the default) takes
        the scenario's own bead drag over its trap stiffness.
    ``stage``
        Stage controller gains, :class:`StageGainsSection`.
    ``region`` / ``regions``
        Exactly one of them: one dynamic region for every hand, or a list with one per hand.
    ``stage_trajectory``
        Desired stage trajectory; by default hold at the rig's initial stage position.
    """

    kind: Literal["paper"] = "paper"
    k_q: Positive = _default(PaperControllerConfig, "k_q")
    L_k: PositiveVec2 = _default(PaperControllerConfig, "L_k")
    nominal_omega_per_s: list[PositiveVec2] | None = None
    nominal_bead_relaxation_s: Positive | None = None
    chi: Count = _default(PaperControllerConfig, "chi")
    formation_strength: Positive = _default(PaperControllerConfig, "formation_strength")
    alpha: NonNegative = _default(PaperControllerConfig, "alpha")
    collision_distance_um: Positive = _default(PaperControllerConfig, "collision_distance_um")
    collision_beta: Annotated[int, Field(ge=2)] = _default(PaperControllerConfig, "collision_beta")
    collision_strength: Positive = _default(PaperControllerConfig, "collision_strength")
    collision_weight: NonNegative = _default(PaperControllerConfig, "collision_weight")
    collision_guard_fraction: Annotated[float, Field(gt=0, le=1)] | None = _default(
        PaperControllerConfig, "collision_guard_fraction"
    )
    release_speed_ratio: Count = _default(PaperControllerConfig, "release_speed_ratio")
    rotation_gain_per_s: NonNegative = _default(PaperControllerConfig, "rotation_gain_per_s")
    max_rotation_rate_rad_s: Positive = _default(PaperControllerConfig, "max_rotation_rate_rad_s")
    max_hand_speed_um_s: Positive | None = _default(PaperControllerConfig, "max_hand_speed_um_s")
    max_trap_offset_um: Positive | None = _default(PaperControllerConfig, "max_trap_offset_um")
    max_trap_speed_um_s: Positive | None = _default(PaperControllerConfig, "max_trap_speed_um_s")
    sampled_data: bool = _default(PaperControllerConfig, "sampled_data")
    stage: StageGainsSection = Field(default_factory=StageGainsSection)
    region: RegionSection | None = None
    regions: Annotated[list[RegionSection], Field(min_length=1)] | None = None
    stage_trajectory: StageTrajectorySection = Field(default_factory=HoldTrajectorySection)

    @field_validator("nominal_omega_per_s", mode="before")
    @classmethod
    def _one_omega(cls, value: Any) -> Any:
        return _pair_for_all(value)

    @model_validator(mode="after")
    def _one_region_choice(self) -> PaperControllerSection:
        if self.region is None and self.regions is None:
            raise _FieldError(
                "region", "required: give region (for every hand) or regions (one per hand)"
            )
        if self.region is not None and self.regions is not None:
            raise _FieldError("regions", "not allowed together with region")
        return self

    def check(self, n_fingertips: int, n_hands: int) -> None:
        if self.regions is not None and len(self.regions) != n_hands:
            raise _FieldError(
                "regions",
                f"needs one region per hand: {len(self.regions)} given for {n_hands} hand(s)",
            )
        omega = self.nominal_omega_per_s
        if omega is not None and len(omega) not in (1, n_hands):
            raise _FieldError(
                "nominal_omega_per_s",
                f"needs one [Ωx, Ωy] for all or one per hand ({n_hands})",
                omega,
            )

    def build(self, setup: SimulationSetup) -> Controller:
        from microhands.lyapunov import true_omega_per_s
        from microhands.paper_controller import PaperController

        try:
            self.check(len(setup.layout.fingertips), len(setup.layout.hands))
        except _FieldError as error:
            raise ScenarioError(f"controller.{error.path}: {error.message}") from None
        if self.nominal_omega_per_s is None:
            omega = tuple(
                (float(x), float(y)) for x, y in np.asarray(true_omega_per_s(setup), dtype=float)
            )
        else:
            omega = _tupled(self.nominal_omega_per_s)
        relaxation = self.nominal_bead_relaxation_s
        if relaxation is None:
            rig = setup.rig
            relaxation = rig.bead.drag_pN_s_per_um(rig.medium) / rig.trap.stiffness_pN_per_um
        config = PaperControllerConfig(
            **_tupled(self.model_dump(exclude=_NOT_CONFIG)),
            nominal_omega_per_s=omega,
            nominal_bead_relaxation_s=relaxation,
            stage=self.stage.build(),
        )
        if self.region is not None:
            sections, paths = [self.region], ["region"]
        else:
            sections = list(self.regions or [])
            paths = [f"regions.{k}" for k in range(len(sections))]
        regions = [section.build() for section in sections]
        for path, region in zip(paths, regions, strict=True):
            _check_scaling_during(region.scaling, setup.timing, f"controller.{path}.scaling")
        return PaperController(config, regions, self.stage_trajectory.build(setup))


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


ControllerSection = Annotated[
    HoldControllerSection | OpenLoopControllerSection | PaperControllerSection,
    Field(discriminator="kind"),
]


# --- task timeline -------------------------------------------------------------------------
#
# Every condition and action is a mapping with exactly one key naming it, e.g.
# ``{at_time_s: 3}`` or ``{merge: {keep: 0, other: 1}}``; ``build`` returns the object of
# microhands.timeline. Index checks need the whole scenario: ``check`` gets a _TimelineSizes.


@dataclasses.dataclass(frozen=True)
class _TimelineSizes:
    """What the timeline's indices and phase names are checked against."""

    n_fingertips: int
    n_hands: int
    n_objects: int
    unassigned_fingertips: frozenset[int]
    phases: frozenset[str]
    phase: str


def _index_in(path: str, value: int, count: int, what: str) -> None:
    if value >= count:
        raise _FieldError(path, f"no such {what}, {count} defined", value)


def _hands_in(path: str, hands: list[int] | None, sizes: _TimelineSizes) -> None:
    for i, hand in enumerate(hands or []):
        _index_in(f"{path}.{i}" if path else str(i), hand, sizes.n_hands, "hand")


def _prefixed(prefix: str, error: _FieldError) -> _FieldError:
    return _FieldError(
        f"{prefix}.{error.path}" if error.path else prefix, error.message, error.value
    )


class _OneKeySection(_Section):
    """A mapping with exactly one of its fields (the condition or action it names)."""

    what: ClassVar[str] = "entry"

    @model_validator(mode="before")
    @classmethod
    def _one_key(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data  # pydantic reports "must be a mapping"
        known = ", ".join(cls.model_fields)
        for key in data:
            if key not in cls.model_fields:
                raise _FieldError(str(key), f"unknown {cls.what}, expected one of: {known}")
        if len(data) != 1:
            given = f" (got {', '.join(map(str, data))})" if data else ""
            raise _FieldError("", f"needs exactly one {cls.what} of: {known}{given}")
        return data

    @model_serializer(mode="wrap")
    def _only_the_key(self, handler: Any) -> Any:
        return {k: v for k, v in handler(self).items() if v is not None}

    def _chosen(self) -> tuple[str, Any]:
        name = next(k for k in type(self).model_fields if getattr(self, k) is not None)
        return name, getattr(self, name)

    def check(self, sizes: _TimelineSizes) -> None:
        """Raise :class:`_FieldError` (path below this mapping) for a bad index or name."""
        name, value = self._chosen()
        try:
            if isinstance(value, _TimelineItem):
                value.check(sizes)
            elif isinstance(value, list):
                for i, item in enumerate(value):
                    try:
                        item.check(sizes)
                    except _FieldError as error:
                        raise _prefixed(str(i), error) from None
        except _FieldError as error:
            raise _prefixed(name, error) from None


class _TimelineItem(_Section):
    """Base of a condition's or action's parameters."""

    def check(self, sizes: _TimelineSizes) -> None:
        """Raise :class:`_FieldError` for an index or name that does not exist."""


class ObjectsInContactSection(_TimelineItem):
    """Surface gap between objects ``first`` and ``second`` at most ``gap_um``."""

    first: Index
    second: Index
    gap_um: float = 0.1

    def check(self, sizes: _TimelineSizes) -> None:
        _index_in("first", self.first, sizes.n_objects, "object")
        _index_in("second", self.second, sizes.n_objects, "object")
        if self.first == self.second:
            raise _FieldError("second", "must differ from first", self.second)


class InsideRegionSection(_TimelineItem):
    """Every listed hand's object (``null``: every active hand's) in its region."""

    hands: list[Index] | None = None
    max_region_error: NonNegative = 0.0

    def check(self, sizes: _TimelineSizes) -> None:
        _hands_in("hands", self.hands, sizes)


class StageReachedSection(_TimelineItem):
    """``‖z − z_d(t)‖ ≤ tolerance_um``."""

    tolerance_um: Positive


class PhaseFinishedSection(_TimelineItem):
    """``delay_s`` after the phase ``name`` finished."""

    name: Annotated[str, Field(min_length=1)]
    delay_s: NonNegative = 0.0

    def check(self, sizes: _TimelineSizes) -> None:
        if self.name == sizes.phase:
            raise _FieldError("name", "a phase cannot wait for itself", self.name)
        if self.name not in sizes.phases:
            raise _FieldError("name", "no such phase", self.name)


class ConditionSection(_OneKeySection):
    """One condition, :mod:`microhands.timeline`; ``all_of`` combines several."""

    what: ClassVar[str] = "condition"
    at_time_s: NonNegative | None = None
    objects_in_contact: ObjectsInContactSection | None = None
    inside_region: InsideRegionSection | None = None
    stage_reached: StageReachedSection | None = None
    phase_finished: PhaseFinishedSection | None = None
    all_of: Annotated[list[ConditionSection], Field(min_length=1)] | None = None

    def build(self) -> Any:
        """The :class:`~microhands.timeline.Condition`."""
        from microhands import timeline as tl

        name, v = self._chosen()
        if name == "at_time_s":
            return tl.AtTime(v)
        if name == "all_of":
            return tl.AllOf(tuple(c.build() for c in v))
        kinds = {"objects_in_contact": tl.ObjectsInContact, "inside_region": tl.InsideRegion,
                 "stage_reached": tl.StageReached, "phase_finished": tl.PhaseFinished}  # fmt: skip
        return kinds[name](**_tupled(v.model_dump()))


class HandsRegionSection(_TimelineItem):
    """A new region for the listed hands (``null``: every hand)."""

    hands: list[Index] | None = None
    region: RegionSection

    def check(self, sizes: _TimelineSizes) -> None:
        _hands_in("hands", self.hands, sizes)


class HandsScalingSection(_TimelineItem):
    """A new S(t), in absolute time, for the listed hands' regions (``null``: every hand)."""

    hands: list[Index] | None = None
    scaling: ScalingSection

    def check(self, sizes: _TimelineSizes) -> None:
        _hands_in("hands", self.hands, sizes)


class ReleaseSection(_TimelineItem):
    """Fingertips (of some hand) to reposition."""

    fingertips: Annotated[list[Index], Field(min_length=1)]

    def check(self, sizes: _TimelineSizes) -> None:
        for i, tip in enumerate(self.fingertips):
            _index_in(f"fingertips.{i}", tip, sizes.n_fingertips, "fingertip")
            if tip in sizes.unassigned_fingertips:
                raise _FieldError(f"fingertips.{i}", "this fingertip belongs to no hand", tip)


class MergeSection(_TimelineItem):
    """Hand ``other`` joins hand ``keep``."""

    keep: Index
    other: Index

    def check(self, sizes: _TimelineSizes) -> None:
        _index_in("keep", self.keep, sizes.n_hands, "hand")
        _index_in("other", self.other, sizes.n_hands, "hand")
        if self.keep == self.other:
            raise _FieldError("other", "must differ from keep", self.other)


class RotateToSection(_TimelineItem):
    """Turn ``hand`` to ``angle_rad``."""

    hand: Index
    angle_rad: float

    def check(self, sizes: _TimelineSizes) -> None:
        _index_in("hand", self.hand, sizes.n_hands, "hand")


class RotateAtSection(_TimelineItem):
    """Turn ``hand`` at ``rate_rad_s``."""

    hand: Index
    rate_rad_s: float

    def check(self, sizes: _TimelineSizes) -> None:
        _index_in("hand", self.hand, sizes.n_hands, "hand")


class ScaleFormationSection(_TimelineItem):
    """Scale the desired fingertip offsets of ``hand`` by ``factor``."""

    hand: Index
    factor: Positive

    def check(self, sizes: _TimelineSizes) -> None:
        _index_in("hand", self.hand, sizes.n_hands, "hand")


class ActionSection(_OneKeySection):
    """One task command, :mod:`microhands.timeline`."""

    what: ClassVar[str] = "action"
    set_region: HandsRegionSection | None = None
    set_scaling: HandsScalingSection | None = None
    release: ReleaseSection | None = None
    merge: MergeSection | None = None
    rotate_to: RotateToSection | None = None
    rotate_at: RotateAtSection | None = None
    set_stage_trajectory: StageTrajectorySection | None = None
    scale_formation: ScaleFormationSection | None = None

    def build(self, setup: SimulationSetup, path: str) -> Any:
        """The :class:`~microhands.timeline.Action`; ``path`` names it in errors."""
        from microhands import timeline as tl

        name, v = self._chosen()
        if name == "set_region":
            region = v.region.build()
            _check_scaling_during(region.scaling, setup.timing, f"{path}.{name}.region.scaling")
            return tl.SetRegion(_tupled(v.hands), region)
        if name == "set_scaling":
            scaling = v.scaling.build()
            _check_scaling_during(scaling, setup.timing, f"{path}.{name}.scaling")
            return tl.SetScaling(_tupled(v.hands), scaling)
        if name == "set_stage_trajectory":
            return tl.SetStageTrajectory(v.build(setup))
        kinds = {"release": tl.Release, "merge": tl.Merge, "rotate_to": tl.RotateTo,
                 "rotate_at": tl.RotateAt, "scale_formation": tl.ScaleFormation}  # fmt: skip
        return kinds[name](**_tupled(v.model_dump()))


class PhaseSection(_Section):
    """A phase of the task timeline, :class:`~microhands.timeline.Phase`."""

    name: Annotated[str, Field(min_length=1)]
    start: ConditionSection
    actions: list[ActionSection] = []
    done: ConditionSection | None = None

    def check(self, sizes: _TimelineSizes) -> None:
        """Raise :class:`_FieldError` (path below the phase) for a bad index or name."""
        parts: list[tuple[str, _OneKeySection | None]] = [("start", self.start)]
        parts += [(f"actions.{i}", a) for i, a in enumerate(self.actions)]
        parts.append(("done", self.done))
        for path, part in parts:
            try:
                if part is not None:
                    part.check(sizes)
            except _FieldError as error:
                raise _prefixed(path, error) from None

    def build(self, setup: SimulationSetup, path: str) -> Any:
        """The :class:`~microhands.timeline.Phase`; ``path`` names it in errors."""
        from microhands.timeline import Phase

        return Phase(
            name=self.name,
            start=self.start.build(),
            actions=tuple(
                a.build(setup, f"{path}.actions.{i}") for i, a in enumerate(self.actions)
            ),
            done=None if self.done is None else self.done.build(),
        )


class TimingSection(_Section):
    """Run length and time steps, :class:`~microhands.config.TimingSpec`."""

    duration_s: Positive
    control_rate_Hz: Positive = _default(TimingSpec, "control_rate_Hz")
    substeps: Count | None = None
    record_every: Count = _default(TimingSpec, "record_every")

    @model_validator(mode="after")
    def _one_frame(self) -> TimingSection:
        if self.duration_s * self.control_rate_Hz < 1.0 - 1e-9:
            raise _FieldError("duration_s", "shorter than one control frame", self.duration_s)
        return self


class MeasurementSection(_Section):
    """Measurement model, :class:`~microhands.config.MeasurementSpec`."""

    position_noise_um: NonNegative = _default(MeasurementSpec, "position_noise_um")
    angle_noise_rad: NonNegative = _default(MeasurementSpec, "angle_noise_rad")
    latency_frames: Annotated[int, Field(ge=0)] = _default(MeasurementSpec, "latency_frames")


class OutputSection(_Section):
    """Where ``microhands run`` writes its result (relative to the working directory)."""

    path: Annotated[str, Field(min_length=1)] | None = None


# --- the scenario --------------------------------------------------------------------------


class Scenario(_Section):
    """A whole run as read from a scenario file; see the module docstring."""

    physics: PhysicsSection = Field(default_factory=PhysicsSection)
    rig: RigSection = Field(default_factory=RigSection)
    bead: BeadSection = Field(default_factory=BeadSection)
    objects: list[ObjectSection] = []
    hands: list[HandSection] = []
    fingertips: Annotated[list[FingertipSection], Field(min_length=1)]
    controller: ControllerSection = Field(default_factory=HoldControllerSection)
    timing: TimingSection
    measurement: MeasurementSection = Field(default_factory=MeasurementSection)
    plant: PlantKind = "contact"
    seed: Index = 0
    output: OutputSection = Field(default_factory=OutputSection)
    timeline: list[PhaseSection] = []

    @model_validator(mode="after")
    def _references(self) -> Scenario:
        for i, tip in enumerate(self.fingertips):
            if tip.hand is not None and tip.hand >= len(self.hands):
                raise _FieldError(
                    f"fingertips.{i}.hand", f"no such hand, {len(self.hands)} defined", tip.hand
                )
        for k, hand in enumerate(self.hands):
            if hand.object >= len(self.objects):
                raise _FieldError(
                    f"hands.{k}.object",
                    f"no such object, {len(self.objects)} defined",
                    hand.object,
                )
            if not any(tip.hand == k for tip in self.fingertips):
                raise _FieldError(f"hands.{k}", "no fingertip belongs to this hand")
        try:
            self.controller.check(len(self.fingertips), len(self.hands))
        except _FieldError as error:
            raise _FieldError(f"controller.{error.path}", error.message, error.value) from None
        self._check_timeline()
        return self

    def _check_timeline(self) -> None:
        if not self.timeline:
            return
        if self.controller.kind != "paper":
            raise _FieldError("timeline", "needs controller.kind: paper", self.controller.kind)
        names = [phase.name for phase in self.timeline]
        for i, name in enumerate(names):
            if name in names[:i]:
                raise _FieldError(f"timeline.{i}.name", "phase name used before", name)
        unassigned = frozenset(i for i, tip in enumerate(self.fingertips) if tip.hand is None)
        for i, phase in enumerate(self.timeline):
            sizes = _TimelineSizes(
                n_fingertips=len(self.fingertips), n_hands=len(self.hands),
                n_objects=len(self.objects), unassigned_fingertips=unassigned,
                phases=frozenset(names), phase=phase.name,
            )  # fmt: skip
            try:
                phase.check(sizes)
            except _FieldError as error:
                raise _prefixed(f"timeline.{i}", error) from None

    def to_setup(self) -> SimulationSetup:
        """Build the simulator's set-up.

        Returns
        -------
        SimulationSetup
            Rig, layout, timing, measurement model, plant kind and seed.

        Raises
        ------
        ScenarioError
            If the layout is inadmissible, e.g. two bodies overlap initially.
        """
        physics = self.physics
        rig = RigSpec(
            medium=Medium(
                temperature_K=physics.temperature_K,
                viscosity_pN_s_per_um2=physics.viscosity_pN_s_per_um2,
            ),
            bead=BeadSpec(**self.bead.model_dump()),
            trap=TrapSpec(**self.rig.trap.model_dump()),
            stage=StageSpec(**_tupled(self.rig.stage.model_dump())),
            fov_um=_tupled(self.rig.fov_um),
            brownian=physics.brownian,
            contact_tolerance_um=physics.contact_tolerance_um,
        )
        objects = tuple(
            ObjectSpec(
                shape=o.shape,
                semi_axes_um=o.semi_axes,
                position_um=_tupled(o.position_um),
                angle_rad=o.angle_rad,
                height_um=o.height_um,
                density_kg_per_m3=o.density_kg_per_m3,
            )
            for o in self.objects
        )
        try:
            layout = Layout(
                fingertips=tuple(FingertipSpec(**_tupled(t.model_dump())) for t in self.fingertips),
                objects=objects,
                hands=tuple(HandSpec(**h.model_dump()) for h in self.hands),
            )
        except ValueError as error:
            raise ScenarioError(str(error)) from None
        overlaps = geometry.find_overlaps(layout, rig)
        if overlaps:
            raise ScenarioError("initial overlap: " + "; ".join(overlaps))
        return SimulationSetup(
            rig=rig,
            layout=layout,
            timing=TimingSpec(**self.timing.model_dump()),
            measurement=MeasurementSpec(**self.measurement.model_dump()),
            plant=self.plant,
            seed=self.seed,
        )

    def make_controller(self, setup: SimulationSetup) -> Controller:
        """Return a fresh controller of the kind the scenario names, sized for ``setup``.

        With a ``timeline`` it is a :class:`~microhands.timeline.TaskController` wrapping the
        paper's controller.
        """
        controller = self.controller.build(setup)
        if not self.timeline:
            return controller
        from microhands.paper_controller import PaperController
        from microhands.timeline import TaskController

        assert isinstance(controller, PaperController)  # checked by _check_timeline
        phases = [phase.build(setup, f"timeline.{i}") for i, phase in enumerate(self.timeline)]
        semi_axes = np.array([o.semi_axes_um for o in setup.layout.objects], dtype=float)
        return TaskController(controller, phases, semi_axes.reshape(-1, 2))

    def to_yaml(self) -> str:
        """Return the scenario as YAML with every default spelled out.

        ``parse_scenario(s.to_yaml()) == s`` for every scenario ``s``.
        """
        data = self.model_dump(mode="json")
        return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, allow_unicode=True)


# --- reading -------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """Safe YAML loader that reads ``1e-5`` as a float and rejects repeated keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, str) and key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            if isinstance(key, str):
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)

_MESSAGES = {
    "extra_forbidden": "unknown key",
    "missing": "required key is missing",
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "finite_number": "must be finite",
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
    "string_too_short": "must not be empty",
    "list_type": "must be a list",
    "model_type": "must be a mapping",
    "too_short": "must have at least {min_length} item(s)",
    "literal_error": "must be {expected}",
    "union_tag_invalid": "unknown kind, expected one of {expected_tags}",
    "union_tag_not_found": "required key is missing",
}
_VALUELESS = frozenset({"extra_forbidden", "missing", "union_tag_not_found"})


def _show(value: Any) -> str:
    """A value as the file would spell it, cut to 60 characters."""
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _plain(value: Any) -> Any:
    """``0.0`` → ``0`` in messages such as ``must be > 0``."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


def _file_path(loc: tuple[int | str, ...], data: Any) -> list[str]:
    """Pydantic's error location as keys of the file: the tags of ``kind`` unions left out.

    A discriminated union (controller, region shape, scaling, stage trajectory) puts its tag
    into the location (``controller.paper.k_q``); the tag is recognised as the ``kind`` of the
    mapping at that point of the file's data.
    """
    path: list[str] = []
    node = data
    for part in loc:
        if isinstance(node, dict) and node.get("kind") == part:
            continue  # the union's tag, not a key of the file
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            node = None
        path.append(str(part))
    return path


def _describe(error: ErrorDetails, data: Any) -> str:
    """``<dotted.path>: <message> (got <value>)`` for one pydantic error on ``data``."""
    loc = _file_path(error["loc"], data)
    kind, ctx, value = error["type"], error.get("ctx", {}), error["input"]
    cause = ctx.get("error")
    if isinstance(cause, _FieldError):
        loc += cause.path.split(".") if cause.path else []
        message, value = cause.message, cause.value
    elif kind == "value_error":
        message = str(cause)
    elif kind in _MESSAGES:
        message = _MESSAGES[kind].format(**{k: _plain(v) for k, v in ctx.items()})
    else:
        message = error["msg"]
    if kind.startswith("union_tag"):
        loc.append("kind")
        value = ctx.get("tag")
    got = "" if kind in _VALUELESS or value is _NO_VALUE else f" (got {_show(value)})"
    return f"{'.'.join(loc) or '<top level>'}: {message}{got}"


def parse_scenario(text: str, *, source: str = "<string>") -> Scenario:
    """Parse and validate scenario YAML.

    Parameters
    ----------
    text
        The YAML text.
    source
        Name used at the start of error messages (the file name).

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    ScenarioError
        One line naming the field and the value, for YAML that is not valid, not a mapping, or
        that fails validation (the first failure is reported, with the count of the others).
    """
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(f"{source}: not valid YAML: {error.problem}{where}") from None
    except yaml.YAMLError as error:
        raise ScenarioError(f"{source}: not valid YAML: {' '.join(str(error).split())}") from None
    if data is None:
        raise ScenarioError(f"{source}: empty file, not a scenario")
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{source}: not a scenario: expected a mapping of sections (got {_show(data)})"
        )
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        errors = error.errors()
        more = f" [and {len(errors) - 1} more error(s)]" if len(errors) > 1 else ""
        line = " ".join(_describe(errors[0], data).split())
        raise ScenarioError(f"{source}: {line}{more}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path
        The YAML file.

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    ScenarioError
        If the file cannot be read or is not a valid scenario (see :func:`parse_scenario`).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, not a scenario file") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a YAML file (not UTF-8 text)") from None
    except OSError as error:
        raise ScenarioError(f"{path}: cannot read ({error.strerror})") from None
    return parse_scenario(text, source=str(path))
