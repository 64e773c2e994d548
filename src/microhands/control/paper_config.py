"""Every constant of the paper's controller, in one frozen record.

The equations these constants enter are in ``docs/model.md``; the choices the paper leaves open
(units of (36), the sampled-data realisation, saturations, collision distances) are in
``docs/controller.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from microhands.control.stage_control import StageGains


@dataclass(frozen=True, kw_only=True, slots=True)
class PaperControllerConfig:
    """Every constant of the paper's controller (defaults: experiment 1 where the paper says).

    Parameters
    ----------
    k_q
        Region-error gain k_q of (36) (5e-4).
    L_k
        Diagonal of the adaptation gain L_k of (37) (1e-5 I).
    nominal_omega_per_s
        Nominal Ω_k = κ (n_k B_f + B_o)⁻¹ (38) per hand (diagonal, 1/s), used in
        Λ_k = S⁻¹ Ω_k S⁻ᵀ of (55), for the start of φ̂_k and for the sampled-data realisation; one
        pair for all hands or one per hand. The default, 85.1/s, is that of the default rig: four
        5 µm beads at 20 pN/µm around an 8 µm object in water.
    nominal_bead_relaxation_s
        Nominal γ_b/κ of one fingertip (s): a tangential offset ``τ ω ẑ × ℓ`` of every fingertip
        turns a hand at ω when its object's rotational drag is small next to the fingertips'
        (default: the default rig's 2.1 ms); the angle loop of :meth:`PaperController.rotate_to`
        corrects the rest.
    chi
        Exponent χ of the formation potential (17) (2).
    formation_strength
        λ_ij of (17), the same for every pair (symmetric, so (53) holds).
    alpha
        Weight α of the formation interaction in (36).
    collision_distance_um
        r of (26) (3.25 µm in experiment 1).
    collision_beta
        Exponent β of the collision potential (27) (4).
    collision_strength
        λ of (27)/(29).
    collision_weight
        Weight γ of the collision force in (36).
    collision_guard_fraction
        Pairs closer than this fraction of r are pushed straight apart (θ = 0) instead of at the
        angle of (55); ``None`` (default, the paper's law) keeps (55) for every pair (see the
        module notes).
    release_speed_ratio
        c of (21)–(25): how fast a released fingertip moves sideways relative to the formation.
    rotation_gain_per_s
        Proportional gain of the hand-rotation loop (to a target angle).
    max_rotation_rate_rad_s
        Largest commanded hand rotation rate.
    max_hand_speed_um_s
        Saturation of the speed the region-error feedback asks of a hand, per axis (``None``:
        none); feedforward, formation, collision and rotation terms come on top.
    max_trap_offset_um
        Saturation of ‖q − (y − z)‖ per fingertip (``None``: none).
    max_trap_speed_um_s
        Saturation of the commanded trap speed (``None``: none).
    sampled_data
        Realise (36) at the control rate (see the module notes); ``False`` sends (36) verbatim.
    compiled
        Compute the per-fingertip sums and the trap command in compiled loops
        (:mod:`microhands.control.kernels`, :mod:`microhands.control.trap_command`); ``False`` uses
        the plain NumPy references. Same results (tested); the compiled path is several times
        faster.
    stage
        Gains of the stage controller.
    """

    k_q: float = 5e-4
    L_k: tuple[float, float] = (1e-5, 1e-5)
    nominal_omega_per_s: tuple[tuple[float, float], ...] = ((85.1, 85.1),)
    nominal_bead_relaxation_s: float = 2.1e-3
    chi: int = 2
    formation_strength: float = 1e-3
    alpha: float = 1.0
    collision_distance_um: float = 3.25
    collision_beta: int = 4
    collision_strength: float = 1e-3
    collision_weight: float = 1.0
    collision_guard_fraction: float | None = None
    release_speed_ratio: int = 1
    rotation_gain_per_s: float = 2.0
    max_rotation_rate_rad_s: float = 0.5
    max_hand_speed_um_s: float | None = 20.0
    max_trap_offset_um: float | None = 1.25
    max_trap_speed_um_s: float | None = None
    sampled_data: bool = True
    compiled: bool = True
    stage: StageGains = field(default_factory=StageGains)
