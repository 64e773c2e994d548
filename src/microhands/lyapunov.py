"""The Lyapunov function V of (48)–(50), evaluated where the truth is known (the simulator).

``V = Σ_k [Q_k + ½ (Ω_k⁻¹ϑ_k − φ̂_k)ᵀ L_k⁻¹ Ω_k (Ω_k⁻¹ϑ_k − φ̂_k)] + ½ sᵀ M s + ½ Δθzᵀ L_s⁻¹ Δθz``

with ``ϑ_k = 1 − Ω_k`` (so ``Ω_k⁻¹ϑ_k = Ω_k⁻¹ − 1``, the ideal value of φ̂_k) and
``Δθz = θ̂z − θz``. The controller knows only its estimates φ̂, θ̂z and the measured Q_k and s;
the true Ω_k = κ (n_k γ_b + γ_o)⁻¹ (38) and θz = (M, B) come from the plant's parameters.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from microhands.config import SimulationSetup
from microhands.storage.result import SimulationResult

FloatArray = NDArray[np.float64]

REQUIRED_TELEMETRY = ("region_potential", "phi_hat", "theta_hat_z", "stage_sliding")


def true_omega_per_s(setup: SimulationSetup) -> FloatArray:
    """Ω_k = κ_k (n_k γ_b + γ_o)⁻¹ per hand and body axis, (H, 2) (38).

    κ_k is the mean stiffness of the hand's traps. The hand and its object relax towards their
    traps at the rate n_k Ω_k.
    """
    rig, layout = setup.rig, setup.layout
    gamma_b = rig.bead.drag_pN_s_per_um(rig.medium)
    stiffness = layout.trap_stiffness_pN_per_um(rig.trap)
    hands = layout.fingertip_hand
    omega = np.zeros((len(layout.hands), 2))
    for k, hand in enumerate(layout.hands):
        members = hands == k
        n_k = members.sum()
        drag = np.array(layout.objects[hand.object].drag(rig.medium)[:2]) + n_k * gamma_b
        omega[k] = stiffness[members].mean() / drag
    return omega


def lyapunov_parts(
    result: SimulationResult,
    setup: SimulationSetup,
    adaptation_gain: tuple[float, float],
    stage_adaptation_gain: tuple[float, float, float, float],
) -> dict[str, FloatArray]:
    """The terms of V at every recorded frame, and their sum ``"lyapunov"``; each (T,).

    Parameters
    ----------
    result
        A run of the paper's controller (its telemetry holds Q_k, φ̂_k, θ̂z and s).
    setup
        The run's set-up, for the true Ω_k and θz.
    adaptation_gain, stage_adaptation_gain
        Diagonals of L_k and L_s.
    """
    missing = [name for name in REQUIRED_TELEMETRY if name not in result.telemetry]
    if missing:
        raise ValueError(f"result lacks the telemetry {missing} of the paper's controller")
    omega = true_omega_per_s(setup)
    ideal = 1.0 / omega - 1.0
    mismatch = ideal[None] - result["phi_hat"]
    hand_adaptation = 0.5 * (mismatch**2 * omega[None] / np.asarray(adaptation_gain)).sum(
        axis=(1, 2)
    )
    stage = setup.rig.stage
    theta_true = np.array([*stage.mass_pN_s2_per_um, *stage.damping_pN_s_per_um])
    stage_error = result["theta_hat_z"] - theta_true
    sliding = result["stage_sliding"]
    parts = {
        "lyapunov_region": result["region_potential"].sum(axis=1),
        "lyapunov_hand_adaptation": hand_adaptation,
        "lyapunov_stage_sliding": 0.5 * (np.asarray(stage.mass_pN_s2_per_um) * sliding**2).sum(1),
        "lyapunov_stage_adaptation": 0.5
        * (stage_error**2 / np.asarray(stage_adaptation_gain)).sum(1),
    }
    parts["lyapunov"] = sum(parts.values())  # type: ignore[assignment]
    return parts
