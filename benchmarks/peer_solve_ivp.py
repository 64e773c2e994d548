"""The solve_ivp peer of the exp1 benchmark: the same closed loop, written without
microhands' plant.

Usage::

    python benchmarks/peer_solve_ivp.py [--repeats 3] [--duration 20]

solve_ivp cannot integrate the contact + Brownian plant (a stochastic system with hard
contacts), so the peer is the paper's deterministic rigid-grasp plant, the model of
:mod:`microhands.physics.rigid_plant` with Brownian motion off (``microhands reproduce exp1 --plant
rigid``). Each hand k and its object move as one rigid body centred on the object, fingertip i
at ``y_i = x_k + R(θ_k) ρ_i``, and the stage obeys (1)::

    (n_k γ_f + γ_o) ẋ_k = κ Σ_i (q_i + z − y_i)                                   (8)
    (γ_r + γ_f Σ_i |ρ_i|²) θ̇_k = Σ_i (y_i − x_k) × κ (q_i + z − y_i)
    M z̈ + B ż = u                                                                (1)

with γ_f = 6πηa of a bead, γ_o = 6πηr and γ_r = 8πηr³ of a circular object of radius r. The
controller's command (q, u) is held over each control frame (zero-order hold); q is in the FOV
frame, so the traps ride with the stage (``q + z(t)`` in the stage frame), and the trap device
clamps q to the field of view. This file writes that closed loop as a user without microhands
would: the constants from the scenario's parameter values, the right-hand side in NumPy, one
``scipy.integrate.solve_ivp`` call per frame on the whole state (x, θ, z, ż), the measurement
built from the state, the paper's controller from the scenario. It imports nothing from
microhands' plants, stage or actuators.

:func:`peer_comparison` measures, on exp1 (20 s, 4200 frames), the error in object position of
microhands' rigid plant (RK4 substeps at its default count) and of solve_ivp at a range of
tolerances against a tight reference (DOP853, rtol = atol = 1e-11), picks the loosest solve_ivp
tolerance (and the fastest method) whose error is no larger than microhands', and times both
closed loops. Wall times include the controller, which both loops share; the controller's own
time is measured inside each run and also reported, so that the integration can be compared
on its own.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from microhands.config import SimulationSetup
from microhands.interface import (
    AdaptiveController,
    Command,
    Controller,
    Measurement,
    RigDescription,
)
from microhands.scenario import MeasurementSection, Scenario, parse_scenario
from microhands.simulator import simulate

FloatArray = NDArray[np.float64]

REFERENCE_METHOD = "DOP853"
REFERENCE_RTOL = 1e-11
"""Tolerance of the reference trajectory (relative, and absolute in µm, rad and µm/s)."""

CANDIDATE_METHODS = ("RK45", "DOP853", "LSODA")
CANDIDATE_RTOLS = tuple(10.0 ** (-k / 2) for k in range(4, 21))
"""Tolerances tried for the peer, loosest first: 1e-2, 3.2e-3, ..., 1e-10."""


# -- the scenario --------------------------------------------------------------------------------
def exp1_rigid(duration_s: float | None = None) -> tuple[Scenario, SimulationSetup]:
    """exp1 in the rigid-grasp plant without noise, as ``microhands reproduce --plant rigid``.

    Parameters
    ----------
    duration_s
        Shorten the run to this length (``None``: the scenario's 20 s).

    Returns
    -------
    tuple
        The scenario (for :meth:`~microhands.scenario.Scenario.make_controller`) and its set-up.
    """
    text = (resources.files("microhands") / "scenarios" / "exp1.yaml").read_text()
    scenario = parse_scenario(text)
    physics = scenario.physics.model_copy(update={"brownian": False})
    scenario = scenario.model_copy(
        update={"plant": "rigid", "physics": physics, "measurement": MeasurementSection()}
    )
    setup = scenario.to_setup()
    if duration_s is not None:
        setup = dataclasses.replace(
            setup, timing=dataclasses.replace(setup.timing, duration_s=duration_s)
        )
    return scenario, setup


# -- the plain model ---------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class GraspModel:
    """Constants of the rigid-grasp equations and the stage, from the set-up's parameter values.

    Attributes
    ----------
    stiffness
        κ of each fingertip's trap, pN/µm, (F,).
    owner
        Object each fingertip is attached to, (F,).
    incidence
        ``incidence[o, i] = 1`` when fingertip i is attached to object o, (O, F).
    offset
        Body-frame offset ρ_i of each fingertip from its object's centre, µm, (F, 2).
    drag
        Translational drag n_k γ_f + γ_o of each hand + object, pN·s/µm, (O,).
    rotational_drag
        γ_r + γ_f Σ|ρ_i|² of each hand + object, pN·µm·s, (O,).
    mass, damping
        Diagonals of the stage's M and B, (2,).
    fov
        Field of view, µm, (2,): trap commands are clamped to ``[0, fov]``.
    """

    stiffness: FloatArray
    owner: NDArray[np.int64]
    incidence: FloatArray
    offset: FloatArray
    drag: FloatArray
    rotational_drag: FloatArray
    mass: FloatArray
    damping: FloatArray
    fov: FloatArray

    @property
    def n_objects(self) -> int:
        """Number of objects O."""
        return int(self.drag.shape[0])


def grasp_model(setup: SimulationSetup) -> GraspModel:
    """The constants of :class:`GraspModel` for ``setup``.

    Supports what exp1 uses: every fingertip in a hand, one hand per object, circular objects at
    angle 0, bulk (no wall) drag, traps without speed limit and an unquantised stage.

    Raises
    ------
    ValueError
        When the set-up needs more than that.
    """
    rig, layout = setup.rig, setup.layout
    tips, objects = layout.fingertips, layout.objects
    if any(t.hand is None for t in tips) or len({h.object for h in layout.hands}) < len(
        layout.hands
    ):
        raise ValueError("plain peer: every fingertip needs a hand, every hand its own object")
    if any(o.shape != "circle" or o.angle_rad != 0.0 or o.height_um is not None for o in objects):
        raise ValueError("plain peer: only circular objects at angle 0 in bulk")
    if rig.bead.height_um is not None or rig.trap.speed_limit_um_s is not None:
        raise ValueError("plain peer: no wall correction, no trap speed limit")
    if rig.stage.quantize:
        raise ValueError("plain peer: unquantised stage only")
    eta, a = rig.medium.viscosity, rig.bead.radius_um
    bead_drag = 6.0 * math.pi * eta * a
    power = np.array([rig.trap.power_W if t.trap_power_W is None else t.trap_power_W for t in tips])
    stiffness = power * rig.trap.stiffness_per_power_pN_per_um_per_W
    owner = np.array([layout.hands[t.hand].object for t in tips], dtype=np.int64)
    incidence = (owner[None, :] == np.arange(len(objects))[:, None]).astype(float)
    centre = np.array([o.position_um for o in objects], dtype=float)
    offset = np.array([t.position_um for t in tips], dtype=float) - centre[owner]
    radius = np.array([o.semi_axes_um[0] for o in objects], dtype=float)
    n_tips = incidence.sum(axis=1)
    return GraspModel(
        stiffness=stiffness,
        owner=owner,
        incidence=incidence,
        offset=offset,
        drag=n_tips * bead_drag + 6.0 * math.pi * eta * radius,
        rotational_drag=8.0 * math.pi * eta * radius**3
        + bead_drag * (incidence @ (offset**2).sum(axis=1)),
        mass=np.asarray(rig.stage.mass_pN_s2_per_um, dtype=float),
        damping=np.asarray(rig.stage.damping_pN_s_per_um, dtype=float),
        fov=np.asarray(rig.fov_um, dtype=float),
    )


def initial_state(setup: SimulationSetup) -> FloatArray:
    """State vector ``(x (O×2), θ (O), z (2), ż (2))`` at t = 0."""
    layout, stage = setup.layout, setup.rig.stage
    return np.concatenate(
        [
            layout.object_position_um.ravel(),
            layout.object_angle_rad,
            stage.initial_position_um,
            stage.initial_velocity_um_s,
        ]
    )


def _split(
    state: FloatArray, n_objects: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    x = state[: 2 * n_objects].reshape(n_objects, 2)
    angle = state[2 * n_objects : 3 * n_objects]
    return x, angle, state[3 * n_objects : 3 * n_objects + 2], state[3 * n_objects + 2 :]


def _levers(model: GraspModel, angle: FloatArray) -> FloatArray:
    """R(θ) ρ_i of each fingertip, (F, 2)."""
    c, s = np.cos(angle[model.owner]), np.sin(angle[model.owner])
    ox, oy = model.offset[:, 0], model.offset[:, 1]
    return np.stack([c * ox - s * oy, s * ox + c * oy], axis=1)


def rates(
    t: float, state: FloatArray, model: GraspModel, trap_fov: FloatArray, drive: FloatArray
) -> FloatArray:
    """Right-hand side of (8) with rotation and of (1), traps ``trap_fov`` and drive held."""
    x, angle, z, v = _split(state, model.n_objects)
    lever = _levers(model, angle)
    pull = model.stiffness[:, None] * (trap_fov + z - x[model.owner] - lever)
    force = model.incidence @ pull
    torque = model.incidence @ (lever[:, 0] * pull[:, 1] - lever[:, 1] * pull[:, 0])
    return np.concatenate(
        [
            (force / model.drag[:, None]).ravel(),
            torque / model.rotational_drag,
            v,
            (drive - model.damping * v) / model.mass,
        ]
    )


def measure(time_s: float, state: FloatArray, model: GraspModel) -> Measurement:
    """The exact measurement of ``state``."""
    x, angle, z, v = _split(state, model.n_objects)
    return Measurement(
        time_s=time_s,
        fingertip_position_um=x[model.owner] + _levers(model, angle),
        object_position_um=x.copy(),
        object_angle_rad=angle.copy(),
        stage_position_um=z.copy(),
        stage_velocity_um_s=v.copy(),
    )


# -- the closed loops --------------------------------------------------------------------------
class _TimedController:
    """Passes a controller through and adds up the wall time of its steps."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.seconds = 0.0

    def reset(self, rig: RigDescription, first: Measurement) -> None:
        self.inner.reset(rig, first)

    def step(self, measurement: Measurement) -> Command:
        start = time.perf_counter()
        command = self.inner.step(measurement)
        self.seconds += time.perf_counter() - start
        return command


class _TimedAdaptiveController(_TimedController):
    """:class:`_TimedController` of an adaptive controller: microhands' simulator then records
    the Lyapunov function as it does for the unwrapped controller."""

    def adaptation_gains(self) -> tuple[tuple[float, float], tuple[float, float, float, float]]:
        return self.inner.adaptation_gains()  # type: ignore[attr-defined]


def _timed(inner: Controller) -> _TimedController:
    if isinstance(inner, AdaptiveController):
        return _TimedAdaptiveController(inner)
    return _TimedController(inner)


@dataclass(frozen=True, kw_only=True)
class Run:
    """One closed-loop run of exp1.

    Attributes
    ----------
    time
        Frame start times t_n, (N,).
    x
        Object positions at t_n, (N, O, 2).
    angle
        Object angles at t_n, (N, O).
    wall_s
        Wall time of the whole loop (controller construction excluded).
    controller_s
        Part of ``wall_s`` spent in the controller's steps.
    rhs_evaluations
        Right-hand-side evaluations (solve_ivp runs only, 0 otherwise).
    substeps
        RK4 substeps per frame (microhands runs only, 0 otherwise).
    """

    time: FloatArray
    x: FloatArray
    angle: FloatArray
    wall_s: float
    controller_s: float
    rhs_evaluations: int = 0
    substeps: int = 0


def run_solve_ivp(
    setup: SimulationSetup,
    controller: Controller,
    *,
    rtol: float,
    atol: float | None = None,
    method: str = "RK45",
    model: GraspModel | None = None,
) -> Run:
    """The closed loop with one ``solve_ivp`` call per control frame.

    Parameters
    ----------
    setup
        The run's set-up (from :func:`exp1_rigid`).
    controller
        A fresh controller (reset here).
    rtol, atol
        solve_ivp's tolerances; ``atol`` defaults to ``rtol`` (in µm, rad and µm/s, so it acts
        like rtol on unit-sized values; positions of tens of µm are governed by ``rtol``).
    method
        solve_ivp's method.
    model
        Overrides the constants derived from ``setup`` (to see what a wrong one changes).
    """
    controller = _timed(controller)
    model = grasp_model(setup) if model is None else model
    period, n_frames = setup.timing.control_period_s, setup.timing.n_frames
    layout = setup.layout
    rig = RigDescription(
        control_period_s=period,
        fingertip_hand=layout.fingertip_hand,
        hand_object=layout.hand_object,
        fov_um=setup.rig.fov_um,
    )
    atol = rtol if atol is None else atol
    state = initial_state(setup)
    times = np.arange(n_frames) * period
    x = np.empty((n_frames, model.n_objects, 2))
    angle = np.empty((n_frames, model.n_objects))
    evaluations = 0
    start = time.perf_counter()
    controller.reset(rig, measure(0.0, state, model))
    for n, t in enumerate(times):
        x[n], angle[n] = _split(state, model.n_objects)[:2]
        command = controller.step(measure(t, state, model))
        traps = np.clip(command.trap_position_fov_um, 0.0, model.fov)
        drive = np.asarray(command.stage_input_pN, dtype=float)
        solution = solve_ivp(
            rates, (t, t + period), state, method=method, rtol=rtol, atol=atol,
            args=(model, traps, drive),
        )  # fmt: skip
        if not solution.success:
            raise RuntimeError(f"solve_ivp failed at t = {t:.4f} s: {solution.message}")
        state = solution.y[:, -1]
        evaluations += solution.nfev
    wall = time.perf_counter() - start
    return Run(
        time=times,
        x=x,
        angle=angle,
        wall_s=wall,
        controller_s=controller.seconds,
        rhs_evaluations=evaluations,
    )


def run_microhands(
    setup: SimulationSetup, controller: Controller, substeps: int | None = None
) -> Run:
    """The closed loop in ``microhands.simulator.simulate`` with the rigid plant.

    Parameters
    ----------
    setup
        The run's set-up (from :func:`exp1_rigid`).
    controller
        A fresh controller.
    substeps
        RK4 substeps per frame (``None``: the plant's default).
    """
    if substeps is not None:
        setup = dataclasses.replace(
            setup, timing=dataclasses.replace(setup.timing, substeps=substeps)
        )
    controller = _timed(controller)
    start = time.perf_counter()
    result = simulate(setup, controller)
    wall = time.perf_counter() - start
    return Run(
        time=result.time,
        x=np.asarray(result["x"]),
        angle=np.asarray(result["theta"]),
        wall_s=wall,
        controller_s=controller.seconds,
        substeps=int(result.attrs["physics_substeps_per_frame"]),
    )


def max_position_error(run: Run, reference: Run) -> float:
    """Largest distance between an object's positions in two runs at the same frames, µm."""
    if not np.allclose(run.time, reference.time, rtol=0.0, atol=1e-12):
        raise ValueError("runs recorded at different times")
    return float(np.linalg.norm(run.x - reference.x, axis=-1).max())


# -- the comparison ----------------------------------------------------------------------------
def reference_run(scenario: Scenario, setup: SimulationSetup) -> Run:
    """The tight solve_ivp trajectory every error is measured against."""
    controller = scenario.make_controller(setup)
    return run_solve_ivp(setup, controller, rtol=REFERENCE_RTOL, method=REFERENCE_METHOD)


def loosest_matching(
    scenario: Scenario, setup: SimulationSetup, reference: Run, target_um: float, method: str
) -> tuple[float | None, Run | None, list[tuple[float, float]]]:
    """The loosest of :data:`CANDIDATE_RTOLS` whose error is at most ``target_um``.

    Returns
    -------
    tuple
        That rtol and its run (both None when no candidate is accurate enough), and the
        (rtol, error) pairs tried.
    """
    tried = []
    for rtol in CANDIDATE_RTOLS:
        run = run_solve_ivp(setup, scenario.make_controller(setup), rtol=rtol, method=method)
        error = max_position_error(run, reference)
        tried.append((rtol, error))
        if error <= target_um:
            return rtol, run, tried
    return None, None, tried


def peer_comparison(repeats: int = 3, duration_s: float | None = None) -> dict[str, Any]:
    """Measure microhands' rigid plant against the solve_ivp peer on exp1.

    Parameters
    ----------
    repeats
        Timed runs of each loop (medians reported), after one untimed warm-up run of
        microhands (numba cache, imports).
    duration_s
        Shorten exp1 (``None``: its 20 s).

    Returns
    -------
    dict
        ``simulated_s`` and ``frame_s``; ``reference`` (method, rtol); ``microhands``: ``substeps``,
        ``error_um``, medians ``wall_s`` and ``controller_s``; ``peers``: method → ``rtol``
        (loosest matching), ``error_um``, ``rhs_evaluations``, ``scan`` (the (rtol, error)
        pairs tried, loosest first), medians ``wall_s`` and ``controller_s``; ``unreached``:
        method → its scan, for methods no candidate rtol makes as accurate; ``method``, the
        fastest peer; ``ratio``, its wall time over microhands'; ``integration_ratio``, the same
        with each run's controller time taken out.
    """
    scenario, setup = exp1_rigid(duration_s)

    def ours() -> Run:
        return run_microhands(setup, scenario.make_controller(setup))

    def theirs(method: str, rtol: float) -> Run:
        return run_solve_ivp(setup, scenario.make_controller(setup), rtol=rtol, method=method)

    ours()  # warm-up
    reference = reference_run(scenario, setup)
    first = ours()
    target = max_position_error(first, reference)
    peers: dict[str, dict[str, Any]] = {}
    unreached: dict[str, list[tuple[float, float]]] = {}
    for method in CANDIDATE_METHODS:
        rtol, run, tried = loosest_matching(scenario, setup, reference, target, method)
        if rtol is None or run is None:  # this method cannot reach microhands' accuracy
            unreached[method] = tried
            continue
        peers[method] = {
            "rtol": rtol,
            "error_um": max_position_error(run, reference),
            "rhs_evaluations": run.rhs_evaluations,
            "scan": tried,
            "runs": [],
        }
    mine: list[Run] = []
    for _ in range(repeats):  # interleaved, so that a change in machine load hits every loop
        mine.append(ours())
        for method, peer in peers.items():
            peer["runs"].append(theirs(method, peer["rtol"]))

    def medians(runs: list[Run]) -> dict[str, float]:
        return {
            "wall_s": float(np.median([r.wall_s for r in runs])),
            "controller_s": float(np.median([r.controller_s for r in runs])),
            "integration_s": float(np.median([r.wall_s - r.controller_s for r in runs])),
        }

    for peer in peers.values():
        peer.update(medians(peer.pop("runs")))
    microhands = {"substeps": first.substeps, "error_um": target, **medians(mine)}
    fastest = min(peers, key=lambda m: peers[m]["wall_s"])
    return {
        "simulated_s": setup.timing.n_frames * setup.timing.control_period_s,
        "frame_s": setup.timing.control_period_s,
        "reference": (REFERENCE_METHOD, REFERENCE_RTOL),
        "microhands": microhands,
        "peers": peers,
        "unreached": unreached,
        "method": fastest,
        "ratio": peers[fastest]["wall_s"] / microhands["wall_s"],
        "integration_ratio": peers[fastest]["integration_s"] / microhands["integration_s"],
    }


def table_rows(figures: dict[str, Any]) -> list[tuple[str, str]]:
    """(label, value) rows of :func:`peer_comparison`'s figures, for bench.py's table."""
    mh = figures["microhands"]

    def loop(label: str, run: dict[str, Any]) -> list[tuple[str, str]]:
        return [
            (f"exp1 rigid, {label}, wall", f"{run['wall_s']:9.2f} s"),
            ("  of which the controller", f"{run['controller_s']:9.2f} s"),
            ("  max object-position error", f"{run['error_um']:9.1e} µm"),
        ]

    rows = loop(f"microhands ({mh['substeps']} RK4 substeps)", mh)
    for method, peer in figures["peers"].items():
        rows += loop(f"solve_ivp {method} {peer['rtol']:.0e}", peer)
    fastest = figures["method"]
    return [
        *rows,
        (f"solve_ivp {fastest} / microhands wall time", f"{figures['ratio']:9.2f} ×"),
        ("  the same without the controller's time", f"{figures['integration_ratio']:9.2f} ×"),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None, help="shorten exp1 (s)")
    args = parser.parse_args()
    figures = peer_comparison(args.repeats, args.duration)
    method, rtol = figures["reference"]
    print(f"reference: solve_ivp {method}, rtol = atol = {rtol:g}; errors are the largest")
    print("distance of an object from its reference position over the run")
    print(f"microhands rigid plant: {figures['microhands']['error_um']:.2e} µm")
    print(f"{'method':8s} {'rtol':>9s} {'error (µm)':>12s}")
    scans = {name: peer["scan"] for name, peer in figures["peers"].items()}
    for name, scan in {**scans, **figures["unreached"]}.items():
        for r, error in scan:
            print(f"{name:8s} {r:9.1e} {error:12.2e}")
    for name in figures["unreached"]:
        print(f"{name}: no rtol down to {CANDIDATE_RTOLS[-1]:g} is as accurate as microhands")
    frames = round(figures["simulated_s"] / figures["frame_s"])
    for name, peer in figures["peers"].items():
        per_frame = peer["rhs_evaluations"] / frames
        print(f"{name} at rtol {peer['rtol']:.1e}: {per_frame:.1f} rhs evaluations per frame")
    print(f"{'benchmark (' + str(args.repeats) + ' repeats)':44s} {'median':>12s}")
    for label, value in table_rows(figures):
        print(f"{label:44s} {value}")


if __name__ == "__main__":
    main()
