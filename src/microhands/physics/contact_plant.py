"""The full plant, models (3)–(4): overdamped beads in traps and untrappable hard objects.

Per substep Δt (Euler–Maruyama):

1. every bead moves by ``Δt F_trap/γ_b`` with the force of its trap
   (:class:`~microhands.physics.parameters.TrapSpec`), which sits at ``q + z``, ``z`` the stage
   position of that substep; traps time-shared by one beam (``TrapSpec.time_shared_dwell_s``)
   pull with N times their average stiffness for the part ``τ_lit`` of the substep their
   window of the cycle covers, ``τ_lit F_trap/γ_b`` (the averaged trap when the substep spans
   many cycles, the ripple resolved when it is shorter than a dwell: :data:`RESOLVE_RIPPLE_ABOVE`);
2. with Brownian motion on, every body gets the thermal kick ``√(2 kT Δt/γ) ξ`` per axis of
   its body frame (beads isotropic; objects with their anisotropic and rotational drag);
3. overlaps are removed by equal and opposite contact impulses
   (:func:`microhands.physics.geometry.resolve_contacts`): the contact forces ``f_ki`` of (3)–(4).

Contact events (``contact_begin``/``contact_end``, with the hysteresis of
:data:`CONTACT_BEGIN_GAP_um` and :data:`CONTACT_END_GAP_um`) are recorded for every pair except a
fingertip and the object of its own hand: that contact is the normal state of a grasp, made and
broken by thermal breathing of the cage many times a second, and its forces are in the time series
(``fingertip_contact_force``, ``object_contact_force``). Pairs of bodies of different hands,
object–object pairs, beads of no hand, beads of one hand: all recorded.

Candidate contact pairs come from a Verlet list (a cell list with a skin,
:mod:`microhands.physics.neighbours`; rebuilt each frame and whenever a body has moved more than
half the skin), so the cost grows with the number of bodies, not its square. The whole frame runs in
one compiled call.
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor

import numba
import numpy as np
from numpy.typing import NDArray

from microhands.interface import Command, Measurement
from microhands.physics.actuators import Actuators
from microhands.physics.geometry import body_labels, pair_depths, resolve_contacts
from microhands.physics.layout import NO_HAND, Layout
from microhands.physics.neighbours import pairs_with_gap_below
from microhands.physics.parameters import RigSpec
from microhands.physics.plant import FrameReport, substeps_per_frame
from microhands.physics.time_sharing import equal_dwell_ripple
from microhands.storage.events import Event

FloatArray = NDArray[np.float64]

VERLET_SKIN_um = 1.0
"""Extra distance within which body pairs are kept as contact candidates."""
CONTACT_BEGIN_GAP_um = 0.01
"""A pair is reported in contact when its gap closes to this (hysteresis: see next)."""
CONTACT_END_GAP_um = 0.1
"""A pair in contact is reported apart when its gap opens beyond this."""
MAX_CONTACT_SWEEPS = 200
"""Cap on Gauss–Seidel sweeps of the contact solver per substep."""
RESOLVE_RIPPLE_ABOVE = 1e-3
"""Time-shared traps: a ripple raising the positional variance by more than this share makes the
substeps resolve the lit relaxation γ/(N κ) instead of the averaged γ/κ (a faster cycle is the
averaged trap to within it, and the force integrated over each substep's lit part holds it)."""
PREFETCH_KICKS_FROM = 20_000
"""Thermal-noise numbers per frame from which the next frame's are drawn on a second thread."""


@numba.njit(cache=True, inline="always")
def _lit_until(t: float, slot: int, n_slots: int, dwell: float) -> float:
    """Time trap ``slot`` of a beam cycling over ``n_slots`` with ``dwell`` has been lit in
    [0, t): whole cycles, then the part of its window [slot·dwell, (slot + 1)·dwell) passed."""
    cycle = n_slots * dwell
    cycles = math.floor(t / cycle)
    into = t - cycles * cycle - slot * dwell
    return cycles * dwell + min(max(into, 0.0), dwell)


@numba.njit(cache=True, nogil=True)
def _advance_substeps(
    start: int,
    t0: float,
    dt: float,
    position: FloatArray,
    angle: FloatArray,
    semi_axes: FloatArray,
    mobility: FloatArray,
    trap_node_fov: FloatArray,
    stage_middle: FloatArray,
    stiffness: FloatArray,
    dwell: float,
    trap_width: FloatArray,
    gaussian: bool,
    ghost_fov: FloatArray,
    ghost_stiffness: FloatArray,
    brownian: bool,
    kicks: FloatArray,
    kick_std: FloatArray,
    pairs: NDArray[np.int64],
    reference: FloatArray,
    half_skin: float,
    tolerance: float,
    impulse: FloatArray,
    max_trap_distance: FloatArray,
) -> tuple[int, float]:
    """Substeps ``start`` … until the frame ends or the Verlet list must be rebuilt.

    Over substep s the traps sit at their FOV position at the substep's start,
    ``trap_node_fov[2 s]``, carried by the stage position at its middle, ``stage_middle[s]``.
    ``stiffness`` is each trap's while lit; with ``dwell`` > 0 the traps are time-shared (trap
    i lit in [i dwell, (i + 1) dwell) of each cycle, t0 the frame's start) and the force
    acts for the lit part of each substep.
    """
    n_sub = stage_middle.shape[0]
    n_tips = trap_node_fov.shape[1]
    n_bodies = position.shape[0]
    worst = -math.inf
    for s in range(start, n_sub):
        t_start, t_end = t0 + s * dt, t0 + (s + 1) * dt
        for i in range(n_tips):
            dx = (trap_node_fov[2 * s, i, 0] + stage_middle[s, 0]) - position[i, 0]
            dy = (trap_node_fov[2 * s, i, 1] + stage_middle[s, 1]) - position[i, 1]
            if dwell > 0.0:
                lit = _lit_until(t_end, i, n_tips, dwell) - _lit_until(t_start, i, n_tips, dwell)
                gain = stiffness[i] * mobility[i, 0] * lit
            else:
                gain = stiffness[i] * mobility[i, 0] * dt
            if gaussian:
                gain *= math.exp(-0.5 * (dx * dx + dy * dy) / (trap_width[i] * trap_width[i]))
            position[i, 0] += gain * dx
            position[i, 1] += gain * dy
        for g in range(ghost_fov.shape[0]):  # stray spots: Gaussian wells acting on every bead
            for i in range(n_tips):
                dx = (ghost_fov[g, 0] + stage_middle[s, 0]) - position[i, 0]
                dy = (ghost_fov[g, 1] + stage_middle[s, 1]) - position[i, 1]
                w2 = trap_width[i] * trap_width[i]
                gain = ghost_stiffness[g] * mobility[i, 0] * dt
                gain *= math.exp(-0.5 * (dx * dx + dy * dy) / w2)
                position[i, 0] += gain * dx
                position[i, 1] += gain * dy
        if brownian:
            for b in range(n_bodies):
                ex = kick_std[b, 0] * kicks[s, b, 0]
                ey = kick_std[b, 1] * kicks[s, b, 1]
                if angle[b] == 0.0:  # every bead, always: its frame is the lab frame
                    position[b, 0] += ex
                    position[b, 1] += ey
                else:
                    c = math.cos(angle[b])
                    sn = math.sin(angle[b])
                    position[b, 0] += c * ex - sn * ey
                    position[b, 1] += sn * ex + c * ey
                angle[b] += kick_std[b, 2] * kicks[s, b, 2]
        left = resolve_contacts(
            position, angle, semi_axes, mobility, pairs, tolerance, MAX_CONTACT_SWEEPS, impulse
        )
        if left > worst:
            worst = left
        for i in range(n_tips):
            dx = (trap_node_fov[2 * s, i, 0] + stage_middle[s, 0]) - position[i, 0]
            dy = (trap_node_fov[2 * s, i, 1] + stage_middle[s, 1]) - position[i, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d > max_trap_distance[i]:
                max_trap_distance[i] = d
        for b in range(n_bodies):
            mx = position[b, 0] - reference[b, 0]
            my = position[b, 1] - reference[b, 1]
            if mx * mx + my * my > half_skin * half_skin:
                return s + 1, worst
    return n_sub, worst


@numba.njit(cache=True)
def _contact_transitions(
    keys: NDArray[np.int64],
    depth: FloatArray,
    previous: NDArray[np.int64],
    begin_gap: float,
    end_gap: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Pairs in contact now, those that began and those that ended (sorted pair keys).

    A pair is in contact when its gap (−depth) is at most ``begin_gap``, or it was in contact
    and its gap is at most ``end_gap`` (hysteresis). ``keys`` and ``previous`` are sorted.
    """
    now = np.empty(keys.shape[0], dtype=np.int64)
    n_now = 0
    p = 0
    for a in range(keys.shape[0]):
        while p < previous.shape[0] and previous[p] < keys[a]:
            p += 1
        was = p < previous.shape[0] and previous[p] == keys[a]
        if depth[a] >= -begin_gap or (was and depth[a] >= -end_gap):
            now[n_now] = keys[a]
            n_now += 1
    now = now[:n_now]
    began = np.empty(n_now, dtype=np.int64)
    ended = np.empty(previous.shape[0], dtype=np.int64)
    n_began = n_ended = 0
    a = b = 0
    while a < n_now or b < previous.shape[0]:
        if b == previous.shape[0] or (a < n_now and now[a] < previous[b]):
            began[n_began] = now[a]
            n_began += 1
            a += 1
        elif a == n_now or previous[b] < now[a]:
            ended[n_ended] = previous[b]
            n_ended += 1
            b += 1
        else:
            a += 1
            b += 1
    return now, began[:n_began], ended[:n_ended]


class ContactPlant:
    """Beads, objects, traps and stage with hard-body contacts and Brownian motion.

    Parameters
    ----------
    rig, layout
        The rig's physical parameters and the bodies with their hands.
    frame_s
        Control period: each :meth:`advance` holds a command for this long.
    rng
        Source of the thermal noise.
    substeps
        Physics substeps per frame; ``None`` derives them from the fastest relaxation time
        (:func:`~microhands.physics.plant.substeps_per_frame`).
    """

    def __init__(
        self,
        rig: RigSpec,
        layout: Layout,
        frame_s: float,
        rng: np.random.Generator,
        substeps: int | None = None,
    ) -> None:
        medium = rig.medium
        self._rng = rng
        self._next_kicks: Future[FloatArray] | None = None
        self._prefetch: ThreadPoolExecutor | None = None
        self._brownian = rig.brownian
        self._gaussian = rig.trap.profile == "gaussian"
        self._tolerance = rig.contact_tolerance_um
        n_tips, n_obj = len(layout.fingertips), len(layout.objects)
        self.n_fingertips, self.n_objects = n_tips, n_obj
        self._labels = body_labels(n_tips, n_obj)

        self.stiffness_pN_per_um = layout.trap_stiffness_pN_per_um(rig.trap)
        bead_drag = rig.bead.drag_pN_s_per_um(medium)
        self.bead_drag_pN_s_per_um = bead_drag
        self._trap_width = np.full(n_tips, rig.bead.radius_um)
        self._escape_distance = rig.trap.escape_distance_factor * rig.bead.radius_um

        object_drag = np.array([o.drag(medium) for o in layout.objects]).reshape(-1, 3)
        self.object_drag = object_drag
        self._mobility = np.concatenate(
            [np.tile([1.0 / bead_drag, 1.0 / bead_drag, 0.0], (n_tips, 1)), 1.0 / object_drag]
        )
        self._semi_axes = np.concatenate(
            [
                np.full((n_tips, 2), rig.bead.radius_um),
                np.array([o.semi_axes_um for o in layout.objects], dtype=float).reshape(-1, 2),
            ]
        )
        self._bounding = self._semi_axes.max(axis=1)
        self.position_um = np.concatenate(
            [layout.fingertip_position_um, layout.object_position_um]
        ).copy()
        self.angle_rad = np.concatenate([np.zeros(n_tips), layout.object_angle_rad])

        dwell = rig.trap.time_shared_dwell_s
        self._dwell_s = 0.0 if dwell is None or n_tips == 0 else float(dwell)
        # lit, a time-shared trap pulls with N times its average (its duty is 1/N)
        shared = n_tips if self._dwell_s > 0 else 1
        self._traps_sharing = shared
        self._ghost_fov_um, self._ghost_stiffness = np.zeros((0, 2)), np.zeros(0)
        finite = self.stiffness_pN_per_um > 0
        stiffest = self.stiffness_pN_per_um[finite].max() if finite.any() else 0.0
        if self._dwell_s > 0 and stiffest > 0:
            ripple = equal_dwell_ripple(stiffest, shared, self._dwell_s, bead_drag,
                                        medium.kT_pN_um)  # fmt: skip
            if ripple > 1.0 + RESOLVE_RIPPLE_ABOVE:  # a slow cycle: resolve the lit relaxation
                stiffest *= shared
        shortest = bead_drag / stiffest if stiffest > 0 else math.inf
        self.n_substeps = substeps_per_frame(frame_s, shortest, fixed=substeps)
        self._dt = frame_s / self.n_substeps
        self._kick_std = np.sqrt(2.0 * medium.kT_pN_um * self._mobility * self._dt)
        self._frame_s = frame_s
        initial_trap = layout.fingertip_position_um - np.asarray(rig.stage.initial_position_um)
        self._actuators = Actuators(rig, initial_trap, frame_s, self.n_substeps)
        self._escaped = np.zeros(n_tips, dtype=bool)
        self._in_contact = np.zeros(0, dtype=np.int64)  # pair keys i·n + j of pairs in contact
        # body index of each body's own grasped object (a fingertip's hand's object), -1: none;
        # pairs (i, own[i]) are grasp contacts, not reported as events
        tip_hand, hand_object = layout.fingertip_hand, layout.hand_object
        self._own_object = np.full(n_tips + n_obj, -1, dtype=np.int64)
        in_hand = tip_hand != NO_HAND
        self._own_object[:n_tips][in_hand] = n_tips + hand_object[tip_hand[in_hand]]
        self._pairs = self._candidate_pairs()

    # -- state ------------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Load the kernels that only contacts between bodies of different hands reach (the
        depth of each candidate pair; a first frame has none), so that a plant advanced on a
        real-time clock never compiles; the state is left as it was."""
        if self.position_um.shape[0] >= 2:
            pair_depths(self.position_um, self.angle_rad, self._semi_axes,
                        np.array([[0, 1]], dtype=np.int64))  # fmt: skip

    def truth(self, time_s: float) -> Measurement:
        """The true state as a perfect measurement."""
        n = self.n_fingertips
        return Measurement(
            time_s=time_s,
            fingertip_position_um=self.position_um[:n].copy(),
            object_position_um=self.position_um[n:].copy(),
            object_angle_rad=self.angle_rad[n:].copy(),
            stage_position_um=self._actuators.realised_stage_position_um,
            stage_velocity_um_s=self._actuators.stage_velocity_um_s.copy(),
        )

    def trap_fov_um(self) -> FloatArray:
        """Actual trap centres in the FOV frame, (F, 2)."""
        return self._actuators.trap_fov_um.copy()

    def set_ghost_traps(self, fov_um: FloatArray, stiffness_pN_per_um: FloatArray) -> None:
        """Stray spots of light (an SLM's ghosts) for the next frames: Gaussian wells of the
        traps' width at ``fov_um`` (G, 2, FOV frame, carried by the stage) with these
        stiffnesses (G,), pulling every bead; an empty array removes them."""
        where = np.ascontiguousarray(np.asarray(fov_um, dtype=float).reshape(-1, 2))
        stiffness = np.ascontiguousarray(np.asarray(stiffness_pN_per_um, dtype=float).ravel())
        if stiffness.shape[0] != where.shape[0]:
            raise ValueError(f"ghost traps: {where.shape[0]} positions, {stiffness.shape[0]} "
                             "stiffnesses")  # fmt: skip
        if not (np.all(np.isfinite(where)) and np.all(np.isfinite(stiffness))
                and np.all(stiffness >= 0)):  # fmt: skip
            raise ValueError("ghost traps: positions and stiffnesses must be finite, ≥ 0")
        self._ghost_fov_um, self._ghost_stiffness = where, stiffness

    def _thermal_kicks(self, n_bodies: int) -> FloatArray:
        """This frame's standard normal numbers, (n_substeps, bodies, 3) (empty without noise).

        From :data:`PREFETCH_KICKS_FROM` numbers a frame on, the next frame's are drawn on a
        second thread while this frame is integrated and the controller runs (NumPy releases the
        GIL while it fills an array). The draws are the same calls on the same generator in the
        same order, so the numbers, hence the results, are the same as drawn in line.
        """
        if not self._brownian:
            return np.zeros((0, n_bodies, 3))
        shape = (self.n_substeps, n_bodies, 3)
        if math.prod(shape) < PREFETCH_KICKS_FROM:
            return self._rng.standard_normal(shape)
        if self._next_kicks is None:
            self._prefetch = ThreadPoolExecutor(1, thread_name_prefix="microhands-kicks")
            kicks = self._rng.standard_normal(shape)
        else:
            kicks = self._next_kicks.result()
        self._next_kicks = self._prefetch.submit(self._rng.standard_normal, shape)
        return kicks

    def _candidate_pairs(self) -> NDArray[np.int64]:
        if self.position_um.shape[0] < 2:
            return np.zeros((0, 2), dtype=np.int64)
        return pairs_with_gap_below(self.position_um, self._bounding, VERLET_SKIN_um)

    # -- dynamics ---------------------------------------------------------------------------
    def advance(self, command: Command, time_s: float) -> FrameReport:
        """Hold ``command`` for one frame starting at ``time_s``; return forces and events."""
        actuation = self._actuators.actuate(command, time_s)
        stage_middle = np.ascontiguousarray(actuation.stage_position_um)
        n_bodies = self.position_um.shape[0]
        kicks = self._thermal_kicks(n_bodies)
        impulse = np.zeros((n_bodies, 3))
        max_distance = np.zeros(self.n_fingertips)
        worst = -math.inf
        done = 0
        # the average stiffness may be changed between frames (an SLM's uneven spots)
        lit_stiffness = self.stiffness_pN_per_um * self._traps_sharing
        while done < self.n_substeps:
            if done > 0:
                self._pairs = self._candidate_pairs()
            done, left = _advance_substeps(
                done, time_s, self._dt, self.position_um, self.angle_rad, self._semi_axes,
                self._mobility, actuation.trap_node_fov_um, stage_middle, lit_stiffness,
                self._dwell_s, self._trap_width, self._gaussian, self._ghost_fov_um,
                self._ghost_stiffness, self._brownian, kicks, self._kick_std, self._pairs,
                self.position_um.copy(), 0.5 * VERLET_SKIN_um, self._tolerance, impulse,
                max_distance,
            )  # fmt: skip
            worst = max(worst, left)
        self._pairs = self._candidate_pairs()
        end_time = time_s + self._frame_s
        events = actuation.events
        last_trap = actuation.trap_node_fov_um[-3] + stage_middle[-1]
        events += self._escape_events(last_trap, max_distance, end_time)
        events += self._contact_events(end_time)
        if worst > self._tolerance:
            events.append(Event(time_s=end_time, kind="contact_unresolved", value=worst))
        force = impulse / self._frame_s
        n = self.n_fingertips
        return FrameReport(
            fingertip_contact_force_pN=force[:n, :2],
            object_contact_force_pN=force[n:, :2],
            object_contact_torque_pN_um=force[n:, 2],
            max_overlap_um=float(worst),
            events=events,
        )

    def _escape_events(
        self, trap_stage_um: FloatArray, max_distance: FloatArray, time_s: float
    ) -> list[Event]:
        if not self._gaussian:  # a linear trap has no edge to escape over
            return []
        if not self._escaped.any() and not max_distance.max(initial=0.0) > self._escape_distance:
            return []  # nothing escaped before, nothing escapes now
        held = self.stiffness_pN_per_um > 0
        escaped = held & ~self._escaped & (max_distance > self._escape_distance)
        end_distance = np.linalg.norm(trap_stage_um - self.position_um[: self.n_fingertips], axis=1)
        recaptured = self._escaped & (end_distance < self._trap_width)
        self._escaped = (self._escaped | escaped) & ~recaptured
        return [
            Event(time_s=time_s, kind="bead_escape", body=self._labels[i], value=max_distance[i])
            for i in np.flatnonzero(escaped)
        ] + [
            Event(
                time_s=time_s, kind="bead_recaptured", body=self._labels[i], value=end_distance[i]
            )
            for i in np.flatnonzero(recaptured)
        ]

    def _contact_events(self, time_s: float) -> list[Event]:
        """Begin/end events of the candidate pairs, grasp contacts (fingertip and the object of
        its own hand) left out."""
        n_bodies = self.position_um.shape[0]
        pairs = self._pairs[self._own_object[self._pairs[:, 0]] != self._pairs[:, 1]]
        keys = pairs[:, 0] * n_bodies + pairs[:, 1]  # sorted: the pairs are
        if pairs.shape[0] == 0:
            depth = np.zeros(0)
        else:
            depth = pair_depths(self.position_um, self.angle_rad, self._semi_axes, pairs)
        now, began, ended = _contact_transitions(
            keys, depth, self._in_contact, CONTACT_BEGIN_GAP_um, CONTACT_END_GAP_um
        )
        self._in_contact = now
        if began.size == 0 and ended.size == 0:
            return []

        def depth_of(key: int) -> float:
            at = int(np.searchsorted(keys, key))
            return float(depth[at]) if at < keys.size and keys[at] == key else -math.inf

        def labels(key: int) -> tuple[str, str]:
            return self._labels[key // n_bodies], self._labels[key % n_bodies]

        return [
            Event(time_s=time_s, kind="contact_begin", body=labels(k)[0], other=labels(k)[1],
                  value=depth_of(k))
            for k in began
        ] + [
            Event(time_s=time_s, kind="contact_end", body=labels(k)[0], other=labels(k)[1],
                  value=depth_of(k))
            for k in ended
        ]  # fmt: skip
