"""Physics of the cable team (plants/cable_team.py): theory first.

Closed forms: the exact pendulum period (complete elliptic integral), the static
tensions of a hovering team, the two-body inelastic impact (reduced mass), the
spring-mass period of an elastic cable; invariants: energy while taut and unforced,
momentum through an impact and its energy loss 1/2 (J v)^T (J M^-1 J^T)^-1 (J v)
with the Jacobian taken by finite differences here (independent of the plant's).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.special import ellipk

from cooplift.plants.cable_team import (
    BODY,
    Cable,
    CablePayload,
    CableTeam,
    CableTeamParams,
    cable_team_state,
    quat_rotation,
    quaternion_along,
)
from cooplift.plants.quadrotor import QuadrotorParams

G = 9.81


def calm(t, x):
    return np.zeros(3)


def quad(**kw) -> QuadrotorParams:
    """A set-B quadrotor without aerodynamic drag (energy is then conserved)."""
    return QuadrotorParams(translational_drag=(0, 0, 0), angular_drag=(0, 0, 0), **kw)


def payload(**kw) -> CablePayload:
    return CablePayload(translational_drag=(0, 0, 0), **kw)


def run(plant, x, u, seconds, h=1e-3, t=0.0):
    xs = [x]
    for _ in range(round(seconds / h)):
        x = plant.advance(t, x, u, calm, h)
        t += h
        xs.append(x)
    return np.array(xs)


def thrust_speeds(q: QuadrotorParams, force: float) -> np.ndarray:
    """Four equal rotor speeds giving ``force`` [N] of thrust and no torque."""
    return np.full(4, math.sqrt(force / (4 * q.thrust_coefficient)))


# ------------------------------------------------------------------ pendulum
def test_pendulum_period_is_the_elliptic_closed_form():
    """A vehicle without thrust hanging from the resting payload is a pendulum:
    T = 4 sqrt(L/g) K(sin^2(theta0/2)), exactly (no small-angle series)."""
    L, th0 = 1.0, 0.5
    par = CableTeamParams((quad(),), (Cable(L),), payload(rest_height=3.0), ground_z=0.0)
    plant = CableTeam(par)
    x = cable_team_state([[L * math.sin(th0), 0, 3.0 - L * math.cos(th0)]], [0, 0, 3.0])
    u = np.zeros(4)
    x = plant.initial_state(x, u)
    assert x[-2] == 1.0 and x[-1] == 1.0  # taut, payload resting
    X = run(plant, x, u, 2.7)  # past 5T/4 = 2.55 s: two downward crossings
    px = X[:, 0]
    h = 1e-3
    s = np.flatnonzero((px[:-1] > 0) & (px[1:] <= 0))
    cross = [h * (i + px[i] / (px[i] - px[i + 1])) for i in s]
    T = 4 * math.sqrt(L / G) * ellipk(math.sin(th0 / 2) ** 2)
    # the first downward zero crossing is at a quarter period, the next at 5/4
    assert cross[0] == pytest.approx(T / 4, rel=1e-6)
    assert len(cross) == 2 and cross[1] - cross[0] == pytest.approx(T, rel=1e-6)
    res = np.abs(np.linalg.norm(X[:, 0:3] - [0, 0, 3.0], axis=1) - L)
    assert res.max() <= 1e-9
    assert plant.events == []


# ---------------------------------------------------------------- energy
def spinning_team(point_mass: bool = False):
    """Three vehicles on cables to a payload, the whole spinning about z in free fall
    (every cable in centripetal tension), with a tumble of the payload."""
    n, R0, L = 3, 0.3, 1.0
    r = (
        [(0.0, 0.0, 0.0)] * n
        if point_mass
        else [
            (R0 * math.cos(2 * math.pi * k / n), R0 * math.sin(2 * math.pi * k / n), 0.0)
            for k in range(n)
        ]
    )
    par = CableTeamParams(
        (quad(),) * n,
        tuple(Cable(L, a) for a in r),
        payload(mass=1.0, inertia=(0.02, 0.03, 0.04), point_mass=point_mass),
        ground_z=None,
    )
    plant = CableTeam(par)
    w = np.array([0.0, 0.0, 3.0])
    pq, vq = [], []
    for k in range(n):
        e = np.array([math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n), 0.2])
        e /= np.linalg.norm(e)
        p = np.array(r[k]) + L * e
        pq.append(p)
        vq.append(np.cross(w, p) + np.array([0.0, 0.0, 0.1 * (k - 1)]))
    x = cable_team_state(
        np.array(pq),
        [0, 0, 0],
        quad_velocities=np.array(vq),
        payload_rates=[0.0, 0.0, 0.0] if point_mass else [0.4, -0.3, 3.0],
        quad_rates=np.array([[1.0, 2.0, 3.0]] * n),
    )
    x[BODY * (n + 1) : BODY * (n + 1) + n] = 1.0  # taut; project onto the constraints
    return plant, plant._project(x)


@pytest.mark.parametrize("point_mass", [False, True])
def test_energy_is_conserved_while_taut_and_unforced(point_mass):
    plant, x = spinning_team(point_mass)
    u = np.zeros(12)
    X = run(plant, x, u, 1.5)
    assert plant.events == []  # every cable stayed taut
    E = np.array([plant.kinetic_energy(s) + plant.potential_energy(s) for s in X])
    assert np.max(np.abs(E - E[0])) <= 1e-7 * abs(plant.kinetic_energy(x))
    g = [plant.geometry(s) for s in X]
    assert max(np.max(np.abs(gg.phi)) for gg in g) <= 1e-9
    ten = np.array([plant.tensions(0.0, s, u, np.zeros(3)) for s in X])
    assert ten.min() > 0


# ----------------------------------------------------------------- statics
def test_hover_tensions_equal_the_static_solution():
    """Four vehicles hold a rigid payload at rest on symmetric cables at angle a:
    every tension is m_L g / (4 cos a) and nothing accelerates."""
    n, L, a, mL = 4, 1.0, 0.3, 1.2
    r = [(0.2 * math.cos(k * math.pi / 2), 0.2 * math.sin(k * math.pi / 2), 0.0) for k in range(n)]
    q = quad()
    par = CableTeamParams((q,) * n, tuple(Cable(L, ri) for ri in r), payload(mass=mL), ground_z=0.0)
    plant = CableTeam(par)
    lam = mL * G / (n * math.cos(a))
    pq, qq, u = [], [], []
    for ri in r:
        e = np.array([ri[0], ri[1], 0.0]) / 0.2
        nv = math.sin(a) * e + math.cos(a) * np.array([0, 0, 1.0])
        pq.append(np.array([ri[0], ri[1], 2.0]) + L * nv)
        f = q.mass * G * np.array([0, 0, 1.0]) + lam * nv  # thrust balances weight + cable
        qq.append(quaternion_along(f))
        u.append(thrust_speeds(q, float(np.linalg.norm(f))))
    u = np.concatenate(u)
    x = cable_team_state(np.array(pq), [0, 0, 2.0], quad_quaternions=np.array(qq))
    x = plant.initial_state(x, u)
    assert np.all(x[BODY * (n + 1) : BODY * (n + 1) + n] == 1.0) and x[-1] == 0.0
    assert plant.tensions(0.0, x, u, np.zeros(3)) == pytest.approx(np.full(n, lam), rel=1e-12)
    xd = plant.derivative(0.0, x, u, np.zeros(3))
    acc = np.concatenate([xd[BODY * k + 3 : BODY * k + 6] for k in range(n + 1)])
    assert np.max(np.abs(acc)) < 1e-12


def test_point_mass_tensions_solve_the_force_balance():
    """Three vehicles at arbitrary places hold a point mass: the tensions are the
    solution of sum lambda_i n_i = m g e3 (a 3x3 system solved here)."""
    pq = np.array([[0.8, 0.1, 1.9], [-0.3, 0.7, 2.0], [-0.2, -0.6, 2.2]])
    L = np.linalg.norm(pq, axis=1)
    q = quad()
    mL = 0.9
    N = pq / L[:, None]
    lam = np.linalg.solve(N.T, [0, 0, mL * G])
    assert np.all(lam > 0)
    par = CableTeamParams(
        (q,) * 3,
        tuple(Cable(float(li)) for li in L),
        payload(mass=mL, point_mass=True),
        ground_z=None,
    )
    plant = CableTeam(par)
    qq, u = [], []
    for k in range(3):
        f = q.mass * G * np.array([0, 0, 1.0]) + lam[k] * N[k]
        qq.append(quaternion_along(f))
        u.append(thrust_speeds(q, float(np.linalg.norm(f))))
    u = np.concatenate(u)
    x = plant.initial_state(cable_team_state(pq, [0, 0, 0], quad_quaternions=np.array(qq)), u)
    assert plant.tensions(0.0, x, u, np.zeros(3)) == pytest.approx(lam, rel=1e-10)


# ----------------------------------------------------------------- impacts
def test_two_body_impact_time_momentum_and_energy_loss():
    """A vehicle flies away from a point mass on a slack cable (free fall, no thrust):
    the cable reaches its length at t* = delta / v exactly, the impulse is mu v and the
    kinetic energy falls by mu v^2 / 2 (mu the reduced mass); momentum changes only by
    gravity's impulse."""
    L, delta, v = 1.0, 0.0123, 0.7
    q = quad()
    mL = 0.5
    par = CableTeamParams((q,), (Cable(L),), payload(mass=mL, point_mass=True), ground_z=None)
    plant = CableTeam(par)
    e = np.array([0.6, 0.0, 0.8])
    x = cable_team_state([(L - delta) * e], [0, 0, 0], quad_velocities=[v * e])
    u = np.zeros(4)
    x = plant.initial_state(x, u)
    assert x[-2] == 0.0
    mom = lambda s: q.mass * s[3:6] + mL * s[BODY + 3 : BODY + 6]  # noqa: E731
    t_star = delta / v
    h = 1e-3
    t = 0.0
    while t + h < t_star:
        x = plant.advance(t, x, u, calm, h)
        t += h
    before = x.copy()
    x = plant.advance(t, x, u, calm, h)
    (ev,) = plant.events
    assert ev.kind == "taut" and ev.cable == 0
    assert abs(ev.time - t_star) <= 1e-9
    mu = q.mass * mL / (q.mass + mL)
    assert ev.impulse == pytest.approx(mu * v, rel=1e-9)
    grav = (q.mass + mL) * G * h * np.array([0, 0, -1.0])
    assert mom(x) == pytest.approx(mom(before) + grav, abs=1e-12)
    # energy of the relative motion (independent of the common fall): mu v^2/2 lost
    rel = lambda s: 0.5 * mu * float(np.sum((s[3:6] - s[BODY + 3 : BODY + 6]) ** 2))  # noqa: E731
    assert rel(before) - rel(x) == pytest.approx(0.5 * mu * v * v, rel=1e-9)
    assert abs(plant.geometry(x).phi[0]) <= 1e-9


def _coords_jacobian(plant: CableTeam, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """d phi / d(quad positions, payload position, payload rotation vector) by central
    differences (independent of the plant's analytic Jacobian)."""
    n = plant.n
    cols = []
    for j in range(3 * n + 6):
        xs = []
        for s in (+eps, -eps):
            y = x.copy()
            if j < 3 * n:
                y[BODY * (j // 3) + j % 3] += s
            elif j < 3 * n + 3:
                y[BODY * n + j - 3 * n] += s
            else:
                th = np.zeros(3)
                th[j - 3 * n - 3] = s
                qL = y[BODY * n + 6 : BODY * n + 10]
                dq = np.array([1.0, *(0.5 * th)])
                w0, x0, y0, z0 = qL
                w1, x1, y1, z1 = dq
                qn = np.array(
                    [
                        w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
                        w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
                        w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1,
                        w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1,
                    ]
                )
                y[BODY * n + 6 : BODY * n + 10] = qn / np.linalg.norm(qn)
            xs.append(plant.geometry(y).phi)
        cols.append((xs[0] - xs[1]) / (2 * eps))
    return np.array(cols).T


def test_simultaneous_impact_conserves_momentum_and_loses_the_theoretical_energy():
    """Three cables to a rigid payload reach their lengths together: linear and angular
    momentum are conserved through the impulse and the kinetic energy falls by
    1/2 (J v)^T (J M^-1 J^T)^-1 (J v) (every cable stretching, so all are active)."""
    n, L = 3, 1.0
    r = [
        (0.3 * math.cos(2 * math.pi * k / n), 0.3 * math.sin(2 * math.pi * k / n), 0.05)
        for k in range(n)
    ]
    JL = np.array([0.02, 0.03, 0.05])
    par = CableTeamParams(
        (quad(),) * n,
        tuple(Cable(L, ri) for ri in r),
        payload(mass=1.0, inertia=tuple(JL)),
        ground_z=None,
    )
    plant = CableTeam(par)
    rng = np.random.default_rng(3)
    qL = np.array([0.97, 0.1, -0.15, 0.1])
    qL /= np.linalg.norm(qL)
    RL = quat_rotation(qL)
    pq, vq = [], []
    for ri in r:
        e = np.array([ri[0], ri[1], 0.0]) / 0.3 + np.array([0.0, 0.0, 1.5])
        e /= np.linalg.norm(e)
        pq.append(RL @ np.array(ri) + L * e)
        vq.append(0.8 * e + 0.2 * rng.standard_normal(3))
    x = cable_team_state(
        np.array(pq),
        [0, 0, 0],
        payload_quaternion=qL,
        quad_velocities=np.array(vq),
        payload_velocity=[0.05, -0.1, 0.0],
        payload_rates=[0.2, 0.1, -0.3],
    )
    g = plant.geometry(x)
    assert np.max(np.abs(g.phi)) < 1e-12 and np.all(g.dphi > 0)  # at length, stretching
    m = np.array([qq.mass for qq in par.quadrotors])
    Minv = np.diag(np.concatenate([np.repeat(1 / m, 3), np.full(3, 1.0), 1 / JL]))
    J = _coords_jacobian(plant, x)
    nu = np.concatenate(
        [x[BODY * k + 3 : BODY * k + 6] for k in range(n)]
        + [x[BODY * n + 3 : BODY * n + 6], x[BODY * n + 10 : BODY * n + 13]]
    )
    Jv = J @ nu
    loss = 0.5 * Jv @ np.linalg.solve(J @ Minv @ J.T, Jv)
    P = plant.impulse(x, np.ones(n, bool))
    y = plant.apply_impulse(x, P, resting=False)

    def momenta(s):
        lin = sum(m[k] * s[BODY * k + 3 : BODY * k + 6] for k in range(n))
        lin = lin + 1.0 * s[BODY * n + 3 : BODY * n + 6]
        ang = sum(
            m[k] * np.cross(s[BODY * k : BODY * k + 3], s[BODY * k + 3 : BODY * k + 6])
            for k in range(n)
        )
        ang = ang + np.cross(s[BODY * n : BODY * n + 3], s[BODY * n + 3 : BODY * n + 6])
        ang = ang + quat_rotation(s[BODY * n + 6 : BODY * n + 10]) @ (
            JL * s[BODY * n + 10 : BODY * n + 13]
        )
        return lin, ang

    (l0, a0), (l1, a1) = momenta(x), momenta(y)
    assert l1 == pytest.approx(l0, abs=1e-13)
    assert a1 == pytest.approx(a0, abs=1e-13)
    assert np.all(P > 0)
    assert plant.kinetic_energy(x) - plant.kinetic_energy(y) == pytest.approx(loss, rel=1e-8)
    assert np.max(np.abs(plant.geometry(y).dphi)) < 1e-12  # no cable stretches after


# ----------------------------------------------------------- ground and lift
def _lift_team(mL=0.3):
    q = quad()
    pl = payload(mass=mL, point_mass=True, rest_height=0.05)
    par = CableTeamParams((q,), (Cable(1.0),), pl, ground_z=0.0)
    x = cable_team_state([[0.0, 0.0, 0.95]], [0, 0, 0.05], quad_velocities=[[0, 0, 0.3]])
    return q, CableTeam(par), x


def test_a_thrust_above_the_total_weight_lifts_at_the_taut_instant():
    """Thrust above both weights: the payload lifts off at the instant the cable goes taut."""
    q, plant, x = _lift_team()
    climb = thrust_speeds(q, 1.1 * (q.mass + 0.3) * G)
    x = plant.initial_state(x, climb)
    assert x[-1] == 1.0 and x[-2] == 0.0  # resting, slack
    X = run(plant, x, climb, 0.5)
    assert [e.kind for e in plant.events] == ["taut", "liftoff"]
    assert plant.events[0].time == plant.events[1].time
    assert X[-1, BODY + 5] > 0  # rising


def test_lift_off_when_the_tension_reaches_the_weight_then_touchdown():
    """A vehicle reaches its cable above the resting payload (the impulse stops it: the
    payload does not move) and raises its thrust step by step: the payload lifts off in
    the first step where thrust - m g (the tension of a vertical cable holding the
    vehicle still) reaches m_L g; with the thrust cut below the weights it comes down
    and rests again (a plastic touchdown)."""
    mL = 0.3
    q, plant, x = _lift_team(mL)
    u0 = thrust_speeds(q, 1.02 * q.mass * G)
    x = plant.initial_state(x, u0)
    h, t = 1e-3, 0.0
    forces = []
    for _ in range(1500):
        f = 1.02 * q.mass * G + (max(0.0, t - 0.3) * 2.0 * mL * G)
        forces.append(f)
        x = plant.advance(t, x, thrust_speeds(q, f), calm, h)
        t += h
        if plant.events and plant.events[-1].kind == "liftoff":
            break
    taut, lift = plant.events
    assert taut.kind == "taut" and taut.impulse > 0 and lift.kind == "liftoff"
    assert forces[-1] - q.mass * G >= mL * G - 1e-9 * mL * G
    assert forces[-2] - q.mass * G < mL * G
    assert t - h <= lift.time <= t
    drop = thrust_speeds(q, 0.9 * (q.mass + mL) * G)
    x = run(plant, x, thrust_speeds(q, forces[-1] + 0.5), 0.3, t=t)[-1]
    assert x[BODY + 2] > 0.06  # airborne
    t += 0.3
    for _ in range(3000):
        x = plant.advance(t, x, drop, calm, h)
        t += h
        if plant.events[-1].kind == "touchdown":
            break
    assert plant.events[-1].kind == "touchdown"
    assert x[-1] == 1.0 and np.all(x[BODY + 3 : BODY + 6] == 0.0)
    assert x[BODY + 2] == pytest.approx(0.05, abs=1e-9)


def test_event_time_is_located_not_rounded_to_the_step():
    """Event times fall inside the steps (not on multiples of h)."""
    q = quad()
    par = CableTeamParams((q,), (Cable(1.0),), payload(point_mass=True), ground_z=None)
    plant = CableTeam(par)
    x = cable_team_state([[0, 0, 0.9]], [0, 0, 0], quad_velocities=[[0, 0, 0.37]])
    u = np.zeros(4)
    x = plant.initial_state(x, u)
    run(plant, x, u, 0.5)
    t = plant.events[0].time
    assert t == pytest.approx(0.1 / 0.37, abs=1e-9)
    assert abs(t / 1e-3 - round(t / 1e-3)) > 1e-3


# ----------------------------------------------------------------- elastic
def test_elastic_cable_oscillates_at_the_spring_mass_period():
    """An elastic cable (k, no damping) between a vehicle and a point mass in free fall:
    while stretched the relative distance oscillates with period 2 pi sqrt(mu / k)."""
    q = quad()
    mL, k, L = 0.5, 400.0, 1.0
    par = CableTeamParams(
        (q,), (Cable(L, stiffness=k),), payload(mass=mL, point_mass=True), ground_z=None
    )
    plant = CableTeam(par)
    mu = q.mass * mL / (q.mass + mL)
    # start stretched 1 cm, at rest relative: it stays stretched (amplitude < stretch? no:
    # it oscillates about L +/- 1 cm and the half period in tension is pi sqrt(mu/k))
    x = cable_team_state([[0, 0, L + 0.01]], [0, 0, 0])
    u = np.zeros(4)
    x = plant.initial_state(x, u)
    assert x[-2] == 1.0
    X = run(plant, x, u, 0.2, h=1e-4)
    d = X[:, 2] - X[:, BODY + 2] - L
    s = np.flatnonzero((d[:-1] > 0) & (d[1:] <= 0))
    t_cross = 1e-4 * (s[0] + d[s[0]] / (d[s[0]] - d[s[0] + 1]))
    assert t_cross == pytest.approx(0.25 * 2 * math.pi * math.sqrt(mu / k), rel=1e-6)
    # the slack switch is a located event, at the quarter period itself
    (ev,) = plant.events
    assert ev.kind == "slack" and ev.cable == 0 and ev.impulse == 0.0
    assert abs(ev.time - 0.5 * math.pi * math.sqrt(mu / k)) <= 1e-9
    assert X[-1, -2] == 0.0


def _elastic_pair(k: float, c: float, delta: float, v: float):
    """A vehicle flying away from a point mass on a slack elastic cable, in free fall
    (no thrust, no drag): the relative motion is free until the cable reaches its length
    at delta / v, then a spring-damper with the reduced mass."""
    q = quad()
    mL, L = 0.5, 1.0
    par = CableTeamParams(
        (q,), (Cable(L, stiffness=k, damping=c),), payload(mass=mL, point_mass=True), ground_z=None
    )
    plant = CableTeam(par)
    e = np.array([0.0, 0.6, 0.8])
    x = cable_team_state([(L - delta) * e], [0, 0, 0], quad_velocities=[v * e])
    x = plant.initial_state(x, np.zeros(4))
    assert x[-2] == 0.0
    return plant, x, q.mass * mL / (q.mass + mL)


def test_elastic_cable_goes_taut_and_slack_at_the_located_closed_form_times():
    """Undamped: taut at delta / v, slack half a spring period pi sqrt(mu / k) later
    (the stretch is (v / omega) sin(omega s)), both to 1e-9 s; no impulse.  Steps of
    0.1 ms: RK4's own phase error over the stretch (omega h = 0.04 at 1 ms) would be
    ~2e-9 s, and this checks the location, not the integrator."""
    k, delta, v = 400.0, 0.0123, 0.7
    plant, x, mu = _elastic_pair(k, 0.0, delta, v)
    run(plant, x, np.zeros(4), 0.12, h=1e-4)
    taut, slack = plant.events
    t1 = delta / v
    assert taut.kind == "taut" and abs(taut.time - t1) <= 1e-9 and taut.impulse == 0.0
    assert slack.kind == "slack" and abs(slack.time - (t1 + math.pi * math.sqrt(mu / k))) <= 1e-9


def test_damped_elastic_cable_goes_slack_where_its_force_reaches_zero():
    """With damping the cable stops pulling where k phi + c dphi = 0, before phi = 0:
    the damped oscillator's closed form phi(s) = (v / wd) exp(-z w s) sin(wd s) gives
    that time (found here by bisection on the closed form, not the plant)."""
    k, c, delta, v = 400.0, 2.0, 0.0123, 0.7
    plant, x, mu = _elastic_pair(k, c, delta, v)
    run(plant, x, np.zeros(4), 0.12, h=1e-4)  # 0.1 ms: see the undamped test
    taut, slack = plant.events
    w = math.sqrt(k / mu)
    z = c / (2.0 * math.sqrt(k * mu))
    wd = w * math.sqrt(1.0 - z * z)

    def force(s: float) -> float:
        ph = v / wd * math.exp(-z * w * s) * math.sin(wd * s)
        dph = v * math.exp(-z * w * s) * (math.cos(wd * s) - z * w / wd * math.sin(wd * s))
        return k * ph + c * dph

    lo, hi = 0.5 * math.pi / wd, math.pi / wd  # force > 0 at the peak stretch, < 0 at phi = 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if force(mid) > 0 else (lo, mid)
    assert abs(taut.time - delta / v) <= 1e-9
    assert slack.kind == "slack" and abs(slack.time - (delta / v + lo)) <= 1e-9


# ------------------------------------------------------------------ tipping
@pytest.mark.parametrize("corner", [True, False])
def test_a_cable_at_a_corner_that_would_tip_the_resting_box_is_payload_tipped(corner):
    """One vehicle straight above its attachment, pulling 3 m_L g: resting, that tension
    exceeds the box's weight (the contact cannot hold it), and airborne, a corner cable
    (lever r x e3 != 0) spins the box so its centre of mass would accelerate into the
    ground.  No mode fits: the box would tip (not modelled), so PayloadTipped, not
    SimulationDiverged.  The same pull above the centre of mass lifts the box."""
    from cooplift.errors import PayloadTipped

    q = quad()
    mL, L = 0.2, 1.0
    r = (0.4, 0.3, 0.05) if corner else (0.0, 0.0, 0.05)
    box = payload(
        mass=mL, inertia=(mL * 0.37 / 12, mL * 0.65 / 12, mL * 1.0 / 12), rest_height=0.05
    )
    plant = CableTeam(CableTeamParams((q,), (Cable(L, r),), box, ground_z=0.0))
    x = cable_team_state([[r[0], r[1], 0.05 + r[2] + L]], [0, 0, 0.05])
    u = thrust_speeds(q, q.mass * G + 3 * mL * G)
    if corner:
        with pytest.raises(PayloadTipped, match="tip"):
            plant.initial_state(x, u)
    else:
        x = plant.initial_state(x, u)
        assert x[-2] == 1.0 and x[-1] == 0.0  # taut, lifting


# ------------------------------------------------------- the compiled step
def test_an_event_free_step_is_rk4_with_the_wind_at_the_stage_times():
    """``CableTeam.advance`` (one call of the ``advance`` kernel) over a step without an
    event gives the bits of classical RK4 written out here around the plant's
    ``derivative`` and the projection, with the wind of the stage times read at the
    step's start state (what the compiled loop passes the kernel)."""
    team, x = spinning_team(False)
    par = team.params  # with drag: the wind acts
    pl = CablePayload(mass=1.0, inertia=(0.02, 0.03, 0.04))
    plant = CableTeam(dataclasses.replace(par, quadrotors=(QuadrotorParams(),) * par.n, payload=pl))
    u = np.full(12, 300.0)

    def wind(t, s):
        return np.array([math.sin(3.0 * t), 0.5, -0.2 * t])

    t, h = 0.3, 1e-3
    k1 = plant.derivative(t, x, u, wind(t, x))
    k2 = plant.derivative(t + 0.5 * h, x + (0.5 * h) * k1, u, wind(t + 0.5 * h, x))
    k3 = plant.derivative(t + 0.5 * h, x + (0.5 * h) * k2, u, wind(t + 0.5 * h, x))
    k4 = plant.derivative(t + h, x + h * k3, u, wind(t + h, x))
    want = plant._project(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    got = plant.advance(t, x, u, wind, h)
    assert not plant.events  # no event in this step
    assert np.array_equal(got, want)
    assert not np.array_equal(got, plant.advance(t, x, u, calm, h))  # the wind acts


def test_a_wind_that_reads_the_state_is_refused_not_approximated():
    """The plant reads the wind once per step at its start state: a wind that depends on
    the state would be used wrongly, so it is refused in one line naming the field."""
    from cooplift.errors import ConfigError

    team, x = spinning_team(False)

    def wind(t, s):
        return np.array([0.1 * s[3], 0.5, 0.0])

    with pytest.raises(ConfigError, match="disturbance"):
        team.advance(0.0, x, np.full(12, 300.0), wind, 1e-3)
