"""An acousto-optic deflector pair as the rig's trap device: positions → drive frequencies,
one beam time-shared among the traps.

Each axis's deflector steers the beam by an angle proportional to its acoustic drive
frequency, so a trap at FOV position q (µm) needs the drive frequencies

    f = f₀ + M (q − q₀)                                         (MHz)

with M (MHz per µm, 2 × 2: the deflectors need not be aligned with the camera) and the
reference (q₀, f₀) from the camera↔trap calibration (docs/calibration.md: fit device
coordinates = frequencies against camera pixels, then express per FOV µm). The beam visits the
traps in turn, dwelling ``dwell_s`` on each: one cycle is N × dwell, the pattern can change
once a cycle (the device's update rate 1/cycle and latency one cycle), and trap i is lit a
fraction d_i of the time, so it holds with the time-averaged stiffness κ_b d_i
(:mod:`microhands.physics.time_sharing`), with a ripple where the cycle is slow against the lit
relaxation time γ/κ_b (simulated by the contact plant: :func:`time_shared_setup`). A
frequency outside the deflectors' band is a position the device cannot reach:
:class:`~microhands.rig.devices.DeviceError`, before anything is sent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from microhands.config import SimulationSetup
from microhands.physics.time_sharing import duty_cycles, equal_dwell_ripple
from microhands.rig.devices import DeviceError

if TYPE_CHECKING:
    from microhands.calibration.affine import TrapCalibration

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, slots=True)
class AODSpec:
    """A deflector pair and its driver.

    Parameters
    ----------
    mhz_per_um
        M, 2 × 2 (rows: x and y deflector; columns: FOV x, y).
    reference_fov_um, reference_MHz
        q₀ and f₀: a FOV point and its drive frequencies.
    band_MHz
        ((low, high), (low, high)) of each deflector.
    dwell_s
        Time the beam stays on each trap.
    min_dwell_s
        The driver's shortest dwell (the acoustic wave's transit across the beam: a few µs).
    """

    mhz_per_um: tuple[tuple[float, float], tuple[float, float]] = ((0.25, 0.0), (0.0, 0.25))
    reference_fov_um: tuple[float, float] = (23.975, 18.055)
    reference_MHz: tuple[float, float] = (75.0, 75.0)
    band_MHz: tuple[tuple[float, float], tuple[float, float]] = ((60.0, 90.0), (60.0, 90.0))
    dwell_s: float = 10e-6
    min_dwell_s: float = 2e-6

    def __post_init__(self) -> None:
        matrix = np.asarray(self.mhz_per_um, dtype=float)
        if matrix.shape != (2, 2) or not np.all(np.isfinite(matrix)):
            raise ValueError("AOD: mhz_per_um must be a finite 2 × 2 matrix")
        if abs(np.linalg.det(matrix)) < 1e-12:
            raise ValueError("AOD: mhz_per_um is singular (the deflectors do not span the plane)")
        if not (math.isfinite(self.dwell_s) and self.dwell_s >= self.min_dwell_s > 0):
            raise ValueError(f"AOD: dwell must be ≥ the driver's {self.min_dwell_s:g} s")
        for low, high in self.band_MHz:
            if not (0 < low < high):
                raise ValueError("AOD: each band must be (low, high) with 0 < low < high")

    @classmethod
    def from_calibration(
        cls, calibration: TrapCalibration, pixel_size_um: tuple[float, float], **settings: Any
    ) -> AODSpec:
        """The deflectors of an affine camera↔trap calibration whose device coordinates are
        the drive frequencies (MHz): M and (q₀, f₀) at the calibration's centre."""
        if calibration.order != 1:
            raise ValueError("AOD: the calibration is second order; the AOD map is affine")
        forward = calibration.camera_to_trap
        pixel = np.asarray(pixel_size_um, dtype=float)
        matrix = forward.linear_part / pixel  # MHz per px → per µm, column by column
        centre_px = forward.centre
        reference_um = (centre_px + 0.5) * pixel
        reference_mhz = forward(centre_px[None])[0]
        return cls(mhz_per_um=tuple(map(tuple, matrix.tolist())),  # type: ignore[arg-type]
                   reference_fov_um=tuple(reference_um.tolist()),  # type: ignore[arg-type]
                   reference_MHz=tuple(reference_mhz.tolist()), **settings)  # fmt: skip

    def cycle_s(self, n_traps: int) -> float:
        """One cycle over ``n_traps`` traps."""
        return max(n_traps, 1) * self.dwell_s


class AODTrapDevice:
    """:class:`~microhands.rig.devices.TrapDevice` driving an AOD pair through ``send``.

    Parameters
    ----------
    spec
        The deflectors.
    n_traps
        Traps in the cycle (fixed for a run: the duty of each is 1/N).
    send
        Takes the frequencies (N, 2) in MHz and the dwell (s): the driver (a DDS board's
        call, or the virtual rig's traps).
    on_positions
        Optional: also told the FOV positions sent (the virtual rig's traps take positions).
    """

    def __init__(
        self,
        spec: AODSpec,
        n_traps: int,
        send: Callable[[FloatArray, float], None],
        on_positions: Callable[[FloatArray], None] | None = None,
    ) -> None:
        self.spec = spec
        self.n_traps = n_traps
        self._send = send
        self._on_positions = on_positions
        self._matrix = np.asarray(spec.mhz_per_um, dtype=float)
        self._q0 = np.asarray(spec.reference_fov_um, dtype=float)
        self._f0 = np.asarray(spec.reference_MHz, dtype=float)
        band = np.asarray(spec.band_MHz, dtype=float)
        self._low, self._high = band[:, 0], band[:, 1]
        self.held = False
        self.last_MHz: FloatArray | None = None

    @property
    def latency_s(self) -> float:
        """A new pattern takes effect at the next cycle."""
        return self.spec.cycle_s(self.n_traps)

    @property
    def max_update_rate_Hz(self) -> float:
        """One pattern per cycle."""
        return 1.0 / self.spec.cycle_s(self.n_traps)

    @property
    def duty(self) -> FloatArray:
        """Each trap's lit fraction (equal dwells: 1/N)."""
        return duty_cycles(np.full(self.n_traps, self.spec.dwell_s))

    def frequencies_MHz(self, positions_fov_um: FloatArray) -> FloatArray:
        """f = f₀ + M (q − q₀) for (N, 2) positions (vectorised; the per-frame update)."""
        q = np.asarray(positions_fov_um, dtype=float).reshape(-1, 2)
        return self._f0 + (q - self._q0) @ self._matrix.T

    def set_positions(self, positions_fov_um: FloatArray) -> None:
        """Send the pattern as frequencies; a position outside the band raises first."""
        if self.held:
            return
        f = self.frequencies_MHz(positions_fov_um)
        outside = np.any((f < self._low) | (f > self._high), axis=1)
        if outside.any():
            first = int(np.argmax(outside))
            raise DeviceError(f"AOD: trap {first} at {np.round(positions_fov_um[first], 3)} µm "
                              f"needs {np.round(f[first], 3)} MHz, outside the band "
                              f"{self.spec.band_MHz}")  # fmt: skip
        self._send(f, self.spec.dwell_s)
        self.last_MHz = f
        if self._on_positions is not None:
            self._on_positions(np.asarray(positions_fov_um, dtype=float))

    def hold(self) -> None:
        """Safe state: the last cycle keeps running; later patterns are ignored."""
        self.held = True


def time_shared_setup(
    setup: SimulationSetup, beam_power_W: float, dwell_s: float
) -> SimulationSetup:
    """``setup`` with its fingertips' traps time-shared by one beam of ``beam_power_W``, equal
    dwells ``dwell_s`` in fingertip order: each trap's power (so its time-averaged stiffness)
    the beam's times its duty 1/N, and the rig's ``trap.time_shared_dwell_s`` set, so the
    contact plant lights each trap only in its window of the cycle. Where the cycle is slow
    against the lit relaxation time the beads' positions breathe with it (the ripple,
    :func:`ripple_of`); the plant simulates it."""
    import dataclasses

    layout = setup.layout
    n = len(layout.fingertips)
    if not (math.isfinite(beam_power_W) and beam_power_W > 0):
        raise ValueError(f"AOD: beam power must be > 0 W (got {beam_power_W})")
    duty = duty_cycles(np.full(n, dwell_s))
    tips = tuple(dataclasses.replace(t, trap_power_W=float(beam_power_W * d))
                 for t, d in zip(layout.fingertips, duty, strict=True))  # fmt: skip
    trap = dataclasses.replace(setup.rig.trap, time_shared_dwell_s=float(dwell_s))
    return dataclasses.replace(setup, layout=dataclasses.replace(layout, fingertips=tips),
                               rig=dataclasses.replace(setup.rig, trap=trap))  # fmt: skip


def ripple_of(setup: SimulationSetup) -> float:
    """The positional-variance ratio of a bead in the set-up's time-shared traps over the
    time-averaged trap (:func:`~microhands.physics.time_sharing.equal_dwell_ripple`; 1 if
    the traps are not time-shared). From fingertip 0's trap (equal dwells: all alike)."""
    rig, layout = setup.rig, setup.layout
    dwell, n = rig.trap.time_shared_dwell_s, len(layout.fingertips)
    if dwell is None or n == 0:
        return 1.0
    averaged = float(layout.trap_stiffness_pN_per_um(rig.trap)[0])
    if averaged <= 0:
        return 1.0
    return equal_dwell_ripple(averaged, n, dwell, rig.bead.drag_pN_s_per_um(rig.medium),
                              rig.medium.kT_pN_um)  # fmt: skip
