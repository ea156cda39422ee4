"""The warm step's structure-exploiting kernels: the same numbers as the dense forms.

The lean residual of the chord step skips the zero entries of A and of the Gram factor
F = B L (B of a mechanical system has rows of zeros, A a block of zeros and an identity)
and forms P G P on its upper triangle.  Theory says each skipped term is an exact +-0.0
added to a sum that is never -0.0, and each mirrored entry the same products summed in
the same order: so every result must equal the dense kernel's to the last bit, and the
warm solutions must still solve the CARE (residual, SciPy's solution, LQR at equilibrium).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from cooplift.riccati import WarmCARE, care_residual, kernels, lqr_gain


def _bits(X) -> np.ndarray:
    return np.ascontiguousarray(X, dtype=np.float64).view(np.int64)


def _mechanical(rng, k: int, m: int, zeros_in_b: bool):
    """A = [[0, I], [S1, S2]], B = [0; X] (``k`` positions, ``m`` inputs), Q, R weights."""
    n = 2 * k
    A = np.zeros((n, n))
    A[:k, k:] = np.eye(k)
    A[k:, :k] = rng.normal(size=(k, k))
    A[k:, k:] = -np.abs(rng.normal(size=(k, k)))
    B = np.zeros((n, m))
    X = rng.normal(size=(k, m))
    if zeros_in_b:
        X[rng.random(size=(k, m)) < 0.5] = 0.0
        for c in range(m):  # every input acts somewhere
            X[c % k, c] = 1.0 + rng.random()
    B[k:] = X
    Q = np.diag(np.r_[rng.uniform(1, 10, k), rng.uniform(0.1, 1, k)])
    Lr = rng.normal(size=(m, m))
    R = Lr @ Lr.T + m * np.eye(m)
    return A, B, Q, R


def _gram_factor(B, R):
    Rinv = np.linalg.inv(R)
    Rinv = 0.5 * (Rinv + Rinv.T)
    L = np.zeros_like(Rinv)
    F = np.zeros_like(B)
    assert kernels._factor_gram(B, Rinv, L, F)
    return Rinv, F


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("k, m", [(3, 3), (3, 9), (7, 7)])
def test_lean_residual_is_the_dense_residual_bit_for_bit(seed, k, m):
    rng = np.random.default_rng(seed)
    A, B, Q, R = _mechanical(rng, k, m, zeros_in_b=seed % 2 == 0)
    n = A.shape[0]
    Rinv, F = _gram_factor(B, R)
    P = sla.solve_continuous_are(A, B, Q, R)
    P = 0.5 * (P + P.T) + 1e-3 * rng.normal(size=(n, n))  # away from the solution too
    P = 0.5 * (P + P.T)
    z = lambda *s: np.zeros(s)  # noqa: E731
    T1, T2, Res, W = z(n, n), z(n, n), z(n, n), z(m, n)
    res = kernels._residual(A, F, Q, P, T1, T2, Res, W, n)
    T1b, Resb, Wb, PGP, T2b = z(n, n), z(n, n), z(m, n), z(n, n), z(n, n)
    resb = kernels._residual_lean(A, F, Q, P, T1b, Resb, Wb, PGP, n)
    assert _bits(resb) == _bits(res)
    np.testing.assert_array_equal(_bits(Resb), _bits(Res))
    np.testing.assert_array_equal(_bits(T1b), _bits(T1))
    np.testing.assert_array_equal(_bits(Wb), _bits(W))
    kernels._gp_rows(F, Wb, T2b, n)
    np.testing.assert_array_equal(_bits(T2b), _bits(T2))
    # the mirrored Gram product is exactly symmetric and is P G P
    np.testing.assert_array_equal(_bits(PGP), _bits(PGP.T))
    G = B @ Rinv @ B.T
    np.testing.assert_allclose(PGP, P @ G @ P, rtol=1e-10, atol=1e-12 * np.abs(PGP).max())
    # and the relative residual is care_residual's
    assert res == pytest.approx(care_residual(A, B, Q, R, P), rel=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_gain_rows_is_the_entrywise_product(seed):
    rng = np.random.default_rng(seed)
    n, m = 8, 4
    BR = rng.normal(size=(n, m))
    BR[rng.random(size=(n, m)) < 0.5] = 0.0
    P = rng.normal(size=(n, n))
    K = np.zeros((m, n))
    kernels._gain_rows(BR, P, K, n, m)
    ref = np.zeros((m, n))
    for c in range(m):  # the sum written entry by entry, in increasing i
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += BR[i, c] * P[i, j]
            ref[c, j] = s
    np.testing.assert_array_equal(_bits(K), _bits(ref))


def _sequence(rng, k, m, steps, zeros_in_b):
    """A slowly varying stabilisable sequence (the SDRE situation: 1 kHz samples)."""
    A0, B0, Q, R = _mechanical(rng, k, m, zeros_in_b)
    dA = np.zeros_like(A0)
    dA[k:] = 0.3 * rng.normal(size=(k, 2 * k))
    dB = np.zeros_like(B0)
    dB[k:] = 0.1 * rng.normal(size=(k, m)) * (B0[k:] != 0)
    w = rng.uniform(0.5, 2.0)
    out = []
    for s in range(steps):
        t = 1e-3 * s
        out.append((A0 + np.sin(w * t) * dA, B0 + np.sin(0.7 * w * t) * dB, Q, R))
    return out


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("k, m, zeros", [(3, 3, True), (3, 9, False), (7, 7, True)])
def test_warm_equals_scipy_on_random_stabilisable_sequences(seed, k, m, zeros):
    rng = np.random.default_rng(100 + seed)
    seq = _sequence(rng, k, m, 120, zeros)
    solver = WarmCARE(2 * k, m)
    for j, (A, B, Q, R) in enumerate(seq):
        P, K = solver.solve_with_gain(A, B, Q, R)
        if j % 10 == 0 or j == len(seq) - 1:
            Ps = sla.solve_continuous_are(A, B, Q, R)
            assert np.linalg.norm(P - Ps) <= 1e-8 * np.linalg.norm(Ps)
            assert care_residual(A, B, Q, R, P) <= 1e-8
            np.testing.assert_allclose(K, np.linalg.solve(R, B.T @ P), rtol=1e-12, atol=1e-12)
            assert np.all(np.linalg.eigvals(A - B @ K).real < 0)
    st = solver.stats
    assert st.cold_solves == 1 and st.fallbacks == 0
    assert st.newton_iterations / (st.calls - 1) < 2.5  # the warm (chord) path did the work


def test_sdre_gain_at_equilibrium_is_the_lqr_gain():
    """At an equilibrium the SDC matrices are the linearisation: the warm gain is LQR's."""
    rng = np.random.default_rng(7)
    A, B, Q, R = _mechanical(rng, 3, 3, zeros_in_b=True)
    solver = WarmCARE(6, 3)
    for s in range(6):  # arrive at the equilibrium along a short sequence, then hold it
        solver.gain(A * (1.0 + 1e-4 * (5 - s)), B, Q, R)
    K = solver.gain(A, B, Q, R)
    assert solver.stats.cold_solves == 1
    np.testing.assert_allclose(K, lqr_gain(A, B, Q, R), rtol=1e-8, atol=1e-10)
