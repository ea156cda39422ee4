"""Two 3-link planar arms and one rigid object (Paper B §3, models.md §6).

State packing (defined here, once: :func:`arm_major_index`).  The plant state
is the paper's (Paper B eqs. 34-35), positions first::

    x = [qL1, qL2, qL3, qR1, qR2, qR3,  qdL1, qdL2, qdL3, qdR1, qdR2, qdR3]
    u = [uL1, uL2, uL3, uR1, uR2, uR3]

The compiled kernels and the controllers work *arm-major*,
``[qL, qdL, qR, qdR]`` = ``x[TO_ARM_MAJOR]``, where each arm's 6-state SDC
block is contiguous; ``FROM_ARM_MAJOR`` turns it back.  The overall SDC model
is block diagonal with arm ``k`` owning states ``{3k..3k+2, 6+3k..6+3k+2}``
and inputs ``3k..3k+2``.

Three plant modes (:class:`DualArmPlant`):

``"independent"``
    Paper B Case 1: no shared object; each arm carries its own point mass,
    folded into link 3 by :class:`~cooplift.plants.arm.ArmParams` ``payload``.
``"sharing"``
    models.md §6 mode P (the paper's load-sharing model, default for Case 2): the
    object's wrench ``f_e = -[m_o (a_o + g); I_o phi_dd]`` is split between
    the arms by the minimum-effort distribution (:func:`min_effort_split`)
    and each arm is loaded with its share.  By default ``tau_k = C qd + G + b``
    in the split and the object's inertia is resolved implicitly (one 6x6
    linear solve, :func:`sharing_derivative`; ``a_o`` is the split-weighted
    average of the object accelerations the two grasps imply).  With ``share_inertia=True``
    the split uses Paper B's literal reading, ``tau_k = D qdd + h`` with the
    accelerations of the previous control step (stored by the actuate slot,
    :func:`plant_actuate`, on both engines); that one-step lag makes the arms'
    relative-wrench mode an integrator and the loop unstable (see
    ``docs/paper_b.md``), so it is kept only as an option.
``"closed"``
    models.md §6 mode C: the exact closed kinematic chain; the object's
    acceleration solves the reduced equation of models.md §6 and both arms follow it.
    :meth:`DualArmPlant.monitor` logs the grasp constraint violation.

The per-arm numerical work is in the compiled kernels of
:mod:`cooplift.plants._arm_kernels`; the two-arm kernels below call them and
are compiled with ``cache=True`` too.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from cooplift._linalg import gauss_solve
from cooplift.errors import ConfigError
from cooplift.plants import _arm_kernels as K
from cooplift.plants.arm import ArmParams, PlanarArm, arm_jacobians, friction_linearised
from cooplift.protocols import FloatArray, KernelSpec

__all__ = [
    "FROM_ARM_MAJOR",
    "INPUT_SLICES",
    "TO_ARM_MAJOR",
    "DualArm",
    "DualArmPlant",
    "ObjectParams",
    "PlantMode",
    "arm_major_index",
    "grasp_transport",
    "grasp_transport_into",
    "min_effort_split",
    "object_pose",
    "workspace",
]

PlantMode = Literal["independent", "sharing", "closed"]


def arm_major_index(n_arms: int) -> np.ndarray:
    """Index ``i`` with ``x[i] = [q_1, qd_1, q_2, qd_2, ...]`` for ``x = [q_1.., qd_1..]``."""
    idx: list[int] = []
    for k in range(n_arms):
        idx += [3 * k + j for j in range(3)] + [3 * n_arms + 3 * k + j for j in range(3)]
    return np.array(idx, dtype=np.int64)


#: Plant state (positions first) -> arm-major ``[qL, qdL, qR, qdR]``.
TO_ARM_MAJOR = arm_major_index(2)
#: Arm-major -> plant state.
FROM_ARM_MAJOR = np.argsort(TO_ARM_MAJOR)
#: Input slice of each arm in the 6-input vector.
INPUT_SLICES = (slice(0, 3), slice(3, 6))


@dataclass(frozen=True)
class ObjectParams:
    """A rigid bar held by both end effectors (models.md §6 placeholders, [P]).

    Attributes
    ----------
    mass
        Object mass ``m_o`` [kg] (Paper B: 5.3 kg).
    width
        Distance between the two grasp points [m]; the grasps sit at
        ``(-width/2, 0)`` (left) and ``(+width/2, 0)`` (right) in the object frame.
    inertia
        Centroidal moment of inertia ``I_o`` [kg m^2]; ``None`` means a slender
        uniform bar, ``m_o width^2 / 12``.
    grasp_angles
        End-effector orientation relative to the object frame at each grasp
        (left, right) [rad]; placeholder ``(0, pi)``, the arms face each other.
    """

    mass: float = 5.3
    width: float = 0.2
    inertia: float | None = None
    grasp_angles: tuple[float, float] = (0.0, math.pi)

    def __post_init__(self) -> None:
        for name in ("mass", "width"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"object.{name}", "a non-negative finite number", v)
            object.__setattr__(self, name, v)
        if self.inertia is not None:
            v = float(self.inertia)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError("object.inertia", "a non-negative number (kg m^2)", v)
            object.__setattr__(self, "inertia", v)
        ga = tuple(float(a) for a in self.grasp_angles)
        if len(ga) != 2 or not all(math.isfinite(a) for a in ga):
            raise ConfigError("object.grasp_angles", "two finite angles (rad)", self.grasp_angles)
        object.__setattr__(self, "grasp_angles", ga)

    @property
    def centroidal_inertia(self) -> float:
        """``I_o`` actually used [kg m^2]."""
        return self.inertia if self.inertia is not None else self.mass * self.width**2 / 12.0

    @property
    def grasp_offsets(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Grasp points in the object frame (left, right) [m]."""
        h = 0.5 * self.width
        return (-h, 0.0), (h, 0.0)

    def packed(self, gravity: float) -> np.ndarray:
        """``[m_o, I_o, rLx, rLy, rRx, rRy, gL, gR, g]`` for the kernels."""
        (lx, ly), (rx, ry) = self.grasp_offsets
        return np.array(
            [self.mass, self.centroidal_inertia, lx, ly, rx, ry, *self.grasp_angles, gravity]
        )


# ----------------------------------------------------------------------------- split
def grasp_transport(r) -> FloatArray:
    """``W = [[1, 0, 0], [0, 1, 0], [-r_y, r_x, 1]]``: grasp-point wrench -> object-COM wrench."""
    return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-float(r[1]), float(r[0]), 1.0]])


def min_effort_split(jacobians, transports, taus, f_e) -> list[FloatArray]:
    """Minimum-total-effort split of an object wrench between arms (models.md §6, eqs. 26-27).

    Minimises ``sum_k ||u_k||^2`` with ``u_k = tau_k - J_k^T f_k`` subject to
    ``sum_k W_k f_k = f_e``.

    Parameters
    ----------
    jacobians
        Planar Jacobians ``J_k`` (3x3, invertible).
    transports
        ``W_k`` of :func:`grasp_transport` (identity when every wrench refers
        to one point).
    taus
        Joint torques ``tau_k = D_k qdd_k + C_k qd_k + G_k + b_k`` each arm
        needs for its own motion [N m].
    f_e
        Object wrench referred to the object COM ``(f_x, f_y, m_z)`` [N, N m],
        e.g. ``-[m_o (a_o + g); I_o phi_dd]``.

    Returns
    -------
    list of ndarray
        ``f_k``, the wrench of the object on end effector ``k`` at its grasp point.
    """
    Jt = [np.linalg.solve(W.T, J) for J, W in zip(jacobians, transports)]  # W^-T J
    Jti = [np.linalg.inv(j.T) for j in Jt]  # (J~^T)^-1
    F_tau = [ji @ t for ji, t in zip(Jti, taus)]
    S = [ji @ ji.T for ji in Jti]
    Omega = np.linalg.inv(sum(S))
    rest = np.asarray(f_e, float) - sum(F_tau)
    F = [ft + s @ (Omega @ rest) for ft, s in zip(F_tau, S)]
    return [np.linalg.solve(W, f) for W, f in zip(transports, F)]


# ----------------------------------------------------------------------------- kernels
@njit(cache=True, inline="always")
def _mv(A, x, out):
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += A[i, j] * x[j]
        out[i] = acc


@njit(cache=True, inline="always")
def _mtv(A, x, out):
    for i in range(3):
        acc = 0.0
        for j in range(3):
            acc += A[j, i] * x[j]
        out[i] = acc


@njit(cache=True, inline="always")
def _arm_terms(p, q, qd, D, Dinv, C, dD, J, Jinv, h, jdqd, tmp):
    """D, D^-1, J, J^-1, h = C qd + G + b and Jdot qd of one arm at (q, qd) (``K.arm_terms``);
    returns det J."""
    return K.arm_terms(p, q, qd, D, Dinv, C, J, Jinv, h, jdqd)


@njit(cache=True, inline="always")
def object_pose(pL, pR, ob, x, pose, rL, rR, tmp):
    """Object pose ``(x, y, phi)`` (mean of the two grasp estimates), world grasp offsets.

    Returns the rates ``(phi_dot)`` and fills ``pose``, ``rL``, ``rR``.
    """
    K.forward_kinematics(pL, x[0:3], tmp[0])
    K.forward_kinematics(pR, x[6:9], tmp[1])
    phiL = tmp[0, 2] - ob[6]
    phiR = tmp[1, 2] - ob[7]
    d = math.atan2(math.sin(phiR - phiL), math.cos(phiR - phiL))
    phi = phiL + 0.5 * d
    c, s = math.cos(phi), math.sin(phi)
    oLx = tmp[0, 0] - (c * ob[2] - s * ob[3])
    oLy = tmp[0, 1] - (s * ob[2] + c * ob[3])
    oRx = tmp[1, 0] - (c * ob[4] - s * ob[5])
    oRy = tmp[1, 1] - (s * ob[4] + c * ob[5])
    pose[0] = 0.5 * (oLx + oRx)
    pose[1] = 0.5 * (oLy + oRy)
    pose[2] = phi
    rL[0] = tmp[0, 0] - pose[0]
    rL[1] = tmp[0, 1] - pose[1]
    rR[0] = tmp[1, 0] - pose[0]
    rR[1] = tmp[1, 1] - pose[1]
    return 0.5 * (x[3] + x[4] + x[5] + x[9] + x[10] + x[11])


@njit(cache=True, inline="always")
def grasp_transport_into(r, W):
    """:func:`grasp_transport` of the offset ``r`` (2,) into ``W`` (3, 3), compiled."""
    for i in range(3):
        for j in range(3):
            W[i, j] = 1.0 if i == j else 0.0
    W[2, 0] = -r[1]
    W[2, 1] = r[0]


@njit(cache=True)
def closed_chain_derivative(pL, pR, ob, x, u, xdot, ws3, wv):
    """``xdot`` of the exact closed chain (models.md §6 mode C); returns min |det J|.

    ``ws3`` is a (27, 3, 3) and ``wv`` a (24, 3) float workspace (:func:`workspace`).
    """
    pose = wv[0]
    rL = wv[1]
    rR = wv[2]
    w = object_pose(pL, pR, ob, x, pose, rL, rR, ws3[22])
    Mt = ws3[0]
    rhs = wv[3]
    for i in range(3):
        for j in range(3):
            Mt[i, j] = 0.0
        rhs[i] = 0.0
    Mt[0, 0] = ob[0]
    Mt[1, 1] = ob[0]
    Mt[2, 2] = ob[1]
    rhs[1] = -ob[0] * ob[8]
    detmin = 1e300
    for k in range(2):
        p = pL if k == 0 else pR
        o = 6 * k
        D = ws3[1 + 8 * k]
        Dinv = ws3[2 + 8 * k]
        C = ws3[3 + 8 * k]
        J = ws3[4 + 8 * k]
        Jinv = ws3[5 + 8 * k]
        W = ws3[6 + 8 * k]
        dD = ws3[19:22]
        h = wv[4 + 8 * k]
        jd = wv[5 + 8 * k]
        ck = wv[6 + 8 * k]
        a = wv[7 + 8 * k]
        b = wv[8 + 8 * k]
        cc = wv[9 + 8 * k]
        tmp = ws3[17 + k]
        det = _arm_terms(p, x[o : o + 3], x[o + 3 : o + 6], D, Dinv, C, dD, J, Jinv, h, jd, tmp)
        detmin = min(detmin, abs(det))
        r = rL if k == 0 else rR
        grasp_transport_into(r, W)
        ck[0] = -w * w * r[0]
        ck[1] = -w * w * r[1]
        ck[2] = 0.0
        _grasp_map(ws3, 6 + 8 * k, 5 + 8 * k, 17 + k)  # T = W J^-T, stored in tmp
        # E = D J^-1 W^T ; Mt += T E ; rhs -= T (D J^-1 (c - Jd qd) + h - u)
        for i in range(3):
            a[i] = ck[i] - jd[i]
        _mv(Jinv, a, b)
        _mv(D, b, a)
        for i in range(3):
            cc[i] = a[i] + h[i] - u[3 * k + i]
        _mv(tmp, cc, a)
        for i in range(3):
            rhs[i] -= a[i]
        # Mt += T D J^-1 W^T
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for m in range(3):
                    for n in range(3):
                        # (D J^-1 W^T)[m, j] = sum_n (D J^-1)[m, n] W[j, n]
                        dj = 0.0
                        for s in range(3):
                            dj += D[m, s] * Jinv[s, n]
                        acc += tmp[i, m] * dj * W[j, n]
                Mt[i, j] += acc
    Mi = ws3[22]
    K.inv3(Mt, Mi)
    qdd_o = wv[20]
    _mv(Mi, rhs, qdd_o)
    for k in range(2):
        o = 6 * k
        Jinv = ws3[5 + 8 * k]
        W = ws3[6 + 8 * k]
        jd = wv[5 + 8 * k]
        ck = wv[6 + 8 * k]
        a = wv[7 + 8 * k]
        b = wv[8 + 8 * k]
        _mtv(W, qdd_o, a)
        for i in range(3):
            a[i] += ck[i] - jd[i]
        _mv(Jinv, a, b)
        for i in range(3):
            xdot[o + i] = x[o + 3 + i]
            xdot[o + 3 + i] = b[i]
    return detmin


@njit(cache=True)
def sharing_loads(pL, pR, ob, x, qdd_lag, qdd_o_lag, use_inertia, f_out, ws3, wv):
    """Minimum-effort shares ``f_k`` (grasp-point wrenches, (2, 3)) on the lagged accelerations.

    ``tau_k = D_k qdd_k^lag + h_k`` (without the ``D qdd`` term if
    ``use_inertia`` is False), ``f_e = -[m_o (a_o^lag + g); I_o phi_dd^lag]``.
    """
    _loads_arms(pL, pR, ob, x, qdd_lag, use_inertia, ws3, wv)
    _loads_split(ob, qdd_o_lag, f_out, ws3, wv)


@njit(cache=True)
def desired_loads(pL, pR, ob, x, qdd, use_inertia, ao, f_out, ws3, wv):
    """:func:`sharing_loads` on a motion ``(x, qdd)`` with the object acceleration it implies.

    The same as :func:`object_acceleration` into ``ao`` followed by
    :func:`sharing_loads` with ``qdd_o_lag = ao`` (bit for bit), with the
    object pose and each arm's Jacobian terms evaluated once.
    """
    w = _loads_arms(pL, pR, ob, x, qdd, use_inertia, ws3, wv)
    for i in range(3):
        ao[i] = 0.0
    for k in range(2):
        _grasp_acceleration(
            ws3[4 + 8 * k], qdd[3 * k : 3 * k + 3], wv[5 + 8 * k], wv[1 + k], w, wv[9 + 8 * k], ao
        )
    _loads_split(ob, ao, f_out, ws3, wv)


@njit(cache=True, inline="always")
def _loads_arms(pL, pR, ob, x, qdd, use_inertia, ws3, wv):
    """The per-arm part of :func:`sharing_loads`: ``F~_k = T_k tau_k``; returns ``phi_dot``."""
    pose = wv[0]
    rL = wv[1]
    rR = wv[2]
    w = object_pose(pL, pR, ob, x, pose, rL, rR, ws3[22])
    Ssum = ws3[0]
    for i in range(3):
        for j in range(3):
            Ssum[i, j] = 0.0
    for k in range(2):
        p = pL if k == 0 else pR
        o = 6 * k
        D = ws3[1 + 8 * k]
        C = ws3[3 + 8 * k]
        J = ws3[4 + 8 * k]
        Jinv = ws3[5 + 8 * k]
        W = ws3[6 + 8 * k]
        T = ws3[7 + 8 * k]  # W J^-T
        h = wv[4 + 8 * k]
        jd = wv[5 + 8 * k]
        tau = wv[6 + 8 * k]
        Ft = wv[7 + 8 * k]
        # D^-1 (slot 2) is not used here; D only with the inertia term
        K.arm_terms(p, x[o : o + 3], x[o + 3 : o + 6], D, ws3[2 + 8 * k], C, J, Jinv, h, jd)
        grasp_transport_into(rL if k == 0 else rR, W)
        _share_terms(ws3, 8 * k)
        for i in range(3):
            acc = h[i]
            if use_inertia:
                for j in range(3):
                    acc += D[i, j] * qdd[3 * k + j]
            tau[i] = acc
        _mv(T, tau, Ft)
    return w


@njit(cache=True, inline="always")
def _loads_split(ob, qdd_o, f_out, ws3, wv):
    """The split of :func:`sharing_loads` once every arm's ``F~_k`` is known."""
    rest = wv[3]
    rest[0] = -ob[0] * qdd_o[0]
    rest[1] = -ob[0] * (qdd_o[1] + ob[8])
    rest[2] = -ob[1] * qdd_o[2]
    for k in range(2):
        Ft = wv[7 + 8 * k]
        for i in range(3):
            rest[i] -= Ft[i]
    Om = ws3[22]
    K.inv3(ws3[0], Om)
    lam = wv[20]
    _mv(Om, rest, lam)
    for k in range(2):
        S = ws3[8 + 8 * k]
        W = ws3[6 + 8 * k]
        Ft = wv[7 + 8 * k]
        a = wv[21]
        _mv(S, lam, a)
        for i in range(3):
            a[i] += Ft[i]
        # f_k = W^-1 F_k : W^-1 = [[1,0,0],[0,1,0],[r_y, -r_x, 1]]
        f_out[k, 0] = a[0]
        f_out[k, 1] = a[1]
        f_out[k, 2] = a[2] + W[2, 0] * a[0] * -1.0 + W[2, 1] * a[1] * -1.0


@njit(cache=True, inline="always")
def _grasp_acceleration(J, qdd, jd, r, w, a, out):
    """``out += 0.5 a_o(grasp)``: the object acceleration grasp ``r`` implies (``a`` scratch).

    ``a = J qdd + Jdot qd`` is the grasp's acceleration, ``a_grasp = a_o + phidd x r - w^2 r``.
    """
    _mv(J, qdd, a)
    for i in range(3):
        a[i] += jd[i]
    out[0] += 0.5 * (a[0] + a[2] * r[1] + w * w * r[0])
    out[1] += 0.5 * (a[1] - a[2] * r[0] + w * w * r[1])
    out[2] += 0.5 * a[2]


@njit(cache=True, inline="always")
def _mm(A, B, out):
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += A[i, k] * B[k, j]
            out[i, j] = acc


@njit(cache=True)
def sharing_derivative(pL, pR, ob, x, u, xdot, f_out, ws3, wv, big):
    """``xdot`` of mode P (models.md §6) with the object's inertia resolved implicitly.

    Each arm carries its minimum-effort share of ``f_e = -[m_o (a_o + g);
    I_o phi_dd]`` with ``tau_k = C_k qd_k + G_k + b_k`` (no own-inertia term).
    ``a_o`` is the average of the object accelerations implied by the two
    grasps, weighted by the split's own matrices ``Omega S_k`` (they sum to
    I): with these weights the map from the arms' accelerations to ``a_o`` is
    the transpose of the map from ``f_e`` to the joint torques, so the
    object adds a symmetric positive semi-definite inertia ``G M_o G^T`` to
    the arms (a plain mean does not, and the loop goes unstable).  ``a_o`` is
    linear in the joint accelerations, so the loads and the accelerations
    solve one 6x6 linear system (no lag).  ``big`` is a
    (6, 7) workspace (the augmented system); the shares ``f_k`` are written to ``f_out`` (2, 3).
    """
    # Past the kernels of each arm, the workspaces are indexed, not sliced: a view costs
    # reference counting.  ws3 slots: 0 Ssum, arm k at 8k + (1 D, 2 D^-1, 3 C, 4 J, 5 J^-1,
    # 6 W then Z, 7 T then E_k, 8 S_k), 17 U, 18 Y, 22 Om, 23 + k Om S_k, 25 + k V_k;
    # wv rows: 0 pose, 1 rL, 2 rR, 3 rest, arm k at 8k + (4 h, 5 Jdot qd, 6 g_k, 7 F~_k),
    # 20 lam, 21 a_o, 22 c0, 23 scratch.
    w = object_pose(pL, pR, ob, x, wv[0], wv[1], wv[2], ws3[22])
    for i in range(3):
        wv[22, i] = 0.0
        for j in range(3):
            ws3[0, i, j] = 0.0
    wv[3, 0] = 0.0
    wv[3, 1] = -ob[0] * ob[8]
    wv[3, 2] = 0.0
    for k in range(2):
        o = 6 * k
        b = 8 * k
        _arm_terms(
            pL if k == 0 else pR,
            x[o : o + 3],
            x[o + 3 : o + 6],
            ws3[1 + b],
            ws3[2 + b],
            ws3[3 + b],
            ws3[19:22],
            ws3[4 + b],
            ws3[5 + b],
            wv[4 + b],
            wv[5 + b],
            ws3[17 + k],
        )
        rx = wv[1 + k, 0]
        ry = wv[1 + k, 1]
        _transport_ws(rx, ry, ws3, 6 + b)
        _share_terms(ws3, b)
        for i in range(3):  # F~_k = T h; rest -= F~_k
            acc = 0.0
            for j in range(3):
                acc += ws3[7 + b, i, j] * wv[4 + b, j]
            wv[7 + b, i] = acc
        for i in range(3):
            wv[3, i] -= wv[7 + b, i]
        # g_k = W^-T jd + [w^2 r_x, w^2 r_y, 0]  (W^-T = [[1,0,r_y],[0,1,-r_x],[0,0,1]])
        jd0 = wv[5 + b, 0]
        jd1 = wv[5 + b, 1]
        jd2 = wv[5 + b, 2]
        wv[6 + b, 0] = jd0 + ry * jd2 + w * w * rx
        wv[6 + b, 1] = jd1 - rx * jd2 + w * w * ry
        wv[6 + b, 2] = jd2
    K.inv3(ws3[0], ws3[22])
    # Y_k = Om S_k, once per arm; S_k Om is its transpose bit for bit (S_k and Om are
    # exactly symmetric: their mirrored entries are the same commuted products)
    for k in range(2):
        _mm_ws(ws3, 22, 8 + 8 * k, 23 + k)
    # a_o = sum_k (Om S_k) (object acceleration implied by grasp k): c0 is its velocity part
    for k in range(2):
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += ws3[23 + k, i, j] * wv[6 + 8 * k, j]
            wv[22, i] += acc
    for i in range(3):  # lam = Om rest
        acc = 0.0
        for j in range(3):
            acc += ws3[22, i, j] * wv[3, j]
        wv[20, i] = acc
    # E_k = D^-1 J^T W^-1 S_k Om M_o ; F0_k = Ft_k + S_k lam
    for k in range(2):
        b = 8 * k
        rx = wv[1 + k, 0]
        ry = wv[1 + k, 1]
        for i in range(3):  # F0_k (COM-referred) = F~_k + S_k lam
            acc = 0.0
            for j in range(3):
                acc += ws3[8 + b, i, j] * wv[20, j]
            wv[7 + b, i] += acc
        # Winv (S Om M_o) -> rows [X0, X1, r_y X0 - r_x X1 + X2], S Om M_o = (Om S)' M_o (18)
        for j in range(3):
            mj = ob[0] if j < 2 else ob[1]
            x0 = ws3[23 + k, j, 0] * mj
            x1 = ws3[23 + k, j, 1] * mj
            ws3[18, 0, j] = x0
            ws3[18, 1, j] = x1
            ws3[18, 2, j] = ry * x0 - rx * x1 + ws3[23 + k, j, 2] * mj
        for i in range(3):  # Z = J^T Y (W's slot)
            for j in range(3):
                acc = 0.0
                for m in range(3):
                    acc += ws3[4 + b, m, i] * ws3[18, m, j]
                ws3[6 + b, i, j] = acc
        _mm_ws(ws3, 2 + b, 6 + b, 7 + b)  # E_k = D^-1 Z (T's slot)
        # b_k = D^-1 (u - h + J^T W^-1 F0) - E c0
        g0 = wv[7 + b, 0]
        g1 = wv[7 + b, 1]
        g2 = ry * wv[7 + b, 0] - rx * wv[7 + b, 1] + wv[7 + b, 2]
        for i in range(3):
            wv[23, i] = ((0.0 + ws3[4 + b, 0, i] * g0) + ws3[4 + b, 1, i] * g1) + ws3[
                4 + b, 2, i
            ] * g2
        for i in range(3):
            wv[23, i] += u[3 * k + i] - wv[4 + b, i]
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += ws3[2 + b, i, j] * wv[23, j] - ws3[7 + b, i, j] * wv[22, j]
            big[3 * k + i, 6] = acc
    # Lambda = I + [E_k V_j],  V_j = Om S_j W_j^-T J_j = G_j^T  (symmetric effective inertia)
    for jj in range(2):
        b = 8 * jj
        rx = wv[1 + jj, 0]
        ry = wv[1 + jj, 1]
        for c in range(3):
            ws3[17, 0, c] = ws3[4 + b, 0, c] + ry * ws3[4 + b, 2, c]
            ws3[17, 1, c] = ws3[4 + b, 1, c] - rx * ws3[4 + b, 2, c]
            ws3[17, 2, c] = ws3[4 + b, 2, c]
        _mm_ws(ws3, 23 + jj, 17, 25 + jj)
    for k in range(2):
        for jj in range(2):
            for i in range(3):
                for c in range(3):
                    acc = 0.0
                    for m in range(3):
                        acc += ws3[7 + 8 * k, i, m] * ws3[25 + jj, m, c]
                    big[3 * k + i, 3 * jj + c] = acc + (1.0 if (k == jj and i == c) else 0.0)
    gauss_solve(big, big[:, 6], 6, -1.0)
    # a_o and the shares
    for i in range(3):
        wv[21, i] = wv[22, i]
    for jj in range(2):
        b = 8 * jj
        rx = wv[1 + jj, 0]
        ry = wv[1 + jj, 1]
        for i in range(3):  # a = J qdd_j
            acc = 0.0
            for j in range(3):
                acc += ws3[4 + b, i, j] * big[3 * jj + j, 6]
            wv[3, i] = acc
        b0 = wv[3, 0] + ry * wv[3, 2]
        b1 = wv[3, 1] - rx * wv[3, 2]
        b2 = wv[3, 2]
        for i in range(3):
            s0 = ((0.0 + ws3[23 + jj, i, 0] * b0) + ws3[23 + jj, i, 1] * b1) + ws3[
                23 + jj, i, 2
            ] * b2
            wv[21, i] += s0
    m0 = ob[0] * wv[21, 0]
    m1 = ob[0] * wv[21, 1]
    m2 = ob[1] * wv[21, 2]
    for k in range(2):
        o = 6 * k
        b = 8 * k
        Y = 23 + k  # (S_k Om)[i, j] = (Om S_k)[j, i]
        F0 = wv[7 + b, 0] - (ws3[Y, 0, 0] * m0 + ws3[Y, 1, 0] * m1 + ws3[Y, 2, 0] * m2)
        F1 = wv[7 + b, 1] - (ws3[Y, 0, 1] * m0 + ws3[Y, 1, 1] * m1 + ws3[Y, 2, 1] * m2)
        F2 = wv[7 + b, 2] - (ws3[Y, 0, 2] * m0 + ws3[Y, 1, 2] * m1 + ws3[Y, 2, 2] * m2)
        f_out[k, 0] = F0
        f_out[k, 1] = F1
        f_out[k, 2] = wv[1 + k, 1] * F0 - wv[1 + k, 0] * F1 + F2
        for i in range(3):
            xdot[o + i] = x[o + 3 + i]
            xdot[o + 3 + i] = big[3 * k + i, 6]


@njit(cache=True, inline="always")
def _mm_ws(ws3, a, b, out):
    """``ws3[out] = ws3[a] @ ws3[b]`` (3x3, sums from 0.0), by index (no views)."""
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += ws3[a, i, k] * ws3[b, k, j]
            ws3[out, i, j] = acc


@njit(cache=True, inline="always")
def _transport_ws(rx, ry, ws3, s):
    """:func:`_transport` into ``ws3[s]``."""
    for i in range(3):
        for j in range(3):
            ws3[s, i, j] = 1.0 if i == j else 0.0
    ws3[s, 2, 0] = -ry
    ws3[s, 2, 1] = rx


@njit(cache=True, inline="always")
def _grasp_map(ws3, w, jinv, out):
    """``ws3[out] = W J^-T`` for ``W = ws3[w]``, ``J^-1 = ws3[jinv]`` (joint torques -> the
    COM-referred wrench of the grasp), by index."""
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += ws3[w, i, m] * ws3[jinv, j, m]
            ws3[out, i, j] = acc


@njit(cache=True, inline="always")
def _share_terms(ws3, b):
    """One arm's part of the minimum-effort split: ``T = W J^-T``, ``S = T T'``, ``Ssum += S``.

    By index in ``ws3`` (no views): the arm's ``W, J^-1, T, S`` at ``6 + b, 5 + b, 7 + b,
    8 + b``, ``Ssum`` at 0.
    """
    _grasp_map(ws3, 6 + b, 5 + b, 7 + b)
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += ws3[7 + b, i, m] * ws3[7 + b, j, m]
            ws3[8 + b, i, j] = acc
            ws3[0, i, j] += acc


@njit(cache=True)
def loaded_derivative(pL, pR, x, u, f, xdot, ws3, wv):
    """``xdot`` of two free arms with grasp-point loads ``f`` ((2, 3))."""
    for k in range(2):
        p = pL if k == 0 else pR
        o = 6 * k
        J = ws3[4 + 8 * k]
        tau = wv[6 + 8 * k]
        K.jacobian(p, x[o : o + 3], J)
        _mtv(J, f[k], tau)
        K.forward_dynamics(
            p,
            x[o : o + 6],
            u[3 * k : 3 * k + 3],
            tau,
            xdot[o : o + 6],
            ws3[1 + 8 * k],
            ws3[2 + 8 * k],
            ws3[3 + 8 * k],
            ws3[19:22],
            ws3[17 + k],
        )


@njit(cache=True)
def object_acceleration(pL, pR, ob, x, xdot, out, ws3, wv):
    """Object acceleration ``(a_x, a_y, phi_dd)`` implied by the arms' accelerations (mean)."""
    pose = wv[0]
    rL = wv[1]
    rR = wv[2]
    w = object_pose(pL, pR, ob, x, pose, rL, rR, ws3[22])
    for i in range(3):
        out[i] = 0.0
    for k in range(2):
        p = pL if k == 0 else pR
        o = 6 * k
        J = ws3[4 + 8 * k]
        jd = wv[5 + 8 * k]
        K.jacobian(p, x[o : o + 3], J)
        K.jacobian_dot_qd(p, x[o : o + 3], x[o + 3 : o + 6], jd)
        _grasp_acceleration(J, xdot[o + 3 : o + 6], jd, rL if k == 0 else rR, w, wv[7 + 8 * k], out)


@njit(cache=True)
def constraint_violation(pL, pR, ob, x, out, fl, fr):  # pragma: no cover - compiled
    """``out = (position [m], angle [rad])`` of the grasp constraint at plant-order ``x``.

    The distance between the object origins implied by the two grasps and the
    difference of the implied object angles; ``fl``, ``fr`` (3,) are workspaces.
    """
    K.forward_kinematics(pL, x[0:3], fl)
    K.forward_kinematics(pR, x[3:6], fr)
    phl = fl[2] - ob[6]
    phr = fr[2] - ob[7]
    dphi = math.atan2(math.sin(phr - phl), math.cos(phr - phl))
    ph = phl + 0.5 * dphi
    c = math.cos(ph)
    s = math.sin(ph)
    dx = (fl[0] - (c * ob[2] - s * ob[3])) - (fr[0] - (c * ob[4] - s * ob[5]))
    dy = (fl[1] - (s * ob[2] + c * ob[3])) - (fr[1] - (s * ob[4] + c * ob[5]))
    out[0] = math.sqrt(dx * dx + dy * dy)
    out[1] = abs(dphi)


# --------------------------------------------------------------------- plant slots
# DualArmPlant as a plant of the compiled engine (standard slots, protocols.KERNEL_SIGNATURES):
# params = (mode, saturation, pL, pR, oL, oR, ob), state = (xa, ua, xda, f, ws3, wv, big, t3, t4,
# lag) (``oL``, ``oR``: the arms whose kinematics give the task output; ``lag`` (9,): mode P
# with ``share_inertia``'s accelerations of the previous control step, the arms' qdd (6) in
# arm order then the object's (a_x, a_y, phi_dd)).
MODE_INDEPENDENT, MODE_SHARING, MODE_CLOSED, MODE_SHARING_LAGGED = 0, 1, 2, 3
PLANT_MODES = {"independent": MODE_INDEPENDENT, "sharing": MODE_SHARING, "closed": MODE_CLOSED}
#: Size of the ``lag`` state of the plant slots.
LAG_SIZE = 9


@njit(cache=True)
def lagged_derivative(pL, pR, ob, xa, ua, xda, f, ws3, wv, lag):  # pragma: no cover - compiled
    """Arm-major ``xda`` of mode P with ``share_inertia``: the arms loaded with the
    minimum-effort shares of the lagged accelerations ``lag`` (:func:`sharing_loads`)."""
    sharing_loads(pL, pR, ob, xa, lag[0:6], lag[6:9], True, f, ws3, wv)
    loaded_derivative(pL, pR, xa, ua, f, xda, ws3, wv)


@njit(cache=True)
def plant_derivative(
    t, x, u, d, xdot, mode, sat, pL, pR, oL, oR, ob, xa, ua, xda, f, ws3, wv, big, t3, t4, lag
):  # pragma: no cover - compiled
    """``xdot`` (plant order) for applied input ``u`` plus disturbance torques ``d``."""
    for k in range(2):  # arm-major (x[TO_ARM_MAJOR])
        for j in range(3):
            xa[6 * k + j] = x[3 * k + j]
            xa[6 * k + 3 + j] = x[6 + 3 * k + j]
    for j in range(6):
        ua[j] = u[j] + d[j]
    if mode == MODE_CLOSED:
        closed_chain_derivative(pL, pR, ob, xa, ua, xda, ws3, wv)
    elif mode == MODE_SHARING:
        sharing_derivative(pL, pR, ob, xa, ua, xda, f, ws3, wv, big)
    elif mode == MODE_SHARING_LAGGED:
        lagged_derivative(pL, pR, ob, xa, ua, xda, f, ws3, wv, lag)
    else:
        loaded_derivative(pL, pR, xa, ua, f, xda, ws3, wv)
    for k in range(2):
        for j in range(3):
            xdot[3 * k + j] = xda[6 * k + j]
            xdot[6 + 3 * k + j] = xda[6 * k + 3 + j]


@njit(cache=True)
def plant_envelope(
    x, u, ua, lo, hi, mode, sat, pL, pR, oL, oR, ob, xa, ua_, xda, f, ws3, wv, big, t3, t4, lag
):  # pragma: no cover - compiled
    """The torque-speed envelope at ``x`` (Paper B eqs. 39-40) and the clipped input.

    Each arm's actuator is the single arm's (:func:`cooplift.plants._arm_kernels.plant_actuate`);
    ``xa`` is left holding ``x`` arm-major.
    """
    s = 1.0 if sat else 0.0
    for k in range(2):
        p = pL if k == 0 else pR
        for j in range(3):  # the arm's [q, qd] (its actuator reads qd)
            xa[6 * k + j] = x[3 * k + j]
            xa[6 * k + 3 + j] = x[6 + 3 * k + j]
        o = 3 * k
        K.plant_actuate(
            xa[6 * k : 6 * k + 6],
            u[o : o + 3],
            ua[o : o + 3],
            lo[o : o + 3],
            hi[o : o + 3],
            p,
            p,
            s,
            ws3[0],
            ws3[1],
            ws3[2],
            ws3[19:22],
            ws3[3],
        )


@njit(cache=True)
def plant_actuate(
    x, u, ua, lo, hi, mode, sat, pL, pR, oL, oR, ob, xa, ua_, xda, f, ws3, wv, big, t3, t4, lag
):  # pragma: no cover - compiled
    """:func:`plant_envelope`; in mode P with ``share_inertia`` it then stores in ``lag``
    the accelerations at the start of this control period (applied input, no
    disturbance, the previous period's ``lag`` in the loads)."""
    plant_envelope(
        x, u, ua, lo, hi, mode, sat, pL, pR, oL, oR, ob, xa, ua_, xda, f, ws3, wv, big, t3, t4, lag
    )
    if mode == MODE_SHARING_LAGGED:
        lagged_derivative(pL, pR, ob, xa, ua, xda, f, ws3, wv, lag)
        for j in range(3):
            lag[j] = xda[3 + j]
            lag[3 + j] = xda[9 + j]
        object_acceleration(pL, pR, ob, xa, xda, lag[6:9], ws3, wv)


@njit(cache=True)
def plant_task(
    x, y, mode, sat, pL, pR, oL, oR, ob, xa, ua, xda, f, ws3, wv, big, t3, t4, lag
):  # pragma: no cover - compiled
    """End-effector positions ``[xL, yL, xR, yR]`` by the output model's kinematics."""
    K.forward_kinematics(oL, x[0:3], t3)
    y[0] = t3[0]
    y[1] = t3[1]
    K.forward_kinematics(oR, x[3:6], t3)
    y[2] = t3[0]
    y[3] = t3[1]


@njit(cache=True)
def plant_monitor(
    t, x, out, mode, sat, pL, pR, oL, oR, ob, xa, ua, xda, f, ws3, wv, big, t3, t4, lag
):  # pragma: no cover - compiled
    """Logged diagnostics: the grasp constraint violation (modes sharing and closed)."""
    if mode != MODE_INDEPENDENT:
        constraint_violation(pL, pR, ob, x, out, t3, t4)


def workspace() -> tuple[np.ndarray, np.ndarray]:
    """The ``(ws3, wv)`` workspaces of this module's two-arm kernels."""
    return np.zeros((27, 3, 3)), np.zeros((24, 3))


_workspace = workspace


# ----------------------------------------------------------------------------- model
class DualArm:
    """Two planar arms and (optionally) one shared rigid object.

    Parameters
    ----------
    left, right
        Arm parameters; bases in ``ArmParams.base``.  In the independent mode a
        point-mass payload may be in ``ArmParams.payload``.
    obj
        The shared object (``None``: no shared object, Case 1).
    """

    def __init__(self, left: ArmParams, right: ArmParams, obj: ObjectParams | None = None) -> None:
        self.arms = (PlanarArm(left), PlanarArm(right))
        self.obj = obj
        g = left.gravity
        self._ob = (obj if obj is not None else ObjectParams(mass=0.0)).packed(g)
        self._ws3, self._wv = _workspace()

    @property
    def left(self) -> PlanarArm:
        return self.arms[0]

    @property
    def right(self) -> PlanarArm:
        return self.arms[1]

    # -------------------------------------------------------------- geometry
    def grasp_poses(self, object_pose) -> list[FloatArray]:
        """End-effector poses ``(x, y, phi)`` of both arms for an object pose ``(x, y, phi)``."""
        if self.obj is None:
            raise ConfigError("object", "an object for grasp poses")
        xo, yo, ph = (float(v) for v in object_pose)
        c, s = math.cos(ph), math.sin(ph)
        out = []
        for (rx, ry), ga in zip(self.obj.grasp_offsets, self.obj.grasp_angles):
            out.append(np.array([xo + c * rx - s * ry, yo + s * rx + c * ry, ph + ga]))
        return out

    def object_pose(self, x) -> tuple[FloatArray, float]:
        """Object pose ``(x, y, phi)`` estimated from both grasps, and its rate ``phi_dot``."""
        pose = np.empty(3)
        rL = np.empty(2)
        rR = np.empty(2)
        xa = np.asarray(x, float)[TO_ARM_MAJOR]
        w = object_pose(
            self.arms[0]._p, self.arms[1]._p, self._ob, xa, pose, rL, rR, np.zeros((3, 3))
        )
        return pose, float(w)

    def constraint_violation(self, x) -> tuple[float, float]:
        """Grasp-constraint violation: ``(position [m], orientation [rad])``.

        Position: distance between the object origins implied by the left and
        the right grasp; orientation: difference of the implied object angles
        (:func:`constraint_violation`).
        """
        out = np.empty(2)
        constraint_violation(
            self.arms[0]._p,
            self.arms[1]._p,
            self._ob,
            np.asarray(x, float),
            out,
            np.empty(3),
            np.empty(3),
        )
        return float(out[0]), float(out[1])

    # -------------------------------------------------------------- dynamics
    def closed_chain_accelerations(self, x, u) -> FloatArray:
        """Joint accelerations (6,) of the closed chain (models.md §6 mode C)."""
        xdot = np.empty(12)
        xa = np.asarray(x, float)[TO_ARM_MAJOR]
        closed_chain_derivative(
            self.arms[0]._p,
            self.arms[1]._p,
            self._ob,
            xa,
            np.asarray(u, float),
            xdot,
            self._ws3,
            self._wv,
        )
        return np.concatenate([xdot[3:6], xdot[9:12]])

    def grasp_wrenches(self, x, u) -> FloatArray:
        """Closed-chain wrenches of the object on each end effector, (2, 3) [N, N, N m]."""
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        qdd = self.closed_chain_accelerations(x, u)
        out = np.empty((2, 3))
        for k, arm in enumerate(self.arms):
            q, qd = x[3 * k : 3 * k + 3], x[6 + 3 * k : 9 + 3 * k]
            tau = arm.inverse_dynamics(q, qd, qdd[3 * k : 3 * k + 3]) - u[3 * k : 3 * k + 3]
            out[k] = np.linalg.solve(arm.jacobian(q).T, tau)
        return out

    def sharing_loads(self, x, qdd_lag, qdd_o_lag, *, use_inertia: bool = True) -> FloatArray:
        """Mode-P shares ``f_k`` (2, 3) on the given (lagged) accelerations."""
        f = np.empty((2, 3))
        sharing_loads(
            self.arms[0]._p,
            self.arms[1]._p,
            self._ob,
            np.asarray(x, float)[TO_ARM_MAJOR],
            np.asarray(qdd_lag, float),
            np.asarray(qdd_o_lag, float),
            use_inertia,
            f,
            self._ws3,
            self._wv,
        )
        return f


class DualArmPlant:
    """Two arms (and an object) as a simulation plant; see the module docstring.

    State ``[qL, qR, qdL, qdR]`` (positions first), inputs ``[uL, uR]``.

    Parameters
    ----------
    model
        The true (possibly perturbed) :class:`DualArm`.
    mode
        ``"independent"``, ``"sharing"`` (mode P) or ``"closed"`` (mode C).
    saturation
        Clip each torque to its motor's torque-speed envelope (Paper B eqs. 39-40).
    output_model
        Model whose kinematics give the task output (direct kinematics of the
        measured joint angles, Paper B eqs. 37-38); default ``model``.  With
        parametric uncertainty pass the nominal model (models.md §9: nominal
        lengths for FK).
    share_inertia
        Mode P only: Paper B's literal lagged reading (see the module docstring);
        default False.
    """

    n_states = 12
    n_inputs = 6
    n_disturbance = 6
    state_names = tuple(
        [f"{a} q{i} [rad]" for a in ("left", "right") for i in (1, 2, 3)]
        + [f"{a} qd{i} [rad/s]" for a in ("left", "right") for i in (1, 2, 3)]
    )
    input_names = tuple(f"{a} u{i} [N m]" for a in ("left", "right") for i in (1, 2, 3))
    task_names = ("left x [m]", "left y [m]", "right x [m]", "right y [m]")
    input_groups = {"left": slice(0, 3), "right": slice(3, 6)}  # noqa: RUF012
    task_groups = {"left": slice(0, 2), "right": slice(2, 4)}  # noqa: RUF012

    def __init__(
        self,
        model: DualArm,
        mode: PlantMode = "sharing",
        *,
        saturation: bool = True,
        share_inertia: bool = False,
        output_model: DualArm | None = None,
    ) -> None:
        if mode not in ("independent", "sharing", "closed"):
            raise ConfigError("plant.mode", "'independent', 'sharing' or 'closed'", mode)
        if mode != "independent" and model.obj is None:
            raise ConfigError("object", f"an object for plant mode {mode!r}")
        self.model = model
        self.mode = mode
        self.saturation = saturation
        self.share_inertia = bool(share_inertia)
        self._pL = model.arms[0]._p
        self._pR = model.arms[1]._p
        self._ob = model._ob
        out = output_model if output_model is not None else model
        self._oL = out.arms[0]._p
        self._oR = out.arms[1]._p
        self._ws3, self._wv = _workspace()
        self._lo = np.empty(6)
        self._hi = np.empty(6)
        self._f = np.zeros((2, 3))
        self._lag = np.zeros(LAG_SIZE)
        self._big = np.zeros((6, 7))
        self._fx = np.zeros((2, 3))
        kmode = PLANT_MODES[mode]
        if mode == "sharing" and self.share_inertia:
            kmode = MODE_SHARING_LAGGED
        self._kparams: tuple[Any, ...] = (
            kmode,
            bool(saturation),
            self._pL,
            self._pR,
            self._oL,
            self._oR,
            self._ob,
        )
        ws3, wv = _workspace()
        self._kargs: tuple[Any, ...] = (
            *self._kparams,
            np.zeros(12),
            np.zeros(6),
            np.zeros(12),
            self._f,
            ws3,
            wv,
            self._big,
            np.zeros(3),
            np.zeros(3),
            self._lag,
        )

    def reset(self) -> None:
        """Forget the lagged accelerations of mode P."""
        self._lag[:] = 0.0

    # ------------------------------------------------------------- protocol
    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        xdot = np.empty(12)
        plant_derivative(t, x, u, d, xdot, *self._kargs)
        return xdot

    # ------------------------------------------------------------ compiled form
    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty: every mode has its kernels)."""
        return ""

    def compiled(self) -> KernelSpec:
        """The plant slots of this module (``plant_derivative`` and siblings).

        The monitor slot logs the grasp-constraint violation in modes sharing and closed.
        In mode P with ``share_inertia`` the lagged accelerations are the record's last
        state (``lag``, updated by the actuate slot once a control period), the same
        array as this plant's, so a compiled run and :meth:`actuate` share one memory.
        """
        slots = {s: f"{__name__}:plant_{s}" for s in ("derivative", "actuate", "task")}
        diag = {}
        if self.mode != "independent":
            slots["monitor"] = f"{__name__}:plant_monitor"
            diag = {"constraint_position_m": 1, "constraint_angle_rad": 1}
        n = len(self._kparams)
        return KernelSpec(
            "plant", slots, params=self._kargs[:n], state=self._kargs[n:], diagnostics=diag
        )

    def jacobians(
        self, t: float, x: FloatArray, u: FloatArray, d: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``(df/dx, df/du)`` at ``(x, u, d)`` to rounding, every mode
        (:func:`~cooplift.plants.arm.arm_jacobians`)."""
        return arm_jacobians(self, t, x, u, d, slice(0, 6), slice(6, 12))

    def _friction_linearised(self, x: FloatArray) -> DualArmPlant:
        """A copy whose arms' friction is its tangent slope at ``x``'s rates
        (:func:`~cooplift.plants.arm.friction_linearised`), the mode-P lag shared."""
        x = np.asarray(x, dtype=float)
        other = copy.copy(self)
        other._pL = friction_linearised(self._pL, x[6:9])
        other._pR = friction_linearised(self._pR, x[9:12])
        other._kparams = (
            self._kparams[0],
            self._kparams[1],
            other._pL,
            other._pR,
            *self._kparams[4:],
        )
        ws3, wv = _workspace()
        n = len(self._kparams)
        state = self._kargs[n:]
        other._ws3, other._wv = _workspace()
        other._kargs = (
            *other._kparams,
            state[0].copy(),
            state[1].copy(),
            state[2].copy(),
            state[3].copy(),
            ws3,
            wv,
            state[6].copy(),
            state[7].copy(),
            state[8].copy(),
            state[9],
        )
        other._f = other._kargs[n + 3]
        other._big = other._kargs[n + 6]
        return other

    def sdc(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Block-diagonal SDC form of the two arms at ``x``, in the plant's state order.

        Each arm's block is :meth:`PlanarArm.sdc`; the object's load (modes P
        and C) is not in it, as in the controllers, which compensate it.
        """
        xa = np.asarray(x, dtype=float)[TO_ARM_MAJOR]
        A = np.zeros((12, 12))
        B = np.zeros((12, 6))
        for k, arm in enumerate(self.model.arms):
            Ak, Bk = arm.sdc(xa[6 * k : 6 * k + 3], xa[6 * k + 3 : 6 * k + 6])
            A[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = Ak
            B[6 * k : 6 * k + 6, 3 * k : 3 * k + 3] = Bk
        return A[np.ix_(FROM_ARM_MAJOR, FROM_ARM_MAJOR)], B[FROM_ARM_MAJOR]

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        lo, hi = np.empty(6), np.empty(6)
        plant_envelope(np.asarray(x, float), np.zeros(6), np.empty(6), lo, hi, *self._kargs)
        return lo, hi

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, np.ndarray]:
        u_cmd = np.asarray(u_cmd, dtype=float)
        applied = np.empty(6)
        plant_actuate(np.asarray(x, float), u_cmd, applied, self._lo, self._hi, *self._kargs)
        return applied, applied != u_cmd

    def task_output(self, x: FloatArray) -> FloatArray:
        out = np.empty(4)
        plant_task(np.asarray(x, float), out, *self._kargs)
        return out

    def monitor(self, t: float, x: FloatArray) -> dict[str, FloatArray]:
        """Logged diagnostics: the grasp constraint violation (closed and sharing modes)."""
        if self.mode == "independent":
            return {}
        out = np.empty(2)
        plant_monitor(t, np.asarray(x, float), out, *self._kargs)
        return {"constraint_position_m": out[0:1], "constraint_angle_rad": out[1:2]}


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
