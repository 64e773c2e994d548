"""A trap time-shared by a scanning beam (an acousto-optic deflector cycling over N traps).

Trap i is lit for its dwell t_i of every cycle T_c = Σ t_j: duty d_i = t_i / T_c. While lit it
pulls with the beam's stiffness κ_b; dark, the bead diffuses freely. When the cycle is short
against the lit relaxation time γ/κ_b, the bead feels the time-averaged force: a trap of
stiffness

    κ_i = κ_b d_i                                               (the plant's model)

With a slower cycle the bead's excursion breathes with the cycle (the ripple). Its exact
stationary variance along one axis, from the Ornstein–Uhlenbeck process lit for t_on = d T_c
(rate ω = κ_b/γ) and free diffusion (D = kT/γ) for t_off = (1 − d) T_c: at the start of the lit
phase

    v₀ = [ (kT/κ_b)(1 − e^{−2ω t_on}) + 2 D t_off ] / (1 − e^{−2ω t_on}),

falling to v₁ = v₀ − 2 D t_off at its end; the cycle-averaged variance (lit phase
``kT/κ_b + (v₀ − kT/κ_b)(1 − e^{−2ω t_on})/(2ω t_on)``, dark phase ``v₁ + D t_off``, weighted by
duty) over the averaged trap's kT/(κ_b d) is :func:`ripple_variance_ratio`: 1 for a fast
cycle, above 1 where the cycle is slow. Units: µm, s, pN.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def duty_cycles(dwell_s: ArrayLike) -> FloatArray:
    """d_i = t_i / Σ t_j of traps with dwells ``dwell_s`` (all > 0)."""
    dwell = np.asarray(dwell_s, dtype=float).reshape(-1)
    if len(dwell) == 0 or not np.all(np.isfinite(dwell)) or np.any(dwell <= 0):
        raise ValueError("dwell times: need at least one, all finite and > 0")
    return dwell / dwell.sum()


def time_shared_stiffness(beam_stiffness_pN_per_um: float, dwell_s: ArrayLike) -> FloatArray:
    """κ_i = κ_b d_i: the time-averaged stiffness of each trap."""
    return beam_stiffness_pN_per_um * duty_cycles(dwell_s)


def _cycle_variances(
    beam_stiffness_pN_per_um: float, drag_pN_s_per_um: float, kT_pN_um: float, cycle_s: float,
    duty: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """(ω, D, t_on, kT/κ_b, v₀) of the stationary cycle (module notes)."""
    if not (0 < duty <= 1 and cycle_s >= 0):
        raise ValueError(f"duty in (0, 1] and cycle ≥ 0 needed (got {duty}, {cycle_s})")
    omega = beam_stiffness_pN_per_um / drag_pN_s_per_um
    diffusion = kT_pN_um / drag_pN_s_per_um
    t_on, t_off = duty * cycle_s, (1 - duty) * cycle_s
    lit_equilibrium = kT_pN_um / beam_stiffness_pN_per_um
    relax = -math.expm1(-2 * omega * t_on)  # 1 − e^{−2ω t_on}
    v0 = lit_equilibrium + 2 * diffusion * t_off / relax if relax > 0 else math.inf
    return omega, diffusion, t_on, lit_equilibrium, v0


def ripple_variance_ratio(
    beam_stiffness_pN_per_um: float,
    drag_pN_s_per_um: float,
    kT_pN_um: float,
    cycle_s: float,
    duty: float,
) -> float:
    """The cycle-averaged positional variance of a time-shared trap over that of the
    time-averaged trap κ_b d (see the module notes); 1 + O((ω T_c)²)."""
    omega, diffusion, t_on, lit_equilibrium, v0 = _cycle_variances(
        beam_stiffness_pN_per_um, drag_pN_s_per_um, kT_pN_um, cycle_s, duty
    )
    t_off = cycle_s - t_on
    averaged = kT_pN_um / (beam_stiffness_pN_per_um * duty)
    x = 2 * omega * t_on
    if x < 1e-9:  # a vanishing cycle: the averaged trap itself
        return 1.0
    relax = -math.expm1(-x)
    v1 = v0 - 2 * diffusion * t_off
    lit_mean = lit_equilibrium + (v0 - lit_equilibrium) * relax / x
    dark_mean = v1 + diffusion * t_off
    return (duty * lit_mean + (1 - duty) * dark_mean) / averaged


def equal_dwell_ripple(
    averaged_stiffness_pN_per_um: float, n_traps: int, dwell_s: float, drag_pN_s_per_um: float,
    kT_pN_um: float,
) -> float:  # fmt: skip
    """:func:`ripple_variance_ratio` of one of ``n_traps`` traps sharing a beam with equal dwells
    ``dwell_s``, given its time-averaged stiffness (the beam's is N times it, the duty 1/N)."""
    return ripple_variance_ratio(averaged_stiffness_pN_per_um * n_traps, drag_pN_s_per_um,
                                 kT_pN_um, n_traps * dwell_s, 1.0 / n_traps)  # fmt: skip


def ripple_variance_um2(
    phase_s: ArrayLike,
    beam_stiffness_pN_per_um: float,
    drag_pN_s_per_um: float,
    kT_pN_um: float,
    cycle_s: float,
    duty: float,
) -> FloatArray:
    """The stationary positional variance along one axis at ``phase_s`` into the cycle (0: the
    trap lights up): ``kT/κ_b + (v₀ − kT/κ_b) e^{−2ω t}`` while lit, ``v₁ + 2D(t − t_on)``
    dark. Its average over the cycle is :func:`ripple_variance_ratio` × kT/(κ_b d)."""
    omega, diffusion, t_on, lit_equilibrium, v0 = _cycle_variances(
        beam_stiffness_pN_per_um, drag_pN_s_per_um, kT_pN_um, cycle_s, duty
    )
    t = np.mod(np.asarray(phase_s, dtype=float), cycle_s) if cycle_s > 0 else np.zeros(1)
    lit = lit_equilibrium + (v0 - lit_equilibrium) * np.exp(-2 * omega * np.minimum(t, t_on))
    return np.where(t < t_on, lit, lit + 2 * diffusion * (t - t_on))
