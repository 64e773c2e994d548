"""Sections of the physical set-up: medium, rig, bodies, layout, timing, measurement, output.

Each field defaults to the value of the matching dataclass in :mod:`microhands.physics.parameters`,
:mod:`microhands.physics.layout` or :mod:`microhands.config`.
"""

# Field names carry their units (power_W, control_rate_Hz), see microhands.units.

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, Field, model_validator

from microhands.config import TimingSpec
from microhands.physics.parameters import (
    BeadSpec,
    Medium,
    ObjectShape,
    ObjectSpec,
    RigSpec,
    StageSpec,
    TrapProfile,
    TrapSpec,
)
from microhands.scenario._base import (
    Count,
    Index,
    NonNegative,
    Positive,
    PositiveVec2,
    Vec2,
    _default,
    _FieldError,
    _pair,
    _Section,
)
from microhands.vision.camera import CameraSpec
from microhands.vision.measurement import CameraFeedbackSpec, MeasurementSpec

WATER_RANGE_K = (273.15, 373.15)
"""Temperatures for which the water viscosity of :mod:`microhands.physics.laws` is defined."""


class PhysicsSection(_Section):
    """Medium and physics switches (:class:`~microhands.physics.parameters.Medium`, RigSpec
    flags)."""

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
    """Optical traps, :class:`~microhands.physics.parameters.TrapSpec`."""

    power_W: Positive = _default(TrapSpec, "power_W")
    stiffness_per_power_pN_per_um_per_W: Positive = _default(
        TrapSpec, "stiffness_per_power_pN_per_um_per_W"
    )
    profile: TrapProfile = _default(TrapSpec, "profile")
    speed_limit_um_s: Positive | None = None
    escape_distance_factor: Positive = _default(TrapSpec, "escape_distance_factor")
    time_shared_dwell_s: Positive | None = None


class StageSection(_Section):
    """Motorised stage, :class:`~microhands.physics.parameters.StageSpec`."""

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
    """The fingertips' beads, :class:`~microhands.physics.parameters.BeadSpec`."""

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
    """A micro-hand, :class:`~microhands.physics.layout.HandSpec`."""

    object: Index
    name: str = ""


class FingertipSection(_Section):
    """A fingertip, :class:`~microhands.physics.layout.FingertipSpec` (``hand: null`` for none)."""

    position_um: Vec2
    hand: Index | None = None
    trap_power_W: NonNegative | None = None


MAX_SUBSTEPS = 1_000_000
"""Most physics substeps per frame a scenario may ask for (the automatic choice is about 90)."""
MAX_LATENCY_FRAMES = 10_000
"""Longest measurement latency in frames (48 s at 210 frames/s)."""
MAX_CAMERA_PIXELS = 8192
"""Largest synthetic-camera image side in pixels."""


class TimingSection(_Section):
    """Run length and time steps, :class:`~microhands.config.TimingSpec`."""

    duration_s: Positive
    control_rate_Hz: Positive = _default(TimingSpec, "control_rate_Hz")
    substeps: Annotated[int, Field(ge=1, le=MAX_SUBSTEPS)] | None = None
    record_every: Count = _default(TimingSpec, "record_every")

    @model_validator(mode="after")
    def _one_frame(self) -> TimingSection:
        if self.duration_s * self.control_rate_Hz < 1.0 - 1e-9:
            raise _FieldError("duration_s", "shorter than one control frame", self.duration_s)
        return self


Probability = Annotated[float, Field(ge=0, lt=1)]
PixelCounts = Annotated[
    list[Annotated[int, Field(ge=16, le=MAX_CAMERA_PIXELS)]], Field(min_length=2, max_length=2)
]


class CameraSection(_Section):
    """Camera feedback, :class:`~microhands.vision.measurement.CameraFeedbackSpec`: the synthetic
    camera's main settings (:class:`~microhands.vision.camera.CameraSpec` for the others) and the
    frame-drop and missed-detection probabilities. The camera's FOV is the rig's."""

    resolution_px: Annotated[
        list[Annotated[int, Field(ge=16)]], Field(min_length=2, max_length=2)
    ] = _default(CameraSpec, "resolution_px")
    bit_depth: Literal[8, 12] = _default(CameraSpec, "bit_depth")
    exposure_s: Positive = _default(CameraSpec, "exposure_s")
    latency_frames: Annotated[int, Field(ge=0, le=MAX_LATENCY_FRAMES)] = _default(
        CameraSpec, "latency_frames"
    )
    read_noise_electrons: NonNegative = _default(CameraSpec, "read_noise_electrons")
    illumination_nonuniformity: Annotated[float, Field(ge=0, lt=1)] = _default(
        CameraSpec, "illumination_nonuniformity"
    )
    defocus_um: NonNegative = _default(CameraSpec, "defocus_um")
    drop_probability: Probability = _default(CameraFeedbackSpec, "drop_probability")
    miss_probability: Probability = _default(CameraFeedbackSpec, "miss_probability")

    def build(self) -> CameraFeedbackSpec:
        """The camera feedback settings."""
        data = self.model_dump()
        drop, miss = data.pop("drop_probability"), data.pop("miss_probability")
        data["resolution_px"] = tuple(data["resolution_px"])
        return CameraFeedbackSpec(
            camera=CameraSpec(**data), drop_probability=drop, miss_probability=miss
        )


class MeasurementSection(_Section):
    """Measurement model, :class:`~microhands.vision.measurement.MeasurementSpec`: Gaussian noise
    and latency, or, with ``camera``, the camera pipeline."""

    position_noise_um: NonNegative = _default(MeasurementSpec, "position_noise_um")
    angle_noise_rad: NonNegative = _default(MeasurementSpec, "angle_noise_rad")
    latency_frames: Annotated[int, Field(ge=0, le=MAX_LATENCY_FRAMES)] = _default(
        MeasurementSpec, "latency_frames"
    )
    camera: CameraSection | None = None

    def build(self) -> MeasurementSpec:
        """The measurement spec."""
        return MeasurementSpec(
            position_noise_um=self.position_noise_um,
            angle_noise_rad=self.angle_noise_rad,
            latency_frames=self.latency_frames,
            camera=None if self.camera is None else self.camera.build(),
        )


class OutputSection(_Section):
    """Where ``microhands run`` writes its result (relative to the working directory)."""

    path: Annotated[str, Field(min_length=1)] | None = None
