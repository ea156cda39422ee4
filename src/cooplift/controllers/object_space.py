"""SDRE control of two arms in object coordinates (cooplift's own policy, not in Paper B).

The state is the pose of the held object and its rate, ``z = [x_o, y_o, phi_o,
xd_o, yd_o, phid_o]``; the inputs are the six joint torques.  For a rigid grasp
(closed chain, SPEC §6 mode C) the object obeys::

    M(q) qdd_o + n(q, qd) = Gamma(q) u,    Gamma = [W_L J_L^-T, W_R J_R^-T]   (3x6)
    M = M_o + sum_k W_k J_k^-T D_k J_k^-1 W_k^T

so the SDC pair is ``A = [[0, I], [0, 0]]``, ``B = [[0], [M^-1 Gamma]]`` (6x6);
gravity, friction and the object's load go into ``u_add`` (the same
:class:`~cooplift.controllers.compensation.DualArmCompensation` as the other
laws) and the velocity-product terms ``n`` are left to the feedback.  The
Riccati solution gives ``u = -R^-1 B' P e + u_add``: the feedback torques lie
in the range of ``R^-1 Gamma'``, i.e. the Riccati input weight ``R`` resolves
the redundancy (3 object coordinates, 6 torques) as the ``R``-weighted
minimum-norm torques that produce the commanded object wrench.

The internal motion of the two arms (the null space of ``Gamma``) is not
controlled: the closed chain removes it physically, the unconstrained
load-sharing plant (mode P) does not, so this policy needs ``plant.mode =
"closed"``.

The object pose is measured through the nominal direct kinematics of both
arms (mean of the two grasp estimates) and its desired value is the same map
applied to the desired joint motion.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError
from cooplift.protocols import FloatArray, Reference

__all__ = ["ObjectSpaceSDRE"]

TermFunction = Callable[[float, FloatArray, Reference], FloatArray]


class ObjectSpaceSDRE:
    """Nominal SDRE on the object pose with six joint torques as inputs.

    Parameters
    ----------
    model
        Nominal :class:`~cooplift.plants.dual_arm.DualArm` with its object.
    Q
        Weight on the object error ``[position (m, m, rad), rate]`` (6x6).
    R
        Weight on the six joint torques (6x6, positive definite).
    compensation
        ``(t, x, ref) -> u_add`` (6,).
    riccati_hold_steps
        Failed solves that may reuse the last solution.

    Notes
    -----
    ``diagnostics``: ``object_error`` (pose error, 3) and ``riccati_held``.
    """

    def __init__(self, model, Q, R, *, compensation: TermFunction | None = None,
                 riccati_hold_steps: int = 0) -> None:  # fmt: skip
        from cooplift.riccati import WarmCARE

        if model.obj is None:
            raise ConfigError("object", "an object for object-space control")
        self.model = model
        self.Q = check_weight("controller.Q", Q, 6, definite=False)
        self.R = check_weight("controller.R", R, 6, definite=True)
        self.Rinv = np.linalg.inv(self.R)
        self.compensation = compensation
        self.solver = WarmCARE(6, 6, blocks=[(range(6), range(6))])
        self.hold = RiccatiGainHold(riccati_hold_steps)
        self._A = np.zeros((6, 6))
        self._A[0:3, 3:6] = np.eye(3)
        self._B = np.zeros((6, 6))
        self._P: FloatArray | None = None
        ob = model.obj
        self._Mo = np.diag([ob.mass, ob.mass, ob.centroidal_inertia])
        self._diag = {"object_error": np.zeros(3), "riccati_held": np.zeros(1)}

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def object_state(self, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Object pose and rate ``(x, y, phi)``, ``(xd, yd, phid)`` from both arms' joints."""
        pose, _ = self.model.object_pose(np.concatenate([q, qd]))
        rate = np.zeros(3)
        for k, arm in enumerate(self.model.arms):
            qk, qdk = q[3 * k : 3 * k + 3], qd[3 * k : 3 * k + 3]
            v = arm.jacobian(qk) @ qdk
            r = arm.forward_kinematics(qk)[:2] - pose[:2]
            rate += 0.5 * np.array([v[0] + v[2] * r[1], v[1] - v[2] * r[0], v[2]])
        return pose, rate

    def sdc(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(A, B)`` of the object model at joint angles ``q`` (6,)."""
        from cooplift.plants.dual_arm import grasp_transport

        pose, _ = self.model.object_pose(np.concatenate([q, np.zeros(6)]))
        M = self._Mo.copy()
        Gam = np.empty((3, 6))
        for k, arm in enumerate(self.model.arms):
            qk = q[3 * k : 3 * k + 3]
            W = grasp_transport(arm.forward_kinematics(qk)[:2] - pose[:2])
            T = W @ np.linalg.inv(arm.jacobian(qk)).T  # W J^-T
            M += T @ arm.mass_matrix(qk) @ T.T
            Gam[:, 3 * k : 3 * k + 3] = T
        self._B[3:6, :] = np.linalg.solve(M, Gam)
        return self._A, self._B

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray:
        q = state[0:6]
        qd = state[6:12]
        A, B = self.sdc(q)
        P = self._P = self.hold.guard(lambda: self.solver.solve(A, B, self.Q, self.R), self._P)
        self._diag["riccati_held"][0] = self.hold.held
        pose, rate = self.object_state(q, qd)
        pose_d, rate_d = self.object_state(reference.position, reference.velocity)
        e = np.concatenate([pose - pose_d, rate - rate_d])
        e[2] = np.arctan2(np.sin(e[2]), np.cos(e[2]))
        self._diag["object_error"][:] = e[0:3]
        u = -(self.Rinv @ (B.T @ (P @ e)))
        if self.compensation is not None:
            u = u + self.compensation(t, state, reference)
        return u
