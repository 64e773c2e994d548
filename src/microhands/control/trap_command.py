"""The trap command (36) with its sampled-data realisation and saturations, per fingertip.

Given the per-hand region terms and the per-fingertip interaction terms of one control step,
:func:`trap_command` assembles the commanded trap centres (FOV frame) exactly as described in
:mod:`microhands.control.paper_controller` (module notes: sampled data, saturation). Two
implementations with one signature: :func:`trap_command_reference`, plain NumPy, and
:func:`trap_command`, one compiled loop over fingertips (the controller's fast path; tests check
they agree).

A limit given as NaN means "no limit".
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def trap_command_reference(
    y: FloatArray,
    hand: IntArray,
    tips: IntArray,
    last_q: FloatArray,
    z: FloatArray,
    z_dot: FloatArray,
    s_inv: FloatArray,
    xi: FloatArray,
    xr_dot: FloatArray,
    phi_hat: FloatArray,
    nominal_omega: FloatArray,
    grasping: BoolArray,
    parked: BoolArray,
    interaction_um: FloatArray,
    rotation_um: FloatArray,
    k_q: float,
    max_hand_speed_um_s: float,
    max_trap_offset_um: float,
    max_trap_speed_um_s: float,
    period_s: float,
    sampled_data: bool,
) -> tuple[FloatArray, int, int]:
    """Trap centres q (FOV frame) of (36) with saturations, in plain NumPy.

    Parameters
    ----------
    y
        (T, 2) positions of the T fingertips that belong to a hand.
    hand
        (T,) their hand indices.
    tips
        (T,) their indices among all F fingertips.
    last_q
        (F, 2) previous command (fingertips of no hand keep theirs).
    z, z_dot
        Stage position and velocity, (2,).
    s_inv, xi, xr_dot, phi_hat, nominal_omega
        Per hand, (H, 2): diagonal of S⁻¹, region error Δξ, reference velocity ẋ_r, adaptive
        estimate φ̂ and nominal Ω.
    grasping, parked
        (T,) masks: fingertips holding their hand's object; fingertips parked after a merge.
    interaction_um
        (T, 2) ``α η + γ ρ`` of (36) (before ``k_q S⁻ᵀ``).
    rotation_um
        (T, 2) rotation offsets.
    k_q
        Region gain.
    max_hand_speed_um_s, max_trap_offset_um, max_trap_speed_um_s
        Saturations (NaN: none).
    period_s
        Control period Δt.
    sampled_data
        Whether to send the sampled-data realisation ``g o − c ż``.

    Returns
    -------
    q, n_saturated, n_speed_limited_hands
        (F, 2) command; how many fingertips a trap offset or speed limit cut; how many hands
        the hand-speed limit slowed.
    """
    n_hands = s_inv.shape[0]
    n_k = np.maximum(np.bincount(hand, weights=grasping.astype(float), minlength=n_hands), 1)
    feedback = k_q * s_inv * xi
    saturated_hands = np.zeros(n_hands, dtype=bool)
    if not math.isnan(max_hand_speed_um_s):
        # an offset o gives the hand the speed n_k Ω_k o in continuous time (8)
        limit = max_hand_speed_um_s / (n_k[:, None] * nominal_omega)
        worst = (np.abs(feedback) / limit).max(axis=1)
        saturated_hands = worst > 1.0
        feedback[saturated_hands] /= worst[saturated_hands, None]
    region_offset = (1.0 + phi_hat) * xr_dot / n_k[:, None] - feedback
    offset = region_offset[hand] - k_q * s_inv[hand] * interaction_um + rotation_um
    if sampled_data:
        rate = n_k[:, None] * nominal_omega
        settled = -np.expm1(-rate * period_s)
        gain, carry = rate * period_s / settled, (period_s - settled / rate) / settled
        offset = gain[hand] * offset - carry[hand] * z_dot
    offset[parked] = 0.0  # parked fingertips hold still
    saturated = np.zeros(len(tips), dtype=bool)
    if not math.isnan(max_trap_offset_um):
        norm = np.linalg.norm(offset, axis=1)
        saturated = norm > max_trap_offset_um
        offset[saturated] *= (max_trap_offset_um / norm[saturated])[:, None]
    q = last_q.copy()
    q[tips] = y - z + offset
    if not math.isnan(max_trap_speed_um_s):
        step = q - last_q
        length = np.linalg.norm(step, axis=1)
        limit = max_trap_speed_um_s * period_s
        fast = length > limit
        q[fast] = last_q[fast] + step[fast] * (limit / length[fast])[:, None]
        saturated |= fast[tips]
    return q, int(saturated.sum()), int(saturated_hands.sum())


@numba.njit(cache=True)
def trap_command(
    y: FloatArray,
    hand: IntArray,
    tips: IntArray,
    last_q: FloatArray,
    z: FloatArray,
    z_dot: FloatArray,
    s_inv: FloatArray,
    xi: FloatArray,
    xr_dot: FloatArray,
    phi_hat: FloatArray,
    nominal_omega: FloatArray,
    grasping: BoolArray,
    parked: BoolArray,
    interaction_um: FloatArray,
    rotation_um: FloatArray,
    k_q: float,
    max_hand_speed_um_s: float,
    max_trap_offset_um: float,
    max_trap_speed_um_s: float,
    period_s: float,
    sampled_data: bool,
) -> tuple[FloatArray, int, int]:
    """:func:`trap_command_reference` as one compiled loop over hands and fingertips: same
    parameters (arrays of the dtypes given there) and results."""
    interaction, rotation, period = interaction_um, rotation_um, period_s
    max_hand_speed, max_trap_offset = max_hand_speed_um_s, max_trap_offset_um
    max_trap_speed = max_trap_speed_um_s
    n_hands = s_inv.shape[0]
    n_tips = y.shape[0]
    n_k = np.zeros(n_hands)
    for t in range(n_tips):
        if grasping[t]:
            n_k[hand[t]] += 1.0
    region_offset = np.empty((n_hands, 2))
    gain = np.ones((n_hands, 2))
    carry = np.zeros((n_hands, 2))
    speed_limited = 0
    for k in range(n_hands):
        n = max(n_k[k], 1.0)
        fx = k_q * s_inv[k, 0] * xi[k, 0]
        fy = k_q * s_inv[k, 1] * xi[k, 1]
        if not math.isnan(max_hand_speed):
            worst = max(
                abs(fx) / (max_hand_speed / (n * nominal_omega[k, 0])),
                abs(fy) / (max_hand_speed / (n * nominal_omega[k, 1])),
            )
            if worst > 1.0:
                fx /= worst
                fy /= worst
                speed_limited += 1
        region_offset[k, 0] = (1.0 + phi_hat[k, 0]) * xr_dot[k, 0] / n - fx
        region_offset[k, 1] = (1.0 + phi_hat[k, 1]) * xr_dot[k, 1] / n - fy
        if sampled_data:
            for a in range(2):
                rate = n * nominal_omega[k, a]
                settled = -math.expm1(-rate * period)
                gain[k, a] = rate * period / settled
                carry[k, a] = (period - settled / rate) / settled
    q = last_q.copy()
    saturated = 0
    for t in range(n_tips):
        k = hand[t]
        ox = region_offset[k, 0] - k_q * s_inv[k, 0] * interaction[t, 0] + rotation[t, 0]
        oy = region_offset[k, 1] - k_q * s_inv[k, 1] * interaction[t, 1] + rotation[t, 1]
        if sampled_data:
            ox = gain[k, 0] * ox - carry[k, 0] * z_dot[0]
            oy = gain[k, 1] * oy - carry[k, 1] * z_dot[1]
        if parked[t]:
            ox = 0.0
            oy = 0.0
        cut = False
        if not math.isnan(max_trap_offset):
            norm = math.sqrt(ox * ox + oy * oy)
            if norm > max_trap_offset:
                ox *= max_trap_offset / norm
                oy *= max_trap_offset / norm
                cut = True
        i = tips[t]
        q[i, 0] = y[t, 0] - z[0] + ox
        q[i, 1] = y[t, 1] - z[1] + oy
        if not math.isnan(max_trap_speed):
            sx = q[i, 0] - last_q[i, 0]
            sy = q[i, 1] - last_q[i, 1]
            length = math.sqrt(sx * sx + sy * sy)
            limit = max_trap_speed * period
            if length > limit:
                q[i, 0] = last_q[i, 0] + sx * (limit / length)
                q[i, 1] = last_q[i, 1] + sy * (limit / length)
                cut = True
        if cut:
            saturated += 1
    return q, saturated, speed_limited
