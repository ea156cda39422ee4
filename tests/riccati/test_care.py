"""Tests of cooplift.riccati: numbers from theory, cross-checks between backends."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numba import njit

from cooplift.errors import CoopliftError
from cooplift.riccati import (
    RiccatiError,
    WarmCARE,
    care_residual,
    detect_blocks,
    lqr_gain,
    newton_kleinman_reference,
    solve_care,
)
from cooplift.riccati.kernels import newton_kleinman_block, nk_work_size

FUZZ = settings(derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def rel(X, Y):
    return float(np.max(np.abs(X - Y)) / max(1e-300, np.max(np.abs(Y))))


def hurwitz(M):
    return bool(np.all(np.linalg.eigvals(M).real < 0))


def closed_loop(A, B, R, P):
    return A - B @ np.linalg.solve(R, B.T @ P)


def random_system(seed, n, m):
    """Generic (hence stabilisable and detectable) random CARE data."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    L = rng.standard_normal((n, n))
    Q = L @ L.T / n + 1e-3 * np.eye(n)
    M = rng.standard_normal((m, m))
    R = M @ M.T / m + 0.1 * np.eye(m)
    return A, B, Q, R


def arm_like(rng, q=5e4, r=(1e-3, 1e-3, 1e-2)):
    """Structure of SPEC eq. (30): A = [[0, I], [0, -D^-1 (C + Bv)]], B = [0; D^-1]."""
    L = rng.standard_normal((3, 3))
    D = L @ L.T + 2.0 * np.eye(3)
    Dinv = np.linalg.inv(D)
    C = 0.3 * rng.standard_normal((3, 3)) + np.diag([0.5, 0.4, 0.2])
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, 3:] = -Dinv @ C
    B = np.zeros((6, 3))
    B[3:] = Dinv
    Q = sla.block_diag(q * np.eye(3), np.zeros((3, 3)))
    return A, B, Q, np.diag(r)


def two_arms(seed):
    rng = np.random.default_rng(seed)
    A1, B1, Q1, R1 = arm_like(rng)
    A2, B2, Q2, R2 = arm_like(rng, r=(1e-3, 1e-3, 1e-3))
    return (
        sla.block_diag(A1, A2),
        sla.block_diag(B1, B2),
        sla.block_diag(Q1, Q2),
        sla.block_diag(R1, R2),
    )


ARM_BLOCKS = [(range(6), range(3)), (range(6, 12), range(3, 6))]


# ----------------------------------------------------------------- closed forms
@pytest.mark.parametrize(
    ("a", "b", "q", "r"),
    [(1.0, 1.0, 1.0, 1.0), (-2.0, 0.5, 3.0, 0.1), (0.0, 2.0, 1.0, 4.0), (5.0, 1e-2, 1e-3, 1e2)],
)
def test_scalar_closed_form(a, b, q, r):
    p = (a + np.sqrt(a * a + b * b * q / r)) * r / (b * b)
    P = solve_care([[a]], [[b]], [[q]], [[r]])
    assert P.shape == (1, 1)
    assert P[0, 0] == pytest.approx(p, rel=1e-12)
    K = lqr_gain([[a]], [[b]], [[q]], [[r]])
    assert K[0, 0] == pytest.approx(b * p / r, rel=1e-12)


@FUZZ
@given(
    a=st.floats(-10, 10),
    b=st.floats(0.1, 10),
    q=st.floats(0.01, 100),
    r=st.floats(0.01, 100),
)
def test_scalar_closed_form_fuzz(a, b, q, r):
    p = (a + np.sqrt(a * a + b * b * q / r)) * r / (b * b)
    P = solve_care([[a]], [[b]], [[q]], [[r]])
    assert P[0, 0] == pytest.approx(p, rel=1e-10)


def test_double_integrator_closed_form():
    # x'' = u, Q = diag(q, 0), R = r: K = [sqrt(q/r), sqrt(2) (q/r)^(1/4)]
    q, r = 4.0, 0.25
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    K = lqr_gain(A, B, np.diag([q, 0.0]), [[r]])
    np.testing.assert_allclose(K, [[np.sqrt(q / r), np.sqrt(2.0) * (q / r) ** 0.25]], rtol=1e-12)


# ------------------------------------------------------------ random systems
@FUZZ
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8), data=st.data())
def test_random_stabilisable_residual(seed, n, data):
    # m >= n/2 keeps the draws well conditioned: with one input and eight states the
    # controllability Gramian alone makes P ~ 1e6 and puts the rounding floor of the
    # residual (for any solver, scipy included) near 1e-9.
    m = data.draw(st.integers(max(1, n // 2), n))
    A, B, Q, R = random_system(seed, n, m)
    P = solve_care(A, B, Q, R)
    assert care_residual(A, B, Q, R, P) < 1e-9
    np.testing.assert_array_equal(P, P.T)
    assert hurwitz(closed_loop(A, B, R, P))
    assert np.all(np.linalg.eigvalsh(P) > -1e-9 * np.abs(P).max())


@pytest.mark.parametrize(("n", "m"), [(1, 1), (3, 1), (6, 3), (12, 4), (12, 6)])
def test_matches_python_control(n, m):
    control = pytest.importorskip("control")
    pytest.importorskip("slycot")
    A, B, Q, R = random_system(100 + n * m, n, m)
    P = solve_care(A, B, Q, R)
    Pc, _, _ = control.care(A, B, Q, R)
    assert rel(P, np.asarray(Pc)) < 1e-8
    Kc, _, _ = control.lqr(A, B, Q, R)
    assert rel(lqr_gain(A, B, Q, R), np.asarray(Kc)) < 1e-8


def test_matches_scipy_on_arm_models():
    A, B, Q, R = two_arms(7)
    P = solve_care(A, B, Q, R)
    assert rel(P, sla.solve_continuous_are(A, B, Q, R)) < 1e-8


def test_care_residual_normalisation():
    A, B, Q, R = random_system(5, 4, 2)
    P = solve_care(A, B, Q, R)
    assert care_residual(A, B, Q, R, P) < 1e-13
    # a perturbed P has a residual of the order of the relative perturbation
    E = 1e-6 * np.abs(P).max() * np.eye(4)
    assert 1e-9 < care_residual(A, B, Q, R, P + E) < 1e-4
    with pytest.raises(RiccatiError) as exc:
        care_residual(A, B, Q, R, P[:3, :3])
    assert exc.value.cause == "dimension"


def test_equilibrium_sdre_equals_lqr():
    A, B, Q, R = two_arms(11)
    K = lqr_gain(A, B, Q, R)
    solver = WarmCARE(12, 6, blocks=ARM_BLOCKS)
    assert rel(solver.gain(A, B, Q, R), K) < 1e-10


# ---------------------------------------------------------------- error causes
def _cause(*args):
    with pytest.raises(RiccatiError) as exc:
        solve_care(*args)
    assert isinstance(exc.value, CoopliftError)
    return exc.value.cause


def test_error_not_stabilisable():
    A = np.diag([1.0, -1.0])  # unstable mode 1 is not reached by B
    B = np.array([[0.0], [1.0]])
    assert _cause(A, B, np.eye(2), np.eye(1)) == "not-stabilisable"


def test_uncontrollable_stable_mode_is_fine():
    A = np.diag([-1.0, 1.0])
    B = np.array([[0.0], [1.0]])
    P = solve_care(A, B, np.eye(2), np.eye(1))
    assert P[0, 0] == pytest.approx(0.5)  # Lyapunov: -2p + 1 = 0


@pytest.mark.parametrize("with_rest", [False, True])
def test_error_imaginary_axis(with_rest):
    # a controllable oscillator that Q does not see: no stabilising solution
    if with_rest:
        rng = np.random.default_rng(0)
        A = rng.standard_normal((6, 6))
        A[:2, :2] = [[0.0, 2.0], [-2.0, 0.0]]
        A[2:, :2] = 0.0
        Q = sla.block_diag(np.zeros((2, 2)), np.eye(4))
        B = rng.standard_normal((6, 2))
        R = np.eye(2)
        # scipy returns a "solution" whose closed loop keeps the oscillator on the axis
        Ps = sla.solve_continuous_are(A, B, Q, R)
        assert np.linalg.eigvals(closed_loop(A, B, R, Ps)).real.max() > -1e-12
    else:
        A = np.array([[0.0, 1.0], [-1.0, 0.0]])
        B = np.array([[0.0], [1.0]])
        Q = np.zeros((2, 2))
        R = np.eye(1)
    assert _cause(A, B, Q, R) == "imaginary-axis"


def test_error_non_finite():
    A = np.array([[np.nan, 1.0], [0.0, 1.0]])
    assert _cause(A, np.ones((2, 1)), np.eye(2), np.eye(1)) == "non-finite"
    assert _cause(np.eye(2), np.ones((2, 1)), np.eye(2), [[np.inf]]) == "non-finite"


@pytest.mark.parametrize("R", [[[-1.0]], [[0.0]], np.diag([1.0, -1.0]), [[1.0, 2.0], [0.0, 1.0]]])
def test_error_singular_R(R):
    R = np.asarray(R)
    m = R.shape[0]
    assert _cause(np.eye(2), np.ones((2, m)), np.eye(2), R) == "singular-R"


@pytest.mark.parametrize(
    "args",
    [
        (np.eye(2), np.ones((3, 1)), np.eye(2), np.eye(1)),
        (np.ones((2, 3)), np.ones((2, 1)), np.eye(2), np.eye(1)),
        (np.eye(2), np.ones((2, 1)), np.eye(3), np.eye(1)),
        (np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2)),
        (np.eye(2), np.ones(2), np.eye(2), np.eye(1)),
        (np.eye(2), np.ones((2, 0)), np.eye(2), np.eye(0)),
        ([[1, 2], [3]], np.ones((2, 1)), np.eye(2), np.eye(1)),
        ("abc", np.ones((2, 1)), np.eye(2), np.eye(1)),
        (np.eye(2) * 1j, np.ones((2, 1)), np.eye(2), np.eye(1)),
        (np.eye(2), np.ones((2, 1)), [[1.0, 1.0], [0.0, 1.0]], np.eye(1)),
    ],
)
def test_error_dimension(args):
    assert _cause(*args) == "dimension"


def test_tiny_asymmetry_is_symmetrised():
    A, B, Q, R = random_system(3, 3, 2)
    Q2 = Q.copy()
    Q2[0, 1] += 1e-12
    np.testing.assert_allclose(solve_care(A, B, Q2, R), solve_care(A, B, Q, R), rtol=1e-9)


def _matrix(n_rows, n_cols):
    scale = st.sampled_from([1e-12, 1e-6, 1.0, 1e6, 1e12])
    elem = st.one_of(
        st.floats(-10, 10),
        st.sampled_from([0.0, 1.0, -1.0, np.nan, np.inf, 1e300, 1e-300]),
    )

    def build(vals, s):
        with np.errstate(all="ignore"):
            return np.array(vals, dtype=float).reshape(n_rows, n_cols) * s

    return st.builds(
        build,
        st.lists(elem, min_size=n_rows * n_cols, max_size=n_rows * n_cols),
        scale,
    )


@st.composite
def care_data(draw):
    n = draw(st.integers(1, 4))
    m = draw(st.integers(1, 3))
    shapes = [(n, n), (n, m), (n, n), (m, m)]
    if draw(st.integers(0, 9)) == 0:  # sometimes a wrong shape
        k = draw(st.integers(0, 3))
        r, c = shapes[k]
        shapes[k] = (r + 1, c)
    A, B, Q, R = (draw(_matrix(r, c)) for r, c in shapes)
    if draw(st.booleans()):  # often make the weights sensible
        with np.errstate(all="ignore"):
            Q = Q @ Q.T if Q.shape[0] == Q.shape[1] else Q
            R = R @ R.T + np.eye(R.shape[0]) if R.shape[0] == R.shape[1] else R
    return A, B, Q, R


def _valid_or_riccati_error(fn, A, B, Q, R):
    with np.errstate(all="ignore"):
        try:
            P = fn(A, B, Q, R)
        except RiccatiError as err:
            assert err.cause in {
                "non-finite",
                "dimension",
                "singular-R",
                "not-stabilisable",
                "imaginary-axis",
                "residual",
            }
            return
        assert care_residual(A, B, Q, R, P) <= 1e-8
        Rs = 0.5 * (R + R.T)
        assert hurwitz(closed_loop(A, B, Rs, P))


@settings(FUZZ, max_examples=300)
@given(care_data())
def test_fuzz_solve_care_valid_or_riccati_error(data):
    _valid_or_riccati_error(solve_care, *data)


@settings(FUZZ, max_examples=150)
@given(care_data())
def test_fuzz_warm_valid_or_riccati_error(data):
    A, B, Q, R = data
    n = A.shape[0]
    m = B.shape[1] if B.ndim == 2 else 1
    solver = WarmCARE(n, m)
    # a sensible first call, then the hostile one warm-started from it
    A0, B0, Q0, R0 = random_system(0, n, m)
    solver.solve(A0, B0, Q0, R0)
    _valid_or_riccati_error(solver.solve, A, B, Q, R)


# ------------------------------------------------------------------ WarmCARE
def slowly_varying(seed, steps, rate=1e-3):
    """A 1 kHz-like sequence: A changes by ~``rate`` relative per step."""
    A, B, Q, R = two_arms(seed)
    rng = np.random.default_rng(seed + 1)
    dA = rng.standard_normal(A.shape) * (A != 0) * rate
    dB = rng.standard_normal(B.shape) * (B != 0) * rate
    for k in range(steps):
        s = np.sin(0.05 * k)
        yield A * (1 + s * dA), B * (1 + s * dB), Q, R


@pytest.mark.parametrize("blocks", [None, ARM_BLOCKS])
def test_warm_equals_cold_along_sequence(blocks):
    solver = WarmCARE(12, 6, blocks=blocks)
    for k, (A, B, Q, R) in enumerate(slowly_varying(2, 40)):
        P, K = solver.solve_with_gain(A, B, Q, R)
        if k % 8 == 0 or k == 39:
            Pc = solve_care(A, B, Q, R)
            assert rel(P, Pc) < 1e-8
            assert rel(K, np.linalg.solve(R, B.T @ Pc)) < 1e-8
    st_ = solver.stats
    assert st_.calls == 40
    assert st_.fallbacks == 0
    assert st_.cold_solves == (1 if blocks is None else 2)
    assert st_.newton_iterations > 0
    # accepted on the estimated error of P (tol = 1e-9 relative); residual bound 1e-8
    assert st_.last_residual < 1e-8


def test_warm_uses_chord_steps_and_skips_unchanged_blocks():
    solver = WarmCARE(12, 6, blocks=ARM_BLOCKS)
    seq = list(slowly_varying(3, 30))
    for A, B, Q, R in seq:
        solver.solve(A, B, Q, R)
    st_ = solver.stats
    # most steps are back-substitutions with a frozen Lyapunov operator
    assert st_.factorisations < st_.newton_iterations / 2
    # a repeated call with identical data reuses P without any Lyapunov solve
    its = st_.newton_iterations
    P = solver.solve(*seq[-1])
    assert st_.newton_iterations == its
    assert rel(P, solve_care(*seq[-1])) < 1e-8


def test_unchanged_data_after_a_cold_solve_is_not_reused():
    A, B, Q, R = random_system(13, 4, 2)
    solver = WarmCARE(4, 2)
    solver.solve(A, B, Q, R)
    solver.solve(A, B, Q, R)  # warm: remembers the data
    A2 = A + 20.0 * np.eye(4)
    solver.solve(A2, B, Q, R)  # jump: cold fallback
    assert rel(solver.solve(A, B, Q, R), solve_care(A, B, Q, R)) < 1e-8


def test_warm_falls_back_on_jump():
    A, B, Q, R = random_system(3, 4, 2)
    solver = WarmCARE(4, 2)
    solver.solve(A, B, Q, R)
    assert solver.stats.fallbacks == 0
    A2 = A + 20.0 * np.eye(4)
    P = solver.solve(A2, B, Q, R)
    assert solver.stats.fallbacks == 1
    assert rel(P, solve_care(A2, B, Q, R)) < 1e-8
    # and back
    P = solver.solve(A, B, Q, R)
    assert rel(P, solve_care(A, B, Q, R)) < 1e-8


def test_warm_first_call_is_cold_and_reset():
    A, B, Q, R = random_system(8, 3, 1)
    solver = WarmCARE(3, 1)
    solver.solve(A, B, Q, R)
    assert solver.stats.cold_solves == 1 and solver.stats.newton_iterations == 0
    solver.solve(A, B, Q, R)
    assert solver.stats.cold_solves == 1 and solver.stats.newton_iterations >= 1
    solver.reset()
    solver.solve(A, B, Q, R)
    assert solver.stats.cold_solves == 2


def test_warm_error_then_recovery():
    A, B, Q, R = random_system(9, 3, 2)
    solver = WarmCARE(3, 2)
    solver.solve(A, B, Q, R)
    bad = A.copy()
    bad[0, 0] = np.nan
    with pytest.raises(RiccatiError) as exc:
        solver.solve(bad, B, Q, R)
    assert exc.value.cause == "non-finite"
    with pytest.raises(RiccatiError) as exc:
        solver.solve(A, B, Q, -R)
    assert exc.value.cause == "singular-R"
    with pytest.raises(RiccatiError) as exc:
        solver.solve(A, B, Q[:2, :2], R)
    assert exc.value.cause == "dimension"
    Qa = Q.copy()
    Qa[0, 1] += 1.0
    with pytest.raises(RiccatiError) as exc:
        solver.solve(A, B, Qa, R)
    assert exc.value.cause == "dimension"
    assert rel(solver.solve(A, B, Q, R), solve_care(A, B, Q, R)) < 1e-8


def test_warm_returns_copies_unless_asked():
    A, B, Q, R = random_system(4, 3, 1)
    solver = WarmCARE(3, 1)
    P1 = solver.solve(A, B, Q, R)
    P1[...] = 0.0
    P2, _ = solver.solve_with_gain(A, B, Q, R, copy=False)
    assert np.abs(P2).max() > 0
    P3, _ = solver.solve_with_gain(A, B, Q, R, copy=False)
    assert P3 is P2


# -------------------------------------------------------------------- blocks
def test_block_solve_equals_full_solve():
    A, B, Q, R = two_arms(5)
    full = solve_care(A, B, Q, R)
    solver = WarmCARE(12, 6, blocks=ARM_BLOCKS)
    P, K = solver.solve_with_gain(A, B, Q, R)  # cold, per block
    assert rel(P, full) < 1e-8
    np.testing.assert_array_equal(P[:6, 6:], 0.0)
    P, K = solver.solve_with_gain(A * 1.0001, B, Q, R)  # warm, per block
    assert rel(P, solve_care(A * 1.0001, B, Q, R)) < 1e-8
    np.testing.assert_array_equal(K[:3, 6:], 0.0)
    assert solver.stats.block_violations == 0


def test_robust_auxiliary_blocks():
    # SPEC §5: B̄ = [B, α(I - B B#)] per arm, R̄ = diag(R̂, (a²+b²) I)
    A, B, Q, R = two_arms(6)
    alpha, ab2 = 0.5, 15.0**2 + 30.0**2
    E = alpha * sla.block_diag(np.eye(3), np.zeros((3, 3)))
    Bbar = np.hstack([sla.block_diag(np.hstack([B[:6, :3], E]), np.hstack([B[6:, 3:], E]))])
    Rbar = sla.block_diag(R[:3, :3], ab2 * np.eye(6), R[3:, 3:], ab2 * np.eye(6))
    Qbar = Q + np.eye(12)
    blocks = detect_blocks(A, Bbar, Qbar, Rbar)
    # the zero columns of α(I - B B#) (velocity rows) drive nothing: dropped, zero gain
    assert blocks == [
        (tuple(range(6)), tuple(range(6))),
        (tuple(range(6, 12)), tuple(range(9, 15))),
    ]
    full = solve_care(A, Bbar, Qbar, Rbar)
    A2 = A * 1.0005
    full2 = solve_care(A2, Bbar, Qbar, Rbar)
    manual = [(range(6), range(9)), (range(6, 12), range(9, 18))]  # per arm 6×9
    for blk in (blocks, manual):
        solver = WarmCARE(12, 18, blocks=blk)
        assert rel(solver.solve(A, Bbar, Qbar, Rbar), full) < 1e-8
        P, K = solver.solve_with_gain(A2, Bbar, Qbar, Rbar)
        assert rel(P, full2) < 1e-8
        assert rel(K, np.linalg.solve(Rbar, Bbar.T @ full2)) < 1e-8
        assert solver.stats.fallbacks == 0


def test_quadrotor_like_blocks():
    # rotational 6-state block (3 torques) + three 2-state translational chains
    rng = np.random.default_rng(1)
    Ar = np.zeros((6, 6))
    Ar[0, 1] = Ar[2, 3] = Ar[4, 5] = 1.0
    Ar[1, 1], Ar[1, 3], Ar[3, 1], Ar[3, 3], Ar[5, 1], Ar[5, 5] = 0.1 * rng.standard_normal(6)
    Br = np.zeros((6, 3))
    Br[1, 0] = Br[3, 1] = 1 / 3.8e-3
    Br[5, 2] = 1 / 7.7e-3
    chain = [np.array([[0.0, 1.0], [0.0, -k]]) for k in (1e-3, 1e-3, 1.3e-3)]
    A = sla.block_diag(Ar, *chain)
    B = sla.block_diag(Br, *[np.array([[0.0], [1.0]])] * 3)
    Q = np.diag([1.0, 0.0] * 6)
    R = np.diag([1e-6, 1e-6, 1e-6, 0.06, 0.06, 0.06])
    blocks = detect_blocks(A, B, Q, R)
    assert [len(s) for s, _ in blocks] == [6, 2, 2, 2]
    solver = WarmCARE(12, 6, blocks=blocks)
    for k in range(3):
        Ak = A * (1 + 1e-3 * k)
        assert rel(solver.solve(Ak, B, Q, R), solve_care(Ak, B, Q, R)) < 1e-8
    assert solver.stats.fallbacks == 0


def test_detect_blocks_union_and_isolated_input():
    A = np.zeros((3, 3))
    A[0, 1] = 1.0
    B = np.zeros((3, 3))
    B[1, 0] = 1.0
    B[2, 1] = 1.0  # input 2 drives nothing
    stack = np.stack([A, A.T * 0])
    blocks = detect_blocks(stack, B, np.eye(3), np.eye(3))
    assert blocks == [((0, 1), (0,)), ((2,), (1,))]
    with pytest.raises(RiccatiError):
        detect_blocks(np.zeros((3, 3)), np.zeros((2, 1)), np.eye(3), np.eye(1))


def test_block_violation_is_detected_and_solved_densely():
    A, B, Q, R = two_arms(4)
    solver = WarmCARE(12, 6, blocks=ARM_BLOCKS)
    solver.solve(A, B, Q, R)
    A2 = A.copy()
    A2[1, 8] = 0.3  # couples the two arms
    P = solver.solve(A2, B, Q, R)
    assert solver.stats.block_violations == 1
    assert rel(P, solve_care(A2, B, Q, R)) < 1e-8


@pytest.mark.parametrize(
    "blocks",
    [
        [(range(3), range(1)), (range(2, 4), range(1, 2))],  # state 2 twice
        [(range(3), range(1))],  # state 3 missing
        [(range(2), range(2)), (range(2, 4), range(1, 2))],  # input 1 twice
        [(range(4), [5])],  # input out of range
        [((), range(2)), (range(4), ())],  # empty block
        [5],
    ],
)
def test_invalid_blocks(blocks):
    with pytest.raises(RiccatiError) as exc:
        WarmCARE(4, 2, blocks=blocks)
    assert exc.value.cause == "dimension"


def test_block_without_inputs():
    # a stable block no input reaches: P solves a Lyapunov equation there
    A = sla.block_diag(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[-2.0]]))
    B = np.array([[0.0], [1.0], [0.0]])
    Q = np.eye(3)
    R = np.eye(1)
    blocks = detect_blocks(A, B, Q, R)
    assert blocks == [((0, 1), (0,)), ((2,), ())]
    solver = WarmCARE(3, 1, blocks=blocks)
    for s in (1.0, 1.001):
        assert rel(solver.solve(A * s, B, Q, R), solve_care(A * s, B, Q, R)) < 1e-8
    assert solver.stats.fallbacks == 0


# ----------------------------------------------------- kernel vs NumPy reference
@pytest.mark.parametrize(("n", "m"), [(2, 1), (6, 3), (6, 9), (5, 0)])
def test_kernel_equals_numpy_reference(n, m):
    rng = np.random.default_rng(n * 10 + m)
    if m == 0:
        A = rng.standard_normal((n, n)) - 4.0 * np.eye(n)
        B = np.zeros((n, 0))
        R = np.zeros((0, 0))
    else:
        A, B, Q, R = random_system(n + m, n, m)
    Q = np.eye(n)
    Rinv = np.linalg.inv(R) if m else R
    P0 = solve_care(A + 0.05 * rng.standard_normal((n, n)), B, Q, R) if m else np.zeros((n, n))
    nf, ni = nk_work_size(n, m)
    for its in (1, 2, 3):
        P = P0.copy()
        K = np.zeros((m, n))
        got = newton_kleinman_block(
            A, B, Q, Rinv, P, K, 0.0, its, np.zeros(nf), np.zeros(ni, dtype=np.int64)
        )
        assert got[0] == its
        Pref, it_ref, res_ref = newton_kleinman_reference(A, B, Q, R, P0, tol=0.0, max_iter=its)
        assert it_ref == its
        assert rel(P, Pref) < 1e-11
        assert got[1] == pytest.approx(res_ref, rel=1e-3, abs=1e-15)
        if m:
            assert rel(K, np.linalg.solve(R, B.T @ P)) < 1e-11
    # converged call: status 0 and the cold solution
    P = P0.copy()
    K = np.zeros((m, n))
    its, res, status = newton_kleinman_block(
        A, B, Q, Rinv, P, K, 1e-12, 10, np.zeros(nf), np.zeros(ni, dtype=np.int64)
    )
    assert status == 0 and res <= 1e-12
    Pc = solve_care(A, B, Q, R) if m else sla.solve_continuous_lyapunov(A.T, -Q)
    assert rel(P, Pc) < 1e-9


@njit(cache=True)
def _nk_loop(A, B, Q, Rinv, P, K):
    """A jitted caller of the kernel, as a compiled closed loop would be."""
    nf, ni = nk_work_size(A.shape[0], B.shape[1])
    fw = np.zeros(nf)
    iw = np.zeros(ni, dtype=np.int64)
    total = 0
    for k in range(5):
        Ak = A * (1.0 + 1e-3 * k)
        its, _, status = newton_kleinman_block(Ak, B, Q, Rinv, P, K, 1e-12, 8, fw, iw)
        if status != 0:
            return -1
        total += its
    return total


def test_kernel_callable_from_njit():
    from cooplift import riccati

    assert riccati.newton_kleinman_block is newton_kleinman_block  # lazy re-export
    A, B, Q, R = random_system(21, 4, 2)
    P = solve_care(A, B, Q, R)
    K = np.zeros((2, 4))
    assert _nk_loop(A, B, Q, np.linalg.inv(R), P, K) > 0
    A4 = A * (1.0 + 4e-3)
    assert rel(P, solve_care(A4, B, Q, R)) < 1e-9


def test_kernel_reports_non_stabilising_start():
    A, B, Q, R = random_system(2, 3, 1)
    Pbad = -solve_care(-A, B, Q, R)  # the anti-stabilising solution
    nf, ni = nk_work_size(3, 1)
    K = np.zeros((1, 3))
    P = Pbad.copy()
    _, _, status = newton_kleinman_block(
        A, B, Q, np.linalg.inv(R), P, K, 1e-12, 1, np.zeros(nf), np.zeros(ni, dtype=np.int64)
    )
    assert status != 0


def test_import_does_not_load_numba():
    code = "import sys, cooplift.riccati; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------ dense (unstructured) sequence
_DENSE: dict = {}


def _dense_sequence(steps, weights="scenario"):
    """The benchmark's rotated Paper B arm sequence (bench/dense_care.py), built once."""
    import importlib.util
    from pathlib import Path

    if "mod" not in _DENSE:
        path = Path(__file__).resolve().parents[2] / "bench" / "dense_care.py"
        spec = importlib.util.spec_from_file_location("dense_care", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _DENSE["mod"] = mod
    mod = _DENSE["mod"]
    if weights not in _DENSE:
        _DENSE[weights] = mod.dense_arm_sequence(120, weights=weights)
    assert steps <= 120
    return _DENSE[weights][:steps], mod


def test_dense_sequence_is_a_rotation_of_the_block_model():
    seq, mod = _dense_sequence(3)
    blk = mod.dense_arm_sequence(3, rotate=False)
    T, U = mod.rotation(12, 1234), mod.rotation(6, 5678)
    np.testing.assert_allclose(T.T @ T, np.eye(12), atol=1e-14)
    A, B, Q, R = seq[1]
    np.testing.assert_allclose(B, T.T @ blk[1][1] @ U, atol=1e-12)
    assert np.count_nonzero(np.abs(A) < 1e-12) == 0  # no zero left: no block structure
    P = solve_care(A, B, Q, R)
    Pb = solve_care(*blk[1])
    # same Riccati problem in rotated coordinates: P_rot = T' P T
    assert rel(P, T.T @ Pb @ T) < 1e-9


@pytest.mark.parametrize("weights", ["scenario", "spec"])
def test_warm_equals_cold_on_dense_sequence(weights):
    seq, _ = _dense_sequence(120, weights)
    solver = WarmCARE(12, 6)
    tol = solver.tol
    for k, data in enumerate(seq):
        P = solver.solve(*data)
        if k % 10:
            continue
        A, B, Q, R = data
        Pc = solve_care(A, B, Q, R)
        # the acceptance test bounds the last Newton correction by tol ||P||_F, and the
        # chord contracts at least 4x a step: P is within tol of the exact solution
        assert np.linalg.norm(P - Pc) <= 2.0 * tol * np.linalg.norm(Pc) + 1e-11 * np.linalg.norm(Pc)
        assert rel(P, Pc) < 1e-8
        assert care_residual(A, B, Q, R, P) < 1e-8
        assert hurwitz(closed_loop(A, B, R, P))  # the stabilising solution
    assert solver.stats.fallbacks == 0
    assert solver.stats.cold_solves == 1


def test_warm_tolerance_reaches_rounding_floor():
    # a tolerance near the rounding floor is still reachable (the residual is formed
    # as a Gram product, so the Newton correction goes down to ~1e-12)
    seq, _ = _dense_sequence(30, "spec")
    solver = WarmCARE(12, 6, tol=1e-11)
    for data in seq:
        P = solver.solve(*data)
    assert solver.stats.fallbacks == 0
    assert rel(P, solve_care(*seq[-1])) < 1e-10


def test_cold_fast_path_equals_careful_path():
    from cooplift.riccati import care

    for seed, (n, m) in enumerate([(1, 1), (3, 2), (6, 3), (12, 6)]):
        A, B, Q, R = random_system(seed, n, m)
        fast = care._solve_fast(A, B, Q, R, care.RESIDUAL_RTOL)
        assert fast is not None
        slow = care._solve_careful(A, B, Q, R, care.RESIDUAL_RTOL)
        assert rel(fast, slow) < 1e-10
        np.testing.assert_array_equal(fast, fast.T)
    # data the fast path does not accept go to the careful path (and its typed errors)
    A = np.diag([1.0, -1.0])
    B = np.array([[0.0], [1.0]])
    assert care._solve_fast(A, B, np.eye(2), np.eye(1), 1e-8) is None


def test_kernel_residual_bound_is_the_cold_one():
    from cooplift.riccati import care, kernels

    assert kernels.RESIDUAL_RTOL == care.RESIDUAL_RTOL


@pytest.mark.parametrize("N", [1, 2, 7, 16, 24])
def test_compiled_schur_is_lapacks_sorted_dgees(N):
    """The kernels' dgees + dtrsen (C entry points) give dgees's own sorted Schur form."""
    from scipy.linalg import lapack

    from cooplift.riccati import _lapack, care

    H = np.random.default_rng(N).standard_normal((N, N))
    T, Z = np.asfortranarray(H.copy()), np.empty((N, N), order="F")
    wr, wi = np.empty(N), np.empty(N)
    nf, ni = _lapack.schur_work_size(N)
    info, sdim = _lapack.schur_stable_first(
        T, Z, wr, wi, np.empty(nf), np.empty(ni, np.int32), _lapack.addresses()
    )
    T2, s2, wr2, wi2, Z2, _, info2 = lapack.dgees(care._select_lhp, H, compute_v=1, sort_t=1)
    assert info == info2 == 0
    assert sdim == s2 == np.count_nonzero(np.linalg.eigvals(H).real < 0)
    np.testing.assert_array_equal(T, T2)
    np.testing.assert_array_equal(Z, Z2)
    np.testing.assert_array_equal(wr, wr2)
    np.testing.assert_array_equal(wi, wi2)
    # and it is a Schur form: H = Z T Z', Z orthogonal, stable block first
    np.testing.assert_allclose(Z @ T @ Z.T, H, atol=1e-12 * max(1.0, np.abs(H).max()))
    np.testing.assert_allclose(Z.T @ Z, np.eye(N), atol=1e-13)
    assert np.all(wr[:sdim] < 0) and np.all(wr[sdim:] >= 0)


def test_compiled_cold_solve_caches_across_processes():
    """The kernel that calls LAPACK through addresses is loaded from numba's cache.

    The addresses are arguments, not constants in the compiled code, so a later
    process finds an earlier one's cache entry (a kernel that refused to cache would
    be compiled again by every process: misses in the second run).  The project's
    own cache is used, so that the test costs a compile only on a fresh checkout.
    """
    import os
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from cooplift.riccati import solve_care, kernels\n"
        "P = solve_care(np.array([[1.0]]), np.array([[1.0]]), np.eye(1), np.eye(1))\n"
        "assert abs(P[0, 0] - (1 + 2 ** 0.5)) < 1e-12\n"
        "st = kernels.cold_solve.stats\n"
        "print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))\n"
    )
    env = dict(os.environ)
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        ).stdout.split()
        for _ in range(2)
    ]
    assert runs[0] in (["0", "1"], ["1", "0"])  # compiled and saved, or loaded
    assert runs[1] == ["1", "0"]  # loaded, not compiled again
