"""The object's path in SE(3) and the joint references of the arms that carry it (``arm_team``).

:class:`ObjectPath`: rest to rest through waypoints (position [m] and rotation), on
straight segments with the rotation turning about one axis per segment, one quintic
time scaling ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` over the whole move (zero
velocity and acceleration at both ends), held still before ``t_start`` and after
the move.

:class:`TeamJointReference`: each arm's joint reference follows its grasp on the
path by closed-loop resolved rates, ``qd = J^+ (V_tip + k e)`` (``J^+`` the
minimum-norm inverse, ``e`` the tip's pose error, ``k`` = :data:`IK_GAIN`),
integrated with RK4 on a grid of ``dt`` from the initial configuration, and is
evaluated between the grid points by cubic Hermite interpolation of ``(q, qd)``
(``qdd`` its second derivative).

Both evaluate through the kernels of :mod:`cooplift.trajectories._arm_team_kernels`,
which the compiled engine composes too.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from cooplift.errors import ConfigError
from cooplift.plants import chain_kernels as CHAIN
from cooplift.protocols import FloatArray, KernelSpec, Reference
from cooplift.trajectories import _arm_team_kernels as ARM_PATH

__all__ = ["IK_GAIN", "ObjectPath", "TeamJointReference"]

#: Rate [1/s] at which the resolved-rate reference corrects its tip pose error.
IK_GAIN = 50.0


def _exp(v) -> FloatArray:
    """Rotation matrix of the rotation vector ``v`` (Rodrigues)."""
    th = float(np.sqrt(v @ v))
    if th < 1e-12:
        return np.eye(3)
    a = v / th
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(th) * K + (1.0 - np.cos(th)) * (K @ K)


def _log(R) -> FloatArray:
    """Rotation vector of ``R`` (angle below pi; SciPy's near pi)."""
    c = min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
    th = float(np.arccos(c))
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-8:
        return w
    if th > np.pi - 1e-6:
        return Rotation.from_matrix(R).as_rotvec()
    return w * (th / np.sin(th))


def _cross(a, b) -> FloatArray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


class ObjectPath:
    """Rest-to-rest motion of the object through waypoints.

    Parameters
    ----------
    positions
        (W, 3) waypoints of the centre of mass [m], W >= 2.
    rotations
        (W, 3, 3) orientations at the waypoints.
    t_start, duration
        When the move starts and how long it takes [s].
    """

    def __init__(self, positions, rotations, t_start: float, duration: float) -> None:
        self.p = np.asarray(positions, dtype=float)
        self.R = np.asarray(rotations, dtype=float)
        if self.p.ndim != 2 or self.p.shape[0] < 2 or self.p.shape[1] != 3:
            raise ConfigError("path.waypoints", "two or more waypoints", len(self.p))
        if not duration > 0:
            raise ConfigError("path.duration", "a positive duration (s)", duration)
        self.t_start, self.duration = float(t_start), float(duration)
        # per segment: the rotation vector from one waypoint to the next, in world axes
        self.theta = np.array(
            [
                self.R[i] @ Rotation.from_matrix(self.R[i].T @ self.R[i + 1]).as_rotvec()
                for i in range(len(self.p) - 1)
            ]
        )

    @property
    def record(self) -> FloatArray:
        """``(t_start, duration)`` as the kernels read it."""
        return np.array([self.t_start, self.duration])

    @property
    def t_end(self) -> float:
        return self.t_start + self.duration

    def __call__(self, t: float):
        """``(p, R, v, w, a, alpha)`` at ``t``: pose, velocity and acceleration, world axes."""
        s, sd, sdd = ARM_PATH.quintic_scaling(float(t), self.t_start, self.duration)
        nseg = len(self.p) - 1
        i, lam = ARM_PATH.path_segment(s, nseg)
        dp = self.p[i + 1] - self.p[i]
        th = self.theta[i]
        p = np.empty(3)
        ARM_PATH.path_position(float(t), self.p, self.record, p)
        R = _exp(lam * th) @ self.R[i]
        return p, R, nseg * sd * dp, nseg * sd * th, nseg * sdd * dp, nseg * sdd * th


def _tip_targets(path: ObjectPath, gR, gp, t: float):
    p, R, v, w, _, _ = path(t)
    r = R @ gp
    v_tip = np.concatenate([v + _cross(w, r), w])
    return R @ gR, p + r, v_tip


class TeamJointReference:
    """Joint references ``(q_d, qd_d, qdd_d)`` of every arm along an :class:`ObjectPath`.

    Parameters
    ----------
    team
        The nominal :class:`~cooplift.plants.arm_team.ArmTeam`.
    path
        The object's path.
    q0
        Joint angles at the start (every arm, e.g. from ``team.solve_configuration``).
    t_final
        Length of the reference [s].
    dt
        Grid of the resolved-rate integration [s].
    """

    def __init__(self, team, path: ObjectPath, q0, t_final: float, dt: float = 0.005) -> None:
        self.team, self.path = team, path
        steps = max(1, int(np.ceil(t_final / dt)))
        times = np.arange(steps + 1) * dt
        n = team.n
        Q = np.empty((steps + 1, n))
        QD = np.empty((steps + 1, n))
        for k, arm in enumerate(team.arms):
            s = team.arm_slice(k)
            gR, gp = team.gR[k], team.gp[k]
            R, p, J = np.empty((3, 3)), np.empty(3), np.empty((6, arm.n))

            def rate(t, q, arm=arm, gR=gR, gp=gp, R=R, p=p, J=J):
                Rd, pd, vd = _tip_targets(path, gR, gp, t)
                tip = (arm.tip_joint, arm.tip_R, arm.tip_p)
                CHAIN.frame_placement(arm.topo, arm.body, q, *tip, R, p)
                CHAIN.frame_jacobian(arm.topo, arm.body, q, *tip, J)
                e = np.concatenate([pd - p, _log(Rd @ R.T)])
                return J.T @ np.linalg.solve(J @ J.T, vd + IK_GAIN * e)  # J^+ (full row rank)

            q = np.array(q0[s], dtype=float)
            for i, t in enumerate(times):
                Q[i, s] = q
                QD[i, s] = rate(t, q)
                if i == steps:
                    break
                k1 = QD[i, s]
                k2 = rate(t + dt / 2, q + dt / 2 * k1)
                k3 = rate(t + dt / 2, q + dt / 2 * k2)
                k4 = rate(t + dt, q + dt * k3)
                q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.times = times
        self.t_final = float(times[-1])
        self._QD = QD
        # the cubic Hermite spline through (Q, QD): c0 + c1 s + c2 s^2 + c3 s^3 per interval
        slope = np.diff(Q, axis=0) / dt
        m0, m1 = QD[:-1], QD[1:]
        c2 = (3.0 * slope - 2.0 * m0 - m1) / dt
        c3 = (m0 + m1 - 2.0 * slope) / (dt * dt)
        self.coef = np.ascontiguousarray(np.stack([Q[:-1], m0, c2, c3], axis=1))
        self.grid = np.array([dt, self.t_final])
        self._params = (self.grid, self.coef, np.ascontiguousarray(path.p), path.record)

    def __call__(self, t: float) -> Reference:
        n = self.team.n
        q, qd, qdd, task = np.empty(n), np.empty(n), np.empty(n), np.empty(3)
        ARM_PATH.reference_evaluate(float(t), q, qd, qdd, task, *self._params)
        return Reference(q, qd, qdd, task)

    def compiled(self) -> KernelSpec:
        """The reference's kernel
        (:func:`~cooplift.trajectories._arm_team_kernels.reference_evaluate`)."""
        return KernelSpec(
            "trajectory",
            {"evaluate": "cooplift.trajectories._arm_team_kernels:reference_evaluate"},
            params=self._params,
        )

    def joint_velocity_peak(self) -> FloatArray:
        """Largest reference rate of each joint at the grid points [rad/s]."""
        return np.abs(self._QD).max(axis=0)
