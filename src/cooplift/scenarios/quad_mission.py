"""``quad_team`` with ``mode = "mission"``: Paper A's whole mission in one run (models.md §10).

Timeline (every duration a field of ``[mission]``; ``t_c`` = ``contact_time``)::

    approach  [0, t_c]          free vehicles, each its own plant and law, on the
                                time-scaled references of cooplift.trajectories.mission;
                                the payload rests on the ground
    attach    t_c               perfectly inelastic grasp (cooplift.plants.quad_mission)
    ground    [t_c, lift-off]   the rigid team, payload still touching the ground
    lift      [lift-off, t_l]   airborne, rising to the carry's start
    carry     [t_l, t_p]        the [trajectory] (point to point or spiral), time from 0
    put_down  [t_p, touchdown]  descent to the ground below the carry's end
    settle    [touchdown, t_r]  on the ground, team attached
    release   t_r               reverse map: vehicles detach
    hover     [t_r, t_final]    each vehicle on its own law climbs release_climb and hovers

Lift-off is detected as the instant after which the ground's normal force on the
payload stays zero until the carry ends; touchdown as the first instant after the
carry with a positive normal force.  The run is a sequence of three closed loops of
:func:`cooplift.sim.simulate` (free, attached, free) joined by the two maps; the
stitched :class:`~cooplift.sim.SimulationResult` uses the free layout (12 n vehicle
states, then the payload's 13) throughout: during the attached part the states are
the release map of the team's state.  Each of the three loops runs on the loop composed
of its components' kernels (:mod:`cooplift.sim.compiled.compose`: the vehicles' swarm
kernel, the free payload's and the grounded team's contact kernels, the pose programs of
the references, the time-shifted wind) unless ``sim.engine = "python"``; the grasp and
release maps run in Python between them, at the fixed instants ``t_c`` and ``t_r``.
Lift-off and touchdown switch nothing: the ground's wrench is part of both plants (zero
off the ground), and they are read off the logged normal force.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from pydantic import Field

from cooplift.controllers.quad_sdre import (
    DecentralisedTeamController,
    EulerModel,
    QuadrotorController,
    SwarmController,
)
from cooplift.disturbances import perturb_team
from cooplift.errors import ConfigError
from cooplift.plants.quad_mission import (
    FreeFlight,
    GroundContact,
    GroundedTeam,
    attach_state,
    contact_rate,
    payload_rest_state,
    release_state,
    release_states,
)
from cooplift.plants.quad_team import TeamParams
from cooplift.plants.quadrotor import hover_state
from cooplift.protocols import KernelSpec, Reference
from cooplift.scenarios.base import Prepared, Strict
from cooplift.scenarios.derive import section_of
from cooplift.sim import SimSettings, SimulationResult, simulate
from cooplift.sim.result import ExitStatus
from cooplift.trajectories.mission import (
    HermitePose,
    Piecewise,
    TimeShifted,
    arrival_spread_bound,
    time_scaled_approach,
)
from cooplift.trajectories.spatial import HoldPose, QuinticPose, Stacked

__all__ = [
    "PHASES",
    "GroundSection",
    "LawFactory",
    "MissionScenario",
    "MissionSection",
    "prepare_approach",
    "run_mission",
]

#: ``model -> (() -> law)``: a fresh vehicle law of the scenario's ``controller.type`` on
#: the Euler model of one vehicle or of the team (the scenario's own factory, passed in).
LawFactory = Callable[[EulerModel], Callable[[], Any]]

#: phase names in order (``attach`` and ``release`` are instants)
PHASES = ("approach", "attach", "ground", "lift", "carry", "put_down", "settle", "release", "hover")


#: Ranges of the ``[mission.ground]`` values.
GROUND_BOUNDS: dict[str, dict[str, float]] = {
    "stiffness": {"gt": 0},
    "damping": {"ge": 0},
    "friction": {"ge": 0},
    "tangential_damping": {"ge": 0},
    "contact_depth": {"ge": 0},
}


class GroundSection(section_of(GroundContact, bounds=GROUND_BOUNDS)):  # type: ignore[misc]
    """``[mission.ground]``: the unilateral spring-damper under the payload ([P], models.md §10).

    The fields of :class:`~cooplift.plants.quad_mission.GroundContact`; ``build()`` makes it.
    """


class MissionSection(Strict):
    """``[mission]``: the phases of the continuous mission (mode = mission)."""

    contact_time: float = Field(6.0, gt=0, description="Commanded contact time t_c [s].")
    dock_time: float = Field(1.5, gt=0, description="Common docking piece T_d [s].")
    hold_time: float = Field(
        1.0, ge=0, description="Hold at the standoff point before docking T_h [s]."
    )
    standoff: float = Field(0.3, gt=0, description="Docking starts this far above the grasp [m].")
    contact_radius: float = Field(
        0.01, gt=0, description="Arrived: inside this ball of the grasp point for good [m]."
    )
    capture_radius: float = Field(
        0.05, gt=0, description="At t_c every vehicle must be this close to grasp [m]."
    )
    ground_hold: float = Field(1.0, gt=0, description="Reference stays on the ground [s].")
    lift_time: float = Field(3.0, gt=0, description="Lift to the carry's start [s].")
    carry_time: float = Field(10.0, gt=0, description="Time on [trajectory] [s].")
    put_down_time: float = Field(3.0, gt=0, description="Descent to the ground [s].")
    settle_time: float = Field(2.0, gt=0, description="Attached on the ground before release [s].")
    release_climb: float = Field(
        0.3, ge=0, description="Each vehicle climbs this after release [m]."
    )
    climb_time: float = Field(2.0, gt=0, description="Duration of that climb [s].")
    ground: GroundSection = GroundSection()

    @property
    def release_time(self) -> float:
        """t_r [s]."""
        return (
            self.contact_time
            + self.ground_hold
            + self.lift_time
            + self.carry_time
            + self.put_down_time
            + self.settle_time
        )


class MissionScenario(Protocol):
    """What the mission reads of its scenario (the ``quad_team`` scenario in mode mission).

    A protocol, so that this module does not import :mod:`cooplift.scenarios.quad_team`
    (which imports this one); its sections are read by their field names.
    """

    @property
    def name(self) -> str: ...
    @property
    def kind(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def mission(self) -> MissionSection: ...
    @property
    def controller(self) -> Any: ...
    @property
    def payload(self) -> Any: ...
    @property
    def sim(self) -> Any: ...
    @property
    def grasp(self) -> Any: ...
    @property
    def quadrotors(self) -> Any: ...
    @property
    def trajectory(self) -> Any: ...
    @property
    def uncertainty(self) -> Any: ...
    @property
    def wind(self) -> Any: ...

    def team_params(self) -> TeamParams:
        """The nominal team."""
        ...


class _ShiftedWind:
    """The mission's wind seen from a run that starts at ``offset`` [s] of its timeline."""

    def __init__(self, dist, offset: float) -> None:
        self.dist, self.offset = dist, float(offset)

    def force(self, t: float, x):
        return self.dist.force(t + self.offset, x)

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        return "" if callable(getattr(self.dist, "compiled", None)) else "its wind has no kernel"

    def compiled(self, horizon: float | None = None) -> KernelSpec | None:
        """:func:`cooplift.disturbances._kernels.shifted_wind_velocity` on the wind's record
        (its turbulence samples drawn to cover the shifted run)."""
        fn = getattr(self.dist, "compiled", None)
        if not callable(fn):
            return None
        if "horizon" in inspect.signature(fn).parameters:
            if horizon is None:
                return None
            spec = fn(horizon=horizon + self.offset)
        else:
            spec = fn()
        if spec is None or spec.functions.get("force") != _WIND:
            return None
        rec, table = spec.params
        off = np.array([self.offset])
        return KernelSpec(
            "disturbance", {"force": _WIND_SHIFTED}, params=(rec, table, off), state=spec.state
        )


_WIND = "cooplift.disturbances._kernels:wind_velocity"
_WIND_SHIFTED = "cooplift.disturbances._kernels:shifted_wind_velocity"


def _whole_periods(value: float, dt: float, field: str) -> int:
    k = round(value / dt)
    if k < 1 or abs(k * dt - value) > 1e-9 * max(1.0, value):
        raise ConfigError(field, f"a whole number of control periods ({dt:g} s)", value)
    return k


def _carry_reference(
    sc: MissionScenario, rest_pose: np.ndarray, t_c: float, rest_z: float
) -> Piecewise:
    """The payload centre's reference from attach to release (global time)."""
    ms = sc.mission
    carry = sc.trajectory.build()
    t_g = t_c + ms.ground_hold
    t_l = t_g + ms.lift_time
    t_p = t_l + ms.carry_time
    c0 = carry(0.0)
    c1 = carry(ms.carry_time)
    z4 = np.zeros(4)
    lift = HermitePose(
        rest_pose, z4, z4, c0.position, c0.velocity, c0.acceleration, ms.lift_time, t_g
    )
    down_goal = c1.position.copy()
    down_goal[2] = rest_z
    down = HermitePose(
        c1.position, c1.velocity, c1.acceleration, down_goal, z4, z4, ms.put_down_time, t_p
    )
    return Piecewise(
        [
            (t_c, HoldPose(rest_pose)),
            (t_g, lift),
            (t_l, TimeShifted(carry, -t_l)),
            (t_p, down),
        ]
    )


def _vehicle_refs(pos: np.ndarray, vel: np.ndarray, team: TeamParams):
    """Where each vehicle should be (pose and rates, (N, n, 4) each) given the payload's
    pose references ``pos`` and their rates ``vel`` (N, 4): ``p + R_z(psi) r_k`` and its
    rate, yaw ``psi + psi_k``."""
    psi, dpsi = pos[:, 3:4], vel[:, 3:4]
    c, s = np.cos(psi), np.sin(psi)
    r = np.asarray([att.position for att in team.attachments], dtype=float)  # (n, 3)
    yaw = np.asarray([att.yaw for att in team.attachments], dtype=float)
    rx, ry, rz = r[None, :, 0], r[None, :, 1], r[None, :, 2]
    P = np.empty((pos.shape[0], team.n, 4))
    V = np.empty_like(P)
    P[:, :, 0] = pos[:, 0:1] + (c * rx - s * ry)
    P[:, :, 1] = pos[:, 1:2] + (s * rx + c * ry)
    P[:, :, 2] = pos[:, 2:3] + rz
    P[:, :, 3] = psi + yaw[None, :]
    V[:, :, 0] = vel[:, 0:1] + dpsi * (-s * rx - c * ry)
    V[:, :, 1] = vel[:, 1:2] + dpsi * (c * rx - s * ry)
    V[:, :, 2] = vel[:, 2:3]
    V[:, :, 3] = dpsi
    return P, V


def _law_controllers(law_factory: LawFactory, team: TeamParams) -> SwarmController:
    make = law_factory(EulerModel.from_quadrotor(team.quadrotors[0]))
    return SwarmController([QuadrotorController(q, make()) for q in team.quadrotors])


class _Setup:
    """The validated pieces of a mission (built once, shared by prepare and run)."""

    def __init__(self, sc: MissionScenario, law_factory: LawFactory) -> None:
        self.law_factory = law_factory
        ms = sc.mission
        nz = sc.controller.sensor_noise
        if nz.position or nz.velocity or nz.attitude or nz.rate:
            raise ConfigError(
                "controller.sensor_noise",
                "zero in mode = 'mission' (noise is modelled in carry mode)",
            )
        if sc.payload.shape != "cross":
            raise ConfigError(
                "payload.shape", "'cross' in mode = 'mission' (the ground supports its tips)"
            )
        dt = sc.sim.dt_control
        t_c, t_r, T = ms.contact_time, ms.release_time, sc.sim.t_final
        if T < t_r + ms.climb_time:
            raise ConfigError(
                "sim.t_final",
                f"at least {t_r + ms.climb_time:g} s (release at {t_r:g} s plus "
                "mission.climb_time)",
                T,
            )
        if ms.dock_time + ms.hold_time >= t_c:
            raise ConfigError(
                "mission.dock_time",
                f"dock_time + hold_time less than mission.contact_time ({t_c:g} s)",
                ms.dock_time,
            )
        if ms.contact_radius >= ms.standoff:
            raise ConfigError(
                "mission.contact_radius",
                f"less than mission.standoff ({ms.standoff:g} m)",
                ms.contact_radius,
            )
        self.n_c = _whole_periods(t_c, dt, "mission.contact_time")
        self.n_r = _whole_periods(t_r, dt, "mission (release time, the sum of the phase times)")
        self.nominal = nominal = sc.team_params()
        rng = np.random.default_rng(sc.seed)
        unc = sc.uncertainty
        self.true = true = perturb_team(nominal, rng, **unc.values())
        self.wind = sc.wind.build(np.random.default_rng([sc.seed, 1]))
        self.ground = ground = ms.ground.build()
        h = sc.sim.dt_sim or dt
        rate = contact_rate(ground, true.payload, sc.payload.half_length)
        if rate * h > 2.5:
            raise ConfigError(
                "mission.ground",
                f"a contact RK4 can integrate at the step {h:g} s: its fastest mode is "
                f"{rate:.3g} 1/s (rate x step {rate * h:.2g} > 2.5); soften stiffness, "
                "damping or tangential_damping, or lower sim.dt_sim",
            )
        self.n = n = nominal.n
        base = np.asarray(sc.grasp.payload_position, dtype=float)
        self.xp0 = xp0 = payload_rest_state(base, 0.0, true.payload, ground, nominal.gravity)
        self.rest_pose = np.append(xp0[:3], 0.0)
        self.free = FreeFlight(true, ground, sc.payload.half_length)
        x0, trajs, dist0 = [], [], []
        for q in sc.quadrotors:
            goal = np.append(xp0[:3] + np.asarray(q.position), q.yaw)
            p0 = goal[:3] + np.asarray(q.start_offset)
            v0 = np.asarray(q.start_velocity, dtype=float)
            xq = hover_state(p0, q.start_attitude[2])
            xq[0], xq[2] = q.start_attitude[0], q.start_attitude[1]
            xq[9], xq[11], xq[7] = v0
            x0.append(xq)
            dist0.append(float(np.linalg.norm(p0 - goal[:3])))
            trajs.append(
                time_scaled_approach(
                    np.append(p0, q.start_attitude[2]),
                    np.append(v0, 0.0),
                    goal,
                    t_c,
                    ms.dock_time,
                    ms.standoff,
                    ms.hold_time,
                )
            )
        self.goals = np.array([tr.parts[1].ends[3][:3] for tr in trajs])  # type: ignore[attr-defined]
        self.approach_ref = Stacked([*trajs, HoldPose(self.rest_pose)])
        self.x0 = np.concatenate([*x0, xp0])
        self.dist0 = dist0
        self.meta = {
            "controller": sc.controller.type,
            "payload_kg": sc.payload.mass,
            "seed": sc.seed,
            "mode": "mission",
            "n_quadrotors": n,
            "policy": "separate, then decentralised",
            "scenario": sc.name,
            "kind": sc.kind,
        }
        self.sc = sc

    def settings(self, duration: float) -> SimSettings:
        s = self.sc.sim
        return SimSettings(duration, s.dt_control, s.dt_sim, s.state_bound, 1)

    def swarm(self) -> _PayloadAwareSwarm:
        return _PayloadAwareSwarm(_law_controllers(self.law_factory, self.nominal), self.n)


def prepare_approach(sc: MissionScenario, law_factory: LawFactory) -> Prepared:
    """The mission's first closed loop (approach) as a :class:`Prepared`; it validates the
    whole ``[mission]``.  The scenario's ``run`` runs the full sequence (:func:`run_mission`).
    ``law_factory`` makes the vehicles' laws (see :data:`LawFactory`)."""
    st = _Setup(sc, law_factory)
    meta = dict(st.meta, mission_phase="approach only (Scenario.run runs the mission)")
    return Prepared(
        st.free,
        st.swarm(),
        st.approach_ref,
        st.x0,
        st.settings(sc.mission.contact_time),
        disturbance=st.wind,
        metadata=meta,
    )


def _segment(
    sc: MissionScenario,
    engines: list[tuple[str, str]],
    plant,
    controller,
    trajectory,
    x0,
    settings: SimSettings,
    disturbance,
    meta,
    progress,
) -> SimulationResult:
    """One closed loop of the mission on the engine ``sim.engine`` picks: the loop composed
    of the components' kernels (:mod:`cooplift.sim.compiled.compose`) when every one
    offers them, else :func:`cooplift.sim.simulate`; ``engines`` collects
    ``(engine, reason)``."""
    from cooplift.sim.compiled.compose import kernel_plan, run_composed

    reason = "sim.engine = 'python'"
    if sc.sim.engine != "python":
        prep = Prepared(
            plant, controller, trajectory, x0, settings, disturbance=disturbance, metadata=meta
        )
        plan, reason = kernel_plan(prep)
        if plan is not None:
            engines.append(("compiled", reason))
            res = run_composed(prep, plan)
            if progress is not None:
                progress(1.0)
            return res
        if sc.sim.engine == "compiled":
            raise ConfigError("sim.engine", f"'auto' or 'python' ({reason})", "compiled")
    engines.append(("python", reason))
    return simulate(
        plant,
        controller,
        trajectory,
        x0,
        settings,
        disturbance=disturbance,
        metadata=meta,
        progress=progress,
    )


def run_mission(sc: MissionScenario, law_factory: LawFactory, progress=None) -> SimulationResult:
    """Run the whole mission and return one stitched result with the phase log in
    ``extra_metrics`` (keys in docs/paper_a.md); ``law_factory`` makes the vehicles' laws
    and the team's (see :data:`LawFactory`)."""
    st = _Setup(sc, law_factory)
    ms = sc.mission
    t_c, t_r, T, dt = ms.contact_time, ms.release_time, sc.sim.t_final, sc.sim.dt_control
    n, true, nominal, free, wind, meta = st.n, st.true, st.nominal, st.free, st.wind, st.meta
    ground, xp0, rest_pose, goals = st.ground, st.xp0, st.rest_pose, st.goals
    n_c, n_r = st.n_c, st.n_r
    segs: list[tuple[str, SimulationResult, float]] = []

    def part(t0: float, dur: float):
        if progress is None:
            return None
        return lambda f: progress(min(1.0, (t0 + f * dur) / T))

    engines: list[tuple[str, str]] = []
    seg1 = _segment(
        sc,
        engines,
        free,
        st.swarm(),
        st.approach_ref,
        st.x0,
        st.settings(t_c),
        wind,
        meta,
        part(0.0, t_c),
    )
    segs.append(("free", seg1, 0.0))
    info: dict[str, Any] = {"initial_distances_m": st.dist0}
    status = seg1.status
    attach_info: dict[str, Any] | None = None
    mission_status = "completed"
    if status.ok:
        x_pre = seg1.states[-1]
        xt, attach_info = attach_state(x_pre, true)
        if max(attach_info["grasp_offsets_m"]) > ms.capture_radius:
            mission_status = "grasp_missed"
    if status.ok and mission_status == "completed":
        team_plant = GroundedTeam(true, ground, sc.payload.half_length)
        controller = DecentralisedTeamController(
            nominal,
            law_factory(EulerModel.from_team(nominal)),
            weights=tuple(sc.controller.allocation_weights),
            centralised=sc.controller.type == "lqr",
        )
        carry_ref = _carry_reference(sc, rest_pose, t_c, float(xp0[2]))
        seg2 = _segment(
            sc,
            engines,
            team_plant,
            controller,
            TimeShifted(carry_ref, t_c),
            xt,
            st.settings((n_r - n_c) * dt),
            _ShiftedWind(wind, t_c),
            meta,
            part(t_c, t_r - t_c),
        )
        segs.append(("team", seg2, t_c))
        status = seg2.status
        if status.ok:
            x_rel = release_state(seg2.states[-1], true)
            hover_refs = []
            for k in range(n):
                p = x_rel[12 * k : 12 * k + 12]
                start = np.array([p[8], p[10], p[6], p[4]])
                goal = start + np.array([0.0, 0.0, ms.release_climb, 0.0])
                hover_refs.append(QuinticPose(start, goal, ms.climb_time, t0=0.0))
            xp_rel = x_rel[12 * n :]
            seg3 = _segment(
                sc,
                engines,
                free,
                st.swarm(),
                Stacked([*hover_refs, HoldPose(np.append(xp_rel[:3], 0.0))]),
                x_rel,
                st.settings(T - t_r),
                _ShiftedWind(wind, t_r),
                meta,
                part(t_r, T - t_r),
            )
            segs.append(("free", seg3, t_r))
            status = seg3.status
    res = _stitch(segs, free, true, status, meta)
    python = [why for engine, why in engines if engine == "python"]
    res.metadata["engine"] = "python" if python else "compiled"
    res.metadata["engine_reason"] = python[0] if python else engines[0][1]
    if mission_status == "grasp_missed" and attach_info is not None:
        res.status, res.status_time = ExitStatus.TASK_FAILED, t_c
        res.message = (
            f"grasp missed: a vehicle was {max(attach_info['grasp_offsets_m']):.3g} m from its "
            f"grasp point at t_c = {t_c:g} s (mission.capture_radius = {ms.capture_radius:g} m)"
        )
    res.extra_metrics.update(
        mission_metrics(res, sc, true, goals, attach_info, mission_status, info)
    )
    if progress is not None:
        progress(1.0)
    return res


class _PayloadAwareSwarm:
    """The free vehicles' controllers on the free plant's state (the payload's 13
    states at the end are not theirs): each vehicle's own law, nothing shared."""

    def __init__(self, swarm: SwarmController, n: int) -> None:
        self.swarm, self.nq = swarm, 12 * n

    def update(self, t: float, state, reference: Reference):
        return self.swarm.update(t, state[: self.nq], reference)

    @property
    def diagnostics(self):
        return self.swarm.diagnostics

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        return self.swarm.compiled_reason()

    def compiled(self) -> KernelSpec | None:
        """The swarm's kernel, which reads the vehicles' states only (the payload's 13
        states at the end are not read)."""
        return self.swarm.compiled()


def _stitch(segs, free: FreeFlight, team: TeamParams, status: ExitStatus, meta) -> SimulationResult:
    """Join the segments on one timeline in the free layout (see the module docstring)."""
    n = team.n
    rows: dict[str, list[np.ndarray]] = {
        k: [] for k in ("T", "X", "RP", "RV", "Y", "YR", "UC", "UA", "S", "LO", "HI")
    }
    extras: list[dict[str, np.ndarray]] = []
    seg_ids = []
    for j, (kind, r, t0) in enumerate(segs):
        last = j == len(segs) - 1
        sl = slice(None) if last else slice(0, max(len(r.time) - 1, 0))
        t = r.time[sl] + t0
        rows["T"].append(t)
        if kind == "free":
            rows["X"].append(r.states[sl])
            rows["RP"].append(r.reference_position[sl])
            rows["RV"].append(r.reference_velocity[sl])
            rows["Y"].append(r.task[sl])
            rows["YR"].append(r.task_reference[sl])
        else:
            X = release_states(r.states[sl], team)
            rows["X"].append(X)
            pr, vr = r.reference_position[sl], r.reference_velocity[sl]
            vp, vv = _vehicle_refs(pr, vr, team)  # (N, n, 4) each
            rows["RP"].append(np.concatenate([vp.reshape(-1, 4 * n), pr], axis=1))
            rows["RV"].append(np.concatenate([vv.reshape(-1, 4 * n), vr], axis=1))
            rows["YR"].append(np.concatenate([vp[:, :, :3].reshape(-1, 3 * n), pr[:, :3]], axis=1))
            nq = 12 * n
            Y = np.concatenate(
                [
                    X[:, :nq].reshape(-1, n, 12)[:, :, [8, 10, 6]].reshape(-1, 3 * n),
                    X[:, nq : nq + 3],
                ],
                axis=1,
            )
            rows["Y"].append(Y)  # free.task_output of each row
        rows["UC"].append(r.input_commanded[sl])
        rows["UA"].append(r.input_applied[sl])
        rows["S"].append(r.saturated[sl])
        rows["LO"].append(r.input_lower[sl])
        rows["HI"].append(r.input_upper[sl])
        extras.append({k: v[sl] for k, v in r.extras.items()})
        seg_ids.append(np.full(len(t), j, dtype=float))
    N = int(sum(len(a) for a in rows["T"]))
    keys: list[str] = []
    for e in extras:
        keys += [k for k in e if k not in keys]
    merged: dict[str, np.ndarray] = {}
    for key in keys:
        width = max(e[key].shape[1] for e in extras if key in e)
        parts = []
        for e, tt in zip(extras, rows["T"]):
            a = np.full((len(tt), width), np.nan)
            if key in e:
                a[:, : e[key].shape[1]] = e[key]
            parts.append(a)
        merged[key] = np.vstack(parts) if parts else np.zeros((0, width))
    merged["segment"] = np.concatenate(seg_ids)[:, None] if seg_ids else np.zeros((0, 1))
    last = segs[-1][1]
    cat = lambda k, w: np.vstack(rows[k]) if rows[k] else np.zeros((0, w))  # noqa: E731
    return SimulationResult(
        time=np.concatenate(rows["T"]) if N else np.zeros(0),
        states=cat("X", free.n_states),
        reference_position=cat("RP", 4 * n + 4),
        reference_velocity=cat("RV", 4 * n + 4),
        task=cat("Y", 3 * n + 3),
        task_reference=cat("YR", 3 * n + 3),
        input_commanded=cat("UC", 4 * n),
        input_applied=cat("UA", 4 * n),
        saturated=np.vstack(rows["S"]).astype(bool),
        input_lower=cat("LO", 4 * n),
        input_upper=cat("HI", 4 * n),
        state_names=free.state_names,
        input_names=free.input_names,
        task_names=free.task_names,
        input_groups=free.input_groups,
        task_groups=free.task_groups,
        extras=merged,
        status=status,
        status_time=(last.status_time + segs[-1][2]) if not status.ok else math.nan,
        message=last.message,
        metadata={**meta, **_segment_timing(segs), **_segment_failure(segs)},
    )


def _segment_timing(segs) -> dict[str, float]:
    """The loop timing of the whole mission: its segments' loops added up."""
    from cooplift.sim.period import timing

    secs = steps = simulated = 0.0
    for _, r, _ in segs:
        wall = float(r.metadata.get("loop_seconds", 0.0))
        secs += wall
        steps += round(float(r.metadata.get("loop_steps_per_second", 0.0)) * wall)
        simulated += float(r.metadata.get("real_time_factor", 0.0)) * wall
    return timing(secs, int(steps), simulated)


def _segment_failure(segs) -> dict[str, object]:
    """The last segment's failure record (``metadata["failure"]``), on the mission's clock."""
    _, last, t0 = segs[-1]
    rec = last.metadata.get("failure")
    if not isinstance(rec, dict):
        return {}
    return {"failure": {**rec, "time_s": float(rec["time_s"]) + t0}}


# ------------------------------------------------------------------ phase log
def _max_err(res: SimulationResult, group: str | list[str], t0: float, t1: float) -> float | None:
    mask = (res.time >= t0 - 1e-9) & (res.time <= t1 + 1e-9)
    if not np.any(mask):
        return None
    groups = [group] if isinstance(group, str) else group
    return float(max(np.max(res.error_norm(gname)[mask]) for gname in groups))


def mission_metrics(
    res: SimulationResult,
    sc: MissionScenario,
    team: TeamParams,
    goals: np.ndarray,
    attach: dict[str, Any] | None,
    mission_status: str,
    info: dict[str, Any],
) -> dict[str, Any]:
    """Phase log and the mission's headline numbers (schema in docs/paper_a.md)."""
    ms = sc.mission
    n = team.n
    t = res.time
    out: dict[str, Any] = dict(info)
    t_c, t_r = ms.contact_time, ms.release_time
    t_l = t_c + ms.ground_hold + ms.lift_time
    t_p = t_l + ms.carry_time
    quads = [f"quad{k}" for k in range(n)]
    # arrival: entry into the contact ball for good, before t_c
    P = res.task[:, : 3 * n].reshape(len(t), n, 3)
    pre = t <= t_c + 1e-9
    arrivals: list[float | None] = []
    for k in range(n):
        d = np.linalg.norm(P[pre, k] - goals[k], axis=1)
        outside = np.nonzero(d > ms.contact_radius)[0]
        if outside.size == 0:
            arrivals.append(0.0)
        elif outside[-1] == int(np.sum(pre)) - 1:
            arrivals.append(None)
        else:
            arrivals.append(float(t[pre][outside[-1] + 1]))
    out["arrival_times_s"] = arrivals
    out["contact_time_s"] = t_c
    out["contact_radius_m"] = ms.contact_radius
    if all(a is not None for a in arrivals):
        out["arrival_time_spread_s"] = float(max(arrivals) - min(arrivals))  # type: ignore[type-var, operator]
    else:
        out["arrival_time_spread_s"] = None
    dock = (t >= t_c - ms.dock_time) & pre
    eps = _max_err(res, quads, t_c - ms.dock_time, t_c) if np.any(dock) else None
    out["docking_tracking_error_m"] = eps
    out["arrival_spread_bound_s"] = (
        arrival_spread_bound(ms.contact_radius, eps, ms.dock_time, ms.standoff)
        if eps is not None
        else None
    )
    if attach is not None:
        out["contact_speeds_m_s"] = attach["contact_speeds_m_s"]
        out["contact_speed_max_m_s"] = float(max(attach["contact_speeds_m_s"]))
        out["attach"] = attach
    else:
        out["contact_speed_max_m_s"] = None
    # normal force: lift-off and touchdown
    N = res.extras.get("normal_force_N")
    nf = N[:, 0] if N is not None else np.zeros(len(t))
    weight = team.payload.mass * team.gravity
    out["payload_weight_N"] = weight
    out["normal_force_initial_N"] = float(nf[0]) if nf.size else None
    liftoff = touchdown = None
    in_air = (t > t_c) & (t <= t_p + 1e-9)
    if np.any(in_air) and t[-1] >= t_p - 1e-9:
        idx = np.nonzero(in_air)[0]
        touching = np.nonzero(nf[idx] > 0.0)[0]
        if touching.size == 0:
            liftoff = float(t[idx[0]])
        elif touching[-1] < idx.size - 1:
            liftoff = float(t[idx[touching[-1] + 1]])
        after = np.nonzero((t > t_p) & (t <= t_r + 1e-9) & (nf > 0.0))[0]
        if after.size:
            touchdown = float(t[after[0]])
    out["liftoff_time_s"] = liftoff
    out["touchdown_time_s"] = touchdown
    out["ground_contact_transitions"] = int(np.sum(np.diff((nf > 0).astype(int)) != 0))
    settle = (t >= t_r - 0.5) & (t < t_r)
    out["normal_force_before_release_N"] = float(np.mean(nf[settle])) if np.any(settle) else None
    out["max_normal_force_N"] = float(np.max(nf)) if nf.size else None
    if mission_status == "completed":
        if not res.status.ok:
            mission_status = f"run_{res.status.value}"
        elif liftoff is None:
            mission_status = "no_liftoff"
        elif touchdown is None:
            mission_status = "no_touchdown"
    out["mission_status"] = mission_status
    # phases
    end = float(t[-1]) if t.size else 0.0
    lo = liftoff if liftoff is not None else t_l
    td = touchdown if touchdown is not None else t_r
    spans = [
        ("approach", 0.0, t_c, quads),
        ("attach", t_c, t_c, None),
        ("ground", t_c, lo, "payload"),
        ("lift", lo, max(lo, t_l), "payload"),
        ("carry", t_l, t_p, "payload"),
        ("put_down", t_p, td, "payload"),
        ("settle", td, t_r, "payload"),
        ("release", t_r, t_r, None),
        ("hover", t_r, sc.sim.t_final, quads),
    ]
    phases = []
    for name, a, b, grp in spans:
        if a > end + 1e-9:
            break
        b = min(b, end)
        if grp is None:
            err = (
                max(attach["grasp_offsets_m"]) if (name == "attach" and attach is not None) else 0.0
            )
        else:
            err = _max_err(res, grp, a, b)
        phases.append({"name": name, "start_s": a, "end_s": b, "max_position_error_m": err})
    out["phases"] = phases
    xp = res.states[-1, 12 * n :] if t.size else np.full(13, np.nan)
    out["final_payload_height_m"] = float(xp[2])
    out["payload_rest_height_m"] = float(res.states[0, 12 * n + 2]) if t.size else None
    out["final_payload_speed_m_s"] = float(np.linalg.norm(xp[3:6]))
    if t.size and t[-1] >= t_r:
        k_r = int(np.searchsorted(t, t_r))
        out["release_payload_position_m"] = res.states[k_r, 12 * n : 12 * n + 3].tolist()
    errs = [p["max_position_error_m"] for p in phases if p["max_position_error_m"] is not None]
    out["max_position_error_m"] = max(errs) if errs else None
    out["max_rotor_speed_rad_s"] = float(np.max(res.input_applied)) if t.size else None
    out["min_rotor_speed_rad_s"] = float(np.min(res.input_applied)) if t.size else None
    out["rotor_speed_limit_rad_s"] = float(np.max(res.input_upper)) if t.size else None
    out["rotor_saturated_fraction"] = (
        float(np.mean(np.any(res.saturated, axis=1))) if t.size else None
    )
    out["controller"] = sc.controller.type
    out["payload_kg"] = sc.payload.mass
    out["seed"] = sc.seed
    out["engine"] = res.metadata.get("engine", "python")
    return out
