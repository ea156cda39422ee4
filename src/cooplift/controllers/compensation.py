"""The compensation term of several arms holding one object (models.md §5; Paper B Case 2)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cooplift.controllers import _compensation_kernels as CPK
from cooplift.plants.arm import PlanarArm
from cooplift.plants.dual_arm import arm_major_index, grasp_transport, workspace
from cooplift.protocols import FloatArray, Reference

__all__ = ["DualArmCompensation"]


class DualArmCompensation:
    """``u_add`` of models.md §5 eq. (32) for several arms, on the nominal model.

    ``u_add,k = G_k(q_k) + b_nv,k(qd_k) - J_k(q_k)^T f_e,k`` at the measured
    state.  With a shared object, ``f_e,k`` is the minimum-effort share
    (:func:`~cooplift.plants.dual_arm.min_effort_split`) of the object wrench
    ``-[m_o (a_o + g); I_o phi_dd]``, both evaluated on the *desired* motion
    (models.md §6: "evaluate it on the desired motion for u_add"); point-mass
    payloads are already part of each arm's gravity.  The split is made for
    every held object, a massless one included: it also shares the arms' own
    loads ``tau_k`` through the grasp (the internal wrench), as the plant's
    load-sharing model does, so an object of mass 0 is the limit of light ones.

    Parameters
    ----------
    arms
        Nominal arm models.
    obj
        :class:`~cooplift.plants.dual_arm.ObjectParams` or ``None``.
    friction
        Include ``b_nv``.
    feedforward
        Add ``D qdd_d + (C + diag b_v) qd_d`` (models.md §5 optional flag, off by default).
    share_inertia
        Use ``tau_k = D qdd_d + h`` in the split (Paper B's literal reading) instead of
        ``tau_k = h``.  Keep it equal to the plant's
        :class:`~cooplift.plants.dual_arm.DualArmPlant` ``share_inertia`` so that the
        controller's split model is the plant's (default False for both).
    """

    def __init__(
        self,
        arms: Sequence[PlanarArm],
        obj=None,
        *,
        friction: bool = True,
        feedforward: bool = False,
        share_inertia: bool = False,
    ) -> None:
        self.arms = list(arms)
        self.obj = obj
        self.friction = friction
        self.feedforward = feedforward
        self.share_inertia = bool(share_inertia)
        self.last_shares = np.zeros((len(self.arms), 3))
        self._am = arm_major_index(len(self.arms))
        n = len(self.arms)
        # a held object, massless or not, couples the arms: the split also shares their own
        # loads (f_e = 0 still has internal wrenches), as the plant's mode P does
        loaded = obj is not None
        # the kernel splits the object wrench itself (two arms, or any number: narm_shares)
        flags = np.zeros(CPK.N_FLAGS)
        flags[CPK.FLAG_FRICTION] = float(friction)
        flags[CPK.FLAG_FEEDFORWARD] = float(feedforward)
        flags[CPK.FLAG_SHARE_INERTIA] = float(share_inertia)
        flags[CPK.FLAG_SHARES] = float(loaded)
        ob = obj.packed(self.arms[0].params.gravity) if obj is not None else np.zeros(9)
        pn = np.ascontiguousarray(np.stack([a.kernel_params for a in self.arms]))
        ws3, wv = workspace()
        z = np.zeros
        self._fsh = z((n, 3))
        self._kargs = (
            pn,
            ob,
            flags,
            self._fsh,
            z(12),
            z(3),
            ws3,
            wv,
            z((3, 3)),
            z((3, 3)),
            z((3, 3, 3)),
            z((3, 3)),
            z(3),
            z(3),
            *CPK.narm_workspace(n),
        )

    def compiled_reason(self) -> str:
        """Why :meth:`kernel_args` is None (empty: never, every number of arms has a kernel)."""
        return ""

    def kernel_args(self) -> tuple | None:
        """The trailing arguments of the compensation kernel
        (:func:`~cooplift.controllers._compensation_kernels.dual_compensation`), for a
        controller kernel that adds this term itself."""
        return self._kargs

    def shares(self, reference: Reference) -> FloatArray:
        """Object wrench shares ``f_e,k`` (n_arms, 3) on the desired motion."""
        self(0.0, np.concatenate([reference.position, reference.velocity]), reference)
        return self.last_shares.copy()

    def shares_reference(self, reference: Reference) -> FloatArray:
        """Plain-NumPy version of :meth:`shares` (any number of arms): the test oracle of
        the kernels (for two arms it agrees where the grasps are symmetric about the
        object's centre, which the two-arm kernel takes from the object's geometry)."""
        from cooplift.plants.dual_arm import min_effort_split

        n = len(self.arms)
        if self.obj is None:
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
            Ws.append(grasp_transport(r))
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
        u = np.empty(3 * len(self.arms))
        xa = np.asarray(state, float)[self._am]
        CPK.dual_compensation(
            xa, reference.position, reference.velocity, reference.acceleration, u, *self._kargs
        )
        self.last_shares = self._fsh.copy()
        return u
