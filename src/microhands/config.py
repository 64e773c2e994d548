"""A whole run's physical set-up: rig, layout, timing, plant kind, measurement model, seed."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from microhands.physics.layout import Layout
from microhands.physics.parameters import RigSpec
from microhands.vision.measurement import MeasurementSpec

PlantKind = Literal["contact", "rigid"]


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
        :data:`~microhands.physics.plant.SUBSTEPS_PER_RELAXATION_TIME` substeps per trap relaxation
        time (:func:`~microhands.physics.plant.substeps_per_frame`).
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
