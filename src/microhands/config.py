"""A whole run's physical set-up: rig, layout, timing, plant kind, measurement model, seed."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from microhands.camera import CameraSpec
from microhands.layout import Layout
from microhands.parameters import RigSpec

PlantKind = Literal["contact", "rigid"]

SUBSTEPS_PER_RELAXATION_TIME = 40
"""Physics substeps per trap relaxation time γ/κ (see :meth:`TimingSpec.substeps_for`).

Euler–Maruyama on a trapped bead over-estimates ⟨x²⟩ by a factor 1/(1 − κΔt/(2γ)): 40 substeps
per γ/κ keep that bias at 1.3 % and the deterministic relaxation error below 1.3 % per step.
"""

RK4_SUBSTEPS_PER_RELAXATION_TIME = 8
"""Substeps per relaxation time for the deterministic RK4 integration of the rigid-grasp plant:
its local error per step is ~ (Δt/τ)⁵/120 ≈ 2e-7, far below anything the controller sees.
"""


@dataclass(frozen=True, kw_only=True, slots=True)
class TimingSpec:
    """Control and physics time steps.

    Parameters
    ----------
    duration_s
        Length of the run.
    control_rate_Hz
        Frame rate of the camera and controller (210 frames/s for the paper's Basler camera);
        commands are held constant over a frame (zero-order hold).
    substeps
        Physics substeps per frame; ``None`` chooses the smallest number with at least
        :data:`SUBSTEPS_PER_RELAXATION_TIME` substeps per trap relaxation time.
    record_every
        Record one frame in this many (decimation keeps long runs' memory bounded).
    """

    duration_s: float
    control_rate_Hz: float = 210.0
    substeps: int | None = None
    record_every: int = 1

    @property
    def control_period_s(self) -> float:
        """1 / control_rate_Hz."""
        return 1.0 / self.control_rate_Hz

    @property
    def n_frames(self) -> int:
        """Number of control frames in the run."""
        return math.floor(self.duration_s * self.control_rate_Hz + 1e-9)

    def substeps_for(
        self,
        shortest_relaxation_time_s: float,
        per_relaxation_time: int = SUBSTEPS_PER_RELAXATION_TIME,
    ) -> int:
        """Substeps per frame for a plant whose fastest relaxation time is the one given.

        Parameters
        ----------
        shortest_relaxation_time_s
            Fastest relaxation time of the plant (``inf``: nothing relaxes, one substep).
        per_relaxation_time
            Substeps wanted per relaxation time (depends on the integrator).
        """
        if self.substeps is not None:
            return self.substeps
        if not math.isfinite(shortest_relaxation_time_s):
            return 1
        per_frame = self.control_period_s / shortest_relaxation_time_s
        return max(1, math.ceil(per_frame * per_relaxation_time))


@dataclass(frozen=True, kw_only=True, slots=True)
class CameraFeedbackSpec:
    """Feed the controller from the synthetic camera, detection and tracking.

    Parameters
    ----------
    camera
        The synthetic camera (its FOV is the rig's; its ``latency_frames`` delays measurements).
    drop_probability
        Probability that a frame is lost (the tracker predicts through it).
    miss_probability
        Probability that any one bead detection is missing from a frame.
    """

    camera: CameraSpec = field(default_factory=CameraSpec)
    drop_probability: float = 0.0
    miss_probability: float = 0.0


@dataclass(frozen=True, kw_only=True, slots=True)
class MeasurementSpec:
    """How the rig measures positions (a pluggable model; see :mod:`microhands.measurement`).

    Parameters
    ----------
    position_noise_um
        Standard deviation of white Gaussian noise on each measured coordinate.
    angle_noise_rad
        Standard deviation of the noise on measured object angles.
    latency_frames
        The controller receives the measurement this many frames late.
    camera
        If given, positions come from the camera pipeline instead (the three fields above are
        then unused): :class:`microhands.camera_loop.CameraMeasurement`.
    """

    position_noise_um: float = 0.0
    angle_noise_rad: float = 0.0
    latency_frames: int = 0
    camera: CameraFeedbackSpec | None = None


@dataclass(frozen=True, kw_only=True, slots=True)
class SimulationSetup:
    """Everything the simulator needs apart from the controller.

    Parameters
    ----------
    rig, layout, timing, measurement
        See their classes.
    plant
        ``"contact"``: full model (3)–(4) with hard-body contacts; ``"rigid"``: the paper's
        reduced rigid-grasp model (7)–(8) with rotation.
    seed
        Seed of every random number in the run (Brownian motion, measurement noise).
    """

    rig: RigSpec
    layout: Layout
    timing: TimingSpec
    measurement: MeasurementSpec = field(default_factory=MeasurementSpec)
    plant: PlantKind = "contact"
    seed: int = 0
