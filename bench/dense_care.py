"""The dense 12-state, 6-input CARE sequence of the Riccati benchmark and tests.

The matrices are the arms' own: the stacked (``overall`` policy) state-dependent
coefficients of both Paper B arms, ``A = blkdiag(A_L, A_R)``,
``B = blkdiag(B_L, B_R)`` (SPEC eq. 30, from :meth:`cooplift.plants.arm.PlanarArm.sdc`),
evaluated at 1 kHz along the joint reference of the shipped ``paper-b-cooperative``
scenario, with the weights its nominal SDRE uses (``weights="scenario"``:
``Q = c^2 blkdiag(Qhat_L, Qhat_R)``, ``R = blkdiag(Rhat_L, Rhat_R)``, the calibrated
p = 1) or SPEC §9's proposal (``weights="spec"``: ``Qhat = 5e4 blkdiag(I3, 0)``,
``Rhat = 1e-2 diag(0.1, 0.1, 1)`` and ``1e-2 diag(0.1, 0.1, 0.1)``, p = 4, the weights
of the block-structured cases of ``bench_riccati.py``; a harder, worse-conditioned
problem).  A fixed orthogonal change of state coordinates
``T`` and of input coordinates ``U`` (QR factors of seeded Gaussian matrices) turns
them into ``T'AT``, ``T'BU``, ``T'QT``, ``U'RU``: the same Riccati problems
(``P_rot = T'PT``, same closed-loop spectrum) with every entry non-zero, so no
block structure is left to exploit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["T0", "dense_arm_sequence", "rotation"]

#: Start of the 1 kHz window on the Paper B path [s] (mid-path: fastest motion).
T0 = 2.0
DT = 1e-3


def rotation(n: int, seed: int) -> np.ndarray:
    """A fixed n×n orthogonal matrix (Q factor of a seeded Gaussian matrix, sign-fixed)."""
    g = np.random.default_rng(seed).standard_normal((n, n))
    q, r = np.linalg.qr(g)
    return q * np.sign(np.diag(r))


def dense_arm_sequence(
    steps: int = 1000, *, rotate: bool = True, t0: float = T0, weights: str = "scenario"
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """``steps`` consecutive CARE data ``(A, B, Q, R)`` (12×12, 12×6, 12×12, 6×6).

    ``rotate=False`` gives the block-diagonal originals; ``weights`` is
    ``"scenario"`` or ``"spec"`` (see the module docstring).
    """
    if weights not in ("scenario", "spec"):
        raise ValueError(f"weights must be 'scenario' or 'spec', got {weights!r}")
    from cooplift.plants.dual_arm import DualArm
    from cooplift.scenarios import load_scenario

    sc = load_scenario("paper-b-cooperative")
    nominal = DualArm(*sc.arm_params(), sc.object.params())
    arms = nominal.arms
    ref = sc.reference(arms)
    c = sc.controller
    Qhat = [np.diag([w.q] * 3 + [w.q * w.v] * 3) for w in (c.left, c.right)]
    Rhat = [np.diag(w.r) for w in (c.left, c.right)]
    # state order [qL, qR, qdL, qdR] regrouped per arm: [qL, qdL, qR, qdR]
    Q = np.zeros((12, 12))
    R = np.zeros((6, 6))
    if weights == "spec":
        Qhat = [np.diag([5e4] * 3 + [0.0] * 3)] * 2
        Rhat = [np.diag(1e-2 * np.array([0.1, 0.1, 1.0])), np.diag(1e-2 * np.array([0.1] * 3))]
        scale = 1.0
    else:
        scale = c.c**2
    for k in range(2):
        Q[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = scale * Qhat[k]
        R[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = Rhat[k]
    T = rotation(12, 1234)
    U = rotation(6, 5678)
    out = []
    for i in range(steps):
        r = ref(t0 + i * DT)
        A = np.zeros((12, 12))
        B = np.zeros((12, 6))
        for k in range(2):
            Ak, Bk = arms[k].sdc(r.position[3 * k : 3 * k + 3], r.velocity[3 * k : 3 * k + 3])
            A[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = Ak
            B[6 * k : 6 * k + 6, 3 * k : 3 * k + 3] = Bk
        if rotate:
            Ar = np.ascontiguousarray(T.T @ A @ T)
            Br = np.ascontiguousarray(T.T @ B @ U)
            Qr = T.T @ Q @ T
            Rr = U.T @ R @ U
            out.append((Ar, Br, 0.5 * (Qr + Qr.T), 0.5 * (Rr + Rr.T)))
        else:
            out.append((A, B, Q.copy(), R.copy()))
    return out
