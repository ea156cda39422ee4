"""A geometric PD law for the quadrotor team as one kernel, a cooplift plugin (docs/extending.md).

The team carries its payload as one rigid body (state ``[p, v, q, w]``: composite
centre of mass, velocity, attitude quaternion ``(w, x, y, z)``, body rates).  The
law is the textbook geometric tracking controller on SE(3) (Lee, Leok and
McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)", CDC 2010)
with frozen gains:

* position: ``a = a_d + Kp (p_d - p) + Kv (v_d - v) + g e3`` (tilt limited), the
  team's force ``f = m a``, its thrust ``F = f . R e3``;
* attitude: the desired frame from ``f`` and the reference yaw, the errors
  ``e_R = vee(Rd' R - R' Rd) / 2`` and ``e_w = w - R' Rd w_d``, and the torque
  ``tau = I (-kR e_R - kw e_w) + w x I w``;
* the wrench ``(F, tau)`` split over the vehicles by the team's weighted
  Moore-Penrose allocation (:class:`cooplift.allocation.Allocator`), each vehicle
  turning its share into signed rotor speeds (``cooplift.allocation.kernels``).

The reference is the payload centre's pose ``(x, y, z, psi)``; the law shifts it
to the composite centre of mass with the nominal offset.
:class:`cooplift.plugins.KernelController` derives the Python ``update`` from the
kernel and offers it to the compiled engine.

``[controller] type = "quad_geometric:quad_geometric"`` (this folder on ``PYTHONPATH``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

from cooplift.allocation import Allocator
from cooplift.allocation import kernels as alloc_kernels
from cooplift.plants import quad_kernels
from cooplift.plugins import KernelController


class GeometricGains(BaseModel):
    """``[controller.params]``: per-axis gains (accelerations per unit error)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    kp: list[float] = Field([4.0, 4.0, 6.0], min_length=3, max_length=3)  # 1/s^2
    kv: list[float] = Field([3.6, 3.6, 4.4], min_length=3, max_length=3)  # 1/s
    kr: list[float] = Field([36.0, 36.0, 9.0], min_length=3, max_length=3)  # 1/s^2
    kw: list[float] = Field([10.8, 10.8, 5.4], min_length=3, max_length=3)  # 1/s
    max_tilt: float = Field(0.6, gt=0.0, lt=1.5)  # rad


@njit(cache=True)
def quad_geometric_update(
    t, x, q_r, qd_r, qdd_r, u, diag, team, inertia, com, op, ginv, kp, kv, kr, kw, R, w
):
    """The standard controller slot, then the records it reads, by name.

    ``team = [mass, g, tan(max_tilt)]``; ``R`` (2, 3, 3) and ``w`` (24,) are workspaces.
    """
    m, g, tan_tilt = team[0], team[1], team[2]
    Rb, Rd = R[0], R[1]
    quad_kernels.rotation(x[6:10], Rb)
    a, b1, b2, b3 = w[0:3], w[3:6], w[6:9], w[9:12]
    er, ew, iw, wrench = w[12:15], w[15:18], w[18:21], w[21:25]
    # --- position: the commanded acceleration of the centre of mass
    for j in range(3):
        pd = q_r[j] + Rb[j, 0] * com[0] + Rb[j, 1] * com[1] + Rb[j, 2] * com[2]
        a[j] = qdd_r[j] + kp[j] * (pd - x[j]) + kv[j] * (qd_r[j] - x[3 + j])
    a[2] = max(a[2] + g, 0.1 * g)
    lateral = math.sqrt(a[0] * a[0] + a[1] * a[1])
    if lateral > tan_tilt * a[2]:
        s = tan_tilt * a[2] / lateral
        a[0] *= s
        a[1] *= s
    # --- thrust along the body axis, desired frame from the force and the yaw
    na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    wrench[0] = m * (a[0] * Rb[0, 2] + a[1] * Rb[1, 2] + a[2] * Rb[2, 2])
    for j in range(3):
        b3[j] = a[j] / na
    c, s = math.cos(q_r[3]), math.sin(q_r[3])
    b2[0] = -b3[2] * s  # b3 x (cos psi, sin psi, 0)
    b2[1] = b3[2] * c
    b2[2] = b3[0] * s - b3[1] * c
    n2 = math.sqrt(b2[0] * b2[0] + b2[1] * b2[1] + b2[2] * b2[2])
    for j in range(3):
        b2[j] /= n2
    b1[0] = b2[1] * b3[2] - b2[2] * b3[1]
    b1[1] = b2[2] * b3[0] - b2[0] * b3[2]
    b1[2] = b2[0] * b3[1] - b2[1] * b3[0]
    for j in range(3):
        Rd[j, 0], Rd[j, 1], Rd[j, 2] = b1[j], b2[j], b3[j]
    # --- attitude errors: e_R = vee(Rd' R - R' Rd) / 2, e_w = w - R' Rd (0, 0, psi_dot)
    for a_ in range(3):  # vee of the skew matrix: its entries (2, 1), (0, 2), (1, 0)
        i, k = (a_ + 2) % 3, (a_ + 1) % 3
        e = 0.0
        for j in range(3):
            e += Rd[j, i] * Rb[j, k] - Rb[j, i] * Rd[j, k]
        er[a_] = 0.5 * e
    for i in range(3):
        wd = 0.0
        for j in range(3):
            wd += Rb[j, i] * Rd[j, 2]
        ew[i] = x[10 + i] - wd * qd_r[3]
    # --- torque: I (-kR e_R - kw e_w) + w x I w
    for i in range(3):
        iw[i] = inertia[i, 0] * x[10] + inertia[i, 1] * x[11] + inertia[i, 2] * x[12]
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += inertia[i, j] * (-kr[j] * er[j] - kw[j] * ew[j])
        wrench[1 + i] = acc
    wrench[1] += x[11] * iw[2] - x[12] * iw[1]
    wrench[2] += x[12] * iw[0] - x[10] * iw[2]
    wrench[3] += x[10] * iw[1] - x[11] * iw[0]
    # --- every vehicle's share of the wrench, as its signed rotor speeds
    share, speeds = w[25:29], w[29:33]
    for q in range(op.shape[0] // 4):
        alloc_kernels.rotor_speeds(op, ginv, q, wrench, share, speeds)
        for j in range(4):
            u[4 * q + j] = speeds[j]
    for j in range(4):
        diag[j] = wrench[j]
    for j in range(3):
        diag[4 + j] = er[j]
    return 0


def quad_geometric(context, params: GeometricGains) -> KernelController:
    """Factory: ``context.model`` is the nominal :class:`~cooplift.plants.quad_team.TeamParams`."""
    team = context.model
    gammas = np.array([q.gamma for q in team.quadrotors])
    alloc = Allocator(team.positions, team.yaws, gammas)
    return KernelController(
        quad_geometric_update,
        4 * team.n,
        params={
            "team": np.array([team.mass, team.gravity, math.tan(params.max_tilt)]),
            "inertia": np.ascontiguousarray(team.inertia, dtype=float),
            "com": np.ascontiguousarray(team.com_offset, dtype=float),
            "op": alloc.operator,
            "ginv": alloc.gamma_inv,
            "kp": np.asarray(params.kp, float),
            "kv": np.asarray(params.kv, float),
            "kr": np.asarray(params.kr, float),
            "kw": np.asarray(params.kw, float),
        },
        state={"R": np.zeros((2, 3, 3)), "w": np.zeros(33)},
        diagnostics={"wrench_cmd": 4, "attitude_error": 3},
    )
