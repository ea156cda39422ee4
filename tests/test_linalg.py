"""The dense kernels of ``cooplift._linalg`` against NumPy/LAPACK and their own invariants."""

from __future__ import annotations

import numpy as np
import pytest

from cooplift import _linalg as LA


def _system(rng, n, swap=True):
    A = rng.normal(size=(n, n)) + n * np.eye(n)
    if swap and n > 1:
        A[[0, -1]] = A[[-1, 0]]  # the first pivot lies in the last row
    return A, rng.normal(size=n)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 21])
def test_gauss_solve_solves_the_system(n):
    rng = np.random.default_rng(n)
    A, b = _system(rng, n)
    W, x = A.copy(), b.copy()
    assert LA.gauss_solve(W, x, n, 0.0)
    np.testing.assert_allclose(A @ x, b, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-11, atol=1e-12)


def test_gauss_solve_in_augmented_form_matches_separate_arrays_bit_for_bit():
    rng = np.random.default_rng(7)
    for n in (1, 3, 6):
        A, b = _system(rng, n)
        Ab = np.hstack([A, b[:, None]])
        LA.gauss_solve(Ab, Ab[:, n], n, -1.0)
        W, x = A.copy(), b.copy()
        LA.gauss_solve(W, x, n, -1.0)
        assert Ab[:, n].tobytes() == x.tobytes()


def test_gauss_solve_refuses_a_pivot_at_or_below_the_tolerance():
    A = np.array([[1.0, 2.0], [2.0, 4.0]])  # rank 1
    assert not LA.gauss_solve(A.copy(), np.ones(2), 2, 1e-14)
    with pytest.raises(ZeroDivisionError):  # untested pivot: numba's Python error model
        LA.gauss_solve(A.copy(), np.ones(2), 2, -1.0)


def test_solve3_leaves_its_inputs_and_equals_gauss_solve():
    rng = np.random.default_rng(11)
    M, b = _system(rng, 3)
    M0, b0 = M.copy(), b.copy()
    out, LU = np.empty(3), np.empty((3, 3))
    LA.solve3(M, b, out, LU)
    assert M.tobytes() == M0.tobytes() and b.tobytes() == b0.tobytes()
    W, x = M.copy(), b.copy()
    LA.gauss_solve(W, x, 3, -1.0)
    assert out.tobytes() == x.tobytes()
    np.testing.assert_allclose(M @ out, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n", [2, 6, 21])
def test_lu_factor_and_solve_solve_several_right_hand_sides(n):
    rng = np.random.default_rng(100 + n)
    A, _ = _system(rng, n)
    F, piv = A.copy(), np.zeros(n, dtype=np.int64)
    assert LA.lu_factor(F, piv, n) > 0.0
    for _ in range(3):
        b = rng.normal(size=n)
        x = b.copy()
        LA.lu_solve(F, piv, n, x)
        np.testing.assert_allclose(A @ x, b, rtol=1e-11, atol=1e-11)
    assert LA.lu_factor(np.zeros((n, n)), piv, n) == 0.0


def test_cholesky_and_spd_inverse():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(5, 5))
    S = X @ X.T + 5 * np.eye(5)
    L = S.copy()
    assert LA.cholesky_inplace(L, 5)
    np.testing.assert_allclose(L, np.linalg.cholesky(S), rtol=1e-12, atol=1e-13)
    assert np.all(np.triu(L, 1) == 0.0)
    Sinv, work = np.empty((5, 5)), np.empty((5, 5))
    assert LA.spd_inverse(S, Sinv, work, 5)
    np.testing.assert_allclose(Sinv @ S, np.eye(5), atol=1e-12)
    assert np.array_equal(Sinv, Sinv.T)
    assert not LA.cholesky_inplace(-S.copy(), 5)
    assert not LA.spd_inverse(np.diag([1.0, 1e-20]), np.empty((2, 2)), np.empty((2, 2)), 2)


def test_inv3_inverts_and_marks_a_singular_matrix_with_nan():
    rng = np.random.default_rng(9)
    a = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    out = np.empty((3, 3))
    det = LA.inv3(a, out)
    assert det == pytest.approx(np.linalg.det(a), rel=1e-12)
    np.testing.assert_allclose(out @ a, np.eye(3), atol=1e-12)
    sentinel = np.full((3, 3), 7.0)
    assert LA.inv3(np.ones((3, 3)), sentinel) == 0.0
    assert np.all(np.isnan(sentinel))  # no stale inverse survives
