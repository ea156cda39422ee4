"""A dual-arm PD-plus-gravity controller as one kernel, a cooplift plugin (see docs/extending.md).

Each arm gets ``u_i = G_i(q_i) + Kp (q_d,i - q_i) + Kd (qd_d,i - qd_i)`` with its
own nominal gravity torque ``G_i`` (the object's weight is left to the PD terms).
The state of a ``dual_arm`` scenario is ``[qL, qR, qdL, qdR]``, its reference the
six joint angles ``[qL_d, qR_d]`` and the input the six joint torques.  The law
is one kernel over named records; :class:`cooplift.plugins.KernelController`
derives the Python ``update`` from it and offers it to the compiled engine.

``[controller] type = "dual_pd:dual_pd"`` (this folder on ``PYTHONPATH``).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

from cooplift.plants import arm_kernels
from cooplift.plugins import KernelController


class DualPDGains(BaseModel):
    """``[controller.params]``: the gains of each arm's joints."""

    model_config = ConfigDict(extra="forbid", strict=True)

    kp: list[float] = Field([900.0, 600.0, 150.0], min_length=3, max_length=3)
    kd: list[float] = Field([90.0, 60.0, 15.0], min_length=3, max_length=3)


@njit(cache=True)
def dual_pd_update(t, x, q_r, qd_r, qdd_r, u, diag, left, right, kp, kd, g):
    """The standard controller slot, then the records it reads, by name."""
    for arm in range(2):
        o = 3 * arm
        arm_kernels.gravity(left if arm == 0 else right, x[o : o + 3], g)
        for j in range(3):
            u[o + j] = g[j] + kp[j] * (q_r[o + j] - x[o + j]) + kd[j] * (qd_r[o + j] - x[6 + o + j])
    return 0


def dual_pd(context, params: DualPDGains) -> KernelController:
    """Factory: ``context.model`` is the nominal :class:`~cooplift.plants.dual_arm.DualArm`."""
    return KernelController(
        dual_pd_update,
        6,
        params={
            "left": context.model.left.kernel_params,
            "right": context.model.right.kernel_params,
            "kp": np.asarray(params.kp, float),
            "kd": np.asarray(params.kd, float),
        },
        state={"g": np.zeros(3)},
    )
