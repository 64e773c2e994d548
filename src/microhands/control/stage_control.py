"""Stage trajectories and the adaptive stage controller (39)–(43).

``ż_r = ż_d − σ (z − z_d)`` (39), ``s = ż − ż_r`` (40),
``u = −K_s s + Γz(ż_r, z̈_r) θ̂z`` (42), ``dθ̂z/dt = −L_s Γzᵀ(ż_r, z̈_r) s`` (43), with
``Γz(a, b) = [[b₁, 0, a₁, 0], [0, b₂, 0, a₂]]`` so that ``M z̈ + B ż = Γz(ż, z̈) θz`` with
``θz = (m₁, m₂, b₁, b₂)`` (2). The estimate is integrated at the control rate (forward Euler
over one control period). The controller reads only the measured stage position and velocity.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class StageTrajectory(Protocol):
    """Desired stage position z_d(t) with its first two derivatives."""

    def at(self, time_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(z_d, ż_d, z̈_d) at ``time_s``, each (2,)."""
        ...


@dataclass(frozen=True, kw_only=True, slots=True)
class HoldTrajectory:
    """Stay at one point (point-to-point regulation when it differs from the start).

    Parameters
    ----------
    position_um
        The point z_d.
    """

    position_um: tuple[float, float]

    def at(self, time_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(z_d, 0, 0)."""
        return np.array(self.position_um, dtype=float), np.zeros(2), np.zeros(2)


@dataclass(frozen=True, kw_only=True, slots=True)
class CircleTrajectory:
    """``z_d = centre + radius (cos(ωt + φ), sin(ωt + φ))`` (the paper's experiment 1).

    Parameters
    ----------
    centre_um, radius_um
        Circle of the path.
    angular_rate_rad_s
        ω (0.4 rad/s in the paper).
    phase_rad
        φ.
    """

    centre_um: tuple[float, float]
    radius_um: float
    angular_rate_rad_s: float
    phase_rad: float = 0.0

    def at(self, time_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity and acceleration on the circle."""
        w = self.angular_rate_rad_s
        a = w * time_s + self.phase_rad
        unit = np.array([np.cos(a), np.sin(a)])
        tangent = np.array([-np.sin(a), np.cos(a)])
        r = self.radius_um
        return np.asarray(self.centre_um) + r * unit, r * w * tangent, -r * w * w * unit


@dataclass(frozen=True, kw_only=True, slots=True)
class LineTrajectory:
    """``z_d = start + velocity · (t − t0)`` from ``t0`` on (and ``start`` before it).

    Parameters
    ----------
    start_um, velocity_um_s
        Start point and constant velocity.
    start_time_s
        t0.
    """

    start_um: tuple[float, float]
    velocity_um_s: tuple[float, float]
    start_time_s: float = 0.0

    def at(self, time_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity and zero acceleration on the line."""
        elapsed = max(0.0, time_s - self.start_time_s)
        velocity = np.asarray(self.velocity_um_s, dtype=float)
        moving = velocity if time_s >= self.start_time_s else np.zeros(2)
        return np.asarray(self.start_um) + velocity * elapsed, moving, np.zeros(2)


def regressor(velocity: FloatArray, acceleration: FloatArray) -> FloatArray:
    """Γz(ż, z̈) of (2): ``[[z̈₁, 0, ż₁, 0], [0, z̈₂, 0, ż₂]]``, shape (2, 4)."""
    return np.array(
        [[acceleration[0], 0.0, velocity[0], 0.0], [0.0, acceleration[1], 0.0, velocity[1]]]
    )


@dataclass(frozen=True, kw_only=True, slots=True)
class StageGains:
    """Constants of the stage controller (the paper's experiment 1 values by default).

    Parameters
    ----------
    sigma_per_s
        σ of (39).
    K_s
        Diagonal of the feedback gain K_s of (42), pN·s/µm.
    L_s
        Diagonal of the adaptation gain L_s of (43), one per entry of θz.
    initial_estimate
        θ̂z(0) = (m̂₁, m̂₂, b̂₁, b̂₂): a nominal identification of the stage (the defaults equal
        the default rig's M and B).
    """

    sigma_per_s: float = 1.0
    K_s: tuple[float, float] = (0.5, 0.5)
    L_s: tuple[float, float, float, float] = (1e-5, 1e-5, 1e-5, 1e-5)
    initial_estimate: tuple[float, float, float, float] = (0.1, 0.1, 1.0, 1.0)


@dataclass(kw_only=True)
class StageController:
    """Adaptive sliding controller of the stage, (39)–(43).

    Parameters
    ----------
    gains
        σ, K_s, L_s and the initial estimate.
    trajectory
        The desired stage trajectory.
    """

    gains: StageGains
    trajectory: StageTrajectory
    estimate: FloatArray = field(init=False)
    sliding: FloatArray = field(init=False)
    target: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.estimate = np.array(self.gains.initial_estimate, dtype=float)
        self.sliding = np.zeros(2)
        self.target = np.zeros(2)

    def step(
        self, time_s: float, position_um: FloatArray, velocity_um_s: FloatArray, period_s: float
    ) -> FloatArray:
        """Stage input u for this control period; updates θ̂z by one Euler step of (43)."""
        g = self.gains
        z_d, zd_dot, zd_ddot = self.trajectory.at(time_s)
        error = position_um - z_d
        zr_dot = zd_dot - g.sigma_per_s * error
        zr_ddot = zd_ddot - g.sigma_per_s * (velocity_um_s - zd_dot)
        self.sliding = velocity_um_s - zr_dot
        gamma = regressor(zr_dot, zr_ddot)
        u = -np.asarray(g.K_s) * self.sliding + gamma @ self.estimate
        self.estimate = self.estimate - period_s * np.asarray(g.L_s) * (gamma.T @ self.sliding)
        self.target = z_d
        return u
