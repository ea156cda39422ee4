"""Compiled kernel of the arms' compensation term on a shared object (SPEC §5 eq. 32).

:class:`cooplift.controllers.compensation.DualArmCompensation` calls
:func:`dual_compensation`, and so do the dual-arm controller kernels
(:mod:`cooplift.controllers._robust_kernels`, :mod:`cooplift.controllers._miss_kernels`),
so the law exists once.  Per arm it is the single arm's
:func:`~cooplift.controllers._sdre_kernels.arm_compensation` minus ``J^T f_e``.
"""

from __future__ import annotations

from numba import njit

from cooplift import _kernelcache
from cooplift.controllers import _sdre_kernels as SK
from cooplift.plants import _arm_kernels as K
from cooplift.plants import dual_arm as DA

#: Named layout of the ``flags`` record (the first two are
#: :mod:`~cooplift.controllers._sdre_kernels`' ``FLAG_FRICTION``, ``FLAG_FEEDFORWARD``).
FLAG_FRICTION, FLAG_FEEDFORWARD, FLAG_SHARE_INERTIA, FLAG_SHARES = 0, 1, 2, 3
N_FLAGS = 4


@njit(cache=True)
def dual_compensation(xa, q_r, qd_r, qdd_r, out, pn, ob, flags, fsh, xd, ao, ws3, wv, D, Cm, dD,
                      J, t3, t4):  # fmt: skip  # pragma: no cover - compiled
    """``u_add`` (3 per arm) into ``out`` at the arm-major state ``xa``.

    ``pn`` (n_arms, N_PARAMS) the nominal arms, ``ob`` the packed object.  With
    ``flags[FLAG_SHARES]`` (two arms holding an object, of any mass) the
    shares ``fsh`` (n_arms, 3) are the minimum-effort split of the object
    wrench on the desired motion; otherwise ``fsh`` is used as given (zeros,
    or shares the caller computed).  The rest are workspaces.
    """
    n = pn.shape[0]
    if flags[FLAG_SHARES] != 0.0:
        for k in range(2):
            for j in range(3):
                xd[6 * k + j] = q_r[3 * k + j]
                xd[6 * k + 3 + j] = qd_r[3 * k + j]
        DA.desired_loads(pn[0], pn[1], ob, xd, qdd_r, flags[FLAG_SHARE_INERTIA] != 0.0, ao, fsh,
                         ws3, wv)  # fmt: skip
    for k in range(n):
        p = pn[k]
        o = 6 * k
        SK.arm_compensation(p, xa[o : o + 6], qd_r[3 * k : 3 * k + 3], qdd_r[3 * k : 3 * k + 3],
                            flags, D, Cm, dD, t4, t3)  # fmt: skip
        K.jacobian(p, xa[o : o + 3], J)
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += J[m, j] * fsh[k, m]
            out[3 * k + j] = t3[j] - acc


_kernelcache.refresh(globals())
