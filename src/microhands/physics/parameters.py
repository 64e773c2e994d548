"""Frozen parameter sets of the rig: medium, beads, traps, target objects and the stage.

Derived quantities (drag, diffusion, stiffness, relaxation times) are properties computed from
the primary ones, never stored, so a changed viscosity or power can never leave a stale drag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from microhands.physics import laws
from microhands.units import thermal_energy_pN_um

ROOM_TEMPERATURE_K = 298.15


@dataclass(frozen=True, kw_only=True, slots=True)
class Medium:
    """The liquid the sample sits in.

    Parameters
    ----------
    temperature_K
        Absolute temperature (default 25 °C).
    viscosity_pN_s_per_um2
        Dynamic viscosity; ``None`` takes water at ``temperature_K``
        (:func:`microhands.physics.laws.water_viscosity_pN_s_per_um2`, 8.90e-4 at 25 °C).
    """

    temperature_K: float = ROOM_TEMPERATURE_K
    viscosity_pN_s_per_um2: float | None = None

    @property
    def viscosity(self) -> float:
        """Viscosity in pN·s/µm² actually used."""
        if self.viscosity_pN_s_per_um2 is not None:
            return self.viscosity_pN_s_per_um2
        return laws.water_viscosity_pN_s_per_um2(self.temperature_K)

    @property
    def kT_pN_um(self) -> float:
        """Thermal energy kT in pN·µm."""
        return thermal_energy_pN_um(self.temperature_K)


@dataclass(frozen=True, kw_only=True, slots=True)
class BeadSpec:
    """A trappable bead used as a fingertip (defaults: the paper's 5 µm latex beads).

    Parameters
    ----------
    radius_um
        Bead radius a (2.5 µm for a 5 µm bead).
    density_kg_per_m3
        Bead density (1500 kg/m³ in the paper); enters only the momentum relaxation time that
        justifies the overdamped model.
    refractive_index
        Refractive index (1.60); documented, used by the camera model.
    height_um
        Height of the bead centre above the coverslip for Faxén's wall correction;
        ``None`` means bulk (no correction).
    """

    radius_um: float = 2.5
    density_kg_per_m3: float = 1500.0
    refractive_index: float = 1.60
    height_um: float | None = None

    def drag_pN_s_per_um(self, medium: Medium) -> float:
        """Translational drag 6πηa, times Faxén's factor when a height is given."""
        drag = laws.stokes_drag_pN_s_per_um(medium.viscosity, self.radius_um)
        if self.height_um is not None:
            drag *= laws.faxen_parallel_factor(self.radius_um, self.height_um)
        return drag

    def diffusion_um2_per_s(self, medium: Medium) -> float:
        """Stokes–Einstein diffusion coefficient D = kT/γ."""
        return medium.kT_pN_um / self.drag_pN_s_per_um(medium)

    def momentum_relaxation_time_s(self, medium: Medium) -> float:
        """m/γ, the time below which inertia matters (≈ 2 µs for the paper's bead)."""
        mass = laws.sphere_mass_pN_s2_per_um(self.radius_um, self.density_kg_per_m3)
        return mass / self.drag_pN_s_per_um(medium)


TrapProfile = Literal["gaussian", "linear"]


@dataclass(frozen=True, kw_only=True, slots=True)
class TrapSpec:
    """The optical traps (one per fingertip) and their calibration.

    The restoring force on a bead at displacement ``d`` from the trap centre is

    * ``"gaussian"`` (default): ``F = −κ d exp(−|d|²/(2w²))``, linear with stiffness κ near the
      centre, peaking at ``|d| = w`` with ``F_max = κ w e^(−1/2)`` and falling off beyond, as a
      real trap does; ``w`` is the bead radius (ray-optics traps of beads larger than the
      wavelength peak near one radius);
    * ``"linear"``: ``F = −κ d`` everywhere (the paper's model (3); no escape possible).

    Parameters
    ----------
    power_W
        Laser power per trap at the sample (0.1 W in the paper).
    stiffness_per_power_pN_per_um_per_W
        Calibration κ/P. The default 200 pN/µm per W gives κ = 20 pN/µm at 0.1 W, inside the
        5–50 pN/µm the literature reports for 5 µm beads at 100 mW, and a peak force of 30 pN,
        i.e. a trapping efficiency Q = F c / (n P) ≈ 0.07 in water, typical of such traps.
    profile
        Force profile, see above.
    speed_limit_um_s
        Maximum speed at which the device can move a trap (AOD/SLM); ``None`` = unlimited, the
        trap jumps to each new command.
    escape_distance_factor
        A bead is recorded as escaped when its distance to its trap exceeds this many bead radii
        (default 2: the restoring force has fallen to 45 % of its peak and keeps falling).
    time_shared_dwell_s
        ``None`` (default): every trap is lit all the time. A time: the traps are one beam
        time-shared (an AOD) that dwells this long on each fingertip's trap in index order, so
        trap i of N is lit during ``[i t_d, (i + 1) t_d)`` of every cycle ``N t_d``, with N times
        its fingertip's stiffness (which is the time average). The contact plant integrates the
        force over the lit part of each substep, so a cycle slow against the lit relaxation
        time shows its ripple (:mod:`microhands.physics.time_sharing`).
    """

    power_W: float = 0.1
    stiffness_per_power_pN_per_um_per_W: float = 200.0
    profile: TrapProfile = "gaussian"
    speed_limit_um_s: float | None = None
    escape_distance_factor: float = 2.0
    time_shared_dwell_s: float | None = None

    def __post_init__(self) -> None:
        dwell = self.time_shared_dwell_s
        if dwell is not None and not (math.isfinite(dwell) and dwell > 0):
            raise ValueError(f"time_shared_dwell_s must be finite and > 0 s (got {dwell})")

    @property
    def stiffness_pN_per_um(self) -> float:
        """Trap stiffness κ = (κ/P) · P."""
        return self.stiffness_per_power_pN_per_um_per_W * self.power_W

    def peak_force_pN(self, bead: BeadSpec) -> float:
        """Largest restoring force the trap can exert on ``bead`` (``inf`` if linear)."""
        if self.profile == "linear":
            return math.inf
        return self.stiffness_pN_per_um * bead.radius_um * math.exp(-0.5)

    def escape_speed_um_s(self, bead: BeadSpec, medium: Medium) -> float:
        """Speed above which a moving trap loses the bead: F_max / γ."""
        return self.peak_force_pN(bead) / bead.drag_pN_s_per_um(medium)


ObjectShape = Literal["circle", "ellipse"]


@dataclass(frozen=True, kw_only=True, slots=True)
class ObjectSpec:
    """An untrappable target object (a cornflour grain, a cell) seen in the focal plane.

    Parameters
    ----------
    shape
        ``"circle"`` (a sphere in 3-D) or ``"ellipse"`` (a prolate spheroid in 3-D).
    semi_axes_um
        (a, b): semi-axes along the body x and y axes; equal for a circle.
    position_um
        Initial centre in the stage frame.
    angle_rad
        Initial orientation of the body x axis.
    height_um
        Height of the centre above the coverslip for wall corrections (``None``: bulk).
    density_kg_per_m3
        Density (starch ≈ 1500 kg/m³); documented, not used by the overdamped model.
    """

    shape: ObjectShape = "circle"
    semi_axes_um: tuple[float, float] = (4.0, 4.0)
    position_um: tuple[float, float] = (0.0, 0.0)
    angle_rad: float = 0.0
    height_um: float | None = None
    density_kg_per_m3: float = 1500.0

    @property
    def bounding_radius_um(self) -> float:
        """Radius of the smallest circle about the centre that contains the object."""
        return max(self.semi_axes_um)

    def drag(self, medium: Medium) -> tuple[float, float, float]:
        """Body-frame drag ``(γ_x, γ_y)`` in pN·s/µm and rotational drag ``γ_r`` in pN·µm·s."""
        a, b = self.semi_axes_um
        eta = medium.viscosity
        if self.shape == "circle" or a == b:
            gx = gy = laws.stokes_drag_pN_s_per_um(eta, a)
            gr = laws.stokes_rotational_drag_pN_um_s(eta, a)
        else:
            par, perp, gr = laws.prolate_spheroid_drag(eta, max(a, b), min(a, b))
            gx, gy = (par, perp) if a >= b else (perp, par)
        if self.height_um is not None:
            radius = min(a, b)
            factor = laws.faxen_parallel_factor(radius, self.height_um)
            gx, gy = gx * factor, gy * factor
            gr *= laws.wall_rotational_factor(radius, self.height_um)
        return gx, gy, gr


@dataclass(frozen=True, kw_only=True, slots=True)
class StageSpec:
    """The motorised (robot-assisted) stage, model (1): ``M z̈ + B ż = u``.

    ``u`` is the drive command the controller sends, in pN-equivalent force; M and B are the
    effective mass and damping of the stage's servo loop *in those units* (identified from a step
    response, not the carriage's mass). The defaults give a time constant M/B = 0.1 s and a top
    speed u/B = 1 µm/s per pN of drive.

    Parameters
    ----------
    mass_pN_s2_per_um
        Diagonal of M.
    damping_pN_s_per_um
        Diagonal of B.
    range_um
        ((x_min, x_max), (y_min, y_max)) of travel of the FOV origin; the default is the paper's
        120 mm × 100 mm, centred on 0. The stage stops at the end of travel (event recorded).
    resolution_um
        Position resolution (0.01 µm).
    quantize
        If true, the stage realises positions on the resolution grid (the encoder reads and the
        traps sit at the quantised position).
    initial_position_um, initial_velocity_um_s
        Initial state.
    """

    mass_pN_s2_per_um: tuple[float, float] = (0.1, 0.1)
    damping_pN_s_per_um: tuple[float, float] = (1.0, 1.0)
    range_um: tuple[tuple[float, float], tuple[float, float]] = (
        (-60_000.0, 60_000.0),
        (-50_000.0, 50_000.0),
    )
    resolution_um: float = 0.01
    quantize: bool = False
    initial_position_um: tuple[float, float] = (0.0, 0.0)
    initial_velocity_um_s: tuple[float, float] = (0.0, 0.0)

    @property
    def time_constant_s(self) -> NDArray[np.float64]:
        """M/B per axis."""
        return np.asarray(self.mass_pN_s2_per_um) / np.asarray(self.damping_pN_s_per_um)


@dataclass(frozen=True, kw_only=True, slots=True)
class RigSpec:
    """Everything physical about the rig except the bodies' initial layout.

    Parameters
    ----------
    medium, bead, trap, stage
        See their classes.
    fov_um
        Size of the camera's field of view (47.95 × 36.11 µm in the paper); the FOV frame has
        its origin at the FOV's corner, so trap commands lie in ``[0, fov_x] × [0, fov_y]``.
    brownian
        Thermal noise on or off.
    contact_tolerance_um
        Largest interpenetration of two bodies the contact solver leaves at the end of a substep.
    """

    medium: Medium = field(default_factory=Medium)
    bead: BeadSpec = field(default_factory=BeadSpec)
    trap: TrapSpec = field(default_factory=TrapSpec)
    stage: StageSpec = field(default_factory=StageSpec)
    fov_um: tuple[float, float] = (47.95, 36.11)
    brownian: bool = True
    contact_tolerance_um: float = 0.005

    @property
    def trap_relaxation_time_s(self) -> float:
        """γ/κ of a fingertip in its trap (≈ 2.1 ms by default)."""
        return self.bead.drag_pN_s_per_um(self.medium) / self.trap.stiffness_pN_per_um
