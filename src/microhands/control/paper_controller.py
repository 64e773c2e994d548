"""The paper's cooperative controller: micro-hands with laser-driven fingertips and the stage.

Every term of Section 3 of the paper (docs/model.md §3–7) is computed from measurements only,
so the same object can drive a real rig. Per control step, for fingertip i of hand k
(F fingertips, H hands):

* region error Δξ_k and reference velocity ẋ_rk of the hand's dynamic region (9)–(15), (34);
* formation interaction η_ki (16)–(18), with released fingertips' distances growing (19)–(25);
* collision force ρ_ki between hands (26)–(30), each pair's rotation θ chosen so that (55) holds;
* trap command (36)::

      q_ki = y_ki − z + (1/n_k) ẋ_rk − k_q S⁻ᵀ (Δξ_k + α η_ki + γ ρ_ki) + (1/n_k) Γ(ẋ_rk) φ̂_k

  plus an optional rotation term (a tangential offset about the hand's centre), then
  saturation (see below); adaptive law (37) ``dφ̂_k/dt = −L_k Γ(ẋ_rk) S⁻ᵀ Δξ_k``;
* stage input (39)–(43) from :class:`~microhands.control.stage_control.StageController`.

Dimensions. (36) adds a velocity ẋ_r to positions: the paper's unit coefficient carries units
of seconds, and ``1 + φ̂_k`` estimates Ω_k⁻¹ (its ideal value is Ω_k⁻¹ϑ_k + 1 = Ω_k⁻¹, (48)).
φ̂_k therefore starts from the nominal ``Ω̂_k⁻¹ − 1`` (the theorem allows any start; a nominal
start avoids a transient of 1/Ω ≈ 300 times the wanted speed).

Sampled data. (36) is a continuous-time law: it assumes q is updated continuously, so that the
hand moves at ``ẋ_k = Ω_k Σ_i (q_ki + z − y_ki)`` (8). A camera-rate controller holds each command
for a frame Δt, during which the traps stay put in the FOV frame and so travel with the stage in
the stage frame, and the hand relaxes towards its traps at the rate n_kΩ_k. With
``sampled_data`` (default) the offsets o_ki of (36) are sent as
``g_k o_ki − c_k ż`` with ``a_k = 1 − exp(−n_kΩ_kΔt)``, ``g_k = n_kΩ_kΔt / a_k`` and
``c_k = (Δt − a_k/(n_kΩ_k)) / a_k`` (nominal Ω_k): for the rigid-grasp plant the hand then moves
over each frame exactly as far as (36) would move it in continuous time, and as Δt → 0 the law
becomes (36) itself (g → 1, c → 0). At 210 frames/s and n_kΩ_k = 340/s, g = 2.0 and c = 3 ms.

Collision guard. The angle θ of (55) makes the avoidance forces do no work on V, so hands slide
around each other; but it can leave a pair with almost no repulsive component (R(θ)ψ nearly
perpendicular to ψ), and nothing in V keeps hands r apart: in the rigid-grasp plant two hands on
a head-on course come to about 0.75 r (``tests/test_paper_controller.py``). Optionally, pairs
closer than ``collision_guard_fraction · r`` are pushed straight apart (θ = 0); (55), hence
V̇ ≤ 0, does not hold for such a pair while it is guarded (``collision_guarded`` counts them).

Saturation. The region-error feedback ``k_q S⁻ᵀ Δξ_k`` of each hand (the same for all its
fingertips) is scaled down, as a whole, so that it asks no axis of the hand for more than
``max_hand_speed_um_s`` (the β-power potential grows like distance^(2β−1), so far from the region
it would ask for absurd speeds). This multiplies the −n_k k_q Δξ_kᵀΛ_kΔξ_k term of V̇ (57) by a
factor in (0, 1] and leaves every other term (feedforward, adaptation) as it is, so V still
cannot increase.
Then the commanded bead–trap displacement ``q_ki − (y_ki − z)`` is scaled down to at most
``max_trap_offset_um`` (default half a bead radius: the Gaussian trap force is then within 12 % of
linear and far below its peak, so no bead escapes), and successive trap commands are kept within
``max_trap_speed_um_s`` per second. Both are hard guarantees on the command. While a
saturation is active the controller no longer realises (36) exactly, so the decrease of V (57)
is not guaranteed then; the recorded ``saturated`` count shows when that happens.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from microhands.control.collision import PairAngles, avoidance_terms, collision_pairs
from microhands.control.formation import (
    RELEASE_SIDES,
    ReleaseSide,
    formation_pairs,
    formation_terms,
    hand_centroids,
    release_distances,
)
from microhands.control.kernels import (
    avoidance_compiled,
    desired_distances_compiled,
    formation_eta,
    hand_angles_compiled,
    hand_centroids_compiled,
    previous_pair_angles,
)
from microhands.control.kernels import warm_up as kernels_warm_up
from microhands.control.paper_config import PaperControllerConfig
from microhands.control.regions import DynamicRegion
from microhands.control.stage_control import StageController, StageTrajectory
from microhands.control.trap_command import trap_command, trap_command_reference
from microhands.interface import Command, Measurement, RigDescription

FloatArray = NDArray[np.float64]


def _limit(value: float | None) -> float:
    """A saturation for the trap-command kernels: NaN for none."""
    return math.nan if value is None else float(value)


def _procrustes_angle(offsets: FloatArray, reference: FloatArray, hand: NDArray[np.int64],
                      n_hands: int) -> FloatArray:  # fmt: skip
    """Rotation of each hand's fingertip offsets relative to the reference offsets, (H,)."""
    cross = reference[:, 0] * offsets[:, 1] - reference[:, 1] * offsets[:, 0]
    dot = (reference * offsets).sum(axis=1)
    return np.arctan2(
        np.bincount(hand, weights=cross, minlength=n_hands),
        np.bincount(hand, weights=dot, minlength=n_hands),
    )


class PaperController:
    """The cooperative micro-hand and stage controller of the paper.

    Parameters
    ----------
    config
        Constants.
    regions
        The dynamic region of each hand (one region for all hands, or one per hand).
    stage_trajectory
        Desired stage trajectory.

    Notes
    -----
    Task commands (from a timeline or an operator) are methods: :meth:`set_region`,
    :meth:`release`, :meth:`rotate_to`, :meth:`rotate_at`, :meth:`set_stage_trajectory`.
    """

    def __init__(
        self,
        config: PaperControllerConfig,
        regions: Sequence[DynamicRegion],
        stage_trajectory: StageTrajectory,
    ) -> None:
        self.config = config
        self._regions_in = tuple(regions)
        self._initial_trajectory = stage_trajectory
        self.stage = StageController(gains=config.stage, trajectory=stage_trajectory)

    # -- set-up ------------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Load the compiled kernels of every path, collision avoidance included, before a
        real-time clock starts (:func:`microhands.control.kernels.warm_up`); nothing to do
        for the NumPy references."""
        if self.config.compiled:
            kernels_warm_up()

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        """Learn the grasp formations from the first measurement."""
        cfg = self.config
        self._period = rig.control_period_s
        self._hand = rig.fingertip_hand.copy()
        self._hand_object = rig.hand_object.copy()
        n_hands = len(self._hand_object)
        self._n_hands = n_hands
        member = self._hand >= 0
        self._member = member
        self._tips = np.flatnonzero(member)
        self._tip_hand = self._hand[self._tips]
        self.regions = list(self._regions_in) * (n_hands if len(self._regions_in) == 1 else 1)
        self._groups_key: tuple[int, ...] | None = None
        if len(self.regions) != n_hands:
            raise ValueError(f"{len(self._regions_in)} regions given for {n_hands} hands")
        omega = np.array(cfg.nominal_omega_per_s, dtype=float).reshape(-1, 2)
        self.nominal_omega = np.broadcast_to(omega, (n_hands, 2)).copy()
        self.phi_hat = 1.0 / self.nominal_omega - 1.0
        y = first.fingertip_position_um[self._tips]
        self._pairs = formation_pairs(self._tip_hand)
        self._offsets0 = y[self._pairs[:, 0]] - y[self._pairs[:, 1]]
        self._pair_scaling = np.broadcast_to(np.eye(2), (len(self._pairs), 2, 2)).copy()
        self._released = np.zeros(len(self._tips), dtype=bool)
        self._release_side = np.zeros(len(self._tips))
        self._release_centroid = np.zeros((n_hands, 2))
        self.stage = StageController(gains=cfg.stage, trajectory=self._initial_trajectory)
        centroid = self._centroids(y)
        self._reference_offsets = y - centroid[self._tip_hand]
        self._rotation_target = np.full(n_hands, np.nan)
        self._rotation_rate = np.zeros(n_hands)
        self._rotating = False  # whether any hand has a rotation target or rate
        self._rotation_start = np.full((n_hands, 2), np.nan)  # (time, angle) of a rotate_at
        self._angle_offset = np.zeros(n_hands)
        self._last_q = first.fingertip_position_um - first.stage_position_um
        self._angles = PairAngles.empty(len(self._tips))
        self._parked = np.zeros(len(self._tips), dtype=bool)
        self._active = np.ones(n_hands, dtype=bool)
        self._object_weights = np.zeros((n_hands, len(first.object_position_um)))
        self._object_weights[np.arange(n_hands), self._hand_object] = 1.0

    def _centroids(self, y: FloatArray, grasping: NDArray[np.bool_] | None = None) -> FloatArray:
        centroids = hand_centroids_compiled if self.config.compiled else hand_centroids
        return centroids(y, self._tip_hand, self._n_hands, grasping)

    def _region_groups(self) -> list[tuple[DynamicRegion, NDArray[np.bool_]]]:
        """Each distinct region with the mask of the hands it serves (cached until it changes)."""
        key = tuple(map(id, self.regions))
        if self._groups_key != key:
            unique = {id(r): r for r in self.regions}.values()
            self._groups = [(r, np.array([h is r for h in self.regions])) for r in unique]
            self._groups_key = key
        return self._groups

    @property
    def initial_regions(self) -> tuple[DynamicRegion, ...]:
        """The regions the controller was built with (one for all hands, or one per hand)."""
        return self._regions_in

    def adaptation_gains(self) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
        """Diagonals of L_k and L_s, for evaluating V (:mod:`microhands.lyapunov`)."""
        return self.config.L_k, self.config.stage.L_s

    # -- task commands -----------------------------------------------------------------------
    def set_region(self, hand: int, region: DynamicRegion) -> None:
        """Give hand ``hand`` a new dynamic region."""
        self.regions[hand] = region

    def set_stage_trajectory(self, trajectory: StageTrajectory) -> None:
        """Give the stage a new desired trajectory (the adaptive estimate is kept)."""
        self.stage.trajectory = trajectory

    def set_formation_scaling(self, hand: int, scaling: FloatArray) -> None:
        """Scale the desired offsets of every fingertip pair of ``hand``: S_ij of (16).

        ``scaling`` is a (2, 2) matrix applied to the grasp's initial offsets Δy_ij0 (``1.1·I``
        opens the hand by 10 %, ``I`` restores it).
        """
        members = self._tip_hand[self._pairs[:, 0]] == hand
        self._pair_scaling[members] = np.asarray(scaling, dtype=float)

    def release(
        self, fingertips: Sequence[int], measurement: Measurement, side: ReleaseSide = "own"
    ) -> None:
        """Start repositioning (releasing) the given fingertips from their formations.

        ``side``: where they leave to, ``"own"`` (the side of the formation's motion each is on),
        ``"left"`` or ``"right"`` of the motion (``"right"``: the printed sign of (23)/(25));
        :func:`microhands.control.formation.release_displacements`.
        """
        if side not in RELEASE_SIDES:
            known = ", ".join(RELEASE_SIDES)
            raise ValueError(f"release side must be one of {known} (got {side!r})")
        index = {int(t): n for n, t in enumerate(self._tips)}
        for tip in fingertips:
            self._released[index[int(tip)]] = True
            self._release_side[index[int(tip)]] = RELEASE_SIDES[side]
        y = measurement.fingertip_position_um[self._tips]
        hands = np.unique(self._tip_hand[[index[int(t)] for t in fingertips]])
        # only the hands that release now restart their schedule
        self._release_centroid[hands] = self._centroids(y, ~self._released)[hands]

    def merge_hands(self, keep: int, other: int, measurement: Measurement) -> None:
        """Make hands ``keep`` and ``other`` one hand holding both objects as one.

        The merged hand holds the mean position of the two objects as its object, with every
        fingertip of both hands that is not released; released fingertips are parked (their
        traps stay on them). Its formation is re-learnt from the current positions, its
        rotation angle restarts from 0, and its nominal Ω is that of the combined drag,
        ``1/(1/Ω_keep + 1/Ω_other)`` (38); ``other`` becomes inactive.
        """
        if keep == other or not (self._active[keep] and self._active[other]):
            raise ValueError(f"cannot merge hands {keep} and {other}")
        members = self._tip_hand == other
        self._tip_hand = np.where(members, keep, self._tip_hand)
        self._parked |= self._released & (self._tip_hand == keep)
        self._released &= ~self._parked
        weights = (self._object_weights[keep] + self._object_weights[other]) > 0
        self._object_weights[keep] = weights / weights.sum()
        self._object_weights[other] = 0.0
        self._active[other] = False
        self.nominal_omega[keep] = 1.0 / (
            1.0 / self.nominal_omega[keep] + 1.0 / self.nominal_omega[other]
        )
        self.phi_hat[keep] = 1.0 / self.nominal_omega[keep] - 1.0
        y = measurement.fingertip_position_um[self._tips]
        self._pairs = formation_pairs(np.where(self._parked, -1, self._tip_hand))
        self._offsets0 = y[self._pairs[:, 0]] - y[self._pairs[:, 1]]
        self._pair_scaling = np.broadcast_to(np.eye(2), (len(self._pairs), 2, 2)).copy()
        grasping = ~self._released & ~self._parked
        centroid = self._centroids(y, grasping)
        merged = self._tip_hand == keep
        self._reference_offsets[merged] = np.where(
            grasping[merged, None], y[merged] - centroid[keep], 0.0
        )
        self._rotation_target[[keep, other]] = np.nan
        self._rotation_rate[[keep, other]] = 0.0
        self._note_rotation()
        self._angles = PairAngles.empty(len(self._tips))

    @property
    def active_hands(self) -> NDArray[np.bool_]:
        """Which hands are still in use (a merged-away hand is not)."""
        return self._active.copy()

    def rotate_to(self, hand: int, angle_rad: float) -> None:
        """Turn hand ``hand`` (its formation, hence its object) to ``angle_rad`` from its start."""
        self._rotation_target[hand] = angle_rad
        self._rotation_rate[hand] = 0.0
        self._note_rotation()

    def rotate_at(self, hand: int, rate_rad_s: float) -> None:
        """Turn hand ``hand`` at a constant rate (``0`` stops it).

        The rate is a feedforward plus the angle loop on the angle it should have reached, so the
        mean rate is the commanded one whatever the error of the nominal rotational response.
        """
        self._rotation_target[hand] = np.nan
        self._rotation_rate[hand] = rate_rad_s
        self._note_rotation()
        self._rotation_start[hand] = np.nan

    def _note_rotation(self) -> None:
        self._rotating = bool(self._rotation_rate.any() or np.isfinite(self._rotation_target).any())

    # -- control law -------------------------------------------------------------------------
    def step(self, measurement: Measurement) -> Command:
        """Trap positions (FOV frame) and stage input for this frame."""
        cfg, m = self.config, measurement
        t, z, z_dot = m.time_s, m.stage_position_um, m.stage_velocity_um_s
        tips, hand = self._tips, self._tip_hand
        y = m.fingertip_position_um[tips]
        x = self._object_weights @ m.object_position_um  # a merged hand holds several objects

        # dynamic regions (9)-(15), reference velocity (34)
        n_hands = self._n_hands
        xi, potential = np.zeros((n_hands, 2)), np.zeros(n_hands)
        scaling, xr_dot = np.ones((n_hands, 2)), np.zeros((n_hands, 2))
        reference = np.zeros((n_hands, 2))
        groups = self._region_groups()
        if len(groups) == 1:  # one region for every hand
            ev = groups[0][0].evaluate(t, x, z, z_dot)
            xi, potential = ev.region_error, ev.potential
            scaling = np.repeat(ev.scaling[None, :], n_hands, axis=0)
            xr_dot, reference = ev.xr_dot, np.repeat(ev.reference_um[None, :], n_hands, axis=0)
        else:
            for region, which in groups:
                ev = region.evaluate(t, x[which], z, z_dot)
                xi[which], potential[which] = ev.region_error, ev.potential
                scaling[which], xr_dot[which] = ev.scaling, ev.xr_dot
                reference[which] = ev.reference_um
        if not self._active.all():  # merged-away hands have no region error
            xi[~self._active], potential[~self._active] = 0.0, 0.0
        s_inv = 1.0 / scaling

        # formation keeping (16)-(18) with repositioning (19)-(25)
        if self._released.any():
            offsets = np.einsum("pij,pj->pi", self._pair_scaling, self._offsets0)  # S_ij Δy_ij0
            distances = release_distances(
                y, self._pairs, offsets, self._released, self._release_centroid, hand,
                cfg.release_speed_ratio, self._release_side,
            )  # fmt: skip
        else:  # nothing released: the desired distances are those of (16)
            distances = self._desired_distances()
        if cfg.compiled:
            eta = formation_eta(y, self._pairs, distances, cfg.formation_strength, cfg.chi)
        else:
            eta = formation_terms(y, self._pairs, distances, cfg.formation_strength, cfg.chi).eta

        # collision avoidance (26)-(30) with the adaptive rotation of (55)
        avoidance, n_pairs, n_guarded = self._avoidance(y, hand, s_inv, xi)

        # trap command (36) with the sampled-data realisation and the saturations
        angle = self._hand_angle(y, hand)
        command = trap_command if cfg.compiled else trap_command_reference
        q, n_saturated, n_speed_limited = command(
            y, hand, tips, self._last_q, z, z_dot, s_inv, xi, xr_dot, self.phi_hat,
            self.nominal_omega, ~self._released & ~self._parked, self._parked,
            cfg.alpha * eta + cfg.collision_weight * avoidance,
            self._rotation_offset(t, y, hand, angle), cfg.k_q, _limit(cfg.max_hand_speed_um_s),
            _limit(cfg.max_trap_offset_um), _limit(cfg.max_trap_speed_um_s), self._period,
            cfg.sampled_data,
        )  # fmt: skip
        self._last_q = q

        # adaptive law (37), forward Euler over the control period
        phi_now, theta_z_now = self.phi_hat.copy(), self.stage.estimate.copy()
        self.phi_hat = self.phi_hat - self._period * np.asarray(cfg.L_k) * xr_dot * s_inv * xi
        u = self.stage.step(t, z, z_dot, self._period)
        return Command(
            trap_position_fov_um=q,
            stage_input_pN=u,
            stage_target_um=self.stage.target.copy(),
            telemetry={
                "region_error": np.linalg.norm(xi, axis=1),
                "region_error_vector": xi,
                "region_potential": potential,
                "region_reference": reference,
                "region_scaling": scaling,
                "phi_hat": phi_now,
                "theta_hat_z": theta_z_now,
                "stage_sliding": self.stage.sliding.copy(),
                "hand_angle": angle,
                "collision_pairs": np.array(float(n_pairs)),
                "collision_guarded": np.array(float(n_guarded)),
                "saturated": np.array(float(n_saturated)),
                "speed_limited_hands": np.array(float(n_speed_limited)),
            },
        )

    def _avoidance(
        self, y: FloatArray, hand: NDArray[np.int64], s_inv: FloatArray, xi: FloatArray
    ) -> tuple[FloatArray, int, int]:
        """ρ_ki of (29) with each pair's angle from (55); also the numbers of pairs and guarded."""
        cfg = self.config
        # released and parked fingertips take no part: they are on their way out of the contact
        # they were released for, and would otherwise hold the hands apart at it
        leaving = self._parked | self._released
        pairs = collision_pairs(y, np.where(leaving, -1, hand), cfg.collision_distance_um)
        if len(pairs) == 0:
            self._angles = PairAngles.empty(len(y))
            return np.zeros_like(y), 0, 0
        weighted = s_inv * self.nominal_omega * s_inv * xi  # Λ_k Δξ_k, Λ = S⁻¹ Ω S⁻ᵀ
        limits = (cfg.collision_distance_um, cfg.collision_beta, cfg.collision_strength,
                  _limit(cfg.collision_guard_fraction))  # fmt: skip
        if not cfg.compiled:
            theta, avoidance, n_guarded = avoidance_terms(
                y, pairs, hand, weighted, self._angles.previous(pairs), *limits
            )
            self._angles = self._angles.updated(pairs, theta)
            return avoidance, len(pairs), n_guarded
        keys = pairs[:, 0] * len(y) + pairs[:, 1]  # sorted, as the pairs are
        previous = previous_pair_angles(self._angles.keys, self._angles.angles, keys)
        theta, avoidance, n_guarded = avoidance_compiled(
            y, pairs, hand, weighted, previous, *limits
        )
        self._angles = PairAngles(n_fingertips=len(y), keys=keys, angles=theta)
        return avoidance, len(pairs), n_guarded

    def _desired_distances(self) -> FloatArray:
        """``D_ij = ‖S_ij Δy_ij0‖`` of (16)."""
        if self.config.compiled:
            return desired_distances_compiled(self._offsets0, self._pair_scaling)
        offsets = np.einsum("pij,pj->pi", self._pair_scaling, self._offsets0)
        return np.sqrt((offsets**2).sum(axis=1))

    def _hand_angle(self, y: FloatArray, hand: NDArray[np.int64]) -> FloatArray:
        grasping = ~self._released & ~self._parked
        if self.config.compiled:
            return hand_angles_compiled(y, hand, self._n_hands, grasping, self._reference_offsets)
        centroid = self._centroids(y, grasping)
        offsets = (y - centroid[hand]) * grasping[:, None]
        return _procrustes_angle(offsets, self._reference_offsets, hand, self._n_hands)

    def _rotation_offset(
        self, t: float, y: FloatArray, hand: NDArray[np.int64], angle: FloatArray
    ) -> FloatArray:
        """Tangential offsets turning each hand about its centre, (F, 2); ``angle`` is
        :meth:`_hand_angle` of this step."""
        if not self._rotating:  # no hand is told to turn
            return np.zeros_like(y)
        rate = self._rotation_rate.copy()
        turning = rate != 0.0
        aiming = np.isfinite(self._rotation_target)
        fresh = turning & ~np.isfinite(self._rotation_start[:, 0])
        self._rotation_start[fresh] = np.stack([np.full(fresh.sum(), t), angle[fresh]], 1)
        target = np.where(
            aiming,
            self._rotation_target,
            self._rotation_start[:, 1] + rate * (t - self._rotation_start[:, 0]),
        )
        error = np.angle(np.exp(1j * (target - angle)))
        feedback = self.config.rotation_gain_per_s * error
        rate = np.where(aiming, feedback, np.where(turning, rate + feedback, 0.0))
        limit = self.config.max_rotation_rate_rad_s
        rate = np.clip(rate, -limit, limit)
        if not rate.any():
            return np.zeros_like(y)
        grasping = ~self._released & ~self._parked
        centre = self._centroids(y, grasping)
        arm = y - centre[hand]
        tangential = np.stack([-arm[:, 1], arm[:, 0]], axis=1) * rate[hand][:, None]
        return self.config.nominal_bead_relaxation_s * tangential * grasping[:, None]
