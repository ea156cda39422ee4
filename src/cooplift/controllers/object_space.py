"""SDRE control of two arms in object coordinates (cooplift's own policy, not in Paper B).

The state is the pose of the held object and its rate, ``z = [x_o, y_o, phi_o,
xd_o, yd_o, phid_o]``; the inputs are the six joint torques.  For a rigid grasp
(closed chain, models.md §6 mode C) the object obeys::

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

from cooplift.controllers import _object_kernels as OK
from cooplift.controllers.robust_sdre import ArmKernelLaw, ArmRiccati
from cooplift.controllers.sdre import RiccatiGainHold, check_weight
from cooplift.errors import ConfigError
from cooplift.plants.dual_arm import arm_major_index
from cooplift.protocols import FloatArray, KernelSpec, Reference

__all__ = ["ObjectSpaceSDRE"]

TermFunction = Callable[[float, FloatArray, Reference], FloatArray]


class ObjectSpaceSDRE(ArmKernelLaw):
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
    ``diagnostics``: ``object_error`` (pose error, 3) and ``riccati_held``.  The law is
    the kernel :func:`cooplift.controllers._object_kernels.object_update`, which
    :meth:`update` calls and the composed compiled loop runs (:meth:`compiled`); its
    Riccati equation is one 6x6 block of :class:`~cooplift.controllers.robust_sdre.ArmRiccati`
    (warm step in the kernel, the cold path and the gain hold in Python).
    """

    _kernel = staticmethod(OK.object_update)
    _slot = "cooplift.controllers._object_kernels:object_update"
    _c_comp = OK.C_COMP

    def __init__(
        self, model, Q, R, *, compensation: TermFunction | None = None, riccati_hold_steps: int = 0
    ) -> None:
        if model.obj is None:
            raise ConfigError("object", "an object for object-space control")
        self.model = model
        self.arms = list(model.arms)
        self.Q = check_weight("controller.Q", Q, 6, definite=False)
        self.R = check_weight("controller.R", R, 6, definite=True)
        self.Rinv = np.linalg.inv(self.R)
        self._riccati = self.riccati = ArmRiccati(1, 6, 6, "independent")
        self.hold = RiccatiGainHold(riccati_hold_steps)
        f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        pn = f(np.stack([a.kernel_params for a in self.arms]))
        self._cfg = np.zeros(OK.N_CFG)
        self._params = (
            arm_major_index(2),
            pn,
            f(model.obj.packed(self.arms[0].params.gravity)),
            f(self.Q[None]),
            f(self.R[None]),
            f(self.Rinv),
            self.riccati.cols,
            self._cfg,
            (),
        )
        self.compensation = compensation
        z = np.zeros
        self._flat = z(4)
        self._state = (
            *self.riccati.kernel_state(),
            z((1, 6, 6)),
            z((1, 6, 6)),
            z(12),
            z(12),
            z((OK.N_WV, 3)),
            z((OK.N_WM, 3, 3)),
            z(6),
        )
        self._diag = {"object_error": self._flat[0:3], "riccati_held": self._flat[3:4]}

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]:
        return self._diag

    def _work(self):
        st = self._state
        return st[-7], st[-6], st[-3], st[-2]  # Ak, Bk, wv, wm

    def object_state(self, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Object pose and rate ``(x, y, phi)``, ``(xd, yd, phid)`` from both arms' joints."""
        xa = np.concatenate([q[0:3], qd[0:3], q[3:6], qd[3:6]]).astype(float)
        pose, rate = np.empty(3), np.empty(3)
        _, _, wv, wm = self._work()
        OK.object_state(xa, self._params[1], self._params[2], pose, rate, wv, wm)
        return pose, rate

    def sdc(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(A, B)`` of the object model at joint angles ``q`` (6,)."""
        q = np.asarray(q, float)
        xa = np.concatenate([q[0:3], np.zeros(3), q[3:6], np.zeros(3)])
        A, B = np.empty((6, 6)), np.empty((6, 6))
        _, _, wv, wm = self._work()
        OK.object_sdc(xa, self._params[1], self._params[2], A, B, wv, wm)
        return A, B

    def design(self, state: FloatArray) -> list[FloatArray]:
        """The step's Riccati solution at ``state`` by a replaced solver, under the hold."""
        Ak, Bk, _, _ = self._work()
        Ak[0], Bk[0] = self.sdc(np.asarray(state, float)[0:6])
        return self._solve_held(Ak, Bk, self._params[3], self._params[4])

    def compiled(self) -> KernelSpec | None:
        """The slot :func:`~cooplift.controllers._object_kernels.object_update` on this
        controller's records; cold Riccati solves and the gain hold run in Python
        (:meth:`ArmRiccati.serve`)."""
        return self._spec(self._params, {k: v.size for k, v in self._diag.items()})
