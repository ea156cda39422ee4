"""Tests of the fast Riccati paths: warm extrapolation and chord inverse, the cold stages.

Each check comes from theory or an independent solver: warm P against a cold
solve at every step of the dense benchmark sequence, the stored inverse against
``M X = I``, the quasi-triangular Lyapunov solve against its residual, block
splitting against the same problem rotated into a dense one, and the typed
errors where no stabilising solution exists.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from cooplift.errors import RiccatiError
from cooplift.riccati import WarmCARE, care, care_residual, kernels, solve_care

ROOT = Path(__file__).resolve().parents[2]
_SEQ: dict = {}


def _dense_module():
    if "mod" not in _SEQ:
        path = ROOT / "bench" / "dense_care.py"
        spec = importlib.util.spec_from_file_location("dense_care", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _SEQ["mod"] = mod
    return _SEQ["mod"]


def _dense(weights: str, steps: int = 1000):
    key = (weights, steps)
    if key not in _SEQ:
        _SEQ[key] = _dense_module().dense_arm_sequence(steps, weights=weights)
    return _SEQ[key]


def _hurwitz(M) -> bool:
    return bool(np.all(np.linalg.eigvals(M).real < 0))


def _rel_fro(X, Y) -> float:
    return float(np.linalg.norm(X - Y) / np.linalg.norm(Y))


# ------------------------------------------------------------------ warm path
@pytest.mark.parametrize("weights", ["scenario", "spec"])
def test_warm_within_1e8_of_cold_at_every_step_of_the_dense_sequence(weights):
    """The issue's acceptance: P within 1e-8 of the cold solution, every one of 1,000 steps."""
    seq = _dense(weights)
    solver = WarmCARE(12, 6)
    worst = 0.0
    for data in seq:
        P = solver.solve(*data)
        Pc = solve_care(*data)
        worst = max(worst, _rel_fro(P, Pc))
    assert worst <= 1e-8
    # the bound actually kept is the solver's tolerance (1e-9), with margin
    assert worst <= 2.0 * solver.tol
    st = solver.stats
    assert st.fallbacks == 0 and st.cold_solves == 1
    # the quadratic start is within the tolerance already: one chord step per call
    assert st.newton_iterations / (st.calls - 1) < 1.5


def test_warm_result_is_stabilising_and_small_residual_on_dense_sequence():
    seq = _dense("spec", 200)
    solver = WarmCARE(12, 6)
    for k, (A, B, Q, R) in enumerate(seq):
        P = solver.solve(A, B, Q, R)
        if k % 25 == 0:
            assert care_residual(A, B, Q, R, P) <= 1e-8
            assert _hurwitz(A - B @ np.linalg.solve(R, B.T @ P))


def test_warm_sequence_same_bytes_twice():
    seq = _dense("scenario", 150)
    runs = []
    for _ in range(2):
        solver = WarmCARE(12, 6)
        runs.append(np.array([solver.solve_with_gain(*d)[1] for d in seq]))
    assert runs[0].tobytes() == runs[1].tobytes()


def test_extrapolation_order_switches_at_a_kink_and_stays_exact():
    """A sequence whose slope jumps: quadratic extrapolation overshoots, the result stays exact."""
    seq = _dense("scenario", 80)
    # run forward 40 steps, then backwards: a kink in every entry of A(t)
    kinked = seq[:40] + seq[39::-1]
    solver = WarmCARE(12, 6)
    ist = solver.kernel_state()[1]
    h = ist[: kernels.HEADER]
    refok = ist[h[kernels.H_REFOK] :][:1]
    linear_seen = False
    for data in kinked:
        P = solver.solve(*data)
        linear_seen |= bool(refok[0] & kernels.REF_LINEAR)
        assert _rel_fro(P, solve_care(*data)) <= 2.0 * solver.tol
    assert linear_seen  # at the kink linear predicted better, and was used next
    assert solver.stats.fallbacks == 0


def test_warm_start_formula():
    rng = np.random.default_rng(0)
    P, P1, P2 = (rng.standard_normal((4, 4)) for _ in range(3))
    out = np.empty((3, 3))
    sidx = np.array([0, 2, 3])
    ix = np.ix_(sidx, sidx)
    for order, want in (
        (0, P[ix]),
        (1, 2 * P[ix] - P1[ix]),
        (2, 3 * P[ix] - 3 * P1[ix] + P2[ix]),
    ):
        kernels._warm_start(P, P1, P2, sidx, order, out)
        np.testing.assert_allclose(out, want, rtol=0, atol=1e-14)


@pytest.mark.parametrize("N", [1, 3, 21, 78])
def test_stored_inverse_and_its_product(N):
    rng = np.random.default_rng(N)
    M = rng.standard_normal((N, N)) + 0.5 * np.eye(N)
    Mf = M.copy()
    piv = np.zeros(N, np.int64)
    assert kernels.lu_factor(Mf, piv, N) > 0.0
    XT = np.empty((N, N))
    kernels.lu_inverse_t(Mf, piv, N, XT, np.empty((N, N)))
    cond = np.linalg.cond(M)
    np.testing.assert_allclose(M @ XT.T, np.eye(N), atol=1e-13 * cond)
    b = rng.standard_normal(N)
    y = np.empty(N)
    kernels.inverse_apply_t(XT, N, b, y)
    np.testing.assert_allclose(y, np.linalg.solve(M, b), rtol=0, atol=1e-12 * cond)


# ------------------------------------------------------------------ cold path
@pytest.mark.parametrize("seed", range(6))
def test_quasi_triangular_lyapunov(seed):
    rng = np.random.default_rng(seed)
    n = 7
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)  # stable, with complex pairs
    T, _ = sla.schur(A, output="real")
    assert np.any(np.abs(np.diag(T, -1)) > 0)  # 2x2 blocks are exercised
    C = rng.standard_normal((n, n))
    Y = np.zeros((n, n))
    assert kernels.quasi_triangular_lyapunov(T, C, Y, np.empty((4, 5)))
    np.testing.assert_allclose(T.T @ Y + Y @ T, C, atol=1e-12 * np.abs(C).max())


def test_quasi_triangular_lyapunov_singular():
    T = np.diag([1.0, -1.0])  # lambda_1 + lambda_2 = 0: T'Y + Y T = C is singular
    assert not kernels.quasi_triangular_lyapunov(T, np.eye(2), np.zeros((2, 2)), np.zeros((4, 5)))


def _components(A, B, Q, R):
    lab = np.empty(A.shape[0] + B.shape[1], np.int64)
    return kernels.cold_components(A, B, Q, R, lab), lab


def test_components_of_a_permuted_block_problem():
    A = np.zeros((5, 5))
    A[0, 3] = A[3, 0] = A[1, 4] = 1.0
    B = np.zeros((5, 3))
    B[0, 1] = B[1, 0] = B[2, 0] = 1.0  # input 2 reaches no state
    Q = np.eye(5)
    Q[2, 4] = Q[4, 2] = 0.5
    count, lab = _components(A, B, Q, np.eye(3))
    assert count == 2
    assert list(lab[:5]) == [0, 1, 1, 0, 1]
    assert list(lab[5:]) == [1, 0, -1]
    # a block of states without an input is not split off
    B[:, 0] = 0.0
    assert _components(A, B, Q, np.eye(3))[0] == 0
    # R coupling merges inputs (and so their blocks)
    B[1, 0] = 1.0
    R = np.eye(3)
    R[0, 1] = R[1, 0] = 0.1
    assert _components(A, B, Q, R)[0] == 1


def _two_arm_problem(seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(2):
        L = rng.standard_normal((3, 3))
        Dinv = np.linalg.inv(L @ L.T + 2.0 * np.eye(3))
        A = np.zeros((6, 6))
        A[:3, 3:] = np.eye(3)
        A[3:, 3:] = -Dinv @ (0.3 * rng.standard_normal((3, 3)) + 0.5 * np.eye(3))
        B = np.zeros((6, 3))
        B[3:] = Dinv
        out.append((A, B, sla.block_diag(5e4 * np.eye(3), np.zeros((3, 3))), np.diag([1e-3] * 3)))
    return tuple(sla.block_diag(out[0][i], out[1][i]) for i in range(4))


@pytest.mark.parametrize("seed", range(3))
def test_block_split_equals_the_rotated_dense_solve(seed):
    A, B, Q, R = _two_arm_problem(seed)
    # shuffle states and inputs: the blocks are interleaved, still found
    ps = np.random.default_rng(10 + seed).permutation(12)
    pi = np.random.default_rng(20 + seed).permutation(6)
    A, B, Q, R = A[np.ix_(ps, ps)], B[np.ix_(ps, pi)], Q[np.ix_(ps, ps)], R[np.ix_(pi, pi)]
    count, _ = _components(A, B, Q, R)
    assert count == 2
    P = solve_care(A, B, Q, R)
    mod = _dense_module()
    T, U = mod.rotation(12, 99), mod.rotation(6, 98)
    Pd = solve_care(T.T @ A @ T, T.T @ B @ U, T.T @ Q @ T, U.T @ R @ U)  # one dense block
    assert _rel_fro(P, T @ Pd @ T.T) < 1e-9
    assert care_residual(A, B, Q, R, P) < 1e-12
    assert np.all(P[np.ix_(ps < 6, ps >= 6)] == 0.0)  # exactly block diagonal
    assert _rel_fro(P, care._solve_careful(A, B, Q, R, 1e-8)) < 1e-10


@pytest.mark.parametrize("seed", range(3))
def test_small_blocks_are_split_and_match_the_whole_solve(seed):
    """Blocks of 1, 2, 3 and 4 states (one with two inputs) are solved one by one in the kernel.

    The assembly must be the stabilising solution of the whole problem: scipy's
    solver on the same data, and our careful path, which solves it unsplit.
    """
    rng = np.random.default_rng(40 + seed)
    sizes, inputs = (1, 2, 3, 4), (1, 1, 1, 2)
    blocks = []
    for ns, ni in zip(sizes, inputs, strict=True):
        A = rng.standard_normal((ns, ns)) + 0.5 * np.eye(ns)  # unstable modes, mostly
        B = rng.standard_normal((ns, ni))
        W = rng.standard_normal((ns, ns))
        blocks.append((A, B, W @ W.T + 0.1 * np.eye(ns), np.diag(rng.uniform(0.1, 2.0, ni))))
    A, B, Q, R = (sla.block_diag(*(b[i] for b in blocks)) for i in range(4))
    ps = rng.permutation(10)
    pi = rng.permutation(5)
    A, B, Q, R = A[np.ix_(ps, ps)], B[np.ix_(ps, pi)], Q[np.ix_(ps, ps)], R[np.ix_(pi, pi)]
    count, lab = _components(A, B, Q, R)
    assert count == 4
    P = care._solve_fast(A, B, Q, R, care.RESIDUAL_RTOL)
    assert P is not None  # taken by the compiled path
    assert _rel_fro(P, sla.solve_continuous_are(A, B, Q, R)) < 1e-10
    assert _rel_fro(P, care._solve_careful(A, B, Q, R, 1e-8)) < 1e-10
    assert care_residual(A, B, Q, R, P) < 1e-12
    other = lab[:10][:, None] != lab[:10][None, :]
    assert np.all(P[other] == 0.0)  # exactly block diagonal
    G = B @ np.linalg.solve(R, B.T)
    assert np.all(np.linalg.eigvals(A - G @ P).real < 0)


def test_block_split_keeps_the_typed_error():
    A, B, Q, R = _two_arm_problem(0)
    A[6, 6] = 1.0  # an unstable position mode in the second arm...
    B[6:9, :] = 0.0  # ...that no input reaches (B acts on the velocities)
    A[6, 9:12] = 0.0
    with pytest.raises(RiccatiError) as exc:
        solve_care(A, B, Q, R)
    assert exc.value.cause == "not-stabilisable"


def test_polish_in_the_kernel_matches_the_careful_path():
    """SPEC weights: the Schur solution needs the Newton polish, now done in the kernel."""
    A, B, Q, R = _two_arm_problem(4)
    A, B, Q, R = A[:6, :6].copy(), B[:6, :3].copy(), Q[:6, :6].copy(), R[:3, :3].copy()
    fast = care._solve_fast(A, B, Q, R, care.RESIDUAL_RTOL)
    assert fast is not None
    assert care_residual(A, B, Q, R, fast) <= care.POLISH_RTOL
    assert _rel_fro(fast, care._solve_careful(A, B, Q, R, care.RESIDUAL_RTOL)) < 1e-10


def test_schur_certificate_accepts_semidefinite_weights():
    """Q = diag(1, 0) per channel: Q + PGP - Res is only semidefinite, certificate 2 proves it."""
    A = np.kron(np.eye(3), np.array([[0.0, 1.0], [0.0, -0.1]]))
    B = np.kron(np.eye(3), np.array([[0.0], [1.0]]))
    A[1, 2] = 0.3  # couple the channels: one block
    Q = np.kron(np.eye(3), np.diag([1.0, 0.0]))
    R = np.eye(3) * 0.01
    P = care._solve_fast(A, B, Q, R, care.RESIDUAL_RTOL)
    assert P is not None  # accepted in the kernel or by the eigenvalue check
    assert _hurwitz(A - B @ np.linalg.solve(R, B.T @ P))
    assert _rel_fro(P, sla.solve_continuous_are(A, B, Q, R)) < 1e-9


@pytest.mark.parametrize("n", [1, 2, 6])
def test_small_problems_take_the_compiled_path(n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, 1))
    Q = np.eye(n)
    R = np.eye(1)
    P = care._solve_fast(A, B, Q, R, care.RESIDUAL_RTOL)
    assert P is not None
    assert _rel_fro(P, sla.solve_continuous_are(A, B, Q, R)) < 1e-10


def _arm_blocks():
    return [(range(6), range(3)), (range(6, 12), range(3, 6))]


@pytest.mark.parametrize("where", ["A", "B", "Q", "R"])
def test_first_call_detects_a_block_violation(where):
    """The first call (no warm start) skips the kernel: its off-block check is done in Python."""
    A, B, Q, R = (x.copy() for x in _two_arm_problem(7))
    if where == "A":
        A[1, 8] = 0.3
    elif where == "B":
        B[2, 4] = 0.2
    elif where == "Q":
        Q[0, 7] = Q[7, 0] = 1.0
    else:
        R[0, 4] = R[4, 0] = 1e-4
    solver = WarmCARE(12, 6, blocks=_arm_blocks())
    P = solver.solve(A, B, Q, R)
    assert solver.stats.block_violations == 1
    assert _rel_fro(P, solve_care(A, B, Q, R)) < 1e-9
    # a clean first call is no violation, and the second call is warm
    solver = WarmCARE(12, 6, blocks=_arm_blocks())
    A0, B0, Q0, R0 = _two_arm_problem(7)
    solver.solve(A0, B0, Q0, R0)
    solver.solve(1.001 * A0, B0, Q0, R0)
    assert solver.stats.block_violations == 0 and solver.stats.cold_solves == 2
    assert solver.stats.newton_iterations > 0


def test_first_call_input_in_no_block():
    A, B, Q, R = _two_arm_problem(8)
    B = np.hstack([B, np.zeros((12, 1))])
    R = sla.block_diag(R, [[1.0]])
    blocks = _arm_blocks()
    solver = WarmCARE(12, 7, blocks=blocks)
    P, K = solver.solve_with_gain(A, B, Q, R)
    assert solver.stats.block_violations == 0
    assert np.all(K[6] == 0.0)  # the input reaches no state: zero gain, P as without it
    assert _rel_fro(P, solve_care(A, B[:, :6], Q, R[:6, :6])) < 1e-12
    R2 = R.copy()
    R2[6, 0] = R2[0, 6] = 1e-4  # the unassigned input is coupled: a violation
    solver = WarmCARE(12, 7, blocks=blocks)
    solver.solve(A, B, Q, R2)
    assert solver.stats.block_violations == 1


def test_first_call_bad_input_is_a_typed_error():
    A, B, Q, R = (x.copy() for x in _two_arm_problem(9))
    A[3, 3] = np.nan
    with pytest.raises(RiccatiError) as exc:
        WarmCARE(12, 6, blocks=_arm_blocks()).solve(A, B, Q, R)
    assert exc.value.cause == "non-finite"
