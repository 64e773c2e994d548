"""Measurement models: how the true state reaches the controller.

:class:`GaussianDelayedMeasurement` adds white Gaussian noise to every coordinate and delivers
each frame's measurement ``latency_frames`` frames late (the controller gets the first
measurement until the pipeline has filled). Other models (the camera pipeline) implement the
same :class:`MeasurementModel` protocol.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from microhands.interface import Measurement
from microhands.vision.camera import CameraSpec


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
    """How the rig measures positions (a pluggable model; see :mod:`microhands.vision.measurement`).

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
        then unused): :class:`microhands.vision.camera_loop.CameraMeasurement`.
    """

    position_noise_um: float = 0.0
    angle_noise_rad: float = 0.0
    latency_frames: int = 0
    camera: CameraFeedbackSpec | None = None


class MeasurementModel(Protocol):
    """Turns the true state of a frame into what the controller receives."""

    def observe(self, truth: Measurement) -> Measurement:
        """Return the measurement the controller sees at this frame."""
        ...


class GaussianDelayedMeasurement:
    """White position/angle noise and a fixed latency in frames.

    Parameters
    ----------
    spec
        Noise levels and latency.
    rng
        Source of the noise.
    """

    def __init__(self, spec: MeasurementSpec, rng: np.random.Generator) -> None:
        self._spec = spec
        self._rng = rng
        self._queue: deque[Measurement] = deque()

    def _noisy(self, truth: Measurement) -> Measurement:
        sigma, sigma_angle = self._spec.position_noise_um, self._spec.angle_noise_rad
        if sigma == 0.0 and sigma_angle == 0.0:
            return truth
        rng = self._rng
        return replace(
            truth,
            fingertip_position_um=truth.fingertip_position_um
            + sigma * rng.standard_normal(truth.fingertip_position_um.shape),
            object_position_um=truth.object_position_um
            + sigma * rng.standard_normal(truth.object_position_um.shape),
            object_angle_rad=truth.object_angle_rad
            + sigma_angle * rng.standard_normal(truth.object_angle_rad.shape),
        )

    def observe(self, truth: Measurement) -> Measurement:
        """Queue this frame's noisy measurement and deliver the one ``latency_frames`` old."""
        self._queue.append(self._noisy(truth))
        if len(self._queue) > self._spec.latency_frames + 1:
            self._queue.popleft()
        return self._queue[0]
