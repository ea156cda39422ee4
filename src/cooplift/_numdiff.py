"""Jacobians by central differences extrapolated to the zero step, or by a complex step.

:func:`jacobian` is the one numerical differentiator of cooplift's
linearisations (:mod:`cooplift.linear` and the plants' ``jacobians``).  Each
column is the limit ``h -> 0`` of the central difference
``D(h) = (f(z + h e_j) - f(z - h e_j)) / 2h``, found by Richardson
extrapolation over the steps ``h0, h0 / 2, h0 / 4, ...`` (Neville's tableau, as
in Ridders' method, C. J. F. Ridders, Adv. Eng. Software 4 (1982) 75-76): the
tableau's entry of least estimated error is returned with that estimate.  The
extrapolation is in all powers of ``h``, not only the even ones of a smooth
function, so that a term like ``w |w|`` (smooth but for its second
derivative, as a quadratic drag) at the point itself converges too.

:func:`complex_step` is the exact alternative for a function that accepts
complex arguments and is the analytic continuation of the real one (the
quadrotor plants' compiled kernels, :mod:`cooplift.plants._quad_kernels`):
``Im f(z + i h e_j) / h`` has no difference to cancel, so with ``h`` far below
the scale of ``z`` it is the derivative to rounding (Squire and Trapp, "Using
complex variables to estimate derivatives of real functions", SIAM Review 40(1),
1998).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from cooplift.errors import ConfigError
from cooplift.protocols import FloatArray

__all__ = ["complex_step", "jacobian"]

#: Imaginary step of :func:`complex_step` (absolute): its truncation error is
#: ``h^2 / 6`` times the third derivative, far below rounding for any state of
#: physical size.
COMPLEX_STEP = 1e-30

#: Step reduction between tableau columns, and the number of steps tried.
RATIO = 2.0
LEVELS = 9
#: A tableau row whose error grows by this factor over the best one ends the search.
SAFE = 2.0
#: Largest accepted error estimate, relative to ``1 + max |column|``.
TOLERANCE = 1e-7


def _column(
    fun: Callable[[FloatArray], FloatArray], z: FloatArray, j: int, h0: float
) -> tuple[FloatArray, float]:
    """The extrapolated central difference of column ``j`` and its error estimate."""
    table: list[list[FloatArray]] = []
    best = None
    err = np.inf
    h = h0
    for i in range(LEVELS):
        zp = z.copy()
        zm = z.copy()
        zp[j] += h
        zm[j] -= h
        row = [(np.asarray(fun(zp), float) - np.asarray(fun(zm), float)) / (zp[j] - zm[j])]
        fac = RATIO
        for k in range(1, i + 1):
            row.append((row[k - 1] * fac - table[i - 1][k - 1]) / (fac - 1.0))
            fac *= RATIO
            e = max(
                float(np.max(np.abs(row[k] - row[k - 1]))),
                float(np.max(np.abs(row[k] - table[i - 1][k - 1]))),
            )
            if e <= err:
                err, best = e, row[k]
        table.append(row)
        if i and float(np.max(np.abs(row[i] - table[i - 1][i - 1]))) >= SAFE * err:
            break
        h /= RATIO
    if best is None:  # pragma: no cover - LEVELS >= 2
        best = table[0][0]
    return best, float(err)


def jacobian(
    fun: Callable[[FloatArray], FloatArray],
    z: FloatArray,
    *,
    scale: float = 1e-2,
    name: str = "z",
) -> tuple[FloatArray, FloatArray]:
    """``(J, err)``: the Jacobian of ``fun`` at ``z`` and each column's error estimate.

    Parameters
    ----------
    fun
        ``R^n -> R^m``; evaluated at points ``z +- h e_j`` only.
    z
        The point (n,).
    scale
        First step, relative: ``h0 = scale * max(1, |z_j|)``; the tableau
        halves it up to ``LEVELS - 1`` times.
    name
        The point's name in the error raised when a column does not converge.

    Returns
    -------
    J : ndarray (m, n)
    err : ndarray (n,)
        The largest difference between the chosen tableau entry and its
        neighbours (a bound on the error where the extrapolation converges).

    Raises
    ------
    ConfigError
        When a column's error estimate exceeds ``TOLERANCE (1 + max |column|)``:
        ``fun`` is not differentiable there (a kink or a jump within the steps).
    """
    z = np.asarray(z, dtype=float)
    f0 = np.asarray(fun(z), dtype=float)
    J = np.empty((f0.shape[0], z.shape[0]))
    err = np.empty(z.shape[0])
    for j in range(z.shape[0]):
        J[:, j], err[j] = _column(fun, z, j, scale * max(1.0, abs(float(z[j]))))
        if not err[j] <= TOLERANCE * (1.0 + float(np.max(np.abs(J[:, j]), initial=0.0))):
            raise ConfigError(
                name,
                f"a point where the derivative is differentiable (component {j}: the "
                f"zero-step limit does not converge, error estimate {err[j]:.2g})",
            )
    return J, err


def complex_step(
    fun: Callable[[NDArray[np.complex128]], NDArray[np.complex128]],
    z: FloatArray,
    *,
    h: float = COMPLEX_STEP,
) -> FloatArray:
    """The Jacobian of ``fun`` at the real point ``z`` by a complex step, ``(m, n)``.

    Column ``j`` is ``Im fun(z + i h e_j) / h``.  ``fun`` must take a complex
    vector and be, on it, the analytic continuation of the real function (no
    ``abs`` or comparisons of the imaginary part; see
    :func:`cooplift.plants._quad_kernels.rabs`); its real part at ``z`` is then
    the real function's value.
    """
    z = np.asarray(z, dtype=float)
    zc = z.astype(np.complex128)
    cols = []
    for j in range(z.shape[0]):
        zj = zc.copy()
        zj[j] += 1j * h
        cols.append(np.asarray(fun(zj)).imag / h)
    if not cols:
        return np.zeros((np.asarray(fun(zc)).shape[0], 0))
    return np.column_stack(cols)
