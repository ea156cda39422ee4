"""Warm-started CARE solver for SDRE loops (:class:`WarmCARE`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from cooplift.errors import RiccatiError
from cooplift.riccati.blocks import Block, block_layout, normalise_blocks
from cooplift.riccati.care import (
    SYMMETRY_RTOL,
    FloatArray,
    _as_matrix,
    _residual,
    check_care_inputs,
    is_hurwitz,
    solve_care,
)

__all__ = ["SolverStats", "WarmCARE"]


@dataclass
class SolverStats:
    """Counters of a :class:`WarmCARE` solver.

    Attributes
    ----------
    calls
        Number of ``solve`` / ``gain`` / ``solve_with_gain`` calls.
    newton_iterations
        Total Lyapunov solves done by the warm path (chord back-substitutions
        and Newton–Kleinman steps).
    factorisations
        Newton–Kleinman steps, each of which factorises a Lyapunov operator.
    fallbacks
        Block solves where the warm Newton–Kleinman path failed (not converged,
        warm start not stabilising, ...) and the cold Schur solver was used.
    cold_solves
        All cold block solves (first call, after a failure, fallbacks).
    block_violations
        Calls whose data had a non-zero entry outside the declared blocks;
        those are solved densely (cold) and are correct but slow.
    last_residual
        Largest relative residual over the blocks in the last call.
    last_iterations
        Newton–Kleinman iterations in the last call (summed over blocks).
    """

    calls: int = 0
    newton_iterations: int = 0
    factorisations: int = 0
    fallbacks: int = 0
    cold_solves: int = 0
    block_violations: int = 0
    last_residual: float = math.nan
    last_iterations: int = 0


def _fast_f64(x: ArrayLike, name: str) -> FloatArray:
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous and x.ndim == 2:
        return x
    return _as_matrix(x, name)


class WarmCARE:
    """Reusable CARE solver that warm-starts Newton–Kleinman from the last solution.

    Made for SDRE loops, where ``A(x)`` and ``B(x)`` change slowly from one
    control step to the next.  The first call (and any call after a failure)
    solves cold with :func:`~cooplift.riccati.solve_care`, block by block.
    Later calls run, per block and in a compiled kernel:

    1. nothing, if the block's data are bit-for-bit those of its last solve;
    2. otherwise, from the last solutions extrapolated along the trajectory
       (quadratic ``3 P_1 - 3 P_2 + P_3`` once three are known, linear
       ``2 P_1 - P_2`` on the third call or when, at the last step, linear
       predicted the solution better; ``P_1`` on the second call), up to
       ``chord`` chord steps: Newton–Kleinman corrections whose Lyapunov
       operator is frozen at the last factorisation, so each step is one
       multiplication by its stored inverse;
    3. if that is not accepted, Newton–Kleinman (Kleinman 1968) with a fresh
       factorisation each iteration, from the same start and then from
       ``P_last``; its last operator becomes the frozen one;
    4. if that fails too, the cold solve (counted in ``stats.fallbacks``).

    A warm result is accepted only when the last Newton correction is at most
    ``tol`` relative to P (``||dP||_F <= tol ||P||_F``: the residual mapped
    through the inverse Lyapunov operator of the closed loop, i.e. the error
    of P to first order, scaled by ||P|| and the conditioning), its relative
    residual is at most 1e-8 (the cold solver's bound) and a Lyapunov
    certificate proves the closed loop ``A - B K`` Hurwitz.  So it is the
    stabilising solution and equals the cold one to about ``tol``.

    Parameters
    ----------
    n, m
        Number of states and inputs.
    blocks
        ``[(state_indices, input_indices), ...]``: a partition of the states
        (each state in exactly one block) and of the inputs (each in at most
        one; an input in no block must have a zero B column and gets a zero
        gain).  ``None``: one dense block.  See
        :func:`~cooplift.riccati.detect_blocks`.
    tol
        Relative size of the last Newton (or chord) correction accepted from
        the warm path; the warm P is then within about ``tol`` (relative) of
        the exact solution.  A bare residual bound is not used: near the
        rounding floor of an ill-conditioned problem it is unreachable.
    max_iter
        Newton–Kleinman iterations per block before falling back.
    chord
        Chord steps per block (back-substitutions with the Lyapunov operator
        frozen at the last factorisation, possibly from an earlier call)
        tried before a full Newton–Kleinman step; 0 disables them.

    Notes
    -----
    *Block check.*  Every call verifies, inside the kernel, that each entry of
    A, Q (states of different blocks), B (state and input of different blocks)
    and R (inputs of different blocks, or an input in no block) is exactly
    ``0.0``.  If not, the call is solved densely and cold (correct but slow)
    and ``stats.block_violations`` is incremented.

    *Input check.*  The kernel also checks that all data are finite and Q, R
    symmetric to ``1e-8`` relative; otherwise the cold path runs and raises the
    :class:`~cooplift.errors.RiccatiError` of :func:`solve_care`.

    The compiled kernels are loaded from numba's cache on first use (and
    compiled, once, in a fresh environment).  An instance is not thread-safe.

    Raises
    ------
    RiccatiError
        ``"dimension"`` for invalid sizes or blocks.
    ValueError
        For a non-positive ``tol`` or ``max_iter < 1``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [0.0, -0.5]]); B = np.array([[0.0], [2.0]])
    >>> solver = WarmCARE(2, 1)
    >>> P0 = solver.solve(A, B, np.eye(2), np.eye(1))       # cold
    >>> P1 = solver.solve(1.001 * A, B, np.eye(2), np.eye(1))  # warm
    >>> solver.stats.cold_solves, solver.stats.newton_iterations > 0
    (1, True)
    """

    def __init__(
        self,
        n: int,
        m: int,
        blocks: Sequence[tuple[Sequence[int], Sequence[int]]] | None = None,
        tol: float = 1e-9,
        max_iter: int = 8,
        chord: int = 3,
    ) -> None:
        from cooplift.riccati import kernels  # numba is imported only here

        n = int(n)
        m = int(m)
        if n < 1 or m < 0:
            raise RiccatiError("dimension", f"need n >= 1 and m >= 0, got n={n}, m={m}")
        if not (tol > 0.0 and max_iter >= 1):
            raise ValueError("tol must be positive and max_iter >= 1")
        self.n = n
        self.m = m
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.chord = max(0, int(chord))
        self.blocks: list[Block] = normalise_blocks(blocks, n, m)
        self.stats = SolverStats()
        nb = len(self.blocks)
        fs, ist = kernels.state_layout(
            n,
            m,
            self.blocks,
            block_layout(self.blocks, n, m),
            tol=self.tol,
            sym_rtol=SYMMETRY_RTOL,
            max_iter=self.max_iter,
            max_chord=self.chord,
        )
        self._fs, self._ist = fs, ist
        h = ist[: kernels.HEADER]
        self._P = fs[h[kernels.H_P] :][: n * n].reshape(n, n)
        self._K = fs[h[kernels.H_K] :][: m * n].reshape(m, n)
        self._bres = fs[h[kernels.H_BRES] :][:nb]
        self._active = ist[h[kernels.H_ACTIVE] :][:nb]
        self._bstat = ist[h[kernels.H_BSTAT] :][:nb]
        self._bits = ist[h[kernels.H_BITS] :][:nb]
        self._refok = ist[h[kernels.H_REFOK] :][:nb]
        self._kernel = kernels.warm_solve_blocks
        self._ix = [
            (np.ix_(s, s), np.ix_(s, i), np.ix_(i, i), np.ix_(i, s)) for s, i in self.blocks
        ]
        # entries that couple different blocks (or an input in no block): must be 0
        self._masks: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if nb > 1 or sum(len(i) for _, i in self.blocks) < m:
            sb = np.full(n, -1)
            ib = np.full(m, -2)
            for b, (s, i) in enumerate(self.blocks):
                sb[list(s)] = b
                ib[list(i)] = b
            rb = ib.copy()
            rb[rb == -2] = -3  # an input in no block: its R couplings must vanish too
            mr = rb[:, None] != ib[None, :]
            np.fill_diagonal(mr, False)
            self._masks = (sb[:, None] != sb[None, :], sb[:, None] != ib[None, :], mr)

    # ------------------------------------------------------------------ API
    def solve(self, A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike) -> FloatArray:
        """Stabilising CARE solution P (n×n), warm-started; see :func:`solve_care`."""
        return self._run(A, B, Q, R)[0].copy()

    def gain(self, A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike) -> FloatArray:
        """Gain ``K = R^-1 B' P`` (m×n) of the stabilising solution."""
        return self._run(A, B, Q, R)[1].copy()

    def solve_with_gain(
        self,
        A: ArrayLike,
        B: ArrayLike,
        Q: ArrayLike,
        R: ArrayLike,
        *,
        copy: bool = True,
    ) -> tuple[FloatArray, FloatArray]:
        """Solution P (n×n) and gain ``K = R^-1 B' P`` (m×n).

        Parameters
        ----------
        A, B, Q, R
            CARE data of shapes (n, n), (n, m), (n, n), (m, m).
        copy
            ``False`` returns the solver's internal arrays (no allocation); they
            are overwritten by the next call and must not be modified.

        Raises
        ------
        RiccatiError
            As :func:`~cooplift.riccati.solve_care` (raised by the cold path);
            after an error the next call starts cold.
        """
        P, K = self._run(A, B, Q, R)
        if copy:
            return P.copy(), K.copy()
        return P, K

    def _run(
        self, A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """Solve; returns the internal P, K (or new arrays from the dense path)."""
        A = _fast_f64(A, "A")
        B = _fast_f64(B, "B")
        Q = _fast_f64(Q, "Q")
        R = _fast_f64(R, "R")
        n, m = self.n, self.m
        if A.shape != (n, n) or B.shape != (n, m) or Q.shape != (n, n) or R.shape != (m, m):
            raise RiccatiError(
                "dimension",
                f"solver built for n={n}, m={m}; got A{A.shape} B{B.shape} Q{Q.shape} R{R.shape}",
            )
        st = self.stats
        st.calls += 1
        if m > 0 and not any(self._active.tolist()):  # (ndarray.any: 10x slower here)
            # nothing to warm-start (first call, or after a failure): the cold path
            # directly, with the kernel's checks done here (so a run whose every
            # solve is cold, or whose first is, need not load the warm kernel)
            return self._slow(A, B, Q, R, 12 if self._off_block(A, B, Q, R) else 10)
        code, ok, its, nfact, res = self._kernel(A, B, Q, R, self._fs, self._ist)
        st.factorisations += nfact
        if ok:
            st.newton_iterations += its
            st.last_iterations = its
            st.last_residual = res
            return self._P, self._K
        return self._slow(A, B, Q, R, code)

    def _off_block(self, A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray) -> bool:
        """A non-zero entry outside the blocks (what the kernel's code 12 reports)."""
        masks = self._masks
        if masks is None:
            return False
        ma, mb, mr = masks
        return bool(np.any(A[ma]) or np.any(Q[ma]) or np.any(B[mb]) or np.any(R[mr]))

    def kernel_state(self) -> tuple[FloatArray, np.ndarray, FloatArray]:
        """``(fs, ist, P)``: the state arrays of the warm kernel and the solution view.

        For a compiled controller that calls
        :func:`cooplift.riccati.kernels.warm_solve_blocks` itself: the kernel
        updates them in place, so this solver continues from the same warm start.
        """
        return self._fs, self._ist, self._P

    def cold_after_kernel(
        self, A: ArrayLike, B: ArrayLike, Q: ArrayLike, R: ArrayLike, code: int
    ) -> tuple[FloatArray, FloatArray]:
        """Finish a step whose warm kernel call was not accepted.

        For compiled code that calls :func:`cooplift.riccati.kernels.warm_solve_blocks`
        on :meth:`kernel_state` itself: given the same data and the kernel's
        returned ``code``, this runs what :meth:`solve_with_gain` runs after
        that call (the cold path of the blocks it did not accept) and returns
        the internal ``(P, K)``.  Raises :class:`RiccatiError` as
        :meth:`solve_with_gain` does.
        """
        A, B = _fast_f64(A, "A"), _fast_f64(B, "B")
        Q, R = _fast_f64(Q, "Q"), _fast_f64(R, "R")
        return self._slow(A, B, Q, R, int(code))

    def reset(self) -> None:
        """Forget the warm start: the next call solves cold."""
        self._active[:] = 0
        self._refok[:] = 0

    # ------------------------------------------------------------ internals
    def _slow(
        self, A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, code: int
    ) -> tuple[FloatArray, FloatArray]:
        st = self.stats
        nb = len(self.blocks)
        its = 0
        res = 0.0
        try:
            if code == 12:
                st.block_violations += 1
                self._active[:] = 0
                return self._dense(A, B, Q, R)
            if code in (10, 11):
                # raises the precise RiccatiError (non-finite / asymmetric); if
                # the cold checks accept the data, solve every block cold
                A, B, Q, R = check_care_inputs(A, B, Q, R)
                self._active[:] = 0
            for b in range(nb):
                if self._active[b] and self._bstat[b] == 0:
                    its += int(self._bits[b])
                    res = max(res, float(self._bres[b]))
                    continue
                if self._active[b]:  # the warm path failed on this block
                    its += int(self._bits[b])
                    st.fallbacks += 1
                    self._active[b] = 0
                res = max(res, self._cold_block(b, A, B, Q, R))
                self._active[b] = 1
                self._refok[b] = 0
        except RiccatiError:
            self._active[:] = 0
            raise
        st.newton_iterations += its
        st.last_iterations = its
        st.last_residual = res
        return self._P, self._K

    def _cold_block(
        self, b: int, A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray
    ) -> float:
        st = self.stats
        st.cold_solves += 1
        ss, si, ii, iss = self._ix[b]
        Ab, Bb, Qb, Rb = A[ss], B[si], Q[ss], R[ii]
        Qb = 0.5 * (Qb + Qb.T)
        if Bb.shape[1] == 0:
            # no inputs: P solves the Lyapunov equation A'P + PA + Q = 0
            check_care_inputs(Ab, np.zeros((Ab.shape[0], 1)), Qb, np.eye(1))
            if not is_hurwitz(Ab):
                raise RiccatiError("not-stabilisable", "a block without inputs has a non-Hurwitz A")
            with np.errstate(all="ignore"):
                from scipy.linalg import solve_continuous_lyapunov

                Pb = solve_continuous_lyapunov(Ab.T, -Qb)
            Pb = 0.5 * (Pb + Pb.T)
            Kb = np.zeros((0, Ab.shape[0]))
            G = np.zeros_like(Ab)
        else:
            Pb = solve_care(Ab, Bb, Qb, Rb)
            Rs = 0.5 * (Rb + Rb.T)
            Kb = np.asarray(np.linalg.solve(Rs, Bb.T @ Pb), dtype=np.float64)
            G = Bb @ np.linalg.solve(Rs, Bb.T)
        self._P[ss] = Pb
        self._K[iss] = Kb
        return _residual(Ab, G, Qb, Pb)

    def _dense(
        self, A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Cold dense solve (data violate the block structure); returns new arrays."""
        st = self.stats
        st.cold_solves += 1
        P = solve_care(A, B, Q, R)
        Rs = 0.5 * (R + R.T)
        K = np.asarray(np.linalg.solve(Rs, B.T @ P), dtype=np.float64)
        st.last_iterations = 0
        st.last_residual = _residual(A, B @ np.linalg.solve(Rs, B.T), 0.5 * (Q + Q.T), P)
        return P, K
