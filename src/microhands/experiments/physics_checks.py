"""Reference checks of the simulator against known physics, with measured and expected values.

Used by the test suite (which asserts the tolerances) and by ``microhands check-physics`` (which
prints the table), so a user can verify the simulator on their own rig parameters.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import curve_fit
from scipy.signal import welch

from microhands.config import SimulationSetup, TimingSpec
from microhands.control.simple import HoldController, OpenLoopController
from microhands.physics.layout import FingertipSpec, Layout
from microhands.physics.parameters import RigSpec
from microhands.simulator import simulate


@dataclass(frozen=True, kw_only=True, slots=True)
class Check:
    """One measured quantity next to its known value.

    Parameters
    ----------
    name
        What was measured.
    measured, expected
        The simulator's value and the physical one, same unit.
    unit
        Their unit.
    """

    name: str
    measured: float
    expected: float
    unit: str

    @property
    def relative_error(self) -> float:
        """(measured − expected) / expected."""
        return (self.measured - self.expected) / self.expected


def aliased_lorentzian(
    frequency_Hz: np.ndarray, variance_um2: float, corner_Hz: float, sample_s: float
) -> np.ndarray:
    """One-sided PSD (µm²/Hz) of a trapped bead's position sampled every ``sample_s``.

    The exact spectrum of the sampled Ornstein–Uhlenbeck process (Berg-Sørensen & Flyvbjerg,
    Rev. Sci. Instrum. 75, 594 (2004)), free of the aliasing bias of a plain Lorentzian fit.
    """
    c = np.exp(-2 * np.pi * corner_Hz * sample_s)
    return (
        2 * variance_um2 * sample_s * (1 - c * c)
        / (1 + c * c - 2 * c * np.cos(2 * np.pi * frequency_Hz * sample_s))
    )  # fmt: skip


def trapped_bead_checks(
    rig: RigSpec | None = None,
    *,
    seed: int = 7,
    duration_s: float = 30.0,
    sample_rate_Hz: float = 1000.0,
    n_beads: int = 6,
    substeps: int | None = None,
) -> tuple[Check, Check]:
    """Equipartition ⟨Δx²⟩ = kT/κ and the corner frequency κ/(2πγ) of trapped beads.

    ``n_beads`` independent beads, 12 µm apart, are held by fixed traps for ``duration_s``; the
    position of each bead along each axis is sampled at ``sample_rate_Hz``. The first 0.5 s are
    dropped (start-up), the variance is averaged over beads and axes, and the corner frequency is
    fitted to the Welch PSD with :func:`aliased_lorentzian` (least squares in log power, f > 1 Hz).
    ``substeps`` overrides the physics substeps per sample (default: the accuracy rule).
    """
    rig = rig or RigSpec()
    if not rig.brownian:
        raise ValueError("trapped-bead checks need Brownian motion on")
    start = np.array([(6.0 + 12.0 * (i % 3), 9.0 + 18.0 * (i // 3)) for i in range(n_beads)])
    layout = Layout(fingertips=tuple(FingertipSpec(position_um=tuple(p)) for p in start))
    timing = TimingSpec(duration_s=duration_s, control_rate_Hz=sample_rate_Hz, substeps=substeps)
    result = simulate(SimulationSetup(rig=rig, layout=layout, timing=timing, seed=seed),
                      HoldController())  # fmt: skip
    settled = round(0.5 * sample_rate_Hz)
    displacement = (result["y"] - start[None])[settled:].reshape(-1, 2 * n_beads)
    kappa = rig.trap.stiffness_pN_per_um
    gamma = rig.bead.drag_pN_s_per_um(rig.medium)
    variance = Check(
        name="trapped bead ⟨Δx²⟩ (equipartition kT/κ)",
        measured=float(displacement.var(axis=0).mean()),
        expected=rig.medium.kT_pN_um / kappa,
        unit="µm²",
    )
    f, psd = welch(displacement, fs=sample_rate_Hz, nperseg=2048, axis=0)
    keep = f > 1.0
    sample_s = 1.0 / sample_rate_Hz
    (_, corner), _ = curve_fit(
        lambda f, v, fc: np.log(aliased_lorentzian(f, v, fc, sample_s)),
        f[keep],
        np.log(psd.mean(axis=1)[keep]),
        p0=(variance.expected, 0.5 * kappa / (2 * np.pi * gamma)),
    )
    corner_check = Check(
        name="PSD corner frequency (κ/2πγ)",
        measured=float(corner),
        expected=kappa / (2 * np.pi * gamma),
        unit="Hz",
    )
    return variance, corner_check


def time_shared_trap_check(
    rig: RigSpec | None = None,
    *,
    beam_power_W: float = 0.4,
    dwell_s: float = 0.5e-3,
    n_beads: int = 4,
    seed: int = 11,
    duration_s: float = 20.0,
    sample_rate_Hz: float = 1000.0,
) -> tuple[Check, float]:
    """Positional variance of beads in traps time-shared by one beam, against the exact
    stationary variance of the lit/dark cycle at the instants sampled.

    ``n_beads`` beads, 12 µm apart, in fixed traps lit in turn for ``dwell_s`` each by a beam of
    ``beam_power_W`` (``rig/aod.py: time_shared_setup``); sampled at ``sample_rate_Hz`` after
    0.5 s. The expected value averages
    :func:`~microhands.physics.time_sharing.ripple_variance_um2` over each bead's cycle phase
    at each sample. Also returns the time-averaged trap's kT/(κ_b/N), the model without ripple.
    The defaults (80 pN/µm lit, a 2 ms cycle against the 0.53 ms lit relaxation time) make the
    ripple raise the variance by 16 % over the cycle, by 21 % at the phases a 1 kHz camera
    samples (the lit window's start and middle).
    """
    from microhands.physics.time_sharing import ripple_variance_um2
    from microhands.rig.aod import time_shared_setup

    rig = rig or RigSpec()
    if not rig.brownian:
        raise ValueError("time-shared trap check needs Brownian motion on")
    start = np.array([(6.0 + 12.0 * (i % 3), 9.0 + 18.0 * (i // 3)) for i in range(n_beads)])
    layout = Layout(fingertips=tuple(FingertipSpec(position_um=tuple(p)) for p in start))
    timing = TimingSpec(duration_s=duration_s, control_rate_Hz=sample_rate_Hz)
    setup = time_shared_setup(SimulationSetup(rig=rig, layout=layout, timing=timing, seed=seed),
                              beam_power_W, dwell_s)  # fmt: skip
    result = simulate(setup, HoldController())
    settled = round(0.5 * sample_rate_Hz)
    displacement = (result["y"] - start[None])[settled:]  # (samples, beads, 2)
    t = np.asarray(result.time)[settled:]
    beam = beam_power_W * rig.trap.stiffness_per_power_pN_per_um_per_W
    gamma, kT = rig.bead.drag_pN_s_per_um(rig.medium), rig.medium.kT_pN_um
    cycle = n_beads * dwell_s
    expected = np.mean([
        ripple_variance_um2(t - i * dwell_s, beam, gamma, kT, cycle, 1.0 / n_beads).mean()
        for i in range(n_beads)
    ])  # fmt: skip
    check = Check(
        name="time-shared trap ⟨Δx²⟩ (lit/dark cycle)",
        measured=float((displacement**2).mean()),
        expected=float(expected),
        unit="µm²",
    )
    return check, kT * n_beads / beam


def free_diffusion_checks(
    rig: RigSpec | None = None,
    *,
    seed: int = 3,
    duration_s: float = 10.0,
    side: int = 14,
    lags_s: tuple[float, ...] = (0.1, 0.5, 1.0),
) -> list[Check]:
    """MSD(τ) = 4Dτ of ``side²`` untrapped beads 15 µm apart (too far to meet), per lag τ.

    The MSD is averaged over beads and over every time origin of the run.
    """
    rig = rig or RigSpec()
    if not rig.brownian:
        raise ValueError("diffusion checks need Brownian motion on")
    spacing = 15.0
    rig = dataclasses.replace(rig, fov_um=(spacing * (side + 1), spacing * (side + 1)))
    tips = tuple(
        FingertipSpec(position_um=(spacing * (1 + i % side), spacing * (1 + i // side)),
                      trap_power_W=0.0)
        for i in range(side * side)
    )  # fmt: skip
    timing = TimingSpec(duration_s=duration_s)
    result = simulate(
        SimulationSetup(rig=rig, layout=Layout(fingertips=tips), timing=timing, seed=seed),
        HoldController(),
    )
    diffusion = rig.bead.diffusion_um2_per_s(rig.medium)
    rate = timing.control_rate_Hz
    y = result["y"]
    checks = []
    for lag_s in lags_s:
        lag = round(lag_s * rate)
        msd = ((y[lag:] - y[:-lag]) ** 2).sum(axis=-1).mean()
        checks.append(
            Check(name=f"free bead MSD at τ = {lag / rate:.3g} s (4Dτ)", measured=float(msd),
                  expected=4 * diffusion * lag / rate, unit="µm²")
        )  # fmt: skip
    return checks


def stage_step_check(
    rig: RigSpec | None = None,
    *,
    input_pN: tuple[float, float] = (2.0, -1.0),
    duration_s: float = 1.5,
) -> Check:
    """Largest deviation of the stage's step response from the analytic solution of (1).

    Reported relative to the largest displacement; ``expected`` is 0.
    """
    rig = rig or RigSpec()
    stage = rig.stage
    layout = Layout(fingertips=(FingertipSpec(position_um=(34.0, 13.0)),))
    timing = TimingSpec(duration_s=duration_s)
    u = np.asarray(input_pN, dtype=float)
    result = simulate(
        SimulationSetup(rig=rig, layout=layout, timing=timing),
        OpenLoopController(trap_velocity_um_s=np.zeros(2), stage_input_pN=u),
    )
    m, b = np.asarray(stage.mass_pN_s2_per_um), np.asarray(stage.damping_pN_s_per_um)
    z0, v0 = np.asarray(stage.initial_position_um), np.asarray(stage.initial_velocity_um_s)
    t, tau = result.time[:, None], m / b
    analytic = u / b * t + (v0 - u / b) * tau * (1 - np.exp(-t / tau))
    error = np.abs(result["z"] - z0 - analytic).max() / np.abs(analytic).max()
    return Check(name="stage step response vs analytic (1)", measured=float(error),
                 expected=0.0, unit="relative")  # fmt: skip


def all_checks(rig: RigSpec | None = None) -> list[Check]:
    """Every reference check on ``rig`` (default rig if ``None``)."""
    return [*trapped_bead_checks(rig), *free_diffusion_checks(rig), stage_step_check(rig)]


def format_check(check: Check) -> str:
    """One line: name, measured, expected and the relative error."""
    if check.expected == 0.0:
        return f"{check.name:48s} {check.measured:11.4g} {check.unit}"
    return (
        f"{check.name:48s} {check.measured:11.4g} vs {check.expected:11.4g} {check.unit}"
        f"  ({100 * check.relative_error:+.2f} %)"
    )


__all__ = ["Check", "all_checks", "format_check"]
