"""The paper's rigid-grasp plant, (5)–(8), with rotation (SPEC §3, Interpretation).

Each hand and its object move as one rigid body centred on the object: fingertip i of hand k
sits at ``y_ki = x_k + R(θ_k) ρ_ki`` with its body-frame offset ``ρ_ki`` fixed at the start.
With the linear trap force of the paper's model (3),

    (n_k γ_f I + B_ok) ẋ_k = κ Σ_i (q_ki + z − y_ki)                         (8)
    (γ_rk + γ_f Σ_i |ρ_ki|²) θ̇_k = Σ_i (y_ki − x_k) × κ (q_ki + z − y_ki)

with ``B_ok = R diag(γ_x, γ_y) Rᵀ`` the object's drag in the stage frame and γ_rk its rotational
drag. Fingertips of no hand are single beads in their traps; objects of no hand only diffuse.
The trap force is always linear here, whatever the rig's profile: this is the model in which the
paper's stability theorem holds. Integration: classical Runge–Kutta (RK4) per substep, traps and
stage held over the substep, plus an Euler–Maruyama thermal kick when Brownian motion is on
(:data:`~microhands.config.RK4_SUBSTEPS_PER_RELAXATION_TIME` substeps per relaxation time: exact
enough for the deterministic theorem; thermal fluctuations are only approximate here, their
variance off by about Δt/2τ ≈ 6 %; use the contact plant for thermal physics).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from microhands.actuators import Actuators
from microhands.config import RK4_SUBSTEPS_PER_RELAXATION_TIME, SimulationSetup
from microhands.interface import Command, Measurement
from microhands.layout import NO_HAND
from microhands.plant import FrameReport

FloatArray = NDArray[np.float64]


def _rotation(angle: FloatArray) -> FloatArray:
    """Rotation matrices R(θ) = [[cos, −sin], [sin, cos]], shape (..., 2, 2)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


class RigidGraspPlant:
    """Hands and their objects as rigid bodies driven by linear traps.

    Parameters
    ----------
    setup
        The run's set-up; each object may be grasped by at most one hand.
    rng
        Source of the thermal noise.
    """

    def __init__(self, setup: SimulationSetup, rng: np.random.Generator) -> None:
        rig, layout = setup.rig, setup.layout
        medium = rig.medium
        self._rng = rng
        self._brownian = rig.brownian
        self._kT = medium.kT_pN_um
        hand_object = layout.hand_object
        if len(set(hand_object.tolist())) != len(hand_object):
            raise ValueError("rigid-grasp plant: an object is grasped by more than one hand")
        tip_hand = layout.fingertip_hand
        self.n_fingertips, self.n_objects = len(layout.fingertips), len(layout.objects)
        self.stiffness_pN_per_um = layout.trap_stiffness_pN_per_um(rig.trap)
        self.bead_drag_pN_s_per_um = rig.bead.drag_pN_s_per_um(medium)

        # fingertip -> object it is rigidly attached to (-1: free bead)
        self._tip_object = np.where(
            tip_hand == NO_HAND,
            -1,
            hand_object[np.maximum(tip_hand, 0)] if len(hand_object) else -1,
        ).astype(np.int64)
        self._grasped = self._tip_object >= 0
        self.object_position_um = layout.object_position_um.copy()
        self.object_angle_rad = layout.object_angle_rad.copy()
        self._free_tip_position = layout.fingertip_position_um.copy()
        owner = self._tip_object[self._grasped]
        offset_stage = layout.fingertip_position_um[self._grasped] - self.object_position_um[owner]
        self._offset_body = np.einsum(
            "nji,nj->ni", _rotation(self.object_angle_rad[owner]), offset_stage
        )
        object_drag = np.array([o.drag(medium) for o in layout.objects]).reshape(-1, 3)
        n_tips_on = np.bincount(owner, minlength=self.n_objects).astype(float)
        gamma_f = self.bead_drag_pN_s_per_um
        # body-frame translational drag of each hand+object and its rotational drag
        self.body_drag = object_drag[:, :2] + n_tips_on[:, None] * gamma_f
        self.body_rotational_drag = object_drag[:, 2] + gamma_f * np.bincount(
            owner, weights=(self._offset_body**2).sum(axis=1), minlength=self.n_objects
        )
        stiff_per_object = np.bincount(
            owner, weights=self.stiffness_pN_per_um[self._grasped], minlength=self.n_objects
        )
        relax = [gamma_f / self.stiffness_pN_per_um.max()] if self.stiffness_pN_per_um.any() else []
        held = stiff_per_object > 0
        relax += list(self.body_drag.min(axis=1)[held] / stiff_per_object[held])
        self.n_substeps = setup.timing.substeps_for(
            min(relax) if relax else np.inf, RK4_SUBSTEPS_PER_RELAXATION_TIME
        )
        frame_s = setup.timing.control_period_s
        self._frame_s = frame_s
        self._dt = frame_s / self.n_substeps
        initial_trap = layout.fingertip_position_um - np.asarray(rig.stage.initial_position_um)
        self._actuators = Actuators(rig, initial_trap, frame_s, self.n_substeps)

    # -- kinematics --------------------------------------------------------------------------
    def _fingertips(self, position: FloatArray, angle: FloatArray) -> FloatArray:
        owner = self._tip_object[self._grasped]
        y = self._free_tip_position.copy()
        y[self._grasped] = position[owner] + np.einsum(
            "nij,nj->ni", _rotation(angle[owner]), self._offset_body
        )
        return y

    @property
    def fingertip_position_um(self) -> FloatArray:
        """Fingertip positions in the stage frame, (F, 2)."""
        return self._fingertips(self.object_position_um, self.object_angle_rad)

    def truth(self, time_s: float) -> Measurement:
        """The true state as a perfect measurement."""
        return Measurement(
            time_s=time_s,
            fingertip_position_um=self.fingertip_position_um,
            object_position_um=self.object_position_um.copy(),
            object_angle_rad=self.object_angle_rad.copy(),
            stage_position_um=self._actuators.realised_stage_position_um,
            stage_velocity_um_s=self._actuators.stage_velocity_um_s.copy(),
        )

    def trap_fov_um(self) -> FloatArray:
        """Actual trap centres in the FOV frame, (F, 2)."""
        return self._actuators.trap_fov_um.copy()

    # -- dynamics ----------------------------------------------------------------------------
    def _rates(
        self, position: FloatArray, angle: FloatArray, free: FloatArray, trap: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        grasped = self._grasped
        owner = self._tip_object[grasped]
        lever = np.einsum("nij,nj->ni", _rotation(angle[owner]), self._offset_body)
        force = self.stiffness_pN_per_um[grasped, None] * (trap[grasped] - position[owner] - lever)
        total = np.stack(
            [np.bincount(owner, weights=force[:, a], minlength=self.n_objects) for a in range(2)], 1
        )
        torque = np.bincount(
            owner,
            weights=lever[:, 0] * force[:, 1] - lever[:, 1] * force[:, 0],
            minlength=self.n_objects,
        )
        rot = _rotation(angle)
        body_force = np.einsum("nji,nj->ni", rot, total)
        velocity = np.einsum("nij,nj->ni", rot, body_force / self.body_drag)
        spin = torque / self.body_rotational_drag
        free_velocity = (
            self.stiffness_pN_per_um[~grasped, None]
            * (trap[~grasped] - free[~grasped])
            / self.bead_drag_pN_s_per_um
        )
        free_rate = np.zeros_like(free)
        free_rate[~grasped] = free_velocity
        return velocity, spin, free_rate

    def advance(self, command: Command, time_s: float) -> FrameReport:
        """Hold ``command`` for one frame (RK4 substeps)."""
        actuation = self._actuators.actuate(command, time_s)
        x, th, y = self.object_position_um, self.object_angle_rad, self._free_tip_position
        dt = self._dt
        for trap in actuation.trap_stage_um:
            k1 = self._rates(x, th, y, trap)
            k2 = self._rates(
                x + 0.5 * dt * k1[0], th + 0.5 * dt * k1[1], y + 0.5 * dt * k1[2], trap
            )
            k3 = self._rates(
                x + 0.5 * dt * k2[0], th + 0.5 * dt * k2[1], y + 0.5 * dt * k2[2], trap
            )
            k4 = self._rates(x + dt * k3[0], th + dt * k3[1], y + dt * k3[2], trap)
            x = x + dt / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            th = th + dt / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            y = y + dt / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            if self._brownian:
                x, th, y = self._thermal_kick(x, th, y)
        self.object_position_um, self.object_angle_rad, self._free_tip_position = x, th, y
        return FrameReport(
            fingertip_contact_force_pN=np.zeros((self.n_fingertips, 2)),
            object_contact_force_pN=np.zeros((self.n_objects, 2)),
            object_contact_torque_pN_um=np.zeros(self.n_objects),
            max_overlap_um=float("-inf"),
            events=actuation.events,
        )

    def _thermal_kick(
        self, x: FloatArray, th: FloatArray, y: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        scale = np.sqrt(2.0 * self._kT * self._dt)
        body = self._rng.standard_normal(x.shape) * scale / np.sqrt(self.body_drag)
        x = x + np.einsum("nij,nj->ni", _rotation(th), body)
        th = th + self._rng.standard_normal(th.shape) * scale / np.sqrt(self.body_rotational_drag)
        free = ~self._grasped
        kick = self._rng.standard_normal((int(free.sum()), 2))
        y = y.copy()
        y[free] += kick * scale / np.sqrt(self.bead_drag_pN_s_per_um)
        return x, th, y
