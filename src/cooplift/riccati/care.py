"""Cold (from-scratch) CARE solver, residual, LQR gain and a NumPy Newton–Kleinman.

numba is imported only on the first solve, for the compiled stages of the fast
path (:mod:`cooplift.riccati.kernels`); the careful NumPy/LAPACK path here is
what every fast path is checked against and falls back to.

Algorithms
----------
* Cold solve: the Schur method on the Hamiltonian matrix (Laub 1979), with
  the stable invariant subspace picked by an ordered real Schur form (LAPACK
  ``dgees`` through SciPy's low-level wrappers), then, when the residual is
  not yet at rounding level, one Newton–Kleinman correction (Kleinman 1968)
  computed from the same Schur form (a quasi-triangular Lyapunov solve,
  ``dtrsyl``).  The closed loop is proved Hurwitz by a Lyapunov certificate
  (``P > 0`` and ``Q + PGP - Res > 0``) or, failing that, by its eigenvalues.
  If the residual test fails, :func:`scipy.linalg.solve_continuous_are`
  (balanced extended-pencil QZ) is tried before giving up.  The PBH
  stabilisability test runs only when a solve fails, to name the cause.
  The fast path (:func:`_solve_fast`) runs the same steps in one compiled
  call (:func:`cooplift.riccati.kernels.cold_solve`), which calls LAPACK
  ``dgees`` and ``dtrsen`` itself through ``scipy.linalg.cython_lapack``
  (:mod:`cooplift.riccati._lapack`; the certificate, failing ``P > 0`` and
  ``Q + PGP - Res > 0``, also from the Schur form), solves a block-diagonal
  problem block by block, and hands anything it does not accept to the
  careful path, which raises the typed errors.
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

import math
import sys

import numpy as np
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


_FLAPACK = None


def _lapack():
    """SciPy's LAPACK wrappers (``dgees``, ``dgetrf``, ...), loaded on first use.

    ``scipy.linalg.lapack`` re-exports the functions of the compiled module
    ``scipy.linalg._flapack``; importing it by name runs ``scipy/linalg/__init__``
    first, which imports all of ``scipy.linalg`` (about 0.15-0.3 s, a large part
    of a short run's start-up, while the cold solve needs five functions).  So
    the extension is loaded from its file under its own name, without its
    package; it is registered in ``sys.modules`` so that a later
    ``import scipy.linalg`` reuses the same module.  Where the file cannot be
    found (another SciPy layout), the public module is imported instead.
    """
    global _FLAPACK
    if _FLAPACK is None:
        name = "scipy.linalg._flapack"
        mod = sys.modules.get(name)
        if mod is None:
            mod = _load_flapack(name)
        _FLAPACK = mod
    return _FLAPACK


def _load_flapack(name: str):
    from cooplift._kernelcache import load_linalg_extension

    mod = load_linalg_extension("_flapack")
    if mod is None:
        from scipy.linalg import lapack

        return lapack
    return mod


def _sla():
    """``scipy.linalg``, imported on first use."""
    import scipy.linalg

    return scipy.linalg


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
#: A Newton correction of the Schur solution is computed when its relative residual
#: exceeds this: a backward-stable Schur solve of a reasonably conditioned problem
#: leaves 1e-13..1e-11 (n up to a few dozen), so larger values mean lost accuracy.
POLISH_RTOL = 1e-10


def _as_matrix(x: ArrayLike, name: str) -> FloatArray:
    """Convert ``x`` to a 2-D float64 array or raise ``RiccatiError('dimension')``."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 2:
        return np.array(x, order="C")  # private copy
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


def _fro(x: FloatArray) -> float:
    """Frobenius norm (one dot product; :func:`numpy.linalg.norm` near over/underflow)."""
    v = x.ravel()
    s = float(v @ v)
    if 1e-290 < s < 1e290 or s == 0.0:
        return math.sqrt(s)
    return float(np.linalg.norm(x))


def _fast_matrix(x: ArrayLike, name: str) -> FloatArray:
    """``x`` itself when it already is a 2-D float64 array, else :func:`_as_matrix`."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.ndim == 2:
        return x
    return _as_matrix(x, name)


def _symmetrised(x: FloatArray, name: str, cause: str, nrm: float | None = None) -> FloatArray:
    if nrm is None:
        nrm = _fro(x)
    asym = _fro(x - x.T)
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
    return _checked(A, B, Q, R)


def _checked(
    A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, *, copy: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`check_care_inputs`; ``copy=False`` may return A and B themselves."""
    conv = _as_matrix if copy else _fast_matrix
    A = conv(A, "A")
    B = conv(B, "B")
    Q = conv(Q, "Q")
    R = conv(R, "R")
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
    with np.errstate(all="ignore"):
        # a finite sum of the four norms proves every entry finite (one test, not eight)
        nq = _fro(Q)
        nr = _fro(R)
        if not math.isfinite(_fro(A) + _fro(B) + nq + nr):
            for name, x in (("A", A), ("B", B), ("Q", Q), ("R", R)):
                if not np.isfinite(x).all():
                    raise RiccatiError("non-finite", f"{name} has NaN or infinite entries")
            for name, x in (("A", A), ("B", B), ("Q", Q), ("R", R)):
                if not np.isfinite(np.linalg.norm(x)):
                    raise RiccatiError("non-finite", f"the norm of {name} overflows")
        Q = _symmetrised(Q, "Q", "dimension", nq)
        R = _symmetrised(R, "R", "singular-R", nr)
        try:
            w = np.linalg.eigvalsh(R)
        except np.linalg.LinAlgError:
            raise RiccatiError("singular-R", "eigenvalues of R could not be computed") from None
        if not np.all(np.isfinite(w)) or w[0] <= 0.0 or w[0] <= 1e-14 * w[-1]:
            raise RiccatiError(
                "singular-R",
                f"R must be symmetric positive definite (eigenvalues in [{w[0]:.3g}, {w[-1]:.3g}])",
            )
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


def _diagnose(A: FloatArray, B: FloatArray, err: RiccatiError) -> RiccatiError:
    """The error to raise for a failed solve: the PBH test's, if it fails, else ``err``."""
    try:
        _check_stabilisable(A, B)
    except RiccatiError as pbh:
        return pbh
    return err


def _select_lhp(wr: float, wi: float) -> bool:
    """``dgees`` ordering: stable eigenvalues first."""
    return wr < 0.0


def _hamiltonian_schur(
    A: FloatArray, G: FloatArray, Q: FloatArray, gn: float, qn: float, axis_tol: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Stabilising solution from the ordered real Schur form of the Hamiltonian (Laub 1979).

    The state is first rescaled by a scalar ``c`` (``x = c x~``, so ``G~ = G / c^2``,
    ``Q~ = c^2 Q``, ``P = P~ / c^2``) that equalises ``||G~||`` and ``||Q~||``
    (``gn``, ``qn`` are ``||G||_F``, ``||Q||_F``).  LAPACK ``dgees`` (stable
    eigenvalues first) through SciPy's low-level wrappers,
    then ``P~ = U21 U11^-1`` from the LU factors of ``U11'`` (``dgetrf``/``dgecon``/``dgetrs``).

    Returns
    -------
    P, T11, U11, lu, piv
        The solution; the stable quasi-triangular block of the Schur form and the
        first block of its Schur vectors (``A - G P = U11 T11 U11^-1``, the scalar
        rescaling leaves ``A - G P`` unchanged); the LU factors of ``U11'``.
    """
    lapack = _lapack()
    n = A.shape[0]
    c2 = np.sqrt(gn / qn) if gn > 0.0 and qn > 0.0 else 1.0
    H = np.empty((2 * n, 2 * n), order="F")
    H[:n, :n] = A
    H[:n, n:] = G
    H[:n, n:] *= -1.0 / c2
    H[n:, :n] = Q
    H[n:, :n] *= -c2
    H[n:, n:] = A.T
    H[n:, n:] *= -1.0
    T, sdim, wr, _, Z, _, info = lapack.dgees(_select_lhp, H, compute_v=1, sort_t=1, overwrite_a=1)
    if info != 0 and info != 2 * n + 2:  # 2n+2: ordering rounding (checked below)
        raise RiccatiError("residual", f"Schur form of the Hamiltonian failed (dgees info {info})")
    closest = float(np.min(np.abs(wr)))
    if sdim != n or closest <= axis_tol:
        raise RiccatiError(
            "imaginary-axis",
            f"the Hamiltonian has eigenvalues on or near the imaginary axis (min |Re| = "
            f"{closest:.2e}, {sdim} of {2 * n} stable): no stabilising solution, "
            "(Q, A) is not detectable on the imaginary axis",
        )
    U11 = Z[:n, :n]
    lu, piv, info = lapack.dgetrf(U11.T)
    rc = 0.0
    if info == 0:
        rc, info = lapack.dgecon(lu, float(np.abs(U11).sum(axis=1).max()))
    if info != 0 or not rc > 1e3 * np.finfo(float).eps:
        raise RiccatiError(
            "not-stabilisable",
            f"the stable invariant subspace is not a graph (rcond(U11) = {rc:.2e}): "
            "(A, B) is not stabilisable",
        )
    X, info = lapack.dgetrs(lu, piv, Z[n:, :n].T)  # X = U11'^-1 U21' = P~'
    P = X.T + X
    P *= 0.5 / c2
    return P, T[:n, :n], U11, lu, piv


def _schur_newton_step(
    P: FloatArray, Res: FloatArray, T11: FloatArray, U11: FloatArray, lu, piv
) -> FloatArray | None:
    """One Newton–Kleinman correction ``P + D``, ``Acl'D + D Acl = -Res``, from the Schur form.

    With ``Acl = U11 T11 U11^-1``, ``Y = U11' D U11`` solves the quasi-triangular
    Lyapunov equation ``T11'Y + Y T11 = -U11' Res U11`` (LAPACK ``dtrsyl``), so
    the correction costs O(n^3) with no new factorisation.  ``None`` on failure.
    """
    lapack = _lapack()
    C = U11.T @ Res @ U11
    Y, scale, info = lapack.dtrsyl(T11, T11, -C, trana="T", tranb="N", isgn=1)
    if info < 0 or not scale > 0.0:
        return None
    W, _ = lapack.dgetrs(lu, piv, Y / scale)  # U11'^-1 Y
    D, _ = lapack.dgetrs(lu, piv, W.T)  # U11'^-1 W' = D'
    Pn = P + 0.5 * (D + D.T)
    return Pn if np.isfinite(Pn).all() else None


def _lyapunov_certificate(P: FloatArray, Q: FloatArray, G: FloatArray, Res: FloatArray) -> bool:
    """``True`` when ``P > 0`` and ``Q + P G P - Res > 0``, which prove ``A - G P`` Hurwitz.

    ``Acl'P + P Acl = Res - Q - P G P`` with ``Acl = A - G P`` (Lyapunov's theorem).
    """
    W = Q + P @ G @ P - Res
    try:
        np.linalg.cholesky(P)
        np.linalg.cholesky(W)
    except np.linalg.LinAlgError:
        return False
    return True


def _residual_full(
    A: FloatArray, G: FloatArray, Q: FloatArray, P: FloatArray, qn: float
) -> tuple[float, FloatArray]:
    """:func:`_residual` and the residual matrix ``A'P + PA - PGP + Q`` (``qn = ||Q||_F``)."""
    AtP = A.T @ P
    PGP = P @ (G @ P)
    res = AtP + AtP.T
    res -= PGP
    res += Q
    den = max(1.0, qn + 2.0 * _fro(AtP) + _fro(PGP))
    val = _fro(res) / den
    return (val if math.isfinite(val) else math.inf), res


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
            P = _sla().solve_continuous_lyapunov(Acl.T, -(Q + K.T @ R @ K))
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
    if _plain(A, B, Q, R):
        P = _solve_fast(A, B, Q, R, rtol)  # type: ignore[arg-type]
        if P is not None:
            return P
    return _solve_careful(A, B, Q, R, rtol)


_F8 = np.dtype(np.float64)


def _plain(A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike) -> bool:
    """Float64 2-D arrays of consistent, non-empty shapes (the fast paths' precondition)."""
    nd = np.ndarray
    if not (type(A) is nd and type(B) is nd and type(Q) is nd and type(R) is nd):
        return False
    if not (A.dtype is _F8 and B.dtype is _F8 and Q.dtype is _F8 and R.dtype is _F8):  # type: ignore[union-attr]
        if not all(x.dtype == np.float64 for x in (A, B, Q, R)):  # type: ignore[union-attr]
            return False
    sa = A.shape  # type: ignore[union-attr]
    sb = B.shape  # type: ignore[union-attr]
    if len(sb) != 2:
        return False
    n, m = sb
    return (
        n > 0
        and m > 0
        and sa == (n, n)
        and Q.shape == (n, n)  # type: ignore[union-attr]
        and R.shape == (m, m)  # type: ignore[union-attr]
    )


#: Independent blocks are solved separately when each has at least this many
#: states.  The blocks are split inside the compiled solve, where one more Schur
#: form costs only its arithmetic (about 1 us for a 2-state block), so every
#: split pays: two 6-state blocks take two 12×12 Schur forms instead of one
#: 24×24 (about 4x less work).
SPLIT_MIN_STATES = 1

_COLD: tuple | None = None


def _cold_kernels() -> tuple:
    """The compiled fast path and the LAPACK addresses it calls (numba imported here)."""
    global _COLD
    if _COLD is None:
        from cooplift.riccati import _lapack, kernels

        _COLD = (kernels.cold_solve, _lapack.addresses())
    return _COLD


_FPAR: dict[float, np.ndarray] = {}


def _solve_fast(
    A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, rtol: float
) -> FloatArray | None:
    """The Schur method with its checks in one compiled call; ``None`` unless clean.

    :func:`~cooplift.riccati.kernels.cold_solve`: the input checks, ``G = B R^-1 B'``,
    the ordered real Schur form of the Hamiltonian (LAPACK ``dgees`` and
    ``dtrsen`` called from the kernel, :mod:`cooplift.riccati._lapack`), the
    solution from its stable subspace and, when its residual is above
    ``min(rtol, POLISH_RTOL)``, the careful path's Newton correction from the
    same Schur form, kept when it lowers the residual; a problem that is block
    diagonal after a permutation of states and inputs is solved block by
    block.  Each block (or the whole problem) is accepted as the careful path
    would accept it: a residual at most ``rtol`` and a Lyapunov certificate
    (``P > 0`` and ``Q + PGP - Res > 0``, or one from the Schur form), or else
    the closed-loop eigenvalue check.  Anything else (bad input, axis
    eigenvalues, a non-graph subspace, no accurate solution) returns ``None``
    and the whole problem goes to :func:`_solve_careful`, which raises the
    typed errors.
    """
    if not (A.flags.c_contiguous and B.flags.c_contiguous):
        A, B = np.ascontiguousarray(A), np.ascontiguousarray(B)
    if not (Q.flags.c_contiguous and R.flags.c_contiguous):
        Q, R = np.ascontiguousarray(Q), np.ascontiguousarray(R)
    solve, lp = _cold_kernels()
    fpar = _FPAR.get(rtol)
    if fpar is None:
        fpar = np.array(
            [SYMMETRY_RTOL, AXIS_RTOL, min(rtol, POLISH_RTOL), rtol, float(SPLIT_MIN_STATES)]
        )
        if len(_FPAR) < 16:
            _FPAR[rtol] = fpar
    n = A.shape[0]
    P = np.empty((n, n))
    code, res, scale = solve(A, B, Q, R, P, fpar, lp)
    if code == 0:
        return P
    if code == 5 and math.isfinite(res):
        # residual accepted but no certificate: the careful path's eigenvalue check
        with np.errstate(all="ignore"):
            G = B @ np.linalg.solve(0.5 * (R + R.T), B.T)
            if is_hurwitz(A - G @ P, AXIS_RTOL * scale):
                return P
    return None


def _solve_careful(
    A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, rtol: float
) -> FloatArray:
    """The checked NumPy/LAPACK path of :func:`solve_care` (raises the typed errors)."""
    A, B, Q, R = _checked(A, B, Q, R, copy=False)
    with np.errstate(all="ignore"):
        G = B @ np.linalg.solve(R, B.T)
        G += G.T
        G *= 0.5
        gn = _fro(G)
        if not math.isfinite(gn):
            raise RiccatiError("non-finite", "B R^-1 B' overflows")
        qn = _fro(Q)
        margin = AXIS_RTOL * (_fro(A) + math.sqrt(gn * qn))
        try:
            P, T11, U11, lu, piv = _hamiltonian_schur(A, G, Q, gn, qn, margin)
        except RiccatiError as err:
            raise _diagnose(A, B, err) from None
        res, Res = _residual_full(A, G, Q, P, qn)
        if not res <= POLISH_RTOL and np.isfinite(res):
            P2 = _schur_newton_step(P, Res, T11, U11, lu, piv)
            if P2 is not None:
                res2, Res2 = _residual_full(A, G, Q, P2, qn)
                if res2 < res:
                    P, res, Res = P2, res2, Res2
        if res <= rtol and (_lyapunov_certificate(P, Q, G, Res) or is_hurwitz(A - G @ P, margin)):
            return P
        # second opinion: scipy's balanced extended-pencil solver
        try:
            P3 = _sla().solve_continuous_are(A, B, Q, R)
            P3 = 0.5 * (P3 + P3.T)
            res3 = _residual(A, G, Q, P3)
        except (np.linalg.LinAlgError, ValueError):
            res3 = float("inf")
        if res3 <= rtol and is_hurwitz(A - G @ P3, margin):
            return P3
        failure = RiccatiError(
            "residual",
            f"no accurate stabilising solution found (relative residual {res:.2e}, "
            f"tolerance {rtol:.1e})",
        )
        raise _diagnose(A, B, failure) from None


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
