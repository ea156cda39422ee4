"""A PD-plus-gravity arm controller, as a cooplift plugin (see docs/extending.md).

``u = G(q) + Kp (q_d - q) + Kd (qd_d - qd)`` with the controller's nominal arm
model for the gravity torque ``G``.  Two forms of the same law:

- :class:`PDGravity`, a plain Python class (runs on the Python loop; with
  ``sim.engine = "compiled"`` cooplift refuses it, naming it);
- the kernel :func:`pd_gravity_update` with the standard controller signature,
  its records (``arm``, ``kp``, ``kd``, the workspace ``g``) named by its own
  parameters; :class:`cooplift.plugins.KernelController` derives the Python
  ``update`` from it and offers it through ``compiled()``, so ``sim.engine =
  "auto"`` runs it on the compiled engine.

Scenario files name the factories: ``type = "pd_gravity:python_controller"``
or ``"pd_gravity:kernel_controller"`` (this folder must be on ``PYTHONPATH``).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

from cooplift.plants import arm_kernels
from cooplift.plugins import KernelController


class PDGains(BaseModel):
    """``[controller.params]`` of both factories (validated by cooplift)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    kp: list[float] = Field([900.0, 600.0, 150.0], min_length=3, max_length=3)
    kd: list[float] = Field([90.0, 60.0, 15.0], min_length=3, max_length=3)


class PDGravity:
    """PD plus gravity compensation, in NumPy."""

    def __init__(self, arm, kp, kd) -> None:
        self.arm = arm  # cooplift.plants.arm.PlanarArm (the nominal model)
        self.kp = np.asarray(kp, float)
        self.kd = np.asarray(kd, float)

    def update(self, t, state, reference):
        q, qd = state[:3], state[3:]
        return (
            self.arm.gravity(q)
            + self.kp * (reference.position - q)
            + self.kd * (reference.velocity - qd)
        )


def python_controller(context, params: PDGains) -> PDGravity:
    """Factory: ``context.model`` is the nominal arm (see cooplift.plugins.BuildContext)."""
    return PDGravity(context.model, params.kp, params.kd)


# -- the kernel form: one kernel, its named records, a factory --------------------------
@njit(cache=True)
def pd_gravity_update(t, x, q_r, qd_r, qdd_r, u, diag, arm, kp, kd, g):
    """The standard controller slot, then the records it reads, by name."""
    arm_kernels.gravity(arm, x[:3], g)
    for j in range(3):
        u[j] = g[j] + kp[j] * (q_r[j] - x[j]) + kd[j] * (qd_r[j] - x[3 + j])
    return 0


def kernel_controller(context, params: PDGains) -> KernelController:
    """Factory of the kernel form (``update`` and ``compiled()`` come from the kernel)."""
    return KernelController(
        pd_gravity_update,
        3,
        params={
            "arm": context.model.kernel_params,
            "kp": np.asarray(params.kp, float),
            "kd": np.asarray(params.kd, float),
        },
        state={"g": np.zeros(3)},
    )
