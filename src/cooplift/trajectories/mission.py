"""References of Paper A's continuous mission (models.md §10): time-scaled approaches that
reach every grasp point at one commanded instant, and the payload's lift / carry /
put-down sequence.

Time-scaled approach and its guarantee
--------------------------------------
Vehicle ``k`` starts at ``p_k(0)`` with velocity ``v_k(0)``; its grasp point is
``g_k``; the commanded contact time is ``t_c``.  Its reference has three pieces:

1. *transfer* on ``[0, t_h]``, ``t_h = t_c - T_d - T_h``: a quintic Hermite
   (:class:`HermitePose`: position, velocity and acceleration matched at both ends)
   from ``(p_k(0), v_k(0), 0)`` to the standoff point ``g_k + delta e_z`` at rest;
2. *hold* at the standoff point on ``[t_h, t_c - T_d]`` (lets the transfer's
   tracking error decay);
3. *docking* on ``[t_c - T_d, t_c]``: ``g_k + delta f((t - t_c + T_d) / T_d) e_z``
   with ``f(s) = 1 - (10 s^3 - 15 s^4 + 6 s^5)``, the rest-to-rest quintic, monotone.

Hence (i) every reference is at its grasp point at ``t_c`` exactly, at rest, with
zero acceleration, whatever the initial distance and velocity (the boundary
conditions); (ii) on ``[t_c - T_d, t_c]`` the reference's distance to its grasp
point is the same function ``d(t) = delta f(.)`` for every vehicle, so every
reference enters a ball of radius ``r < delta`` at the same instant; (iii) if
vehicle ``k`` tracks with error ``|e_k| <= eps`` there, its distance lies in
``d(t) +- eps`` and it enters the ball while ``d`` is in ``[r - eps, r + eps]``, so
the arrival spread is at most the time ``d`` takes to cross that band,
``<= 2 eps / min |d'|`` over it (:func:`arrival_spread_bound`; finite only if
``eps < r``).  The tracking error starts at zero (the reference begins at the
measured state), and the ROSMC's integral surface starts on the surface
(``s(0) = 0``, models.md §4).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from cooplift.errors import ConfigError
from cooplift.protocols import FloatArray, KernelSpec, Reference
from cooplift.trajectories import _spatial_kernels as SPK
from cooplift.trajectories.spatial import pose_program, program_of, programs_spec, quintic_profile

__all__ = [
    "HermitePose",
    "Piecewise",
    "TimeShifted",
    "arrival_spread_bound",
    "docking_distance",
    "time_scaled_approach",
]


def _vec4(v: ArrayLike, field: str) -> FloatArray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape == (3,):
        a = np.append(a, 0.0)
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ConfigError(field, "four finite numbers (x, y, z, psi)", list(a))
    return a


class HermitePose:
    """Quintic from ``(p0, v0, a0)`` to ``(p1, v1, a1)`` over ``duration`` seconds,
    starting at ``t0``.  Outside the interval the nearer end state continues at its
    own constant velocity (so it is held when that velocity is zero)."""

    def __init__(self, p0, v0, a0, p1, v1, a1, duration: float, t0: float = 0.0) -> None:
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError("mission.duration", "a positive duration (s)", duration)
        self.T, self.t0 = float(duration), float(t0)
        T = self.T
        p0, v0, a0 = _vec4(p0, "p0"), _vec4(v0, "v0"), _vec4(a0, "a0")
        p1, v1, a1 = _vec4(p1, "p1"), _vec4(v1, "v1"), _vec4(a1, "a1")
        self.ends = (p0, v0, a0, p1, v1, a1)
        # p(tau) = sum c_i tau^i on tau in [0, 1] with scaled end derivatives
        dp = p1 - p0 - v0 * T - 0.5 * a0 * T * T
        dv = (v1 - v0 - a0 * T) * T
        da = (a1 - a0) * T * T
        c3 = 10 * dp - 4 * dv + 0.5 * da
        c4 = -15 * dp + 7 * dv - da
        c5 = 6 * dp - 3 * dv + 0.5 * da
        self.c = np.array([p0, v0 * T, 0.5 * a0 * T * T, c3, c4, c5])
        rec = np.zeros(SPK.HERMITE_SIZE)
        rec[0:3] = SPK.TRAJ_HERMITE, T, self.t0
        rec[3:19] = np.concatenate([p0, v0, p1, v1])
        rec[19:43] = self.c.reshape(-1)
        self._rec = rec

    def __call__(self, t: float) -> Reference:
        pos, vel, acc = np.empty(4), np.empty(4), np.empty(4)
        SPK.hermite_eval(self._rec, float(t), pos, vel, acc)
        return Reference(pos, vel, acc, pos[:3].copy())

    def kernel_record(self) -> FloatArray:
        """The record of :func:`cooplift.trajectories._spatial_kernels.hermite_eval`."""
        return self._rec.copy()

    def program(self) -> tuple[float, FloatArray]:
        """This piece as a one-row pose program (:func:`.spatial.program_of`)."""
        return pose_program(self._rec)


class Piecewise:
    """Pieces ``(t_start, trajectory)`` in increasing order; each piece is evaluated
    with the global time and is active from its start until the next one's."""

    def __init__(self, pieces: Sequence[tuple[float, Callable[[float], Reference]]]) -> None:
        if not pieces:
            raise ConfigError("mission", "at least one trajectory piece")
        self.starts = np.array([float(s) for s, _ in pieces])
        if np.any(np.diff(self.starts) <= 0):
            raise ConfigError("mission", "increasing piece start times", self.starts.tolist())
        self.parts = [p for _, p in pieces]

    def __call__(self, t: float) -> Reference:
        i = int(np.searchsorted(self.starts, t, side="right")) - 1
        return self.parts[max(i, 0)](t)

    def program(self) -> tuple[float, FloatArray] | None:
        """The pieces as one pose program (``None`` unless every piece is a one-row program,
        e.g. a pose, a Hermite piece or a time-shifted pose)."""
        rows = []
        for start, part in zip(self.starts, self.parts):
            got = program_of(part)
            if got is None or got[1].shape[0] != 1 or got[1][0, SPK.ROW_SHIFT] != 0.0:
                return None
            row = got[1][0].copy()
            row[SPK.ROW_START], row[SPK.ROW_SHIFT] = start, got[0]
            rows.append(row)
        return 0.0, np.array(rows)

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        return "" if self.program() is not None else "a piece is not a one-row pose program"

    def compiled(self) -> KernelSpec | None:
        """The program kernel (:func:`~cooplift.trajectories.spatial.programs_spec`)."""
        return programs_spec([self.program()])


class TimeShifted:
    """``traj(t + offset)``: a piece of a global timeline run from a local clock."""

    def __init__(self, traj: Callable[[float], Reference], offset: float) -> None:
        self.traj, self.offset = traj, float(offset)

    def __call__(self, t: float) -> Reference:
        return self.traj(t + self.offset)

    def program(self) -> tuple[float, FloatArray] | None:
        """The shifted program (``None`` unless the trajectory is a program of its own
        clock, offset zero)."""
        got = program_of(self.traj)
        if got is None or got[0] != 0.0:
            return None
        return self.offset, got[1]

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        return "" if self.program() is not None else "a piece is not a one-row pose program"

    def compiled(self) -> KernelSpec | None:
        """The program kernel (:func:`~cooplift.trajectories.spatial.programs_spec`)."""
        return programs_spec([self.program()])


def docking_distance(s: float) -> tuple[float, float]:
    """``f(s) = 1 - (10 s^3 - 15 s^4 + 6 s^5)`` and ``f'(s)`` (clamped to ``[0, 1]``)."""
    q, dq, _ = quintic_profile(s)
    return 1.0 - q, -dq


def time_scaled_approach(
    start: ArrayLike,
    start_velocity: ArrayLike,
    goal: ArrayLike,
    contact_time: float,
    dock_time: float,
    standoff: float,
    hold_time: float = 0.0,
) -> Piecewise:
    """The three-piece approach of the module docstring, pose ``(x, y, z, psi)``.

    ``start`` and ``goal`` are poses; ``start_velocity`` their rates.  The yaw is
    carried by the transfer piece and held afterwards.
    """
    if not (math.isfinite(contact_time) and contact_time > 0):
        raise ConfigError("mission.contact_time", "a positive time (s)", contact_time)
    if not (math.isfinite(hold_time) and hold_time >= 0):
        raise ConfigError("mission.hold_time", "a non-negative time (s)", hold_time)
    if not (0 < dock_time and dock_time + hold_time < contact_time):
        raise ConfigError(
            "mission.dock_time",
            f"a positive time with dock_time + hold_time < contact_time ({contact_time:g} s)",
            dock_time,
        )
    if not (math.isfinite(standoff) and standoff > 0):
        raise ConfigError("mission.standoff", "a positive distance (m)", standoff)
    g = _vec4(goal, "goal")
    above = g + np.array([0.0, 0.0, standoff, 0.0])
    t_h = contact_time - dock_time - hold_time
    z4 = np.zeros(4)
    transfer = HermitePose(start, start_velocity, z4, above, z4, z4, t_h, 0.0)
    dock = HermitePose(above, z4, z4, g, z4, z4, dock_time, contact_time - dock_time)
    return Piecewise([(0.0, transfer), (contact_time - dock_time, dock)])


def arrival_spread_bound(
    radius: float, tracking_error: float, dock_time: float, standoff: float
) -> float:
    """The guarantee (iii) of the module docstring: the largest spread of the instants
    at which vehicles tracking within ``tracking_error`` enter a ball of ``radius``
    around their grasp points during docking [s]; ``inf`` if the band ``radius +-
    tracking_error`` is not inside ``(0, standoff)``."""
    lo, hi = radius - tracking_error, radius + tracking_error
    if hi >= standoff or lo <= 0:
        return math.inf
    s = np.linspace(0.0, 1.0, 200001)
    d = standoff * (1.0 - s**3 * (10 - 15 * s + 6 * s * s))
    band = np.nonzero((d >= lo) & (d <= hi))[0]
    return float((s[band[-1]] - s[band[0]]) * dock_time)
