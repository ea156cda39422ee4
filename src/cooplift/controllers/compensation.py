"""The compensation term of several arms holding one object (SPEC §5 eq. 32, Paper B Case 2)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cooplift.plants.arm import PlanarArm
from cooplift.plants.dual_arm import arm_major_index
from cooplift.protocols import FloatArray, Reference

__all__ = ["DualArmCompensation"]


class DualArmCompensation:
    """``u_add`` of SPEC §5 eq. (32) for several arms, on the nominal model.

    ``u_add,k = G_k(q_k) + b_nv,k(qd_k) - J_k(q_k)^T f_e,k`` at the measured
    state.  With a shared object, ``f_e,k`` is the minimum-effort share
    (:func:`~cooplift.plants.dual_arm.min_effort_split`) of the object wrench
    ``-[m_o (a_o + g); I_o phi_dd]``, both evaluated on the *desired* motion
    (SPEC §6: "evaluate it on the desired motion for u_add"); point-mass
    payloads are already part of each arm's gravity.

    Parameters
    ----------
    arms
        Nominal arm models.
    obj
        :class:`~cooplift.plants.dual_arm.ObjectParams` or ``None``.
    friction
        Include ``b_nv``.
    feedforward
        Add ``D qdd_d + (C + diag b_v) qd_d`` (SPEC §5 optional flag, off by default).
    share_inertia
        Use ``tau_k = D qdd_d + h`` in the split (SPEC's literal reading) instead of
        ``tau_k = h``.  Keep it equal to the plant's
        :class:`~cooplift.plants.dual_arm.DualArmPlant` ``share_inertia`` so that the
        controller's split model is the plant's (default False for both).
    """

    def __init__(self, arms: Sequence[PlanarArm], obj=None, *, friction: bool = True,
                 feedforward: bool = False, share_inertia: bool = False) -> None:  # fmt: skip
        from cooplift.plants.dual_arm import grasp_transport

        self.arms = list(arms)
        self.obj = obj
        self.friction = friction
        self.feedforward = feedforward
        self.share_inertia = bool(share_inertia)
        self._bv = [np.diag(a.params.viscous) for a in self.arms]
        self._grasp_transport = grasp_transport
        self.last_shares = np.zeros((len(self.arms), 3))
        self._kw = None
        self._am = arm_major_index(len(self.arms))

    def shares(self, reference: Reference) -> FloatArray:
        """Object wrench shares ``f_e,k`` (n_arms, 3) on the desired motion (compiled, 2 arms)."""
        n = len(self.arms)
        if self.obj is None or (self.obj.mass == 0.0 and self.obj.centroidal_inertia == 0.0):
            return np.zeros((n, 3))
        if n != 2:
            return self.shares_reference(reference)
        from cooplift.plants import dual_arm as da

        if self._kw is None:
            self._kw = (da._workspace(), self.obj.packed(self.arms[0].params.gravity),
                        np.empty(12), np.empty(12), np.empty(3), np.empty((2, 3)))  # fmt: skip
        (ws3, wv), ob, xd, xdot, ao, f = self._kw
        pos, vel, acc = reference.position, reference.velocity, reference.acceleration
        for k in range(2):
            xd[6 * k : 6 * k + 3] = pos[3 * k : 3 * k + 3]
            xd[6 * k + 3 : 6 * k + 6] = vel[3 * k : 3 * k + 3]
            xdot[6 * k : 6 * k + 3] = vel[3 * k : 3 * k + 3]
            xdot[6 * k + 3 : 6 * k + 6] = acc[3 * k : 3 * k + 3]
        pL, pR = self.arms[0]._p, self.arms[1]._p
        da.object_acceleration(pL, pR, ob, xd, xdot, ao, ws3, wv)
        qdd = np.concatenate([acc[0:3], acc[3:6]])
        da.sharing_loads(pL, pR, ob, xd, qdd, ao, self.share_inertia, f, ws3, wv)
        return f.copy()

    def shares_reference(self, reference: Reference) -> FloatArray:
        """Plain-NumPy version of :meth:`shares` (any number of arms; the test reference)."""
        from cooplift.plants.dual_arm import min_effort_split

        n = len(self.arms)
        if self.obj is None or (self.obj.mass == 0.0 and self.obj.centroidal_inertia == 0.0):
            return np.zeros((n, 3))
        Js, Ws, taus, acc = [], [], [], np.zeros(3)
        poses = []
        for k, arm in enumerate(self.arms):
            q = reference.position[3 * k : 3 * k + 3]
            qd = reference.velocity[3 * k : 3 * k + 3]
            qdd = reference.acceleration[3 * k : 3 * k + 3]
            J = arm.jacobian(q)
            Js.append(J)
            taus.append(arm.inverse_dynamics(q, qd, qdd if self.share_inertia else 0.0 * qdd))
            poses.append(arm.forward_kinematics(q))
            acc += (J @ qdd + arm.jacobian_dot_qd(q, qd)) / n
        centre = np.mean([p[:2] for p in poses], axis=0)
        w = float(np.mean([np.sum(reference.velocity[3 * k : 3 * k + 3]) for k in range(n)]))
        a_o = acc.copy()
        for p in poses:
            r = p[:2] - centre
            Ws.append(self._grasp_transport(r))
        # object acceleration from the mean grasp acceleration (centripetal terms cancel
        # for symmetric grasps; keep them for general offsets)
        for p in poses:
            r = p[:2] - centre
            a_o[0] += (acc[2] * r[1] + w * w * r[0]) / n
            a_o[1] += (-acc[2] * r[0] + w * w * r[1]) / n
        g = self.arms[0].params.gravity
        m, inertia = self.obj.mass, self.obj.centroidal_inertia
        f_e = -np.array([m * a_o[0], m * (a_o[1] + g), inertia * a_o[2]])
        return np.array(min_effort_split(Js, Ws, taus, f_e))

    def __call__(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        n = len(self.arms)
        state = state[self._am]
        u = np.empty(3 * n)
        fe = self.shares(reference)
        self.last_shares = fe
        for k, arm in enumerate(self.arms):
            q = state[6 * k : 6 * k + 3]
            qd = state[6 * k + 3 : 6 * k + 6]
            uk = arm.gravity(q)
            if self.friction:
                uk += arm.friction_nonviscous(qd)
            uk -= arm.jacobian(q).T @ fe[k]
            if self.feedforward:
                qd_d = reference.velocity[3 * k : 3 * k + 3]
                qdd_d = reference.acceleration[3 * k : 3 * k + 3]
                uk += arm.mass_matrix(q) @ qdd_d + (arm.coriolis_matrix(q, qd) + self._bv[k]) @ qd_d
            u[3 * k : 3 * k + 3] = uk
        return u
