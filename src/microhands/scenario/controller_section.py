"""Controller sections (``hold``, ``open_loop``, ``paper``) and the paper's stage sections.

The controller is discriminated on ``kind``; each section's ``build`` returns a fresh
:class:`~microhands.interface.Controller`. Stage trajectories are discriminated on ``kind`` too
and build the object of :mod:`microhands.control.stage_control` they describe.
"""

# Field names carry their units (power_W, control_rate_Hz), see microhands.units.

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from microhands.config import SimulationSetup
from microhands.control.paper_config import PaperControllerConfig
from microhands.control.stage_control import (
    CircleTrajectory,
    HoldTrajectory,
    LineTrajectory,
    StageGains,
    StageTrajectory,
)
from microhands.errors import ScenarioError
from microhands.interface import Controller
from microhands.scenario._base import (
    Count,
    NonNegative,
    Positive,
    PositiveVec2,
    PositiveVec4,
    Vec2,
    _default,
    _FieldError,
    _pair_for_all,
    _Section,
    _tupled,
)
from microhands.scenario.region_section import RegionSection, _check_scaling_during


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
        from microhands.control.simple import HoldController

        return HoldController()


class OpenLoopControllerSection(_ControllerSection):
    """Traps move at constant velocities, constant stage drive.

    ``trap_velocity_um_s`` is one ``[vx, vy]`` for every fingertip or one per fingertip.
    """

    kind: Literal["open_loop"] = "open_loop"
    trap_velocity_um_s: list[Vec2]
    stage_input_pN: Vec2 = [0.0, 0.0]  # noqa: RUF012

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

        from microhands.control.simple import OpenLoopController

        velocity = np.array(self.trap_velocity_um_s, dtype=float)
        return OpenLoopController(
            trap_velocity_um_s=np.broadcast_to(velocity, (len(setup.layout.fingertips), 2)).copy(),
            stage_input_pN=np.array(self.stage_input_pN, dtype=float),
        )


class _TrajectorySection(_Section):
    """Base of the desired stage trajectories z_d(t) (stage frame, µm)."""

    def build(self, setup: SimulationSetup) -> StageTrajectory:
        """The trajectory of :mod:`microhands.control.stage_control`."""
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
    """Stage controller constants (39)–(43), :class:`~microhands.control.stage_control.StageGains`.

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
    """The paper's cooperative controller,
    :class:`~microhands.control.paper_controller.PaperController`.

    Every constant of :class:`~microhands.control.paper_config.PaperControllerConfig` is a field of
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
    compiled: bool = _default(PaperControllerConfig, "compiled")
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
        from microhands.control.paper_controller import PaperController
        from microhands.lyapunov import true_omega_per_s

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


ControllerSection = Annotated[
    HoldControllerSection | OpenLoopControllerSection | PaperControllerSection,
    Field(discriminator="kind"),
]
