"""Moore–Penrose allocation of the composite wrench to the quadrotors (models.md §2).

The team's wrench ``U = (F, tau_x, tau_y, tau_z)`` is the sum of the
quadrotors' contributions, ``U = sum_q H_q u_q = H u_bar`` with
``u_q = (F_q, M_xq, M_yq, M_zq)`` and

    H_q = [[1, 0, 0, 0], [y_q, c, -s, 0], [-x_q, s, c, 0], [0, 0, 0, 1]]

(``c, s`` = cos, sin of the yaw offset).  ``H`` is team geometry: it is
:func:`cooplift.plants.quad_team.allocation_matrix`, beside the team it describes
(re-exported here).  Four equations with ``4 n``
unknowns: the minimiser of ``u_bar^T W u_bar`` subject to ``H u_bar = U`` is
``u_bar = W^-1 H^T (H W^-1 H^T)^-1 U``; ``W = I`` gives ``H^+ U``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cooplift.allocation import _kernels as AK
from cooplift.errors import ConfigError
from cooplift.plants.quad_team import allocation_matrix
from cooplift.protocols import FloatArray

__all__ = [
    "Allocator",
    "ClipReport",
    "allocation_matrix",
    "clip_report",
    "closed_form_allocation",
    "weighted_pinv_allocation",
]

_RANK_TOL = 1e-9


def _weight_vector(n: int, weights: Sequence[float]) -> FloatArray:
    w = np.tile(np.asarray(weights, dtype=float), n)
    if w.shape != (4 * n,) or np.any(~(w > 0)):
        raise ConfigError(
            "allocation.weights", "four positive numbers (w_F, w_M, w_M, w_psi)", weights
        )
    return w


def weighted_pinv_allocation(
    U: FloatArray, H: FloatArray, w: FloatArray | None = None
) -> FloatArray:
    """``u_bar = W^-1 H^T (H W^-1 H^T)^-1 U`` for diagonal ``W = diag(w)``.

    Entries of ``w`` may be ``inf`` (that component is not used).  Raises
    :class:`ConfigError` when ``H W^-1 H^T`` is singular (rank-deficient layout).
    """
    return _allocation_operator(H, w) @ np.asarray(U, dtype=float)


def _allocation_operator(H: FloatArray, w: FloatArray | None) -> FloatArray:
    winv = np.ones(H.shape[1]) if w is None else 1.0 / np.asarray(w, dtype=float)
    HW = H * winv[None, :]
    G = HW @ H.T
    sv = np.linalg.svd(G, compute_uv=False)
    if sv[-1] <= _RANK_TOL * max(sv[0], 1.0):
        raise ConfigError(
            "quadrotors[*].position",
            "a layout whose allocation matrix H W^-1 H^T has full rank 4 "
            f"(singular values {np.array2string(sv, precision=3)}): with these "
            "attachment points and weights some wrench component cannot be produced",
        )
    return HW.T @ np.linalg.inv(G)


def closed_form_allocation(
    U: FloatArray,
    positions: FloatArray,
    yaws: FloatArray,
    w_F: float = 1.0,
    w_M: float = 1.0,
) -> FloatArray:
    """models.md §2 closed form (Paper A eqs 31–32) of the weighted allocation.

    Valid for identical weights ``W_q = diag(w_F, w_M, w_M, w_psi)`` and a layout
    with ``sum x_q = sum y_q = sum x_q y_q = 0``; raises :class:`ConfigError`
    otherwise.  ``w_M = inf`` gives the thrust-only split.
    """
    positions = np.asarray(positions, dtype=float)
    n = positions.shape[0]
    x, y = positions[:, 0], positions[:, 1]
    scale = max(1.0, float(np.max(np.abs(positions))))
    for name, val in (("sum x", x.sum()), ("sum y", y.sum()), ("sum x y", (x * y).sum())):
        if abs(val) > 1e-9 * scale * n:
            raise ConfigError(
                "quadrotors[*].position",
                f"a symmetric layout for the closed form ({name} = 0)",
                val,
            )
    Sx, Sy = float(x @ x), float(y @ y)
    inv_wm = 0.0 if math.isinf(w_M) else 1.0 / w_M
    den_x, den_y = Sy / w_F + n * inv_wm, Sx / w_F + n * inv_wm
    if den_x <= 0 or den_y <= 0:
        raise ConfigError("quadrotors[*].position", "a layout with roll and pitch authority")
    lx, ly = U[1] / den_x, U[2] / den_y
    out = np.zeros(4 * n)
    for k in range(n):
        c, s = math.cos(yaws[k]), math.sin(yaws[k])
        out[4 * k] = U[0] / n + (y[k] * lx - x[k] * ly) / w_F
        out[4 * k + 1] = (c * lx + s * ly) * inv_wm
        out[4 * k + 2] = (-s * lx + c * ly) * inv_wm
        out[4 * k + 3] = U[3] / n
    return out


@dataclass(frozen=True)
class ClipReport:
    """What rotor clipping did to one command.

    Attributes
    ----------
    applied
        Rotor speeds after clipping to ``[0, omega_max]`` (4n,) [rad/s].
    clipped
        Per-rotor flag (4n,).
    wrench_commanded, wrench_delivered
        ``(F, tau_x, tau_y, tau_z)`` before and after clipping [N, N m].
    """

    applied: FloatArray
    clipped: NDArray[np.bool_]
    wrench_commanded: FloatArray
    wrench_delivered: FloatArray

    @property
    def any_clipped(self) -> bool:
        """True when at least one rotor was clipped."""
        return bool(np.any(self.clipped))

    @property
    def wrench_error(self) -> FloatArray:
        """``delivered - commanded`` [N, N m]."""
        return self.wrench_delivered - self.wrench_commanded


def clip_report(
    omega_sq_cmd: FloatArray, omega_max: FloatArray, wrench_map: FloatArray
) -> ClipReport:
    """Clip requested squared rotor speeds and report the delivered wrench.

    ``wrench_map`` is the team's ``sum_q H_q Gamma_q`` (4 x 4n)."""
    w2 = np.asarray(omega_sq_cmd, dtype=float)
    hi2 = np.asarray(omega_max, dtype=float) ** 2
    w2c = np.clip(w2, 0.0, hi2)
    return ClipReport(
        applied=np.sqrt(w2c),
        clipped=w2c != w2,
        wrench_commanded=wrench_map @ w2,
        wrench_delivered=wrench_map @ w2c,
    )


class Allocator:
    """Precomputed weighted Moore–Penrose split of the team wrench.

    Parameters
    ----------
    positions, yaws
        Attachment points relative to the composite centre of mass (n, 3) [m]
        and yaw offsets (n,) [rad].
    gammas
        Rotor mapping Gamma of each quadrotor (n, 4, 4).
    weights
        ``(w_F, w_M, w_M, w_psi)`` of every quadrotor's ``W_q`` (models.md §2);
        ``w_M = inf`` forbids individual body moments (thrust-only split).
    """

    def __init__(
        self,
        positions: FloatArray,
        yaws: FloatArray,
        gammas: FloatArray,
        weights: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
    ) -> None:
        positions = np.asarray(positions, dtype=float)
        self.n = positions.shape[0]
        self.H = allocation_matrix(positions, yaws)
        self.weights = _weight_vector(self.n, weights)
        self.operator = np.ascontiguousarray(_allocation_operator(self.H, self.weights))  # (4n, 4)
        g = np.asarray(gammas, dtype=float)
        try:
            self.gamma_inv = np.ascontiguousarray([np.linalg.inv(gk) for gk in g], dtype=float)
        except np.linalg.LinAlgError as err:
            raise ConfigError("quadrotor", "rotor parameters with an invertible Gamma") from err

    def split(self, U: FloatArray) -> FloatArray:
        """All quadrotors' ``u_q`` stacked (4n,) for composite wrench ``U``."""
        return self.operator @ U

    def share(self, q: int, U: FloatArray) -> FloatArray:
        """Quadrotor ``q``'s own ``u_q`` (4,) for composite wrench ``U`` (decentralised use)."""
        out = np.empty(4)
        AK.share(self.operator, int(q), np.asarray(U, dtype=float), out)
        return out

    def rotor_speed_squares(self, q: int, u_q: FloatArray) -> FloatArray:
        """``Gamma_q^-1 u_q``: quadrotor ``q``'s requested squared rotor speeds."""
        out = np.empty(4)
        AK.speed_squares(self.gamma_inv, int(q), np.asarray(u_q, dtype=float), out)
        return out

    def rotor_speeds(self, q: int, U: FloatArray) -> FloatArray:
        """Quadrotor ``q``'s signed rotor speeds for the team wrench ``U`` (decentralised use)."""
        out = np.empty(4)
        AK.rotor_speeds(
            self.operator, self.gamma_inv, int(q), np.asarray(U, dtype=float), np.empty(4), out
        )
        return out
