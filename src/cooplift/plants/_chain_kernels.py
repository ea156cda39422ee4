"""Compiled rigid-body kernels of kinematic trees read from URDF (``arm_team``).

A *tree* here is a set of 1-DoF joints, each with a parent index smaller than
its own (``-1`` for a joint fixed to the world).  A team of arms is such a tree
with one root per arm: every kernel below works for one arm and for a whole
team alike, and the team's mass matrix comes out block-diagonal by itself.

The model is two arrays (see :mod:`cooplift.plants.urdf_model`, which fills them):

``topo`` (n, 2) int64
    ``topo[i] = (kind, parent)``, ``kind`` 0 revolute, 1 prismatic.
``body`` (n, BODY_COLS) float64, per joint (column offsets below):
    ``axis`` (3) the joint axis in the joint frame (unit),
    ``Rt`` (9, row-major) and ``pt`` (3) the joint frame at ``q = 0`` in the
    parent joint's frame (for a root: in the world, the arm's base pose folded in),
    ``mass`` [kg], ``com`` (3) [m] in the joint frame, ``Ic`` (9) [kg m^2] the
    rotational inertia about the centre of mass, in joint-frame axes.

A frame (the tool tip) is its joint index and its placement ``(R, p)`` in that
joint's frame.  Conventions are Pinocchio's: a spatial vector is ``[linear;
angular]``; frame Jacobians are ``LOCAL_WORLD_ALIGNED`` (the velocity of the
frame's origin and the angular velocity, both in world axes); gravity is a world
vector, e.g. ``(0, 0, -9.81)``.

Algorithms (Featherstone, *Rigid Body Dynamics Algorithms*, 2008): the
recursive Newton-Euler algorithm in body frames (ch. 5.3), the composite rigid
body algorithm (ch. 6.2), and for the Coriolis matrix the body-level
factorisation of Echeandia & Wensing (2021, "Numerical methods to compute the
Coriolis matrix and Christoffel symbols for rigid-body systems", JCND 16(9)),
summed over subtrees, so that ``Mdot - 2 C`` is skew-symmetric.  None of the
kernels calls LAPACK, so ``cache=True`` stores their machine code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Column offsets of one joint's row of ``body``.
AXIS, RT, PT, MASS, COM, IC = 0, 3, 12, 15, 16, 19
BODY_COLS = 28
REVOLUTE, PRISMATIC = 0, 1


# ------------------------------------------------------------------ small algebra
# Products of small matrices as loops: numba's ``@`` on 2-D arrays calls BLAS and
# allocates; these write into given outputs (which must not alias the inputs).
@njit(cache=True, inline="always")
def mm(A, B, out):
    """``out = A @ B``."""
    for r in range(A.shape[0]):
        for c in range(B.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[r, k] * B[k, c]
            out[r, c] = acc


@njit(cache=True, inline="always")
def mtm(A, B, out):
    """``out = A.T @ B``."""
    for r in range(A.shape[1]):
        for c in range(B.shape[1]):
            acc = 0.0
            for k in range(A.shape[0]):
                acc += A[k, r] * B[k, c]
            out[r, c] = acc


@njit(cache=True, inline="always")
def mmt(A, B, out):
    """``out = A @ B.T``."""
    for r in range(A.shape[0]):
        for c in range(B.shape[0]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[r, k] * B[c, k]
            out[r, c] = acc


@njit(cache=True, inline="always")
def mv(A, x, out):
    """``out = A @ x``."""
    for r in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[r, k] * x[k]
        out[r] = acc


@njit(cache=True, inline="always")
def mtv(A, x, out):
    """``out = A.T @ x``."""
    for c in range(A.shape[1]):
        acc = 0.0
        for k in range(A.shape[0]):
            acc += A[k, c] * x[k]
        out[c] = acc


@njit(cache=True, inline="always")
def dot(a, b):
    acc = 0.0
    for k in range(a.shape[0]):
        acc += a[k] * b[k]
    return acc


@njit(cache=True, inline="always")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _axis_rotation(a, theta, R):
    """Rodrigues: the rotation by ``theta`` about unit axis ``a``, into ``R``."""
    s = math.sin(theta)
    c1 = 1.0 - math.cos(theta)
    x, y, z = a[0], a[1], a[2]
    R[0, 0] = 1.0 - c1 * (y * y + z * z)
    R[0, 1] = -s * z + c1 * x * y
    R[0, 2] = s * y + c1 * x * z
    R[1, 0] = s * z + c1 * x * y
    R[1, 1] = 1.0 - c1 * (x * x + z * z)
    R[1, 2] = -s * x + c1 * y * z
    R[2, 0] = -s * y + c1 * x * z
    R[2, 1] = s * x + c1 * y * z
    R[2, 2] = 1.0 - c1 * (x * x + y * y)


@njit(cache=True)
def local_placements(topo, body, q, Rl, pl):
    """Each joint frame in its parent's frame at ``q``: ``Rl`` (n,3,3), ``pl`` (n,3)."""
    n = topo.shape[0]
    Rj = np.empty((3, 3))
    for i in range(n):
        b = body[i]
        for r in range(3):
            for c in range(3):
                Rl[i, r, c] = b[RT + 3 * r + c]
            pl[i, r] = b[PT + r]
        if topo[i, 0] == REVOLUTE:
            _axis_rotation(b[AXIS : AXIS + 3], q[i], Rj)
            for r in range(3):
                t0 = Rl[i, r, 0]
                t1 = Rl[i, r, 1]
                t2 = Rl[i, r, 2]
                for c in range(3):
                    Rl[i, r, c] = t0 * Rj[0, c] + t1 * Rj[1, c] + t2 * Rj[2, c]
        else:
            for r in range(3):
                pl[i, r] += q[i] * (
                    Rl[i, r, 0] * b[AXIS] + Rl[i, r, 1] * b[AXIS + 1] + Rl[i, r, 2] * b[AXIS + 2]
                )


@njit(cache=True)
def joint_placements(topo, body, q, Rw, pw):
    """World placement of every joint frame at ``q`` into ``Rw`` (n,3,3), ``pw`` (n,3)."""
    n = topo.shape[0]
    Rl = np.empty((n, 3, 3))
    pl = np.empty((n, 3))
    local_placements(topo, body, q, Rl, pl)
    world_from_local(topo, Rl, pl, Rw, pw)


@njit(cache=True)
def world_from_local(topo, Rl, pl, Rw, pw):
    """World placements ``Rw``, ``pw`` of the joint frames from their local ones ``Rl``, ``pl``."""
    n = topo.shape[0]
    for i in range(n):
        lam = topo[i, 1]
        if lam < 0:
            Rw[i] = Rl[i]
            pw[i] = pl[i]
        else:
            for r in range(3):
                acc = pw[lam, r]
                for k in range(3):
                    acc += Rw[lam, r, k] * pl[i, k]
                pw[i, r] = acc
                for c in range(3):
                    Rw[i, r, c] = (
                        Rw[lam, r, 0] * Rl[i, 0, c]
                        + Rw[lam, r, 1] * Rl[i, 1, c]
                        + Rw[lam, r, 2] * Rl[i, 2, c]
                    )


@njit(cache=True)
def frame_placement(topo, body, q, fjoint, fR, fp, R_out, p_out):
    """World placement ``(R_out, p_out)`` of a frame on joint ``fjoint`` at offset ``(fR, fp)``."""
    n = topo.shape[0]
    Rw = np.empty((n, 3, 3))
    pw = np.empty((n, 3))
    joint_placements(topo, body, q, Rw, pw)
    frame_from_joint(Rw[fjoint], pw[fjoint], fR, fp, R_out, p_out)


@njit(cache=True, inline="always")
def frame_from_joint(Rj, pj, fR, fp, R_out, p_out):
    for r in range(3):
        p_out[r] = pj[r] + Rj[r, 0] * fp[0] + Rj[r, 1] * fp[1] + Rj[r, 2] * fp[2]
        for c in range(3):
            R_out[r, c] = Rj[r, 0] * fR[0, c] + Rj[r, 1] * fR[1, c] + Rj[r, 2] * fR[2, c]


# ------------------------------------------------------------------ dynamics
@njit(cache=True)
def _inertia_times(b, v, w, f, n_out):
    """Spatial inertia of a body (joint frame) times the motion ``(v, w)``: force ``(f, n)``."""
    m = b[MASS]
    cx, cy, cz = b[COM], b[COM + 1], b[COM + 2]
    # f = m (v - c x w)
    f[0] = m * (v[0] - (cy * w[2] - cz * w[1]))
    f[1] = m * (v[1] - (cz * w[0] - cx * w[2]))
    f[2] = m * (v[2] - (cx * w[1] - cy * w[0]))
    # n = Ic w + c x f
    for r in range(3):
        n_out[r] = b[IC + 3 * r] * w[0] + b[IC + 3 * r + 1] * w[1] + b[IC + 3 * r + 2] * w[2]
    n_out[0] += cy * f[2] - cz * f[1]
    n_out[1] += cz * f[0] - cx * f[2]
    n_out[2] += cx * f[1] - cy * f[0]


@njit(cache=True)
def rnea_pass(topo, body, gravity, q, qd, qdd, tau, Rl, pl, vel, acc):
    """Newton-Euler in joint frames; body velocities ``vel`` and accelerations ``acc``
    (n, 6: linear, angular; the acceleration with gravity's ``-g`` at the roots) are kept."""
    local_placements(topo, body, q, Rl, pl)
    rnea_from_local(topo, body, gravity, Rl, pl, qd, qdd, tau, vel, acc)


@njit(cache=True)
def rnea_from_local(topo, body, gravity, Rl, pl, qd, qdd, tau, vel, acc):
    """:func:`rnea_pass` on the joints' local placements ``Rl``, ``pl`` (already computed)."""
    n = topo.shape[0]
    frc = np.empty((n, 6))
    pv = np.empty(6)  # parent velocity
    pa = np.empty(6)  # parent acceleration
    f = np.empty(3)
    nn = np.empty(3)
    hv = np.empty(3)
    hw = np.empty(3)
    for i in range(n):
        b = body[i]
        lam = topo[i, 1]
        R = Rl[i]
        p = pl[i]
        if lam < 0:  # the world: at rest, accelerating at -g
            for r in range(3):
                pv[r] = 0.0
                pv[3 + r] = 0.0
                pa[r] = -gravity[r]
                pa[3 + r] = 0.0
        else:
            for r in range(6):
                pv[r] = vel[lam, r]
                pa[r] = acc[lam, r]
        # X: w' = R^T w, v' = R^T (v + w x p)
        t0 = pv[0] + pv[4] * p[2] - pv[5] * p[1]
        t1 = pv[1] + pv[5] * p[0] - pv[3] * p[2]
        t2 = pv[2] + pv[3] * p[1] - pv[4] * p[0]
        u0 = pa[0] + pa[4] * p[2] - pa[5] * p[1]
        u1 = pa[1] + pa[5] * p[0] - pa[3] * p[2]
        u2 = pa[2] + pa[3] * p[1] - pa[4] * p[0]
        for r in range(3):
            vel[i, r] = R[0, r] * t0 + R[1, r] * t1 + R[2, r] * t2
            vel[i, 3 + r] = R[0, r] * pv[3] + R[1, r] * pv[4] + R[2, r] * pv[5]
            acc[i, r] = R[0, r] * u0 + R[1, r] * u1 + R[2, r] * u2
            acc[i, 3 + r] = R[0, r] * pa[3] + R[1, r] * pa[4] + R[2, r] * pa[5]
        # joint motion S qd, S qdd, and the velocity product v_i x (S qd) = v_parent x (S qd)
        a0, a1, a2 = b[AXIS], b[AXIS + 1], b[AXIS + 2]
        v0, v1, v2 = vel[i, 0], vel[i, 1], vel[i, 2]
        w0, w1, w2 = vel[i, 3], vel[i, 4], vel[i, 5]
        s0, s1, s2 = a0 * qd[i], a1 * qd[i], a2 * qd[i]
        if topo[i, 0] == REVOLUTE:
            vel[i, 3] += s0
            vel[i, 4] += s1
            vel[i, 5] += s2
            acc[i, 3] += a0 * qdd[i] + w1 * s2 - w2 * s1
            acc[i, 4] += a1 * qdd[i] + w2 * s0 - w0 * s2
            acc[i, 5] += a2 * qdd[i] + w0 * s1 - w1 * s0
            acc[i, 0] += v1 * s2 - v2 * s1
            acc[i, 1] += v2 * s0 - v0 * s2
            acc[i, 2] += v0 * s1 - v1 * s0
        else:
            vel[i, 0] += s0
            vel[i, 1] += s1
            vel[i, 2] += s2
            acc[i, 0] += a0 * qdd[i] + w1 * s2 - w2 * s1
            acc[i, 1] += a1 * qdd[i] + w2 * s0 - w0 * s2
            acc[i, 2] += a2 * qdd[i] + w0 * s1 - w1 * s0
        # body force f = I a + v x_f (I v); (v, w) x_f (hv, hw) = (w x hv, w x hw + v x hv)
        _inertia_times(b, vel[i, 0:3], vel[i, 3:6], hv, hw)
        _inertia_times(b, acc[i, 0:3], acc[i, 3:6], f, nn)
        v0, v1, v2 = vel[i, 0], vel[i, 1], vel[i, 2]
        w0, w1, w2 = vel[i, 3], vel[i, 4], vel[i, 5]
        frc[i, 0] = f[0] + w1 * hv[2] - w2 * hv[1]
        frc[i, 1] = f[1] + w2 * hv[0] - w0 * hv[2]
        frc[i, 2] = f[2] + w0 * hv[1] - w1 * hv[0]
        frc[i, 3] = nn[0] + w1 * hw[2] - w2 * hw[1] + v1 * hv[2] - v2 * hv[1]
        frc[i, 4] = nn[1] + w2 * hw[0] - w0 * hw[2] + v2 * hv[0] - v0 * hv[2]
        frc[i, 5] = nn[2] + w0 * hw[1] - w1 * hw[0] + v0 * hv[1] - v1 * hv[0]
    for i in range(n - 1, -1, -1):
        b = body[i]
        if topo[i, 0] == REVOLUTE:
            tau[i] = b[AXIS] * frc[i, 3] + b[AXIS + 1] * frc[i, 4] + b[AXIS + 2] * frc[i, 5]
        else:
            tau[i] = b[AXIS] * frc[i, 0] + b[AXIS + 1] * frc[i, 1] + b[AXIS + 2] * frc[i, 2]
        lam = topo[i, 1]
        if lam >= 0:
            R = Rl[i]
            p = pl[i]
            # to the parent: f' = R f, n' = R n + p x (R f)
            for r in range(3):
                f[r] = R[r, 0] * frc[i, 0] + R[r, 1] * frc[i, 1] + R[r, 2] * frc[i, 2]
                nn[r] = R[r, 0] * frc[i, 3] + R[r, 1] * frc[i, 4] + R[r, 2] * frc[i, 5]
            frc[lam, 0] += f[0]
            frc[lam, 1] += f[1]
            frc[lam, 2] += f[2]
            frc[lam, 3] += nn[0] + p[1] * f[2] - p[2] * f[1]
            frc[lam, 4] += nn[1] + p[2] * f[0] - p[0] * f[2]
            frc[lam, 5] += nn[2] + p[0] * f[1] - p[1] * f[0]


@njit(cache=True)
def rnea(topo, body, gravity, q, qd, qdd, tau):
    """Inverse dynamics ``tau = M(q) qdd + C(q, qd) qd + G(q)`` [N m or N], into ``tau``."""
    n = topo.shape[0]
    Rl = np.empty((n, 3, 3))
    pl = np.empty((n, 3))
    vel = np.empty((n, 6))
    acc = np.empty((n, 6))
    rnea_pass(topo, body, gravity, q, qd, qdd, tau, Rl, pl, vel, acc)


@njit(cache=True)
def _motion_transform(R, p, X):
    """6x6 motion transform parent -> child for the child frame ``(R, p)`` in the parent."""
    # X = [[R^T, -R^T [p]x], [0, R^T]]
    for r in range(6):
        for c in range(6):
            X[r, c] = 0.0
    for r in range(3):
        for c in range(3):
            X[r, c] = R[c, r]
            X[3 + r, 3 + c] = R[c, r]
    for r in range(3):
        # row r of -R^T [p]x: -(R[:, r])^T [p]x ; ([p]x)_{kc}
        e0, e1, e2 = R[0, r], R[1, r], R[2, r]
        # (R^T [p]x)[r, c] = sum_k R[k, r] [p]x[k, c]
        X[r, 3] = -(e1 * p[2] - e2 * p[1])
        X[r, 4] = -(e2 * p[0] - e0 * p[2])
        X[r, 5] = -(e0 * p[1] - e1 * p[0])


@njit(cache=True)
def _body_inertia_matrix(b, I6, cx):
    """6x6 spatial inertia of a body about its joint frame's origin, joint-frame axes
    (``cx`` (3, 3) a workspace: it receives ``[c]x``)."""
    m = b[MASS]
    c = b[COM : COM + 3]
    cx[0, 0], cx[1, 1], cx[2, 2] = 0.0, 0.0, 0.0
    cx[0, 1], cx[0, 2], cx[1, 2] = -c[2], c[1], -c[0]
    cx[1, 0], cx[2, 0], cx[2, 1] = c[2], -c[1], c[0]
    for r in range(6):
        for k in range(6):
            I6[r, k] = 0.0
    for r in range(3):
        I6[r, r] = m
        for k in range(3):
            I6[r, 3 + k] = -m * cx[r, k]
            I6[3 + r, k] = m * cx[r, k]
            acc = b[IC + 3 * r + k]
            for j in range(3):
                acc -= m * cx[r, j] * cx[j, k]
            I6[3 + r, 3 + k] = acc


@njit(cache=True)
def crba(topo, body, q, M):
    """Joint-space mass matrix ``M(q)`` (n, n) by the composite rigid body algorithm."""
    n = topo.shape[0]
    Rl = np.empty((n, 3, 3))
    pl = np.empty((n, 3))
    local_placements(topo, body, q, Rl, pl)
    crba_from_local(topo, body, Rl, pl, M)


@njit(cache=True)
def crba_from_local(topo, body, Rl, pl, M):
    """:func:`crba` on the joints' local placements ``Rl``, ``pl`` (already computed).

    Each composite inertia is held as its mass ``m``, first moment ``h = m c`` and
    rotational inertia ``I_O`` about the joint frame's origin; carried to the parent
    frame (child at ``(R, p)``) it becomes ``m``, ``R h + m p`` and
    ``R I_O R^T - [R h]x [p]x - [p]x [R h]x - m [p]x [p]x`` (no 6x6 products).
    The spatial force of a joint's motion ``S`` is ``(m v - h x w, h x v + I_O w)``
    and moves to the parent as ``(R f, R n + p x R f)``.
    """
    n = topo.shape[0]
    cm = np.empty(n)
    ch = np.empty((n, 3))
    cI = np.empty((n, 3, 3))
    for i in range(n):
        b = body[i]
        m = b[MASS]
        cx, cy, cz = b[COM], b[COM + 1], b[COM + 2]
        cm[i] = m
        ch[i, 0], ch[i, 1], ch[i, 2] = m * cx, m * cy, m * cz
        # I_O = Ic - m [c]x [c]x = Ic + m (|c|^2 1 - c c^T)
        cc = cx * cx + cy * cy + cz * cz
        for r in range(3):
            for c in range(3):
                cI[i, r, c] = b[IC + 3 * r + c] - m * b[COM + r] * b[COM + c]
            cI[i, r, r] += m * cc
    T = np.empty((3, 3))
    Rh = np.empty(3)
    for i in range(n - 1, -1, -1):
        lam = topo[i, 1]
        if lam < 0:
            continue
        R = Rl[i]
        p = pl[i]
        m = cm[i]
        for r in range(3):
            Rh[r] = R[r, 0] * ch[i, 0] + R[r, 1] * ch[i, 1] + R[r, 2] * ch[i, 2]
        for r in range(3):
            for c in range(3):
                T[r, c] = R[r, 0] * cI[i, 0, c] + R[r, 1] * cI[i, 1, c] + R[r, 2] * cI[i, 2, c]
        # [a]x [b]x = b a^T - (a . b) 1
        hp = Rh[0] * p[0] + Rh[1] * p[1] + Rh[2] * p[2]
        pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
        for r in range(3):
            for c in range(3):
                v = T[r, 0] * R[c, 0] + T[r, 1] * R[c, 1] + T[r, 2] * R[c, 2]
                v -= p[r] * Rh[c] + Rh[r] * p[c] + m * p[r] * p[c]
                cI[lam, r, c] += v
            cI[lam, r, r] += 2.0 * hp + m * pp
        cm[lam] += m
        for r in range(3):
            ch[lam, r] += Rh[r] + m * p[r]
    for i in range(n):
        for j in range(n):
            M[i, j] = 0.0
    f = np.empty(3)
    nn = np.empty(3)
    g = np.empty(3)
    for i in range(n):
        a0, a1, a2 = body[i, AXIS], body[i, AXIS + 1], body[i, AXIS + 2]
        h0, h1, h2 = ch[i, 0], ch[i, 1], ch[i, 2]
        m = cm[i]
        if topo[i, 0] == REVOLUTE:  # S = (0, a): F = (a x h, I_O a)
            f[0] = a1 * h2 - a2 * h1
            f[1] = a2 * h0 - a0 * h2
            f[2] = a0 * h1 - a1 * h0
            for r in range(3):
                nn[r] = cI[i, r, 0] * a0 + cI[i, r, 1] * a1 + cI[i, r, 2] * a2
            M[i, i] = a0 * nn[0] + a1 * nn[1] + a2 * nn[2]
        else:  # S = (a, 0): F = (m a, h x a)
            f[0], f[1], f[2] = m * a0, m * a1, m * a2
            nn[0] = h1 * a2 - h2 * a1
            nn[1] = h2 * a0 - h0 * a2
            nn[2] = h0 * a1 - h1 * a0
            M[i, i] = a0 * f[0] + a1 * f[1] + a2 * f[2]
        j = i
        while topo[j, 1] >= 0:
            R = Rl[j]
            p = pl[j]
            for r in range(3):
                g[r] = R[r, 0] * f[0] + R[r, 1] * f[1] + R[r, 2] * f[2]
            for r in range(3):
                f[r] = R[r, 0] * nn[0] + R[r, 1] * nn[1] + R[r, 2] * nn[2]
            nn[0] = f[0] + p[1] * g[2] - p[2] * g[1]
            nn[1] = f[1] + p[2] * g[0] - p[0] * g[2]
            nn[2] = f[2] + p[0] * g[1] - p[1] * g[0]
            f[0], f[1], f[2] = g[0], g[1], g[2]
            j = topo[j, 1]
            b0, b1, b2 = body[j, AXIS], body[j, AXIS + 1], body[j, AXIS + 2]
            if topo[j, 0] == REVOLUTE:
                v = b0 * nn[0] + b1 * nn[1] + b2 * nn[2]
            else:
                v = b0 * f[0] + b1 * f[1] + b2 * f[2]
            M[i, j] = v
            M[j, i] = v


@njit(cache=True)
def frame_jacobian(topo, body, q, fjoint, fR, fp, J):
    """``LOCAL_WORLD_ALIGNED`` Jacobian (6, n) of a frame: rows ``[v_origin; omega]``."""
    n = topo.shape[0]
    Rw = np.empty((n, 3, 3))
    pw = np.empty((n, 3))
    joint_placements(topo, body, q, Rw, pw)
    Rf = np.empty((3, 3))
    pf = np.empty(3)
    frame_from_joint(Rw[fjoint], pw[fjoint], fR, fp, Rf, pf)
    jacobian_from_placements(topo, body, Rw, pw, fjoint, pf, J)


@njit(cache=True)
def jacobian_from_placements(topo, body, Rw, pw, fjoint, pf, J):
    n = topo.shape[0]
    for r in range(6):
        for c in range(n):
            J[r, c] = 0.0
    ax = np.empty(3)
    d = np.empty(3)
    t = np.empty(3)
    k = fjoint
    while k >= 0:
        for r in range(3):
            ax[r] = (
                Rw[k, r, 0] * body[k, AXIS]
                + Rw[k, r, 1] * body[k, AXIS + 1]
                + Rw[k, r, 2] * body[k, AXIS + 2]
            )
        if topo[k, 0] == REVOLUTE:
            for r in range(3):
                d[r] = pf[r] - pw[k, r]
            _cross(ax, d, t)
            for r in range(3):
                J[r, k] = t[r]
                J[3 + r, k] = ax[r]
        else:
            for r in range(3):
                J[r, k] = ax[r]
        k = topo[k, 1]


@njit(cache=True)
def frame_bias_acceleration(topo, body, q, qd, fjoint, fR, fp, out):
    """``Jdot(q, qd) qd`` of a frame, ``LOCAL_WORLD_ALIGNED``: the classical acceleration of
    its origin and its angular acceleration [m/s^2, rad/s^2] when ``qdd = 0``, into ``out`` (6)."""
    n = topo.shape[0]
    Rl = np.empty((n, 3, 3))
    pl = np.empty((n, 3))
    vel = np.empty((n, 6))
    acc = np.empty((n, 6))
    tau = np.empty(n)
    zero = np.zeros(n)
    g0 = np.zeros(3)
    rnea_pass(topo, body, g0, q, qd, zero, tau, Rl, pl, vel, acc)
    Rw = np.empty((n, 3, 3))
    pw = np.empty((n, 3))
    joint_placements(topo, body, q, Rw, pw)
    frame_bias_from_pass(vel, acc, Rw, fjoint, fp, out)


@njit(cache=True)
def frame_bias_from_pass(vel, acc, Rw, j, fp, out):
    """The bias acceleration of a frame at ``fp`` on joint ``j`` from a Newton-Euler pass run
    with ``qdd = 0`` and zero gravity (its body velocities ``vel`` and accelerations ``acc``)
    and the joints' world rotations ``Rw``."""
    v = vel[j, 0:3]
    w = vel[j, 3:6]
    a = acc[j, 0:3]
    al = acc[j, 3:6]
    t = np.empty(3)
    vp = np.empty(3)
    ap = np.empty(3)
    _cross(w, fp, t)
    for r in range(3):
        vp[r] = v[r] + t[r]
    _cross(al, fp, t)
    for r in range(3):
        ap[r] = a[r] + t[r]
    _cross(w, vp, t)
    for r in range(3):
        ap[r] += t[r]
    for r in range(3):
        out[r] = Rw[j, r, 0] * ap[0] + Rw[j, r, 1] * ap[1] + Rw[j, r, 2] * ap[2]
        out[3 + r] = Rw[j, r, 0] * al[0] + Rw[j, r, 1] * al[1] + Rw[j, r, 2] * al[2]


# ------------------------------------------------------------------ Coriolis matrix
@njit(cache=True)
def _crm(v, X):
    """Motion cross-product matrix ``v x`` (6x6) of ``v = [lin; ang]``."""
    for r in range(6):
        for c in range(6):
            X[r, c] = 0.0
    _skew_into(v[3:6], X, 0, 0)
    _skew_into(v[0:3], X, 0, 3)
    _skew_into(v[3:6], X, 3, 3)


@njit(cache=True, inline="always")
def _skew_into(a, X, r0, c0):
    X[r0, c0 + 1] += -a[2]
    X[r0, c0 + 2] += a[1]
    X[r0 + 1, c0] += a[2]
    X[r0 + 1, c0 + 2] += -a[0]
    X[r0 + 2, c0] += -a[1]
    X[r0 + 2, c0 + 1] += a[0]


# The 6x6 products of :func:`coriolis_from_world` on the structure of their factors: a
# term whose factor is a structural zero (of a body inertia, a motion transform or a
# motion cross-product matrix) is left out, the others are summed in the dense product's
# order from ``0.0``, so every entry equals the dense product's to the last bit.
@njit(cache=True, inline="always")
def _inertia_times_transform(Il, X, T):
    """``T = Il X``: ``Il = [[m 1, -m [c]x], [m [c]x, I_O]]``, ``X = [[E, Y], [0, E]]``."""
    for r in range(3):
        for c in range(3):
            acc = 0.0
            acc += Il[r, r] * X[r, c]
            T[r, c] = acc
            acc = 0.0
            acc += Il[r, r] * X[r, 3 + c]
            for k in range(3):
                if k != r:
                    acc += Il[r, 3 + k] * X[3 + k, 3 + c]
            T[r, 3 + c] = acc
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                if k != r:
                    acc += Il[3 + r, k] * X[k, c]
            T[3 + r, c] = acc
            acc = 0.0
            for k in range(3):
                if k != r:
                    acc += Il[3 + r, k] * X[k, 3 + c]
            for k in range(3):
                acc += Il[3 + r, 3 + k] * X[3 + k, 3 + c]
            T[3 + r, 3 + c] = acc


@njit(cache=True, inline="always")
def _transform_t_times(X, T, out):
    """``out = X^T T`` for a motion transform ``X`` (its lower left block zero)."""
    for r in range(6):
        kmax = 3 if r < 3 else 6
        for c in range(6):
            acc = 0.0
            for k in range(kmax):
                acc += X[k, r] * T[k, c]
            out[r, c] = acc


@njit(cache=True, inline="always")
def _crm_times(cm, s, out):
    """``out = cm s`` for a motion cross-product matrix ``cm`` (see :func:`_crm`)."""
    for r in range(6):
        acc = 0.0
        k0 = 0 if r < 3 else 3
        for k in range(k0, 6):
            if k != r and k != r + 3:
                acc += cm[r, k] * s[k]
        out[r] = acc


@njit(cache=True, inline="always")
def _half_bias_inertia(cm, Iw, h, out):
    """``out = (-cm^T Iw - Iw cm + bar(h)) / 2`` for a motion cross-product matrix ``cm``.

    The products run over all six terms, the structural zeros of ``cm`` included: a sum
    from ``0.0`` does not change when an exact zero times a finite number is added, so
    this equals the sum over the non-zeros bit for bit, and the fixed-length loops
    without branches run faster."""
    for r in range(6):
        for c in range(6):
            t = 0.0  # (cm^T Iw)[r, c]: column r of cm
            for k in range(6):
                t += cm[k, r] * Iw[k, c]
            u = 0.0  # (Iw cm)[r, c]: column c of cm
            for k in range(6):
                u += Iw[r, k] * cm[k, c]
            out[r, c] = 0.5 * (-t - u + _bar_entry(h, r, c))


@njit(cache=True, inline="always")
def _bar_entry(h, r, c):
    """Entry ``(r, c)`` of ``bar(h) = [[0, -[hl]x], [-[hl]x, -[hn]x]]`` (``bar(f) v = crf(v) f``),
    as :func:`_skew_into` writes it into zeros."""
    if r < 3 and c < 3:
        return 0.0
    if r < 3:
        return _skew_entry(h, 0, r, c - 3)
    if c < 3:
        return _skew_entry(h, 0, r - 3, c)
    return _skew_entry(h, 3, r - 3, c - 3)


@njit(cache=True, inline="always")
def _skew_entry(h, o, r, c):
    """``0.0 + (-[h[o:o+3]]x)[r, c]`` (``0.0`` on the diagonal)."""
    if r == c:
        return 0.0
    if r == 0:
        return 0.0 + (h[o + 2] if c == 1 else -h[o + 1])
    if r == 1:
        return 0.0 + (-h[o + 2] if c == 0 else h[o])
    return 0.0 + (h[o + 1] if c == 0 else -h[o])


@njit(cache=True)
def coriolis_matrix(topo, body, q, qd, C):
    """Coriolis matrix ``C(q, qd)`` (n, n) with ``C qd`` the velocity terms of :func:`rnea` and
    ``Mdot - 2 C`` skew-symmetric.

    World-frame spatial quantities at the world origin: ``S_j`` the joint axes,
    ``v_i`` the body velocities, ``I_i`` the body inertias; with
    ``B_i = (crf(v_i) I_i - I_i crm(v_i) + bar(I_i v_i)) / 2`` (``bar(f) v = crf(v) f``),
    ``C_kj = S_k^T (Ic_d crm(v_j) S_j + Bc_d S_j)`` where ``d`` is the deeper of
    ``k, j`` (zero unless one is the other's ancestor) and ``Ic_d``, ``Bc_d`` are
    summed over the subtree of ``d``.
    """
    n = topo.shape[0]
    Rw = np.empty((n, 3, 3))
    pw = np.empty((n, 3))
    joint_placements(topo, body, q, Rw, pw)
    coriolis_from_world(topo, body, Rw, pw, qd, C)


@njit(cache=True)
def coriolis_from_world(topo, body, Rw, pw, qd, C):
    """:func:`coriolis_matrix` on the joints' world placements ``Rw``, ``pw`` (computed)."""
    n = topo.shape[0]
    S = np.zeros((n, 6))
    V = np.empty((n, 6))
    ax = np.empty(3)
    t = np.empty(3)
    for i in range(n):
        for r in range(3):
            ax[r] = (
                Rw[i, r, 0] * body[i, AXIS]
                + Rw[i, r, 1] * body[i, AXIS + 1]
                + Rw[i, r, 2] * body[i, AXIS + 2]
            )
        if topo[i, 0] == REVOLUTE:
            _cross(pw[i], ax, t)  # linear part at the world origin: p x omega
            for r in range(3):
                S[i, r] = t[r]
                S[i, 3 + r] = ax[r]
        else:
            for r in range(3):
                S[i, r] = ax[r]
        lam = topo[i, 1]
        for r in range(6):
            V[i, r] = (V[lam, r] if lam >= 0 else 0.0) + S[i, r] * qd[i]
    Ic = np.empty((n, 6, 6))
    Bc = np.empty((n, 6, 6))
    Sd = np.empty((n, 6))
    Il = np.empty((6, 6))
    X = np.zeros((6, 6))
    cm = np.empty((6, 6))
    T = np.empty((6, 6))
    h = np.empty(6)
    cx = np.empty((3, 3))
    for i in range(n):
        _body_inertia_matrix(body[i], Il, cx)
        # world-frame inertia: Xw^T Il Xw, Xw the transform world -> joint frame i
        _motion_transform(Rw[i], pw[i], X)
        _inertia_times_transform(Il, X, T)
        Iw = Ic[i]
        _transform_t_times(X, T, Iw)
        _crm(V[i], cm)
        mv(Iw, V[i], h)
        _crm_times(cm, S[i], Sd[i])
        # B = (crf(v) I - I crm(v) + bar(I v)) / 2, crf(v) = -crm(v)^T,
        # bar(f) = [[0, -[fl]x], [-[fl]x, -[fn]x]]
        _half_bias_inertia(cm, Iw, h, Bc[i])
    for i in range(n - 1, -1, -1):
        lam = topo[i, 1]
        if lam >= 0:
            for r in range(6):
                for c in range(6):
                    Ic[lam, r, c] += Ic[i, r, c]
                    Bc[lam, r, c] += Bc[i, r, c]
    for k in range(n):
        for j in range(n):
            C[k, j] = 0.0
    Fd = np.empty(6)
    Gd = np.empty(6)
    Hd = np.empty(6)
    for d in range(n):
        # pairs (k, j) with the deeper one d: d with each of its ancestors (and itself)
        mv(Ic[d], Sd[d], Fd)  # column j = d
        mv(Bc[d], S[d], Gd)
        for r in range(6):
            Fd[r] += Gd[r]
        a = d
        while a >= 0:
            C[a, d] = dot(S[a], Fd)
            a = topo[a, 1]
        # row k = d, columns j = proper ancestors of d
        mtv(Ic[d], S[d], Gd)
        mtv(Bc[d], S[d], Hd)
        a = topo[d, 1]
        while a >= 0:
            C[d, a] = dot(Gd, Sd[a]) + dot(Hd, S[a])
            a = topo[a, 1]


# ------------------------------------------------------------------ forward dynamics
@njit(cache=True)
def cholesky_factor(M, L):
    """Lower Cholesky factor of symmetric ``M`` into ``L``; ``False`` if not positive definite.

    No LAPACK, so the kernels that call it stay cached on disk.
    """
    n = M.shape[0]
    for j in range(n):
        for i in range(j):
            L[i, j] = 0.0
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return True


@njit(cache=True)
def cholesky_apply(L, b, x):
    """Solve ``L L^T x = b`` for ``x`` (``x`` may be ``b``)."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@njit(cache=True)
def cholesky_apply_columns(L, B, X, ncol):
    """Solve ``L L^T X = B`` for the first ``ncol`` columns of ``B`` (n, >= ncol) into ``X``
    (``X`` may be ``B``).

    Each column's arithmetic is :func:`cholesky_apply`'s, operation for operation (so the
    results are equal to the last bit); the columns are swept together, row by row, so
    that their independent divisions and sums overlap in the processor instead of
    waiting on one another.
    """
    n = L.shape[0]
    for i in range(n):
        d = L[i, i]
        for c in range(ncol):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / d
    for i in range(n - 1, -1, -1):
        d = L[i, i]
        for c in range(ncol):
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / d


@njit(cache=True)
def cholesky_solve(M, b, x):
    """Solve ``M x = b`` for symmetric positive-definite ``M``; ``False`` if it is not."""
    L = np.empty_like(M)
    if not cholesky_factor(M, L):
        return False
    cholesky_apply(L, b, x)
    return True


@njit(cache=True)
def lu_solve(K, b, x):
    """Solve the square system ``K x = b`` by Gaussian elimination with partial pivoting.

    ``K`` and ``b`` are left unchanged.  Returns ``False`` when a pivot is below
    ``1e-13`` times the largest entry of ``K`` (numerically singular).
    """
    m = K.shape[0]
    U = K.copy()
    y = b.copy()
    scale = 0.0
    for r in range(m):
        for c in range(m):
            scale = max(scale, abs(U[r, c]))
    if not scale > 0.0:
        return False
    for j in range(m):
        p = j
        for r in range(j + 1, m):
            if abs(U[r, j]) > abs(U[p, j]):
                p = r
        if not abs(U[p, j]) > 1e-13 * scale:
            return False
        if p != j:
            for c in range(m):
                U[j, c], U[p, c] = U[p, c], U[j, c]
            y[j], y[p] = y[p], y[j]
        for r in range(j + 1, m):
            f = U[r, j] / U[j, j]
            if f != 0.0:
                for c in range(j, m):
                    U[r, c] -= f * U[j, c]
                y[r] -= f * y[j]
    for i in range(m - 1, -1, -1):
        s = y[i]
        for c in range(i + 1, m):
            s -= U[i, c] * x[c]
        x[i] = s / U[i, i]
    return True


@njit(cache=True)
def forward_dynamics(topo, body, gravity, q, qd, tau, qdd):
    """``qdd = M(q)^-1 (tau - C(q, qd) qd - G(q))`` into ``qdd``; ``False`` if M is not SPD."""
    n = topo.shape[0]
    M = np.empty((n, n))
    crba(topo, body, q, M)
    h = np.empty(n)
    rnea(topo, body, gravity, q, qd, np.zeros(n), h)
    return cholesky_solve(M, tau - h, qdd)


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
