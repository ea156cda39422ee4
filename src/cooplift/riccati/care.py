"""Cold (from-scratch) CARE solver, residual, LQR gain and a NumPy Newton–Kleinman.

Nothing in this module imports numba; it is the slow, careful path that every
fast path is checked against and falls back to.

Algorithms
----------
* Cold solve: the Schur method on the Hamiltonian matrix (Laub 1979), with
  the stable invariant subspace picked by an ordered real Schur form, followed
  by at most four Newton–Kleinman refinement steps (Kleinman 1968) when the
  residual is not yet at rounding level.  If that fails the residual test,
  :func:`scipy.linalg.solve_continuous_are` (balanced extended-pencil QZ) is
  tried before giving up.
* Reference Newton–Kleinman: each iteration sets ``K = R^-1 B'P``,
  ``Acl = A - B K`` and solves ``Acl'P + P Acl = -(Q + K'RK)`` with
  :func:`scipy.linalg.solve_continuous_lyapunov` (Bartels–Stewart).

References
----------
D. L. Kleinman, "On an iterative technique for Riccati equation
computations", IEEE Trans. Automatic Control 13(1), 1968.

A. J. Laub, "A Schur method for solving algebraic Riccati equations",
IEEE Trans. Automatic Control 24(6), 1979.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from cooplift.errors import RiccatiError

__all__ = [
    "care_residual",
    "check_care_inputs",
    "is_hurwitz",
    "lqr_gain",
    "newton_kleinman_reference",
    "solve_care",
]

FloatArray = NDArray[np.float64]

#: Relative asymmetry ``||X - X'||_F / ||X||_F`` of Q or R that is silently
#: symmetrised; anything larger is rejected.
SYMMETRY_RTOL = 1e-8
#: Default acceptance threshold on the relative residual of a returned P.
RESIDUAL_RTOL = 1e-8
#: Hamiltonian eigenvalues with ``|Re| <= AXIS_RTOL * s`` count as lying on the
#: imaginary axis, where ``s = ||A||_F + sqrt(||G||_F ||Q||_F)`` (``G = B R^-1 B'``)
#: is invariant under a scalar change of state units.  The returned closed loop
#: must have all eigenvalues with ``Re < -AXIS_RTOL * s``.
AXIS_RTOL = 1e-9
#: PBH test: ``[A - lambda I, B]`` counts as rank deficient when its smallest
#: singular value is below ``PBH_RTOL * max(1, ||[A, B]||_F)``.
PBH_RTOL = 1e-10
#: Eigenvalues of A with ``Re >= -UNSTABLE_RTOL * max(1, ||A||_F)`` are
#: checked by the PBH test.
UNSTABLE_RTOL = 1e-10
#: Refinement is attempted when the Schur solution's residual exceeds this.
POLISH_RTOL = 1e-13


def _as_matrix(x: ArrayLike, name: str) -> FloatArray:
    """Convert ``x`` to a 2-D float64 array or raise ``RiccatiError('dimension')``."""
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged lists and the like
        raise RiccatiError("dimension", f"{name} is not a numeric array ({exc})") from None
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.floating)
        or np.issubdtype(arr.dtype, np.integer)
        or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise RiccatiError("dimension", f"{name} must be a real numeric array, got {arr.dtype}")
    if arr.ndim != 2:
        raise RiccatiError("dimension", f"{name} must be 2-D, got shape {arr.shape}")
    return np.array(arr, dtype=np.float64, order="C")  # private copy


def _symmetrised(x: FloatArray, name: str, cause: str) -> FloatArray:
    nrm = float(np.linalg.norm(x))
    asym = float(np.linalg.norm(x - x.T))
    if asym > SYMMETRY_RTOL * nrm:
        raise RiccatiError(
            cause, f"{name} is not symmetric (||{name}-{name}'||/||{name}|| = {asym / nrm:.2e})"
        )
    return 0.5 * (x + x.T)


def check_care_inputs(
    A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Validate and normalise the data of a CARE.

    Parameters
    ----------
    A, B, Q, R
        State matrix (n×n), input matrix (n×m), state weight (n×n, symmetric)
        and input weight (m×m, symmetric positive definite).

    Returns
    -------
    A, B, Q, R
        Private C-contiguous float64 copies; Q and R exactly symmetric.

    Raises
    ------
    RiccatiError
        ``"dimension"`` for non-numeric data, wrong shapes, empty matrices or a
        clearly non-symmetric Q; ``"non-finite"`` for NaN/inf entries;
        ``"singular-R"`` when R is not symmetric positive definite (or is
        numerically singular, condition number above 1e14).
    """
    A = _as_matrix(A, "A")
    B = _as_matrix(B, "B")
    Q = _as_matrix(Q, "Q")
    R = _as_matrix(R, "R")
    n = A.shape[0]
    if n == 0 or A.shape != (n, n):
        raise RiccatiError("dimension", f"A must be square and non-empty, got {A.shape}")
    if B.shape[0] != n or B.shape[1] == 0:
        raise RiccatiError("dimension", f"B must be {n}×m with m >= 1, got {B.shape}")
    m = B.shape[1]
    if Q.shape != (n, n):
        raise RiccatiError("dimension", f"Q must be {n}×{n}, got {Q.shape}")
    if R.shape != (m, m):
        raise RiccatiError("dimension", f"R must be {m}×{m}, got {R.shape}")
    for name, x in (("A", A), ("B", B), ("Q", Q), ("R", R)):
        if not np.all(np.isfinite(x)):
            raise RiccatiError("non-finite", f"{name} has NaN or infinite entries")
    with np.errstate(all="ignore"):
        Q = _symmetrised(Q, "Q", "dimension")
        R = _symmetrised(R, "R", "singular-R")
        try:
            w = np.linalg.eigvalsh(R)
        except np.linalg.LinAlgError:
            raise RiccatiError("singular-R", "eigenvalues of R could not be computed") from None
        if not np.all(np.isfinite(w)) or w[0] <= 0.0 or w[0] <= 1e-14 * w[-1]:
            raise RiccatiError(
                "singular-R",
                f"R must be symmetric positive definite (eigenvalues in [{w[0]:.3g}, {w[-1]:.3g}])",
            )
        for name, x in (("A", A), ("B", B), ("Q", Q), ("R", R)):
            if not np.isfinite(np.linalg.norm(x)):
                raise RiccatiError("non-finite", f"the norm of {name} overflows")
    return A, B, Q, R


def care_residual(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, P: ArrayLike) -> float:
    """Relative residual of a candidate CARE solution.

    Parameters
    ----------
    A, B, Q, R
        CARE data (shapes as in :func:`solve_care`).
    P
        Candidate solution, n×n.

    Returns
    -------
    float
        ``||Res||_F / max(1, ||Q||_F + 2 ||A'P||_F + ||P G P||_F)`` with
        ``Res = A'P + PA - P G P + Q`` and ``G = B R^-1 B'``.  The denominator
        bounds the Frobenius norm of the terms that make up ``Res``, so the
        value is a backward-error-like measure; the ``max(1, .)`` makes it an
        absolute residual for problems whose terms are all smaller than one.
        ``inf`` when anything is non-finite or R is singular.

    Raises
    ------
    RiccatiError
        ``"dimension"`` if the shapes do not match.
    """
    A = _as_matrix(A, "A")
    B = _as_matrix(B, "B")
    Q = _as_matrix(Q, "Q")
    R = _as_matrix(R, "R")
    P = _as_matrix(P, "P")
    n, m = B.shape
    if A.shape != (n, n) or Q.shape != (n, n) or R.shape != (m, m) or P.shape != (n, n):
        raise RiccatiError(
            "dimension",
            f"incompatible shapes A{A.shape} B{B.shape} Q{Q.shape} R{R.shape} P{P.shape}",
        )
    with np.errstate(all="ignore"):
        try:
            G = B @ np.linalg.solve(R, B.T)
        except np.linalg.LinAlgError:
            return float("inf")
        return _residual(A, G, Q, P)


def _residual(A: FloatArray, G: FloatArray, Q: FloatArray, P: FloatArray) -> float:
    AtP = A.T @ P
    PGP = P @ G @ P
    res = AtP + AtP.T - PGP + Q
    den = max(1.0, float(np.linalg.norm(Q) + 2.0 * np.linalg.norm(AtP) + np.linalg.norm(PGP)))
    val = float(np.linalg.norm(res)) / den
    return val if np.isfinite(val) else float("inf")


def is_hurwitz(M: FloatArray, margin: float = 0.0) -> bool:
    """``True`` when every eigenvalue of ``M`` has real part below ``-margin``."""
    with np.errstate(all="ignore"):
        if not np.all(np.isfinite(M)):
            return False
        try:
            ev = np.linalg.eigvals(M)
        except np.linalg.LinAlgError:
            return False
    return bool(np.all(ev.real < -margin))


def _check_stabilisable(A: FloatArray, B: FloatArray) -> None:
    """PBH test on the eigenvalues of A in (or near) the closed right half-plane."""
    n = A.shape[0]
    with np.errstate(all="ignore"):
        try:
            ev = np.linalg.eigvals(A)
        except np.linalg.LinAlgError:
            raise RiccatiError("residual", "eigenvalues of A could not be computed") from None
        scale_a = max(1.0, float(np.linalg.norm(A)))
        scale_ab = max(1.0, float(np.hypot(np.linalg.norm(A), np.linalg.norm(B))))
        for lam in ev:
            if lam.real < -UNSTABLE_RTOL * scale_a or lam.imag < 0.0:
                continue  # stable, or the conjugate of one already tested
            M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
            try:
                smin = np.linalg.svd(M, compute_uv=False)[-1]
            except np.linalg.LinAlgError:
                raise RiccatiError("residual", "PBH test: SVD did not converge") from None
            if smin <= PBH_RTOL * scale_ab:
                raise RiccatiError(
                    "not-stabilisable",
                    f"(A, B) is not stabilisable: mode {lam:.6g} is uncontrollable "
                    f"(PBH sigma_min = {smin:.2e})",
                )


def _axis_scale(A: FloatArray, G: FloatArray, Q: FloatArray) -> float:
    return float(np.linalg.norm(A) + np.sqrt(np.linalg.norm(G) * np.linalg.norm(Q)))


def _hamiltonian_schur(A: FloatArray, G: FloatArray, Q: FloatArray) -> FloatArray:
    """Stabilising solution from the ordered real Schur form of the Hamiltonian (Laub 1979).

    The state is first rescaled by a scalar ``c`` (``x = c x~``, so ``G~ = G / c^2``,
    ``Q~ = c^2 Q``, ``P = P~ / c^2``) that equalises ``||G~||`` and ``||Q~||``.
    """
    n = A.shape[0]
    gn = float(np.linalg.norm(G))
    qn = float(np.linalg.norm(Q))
    c2 = np.sqrt(gn / qn) if gn > 0.0 and qn > 0.0 else 1.0
    H = np.block([[A, -G / c2], [-c2 * Q, -A.T]])
    try:
        T, Z, sdim = sla.schur(H, output="real", sort="lhp")
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RiccatiError("residual", f"Schur form of the Hamiltonian failed ({exc})") from None
    # real parts of the eigenvalues from the 1×1 / 2×2 diagonal blocks
    re = np.empty(2 * n)
    i = 0
    while i < 2 * n:
        if i + 1 < 2 * n and T[i + 1, i] != 0.0:
            re[i] = re[i + 1] = 0.5 * (T[i, i] + T[i + 1, i + 1])
            i += 2
        else:
            re[i] = T[i, i]
            i += 1
    tol = AXIS_RTOL * _axis_scale(A, G, Q)
    closest = float(np.min(np.abs(re)))
    if sdim != n or closest <= tol:
        raise RiccatiError(
            "imaginary-axis",
            f"the Hamiltonian has eigenvalues on or near the imaginary axis (min |Re| = "
            f"{closest:.2e}, {sdim} of {2 * n} stable): no stabilising solution, "
            "(Q, A) is not detectable on the imaginary axis",
        )
    U11 = Z[:n, :n]
    U21 = Z[n:, :n]
    try:
        rc = 1.0 / np.linalg.cond(U11)
    except np.linalg.LinAlgError:
        rc = 0.0
    if not rc > 1e3 * np.finfo(float).eps:
        raise RiccatiError(
            "not-stabilisable",
            f"the stable invariant subspace is not a graph (rcond(U11) = {rc:.2e}): "
            "(A, B) is not stabilisable",
        )
    P = np.linalg.solve(U11.T, U21.T).T / c2
    return 0.5 * (P + P.T)


def newton_kleinman_reference(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    P0: ArrayLike,
    tol: float = 1e-12,
    max_iter: int = 20,
) -> tuple[FloatArray, int, float]:
    """Plain-NumPy Newton–Kleinman iteration (Kleinman 1968), the reference path.

    Parameters
    ----------
    A, B, Q, R
        CARE data.
    P0
        Starting guess.  Convergence to the stabilising solution is guaranteed
        when ``A - B R^-1 B' P0`` is Hurwitz.
    tol
        Stop when :func:`care_residual` of the iterate is at most ``tol``.
    max_iter
        Maximum number of Lyapunov solves.

    Returns
    -------
    P : ndarray
        Last iterate (symmetrised).
    iterations : int
        Number of Lyapunov solves performed.
    residual : float
        Relative residual of ``P`` (see :func:`care_residual`).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.asarray(R, dtype=float)
    P = np.array(P0, dtype=float)
    G = B @ np.linalg.solve(R, B.T)
    res = _residual(A, G, Q, P)
    it = 0
    with np.errstate(all="ignore"):
        while it < max_iter:
            K = np.linalg.solve(R, B.T @ P)
            Acl = A - B @ K
            P = sla.solve_continuous_lyapunov(Acl.T, -(Q + K.T @ R @ K))
            P = 0.5 * (P + P.T)
            it += 1
            res = _residual(A, G, Q, P)
            if not np.isfinite(res) or res <= tol:
                break
    return P, it, res


def solve_care(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    rtol: float = RESIDUAL_RTOL,
) -> FloatArray:
    """Stabilising solution of the continuous-time algebraic Riccati equation.

    Solves ``A'P + PA - P B R^-1 B' P + Q = 0`` for the symmetric P that makes
    ``A - B R^-1 B' P`` Hurwitz.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix.
    Q : array_like, shape (n, n)
        State weight, symmetric (asymmetry up to 1e-8 relative is removed).
    R : array_like, shape (m, m)
        Input weight, symmetric positive definite.
    rtol
        Largest accepted relative residual (see :func:`care_residual`).

    Returns
    -------
    ndarray, shape (n, n)
        The stabilising solution, exactly symmetric.

    Raises
    ------
    RiccatiError
        ``cause`` is ``"dimension"``, ``"non-finite"``, ``"singular-R"`` (input
        checks), ``"not-stabilisable"`` (PBH test on the closed right-half-plane
        eigenvalues of A), ``"imaginary-axis"`` (Hamiltonian eigenvalues on or
        near the imaginary axis: no stabilising solution, typically an
        undetectable oscillatory or integrating mode) or ``"residual"`` (a
        solution was computed but its residual exceeds ``rtol`` or the closed
        loop is not Hurwitz).

    Examples
    --------
    >>> import numpy as np
    >>> P = solve_care(np.array([[1.0]]), np.array([[1.0]]), np.eye(1), np.eye(1))
    >>> round(float(P[0, 0]), 12)  # 1 + sqrt(2)
    2.414213562373
    """
    A, B, Q, R = check_care_inputs(A, B, Q, R)
    _check_stabilisable(A, B)
    with np.errstate(all="ignore"):
        G = B @ np.linalg.solve(R, B.T)
        G = 0.5 * (G + G.T)
        if not np.all(np.isfinite(G)):
            raise RiccatiError("non-finite", "B R^-1 B' overflows")
        P = _hamiltonian_schur(A, G, Q)
        margin = AXIS_RTOL * _axis_scale(A, G, Q)
        res = _residual(A, G, Q, P)
        if not res <= POLISH_RTOL and np.all(np.isfinite(P)) and is_hurwitz(A - G @ P, margin):
            try:
                P2, _, res2 = newton_kleinman_reference(A, B, Q, R, P, tol=POLISH_RTOL, max_iter=4)
            except (np.linalg.LinAlgError, ValueError):
                res2 = float("inf")
            if res2 < res and is_hurwitz(A - G @ P2, margin):
                P, res = P2, res2
        if not res <= rtol or not is_hurwitz(A - G @ P, margin):
            # second opinion: scipy's balanced extended-pencil solver
            try:
                P3 = sla.solve_continuous_are(A, B, Q, R)
                P3 = 0.5 * (P3 + P3.T)
                res3 = _residual(A, G, Q, P3)
            except (np.linalg.LinAlgError, ValueError):
                res3 = float("inf")
            if res3 <= rtol and is_hurwitz(A - G @ P3, margin):
                return P3
            raise RiccatiError(
                "residual",
                f"no accurate stabilising solution found (relative residual {res:.2e}, "
                f"tolerance {rtol:.1e})",
            )
    return P


def lqr_gain(
    A: ArrayLike,
    B: ArrayLike,
    Q: ArrayLike,
    R: ArrayLike,
) -> FloatArray:
    """Infinite-horizon LQR gain ``K = R^-1 B' P`` with P from :func:`solve_care`.

    Parameters
    ----------
    A, B, Q, R
        As in :func:`solve_care`.

    Returns
    -------
    ndarray, shape (m, n)
        The gain; ``u = -K x`` minimises ``∫ x'Qx + u'Ru dt``.

    Raises
    ------
    RiccatiError
        As :func:`solve_care`.
    """
    P = solve_care(A, B, Q, R)
    Bm = np.asarray(B, dtype=float)
    Rm = np.asarray(R, dtype=float)
    Rm = 0.5 * (Rm + Rm.T)
    return np.linalg.solve(Rm, Bm.T @ P)
