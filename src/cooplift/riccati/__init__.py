"""Riccati solvers: cold CARE, warm-started Newton–Kleinman for SDRE loops, blocks.

Public API
----------
``solve_care(A, B, Q, R)``
    Stabilising solution of ``A'P + PA - P B R^-1 B' P + Q = 0`` (Hamiltonian
    Schur method, Laub 1979, with checks before and after) or a
    :class:`~cooplift.errors.RiccatiError` whose ``cause`` says why not.
``care_residual(A, B, Q, R, P)``
    Relative residual ``||Res||_F / max(1, ||Q||_F + 2||A'P||_F + ||PGP||_F)``,
    ``G = B R^-1 B'``.
``lqr_gain(A, B, Q, R)``
    ``K = R^-1 B' P``.
``WarmCARE(n, m, blocks=None, tol=1e-9, max_iter=8, chord=3)``
    Reusable solver for SDRE loops: ``solve``, ``gain``, ``solve_with_gain``,
    ``stats``.  Warm Newton–Kleinman (Kleinman 1968) in numba kernels, block by
    block, with a cold fallback.
``detect_blocks(A_pattern, B_pattern, Q, R)``
    Independent blocks from sparsity patterns.
``newton_kleinman_reference(A, B, Q, R, P0, tol, max_iter)``
    Plain-NumPy Newton–Kleinman (the reference the kernel is tested against).

Kernels for jitted code (:mod:`cooplift.riccati.kernels`, imported lazily:
``import cooplift.riccati`` does not import numba)::

    its, residual, status = newton_kleinman_block(
        A, B, Q, Rinv, P, K, tol, max_iter, fwork, iwork)

with float64 C-contiguous ``A`` (n×n), ``B`` (n×m), ``Q`` (n×n), ``Rinv``
(m×m), ``P`` (n×n, warm start in, solution out), ``K`` (m×n, gain out),
``fwork``/``iwork`` 1-D work arrays of at least ``nk_work_size(n, m)``
(float, int64) entries; ``status == 0`` means converged to the stabilising
solution.  See :mod:`cooplift.riccati.kernels` for the status codes.
"""

from __future__ import annotations

from typing import Any

from cooplift.errors import RiccatiError
from cooplift.riccati.blocks import detect_blocks
from cooplift.riccati.care import (
    care_residual,
    lqr_gain,
    newton_kleinman_reference,
    solve_care,
)
from cooplift.riccati.warm import SolverStats, WarmCARE

__all__ = [
    "RiccatiError",
    "SolverStats",
    "WarmCARE",
    "care_residual",
    "detect_blocks",
    "lqr_gain",
    "newton_kleinman_block",
    "newton_kleinman_reference",
    "nk_work_size",
    "solve_care",
]

_LAZY = {"newton_kleinman_block", "nk_work_size"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from cooplift.riccati import kernels

        return getattr(kernels, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
