"""3-D trajectories for flying vehicles and teams: pose ``(x, y, z, psi)``.

Each trajectory is callable, ``traj(t) -> Reference`` with ``position``,
``velocity`` and ``acceleration`` of the pose ``(x, y, z, psi)`` [m, rad] and
``task = (x, y, z)`` [m] for the error metrics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from cooplift.errors import ConfigError
from cooplift.protocols import FloatArray, KernelSpec, Reference
from cooplift.trajectories import _spatial_kernels as SPK

__all__ = [
    "HoldPose",
    "QuinticPose",
    "Spiral",
    "Stacked",
    "pose_program",
    "program_of",
    "quintic_profile",
]


def _pose(v: ArrayLike, field: str) -> FloatArray:
    a = np.asarray(v, dtype=float)
    if a.shape == (3,):
        a = np.append(a, 0.0)
    if a.shape != (4,) or not np.all(np.isfinite(a)):
        raise ConfigError(
            field,
            "a pose (x, y, z[, psi]) of finite numbers (m, rad)",
            list(v) if isinstance(v, (list, tuple)) else a.tolist(),
        )
    return a


def quintic_profile(tau: float) -> tuple[float, float, float]:
    """Rest-to-rest quintic ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` and its first two
    derivatives with respect to ``tau`` (clamped to ``[0, 1]``)."""
    return SPK.quintic_profile(float(tau))


def _evaluate(rec: FloatArray, t: float) -> Reference:
    pos, vel, acc, task = np.empty(4), np.empty(4), np.empty(4), np.empty(3)
    SPK.pose_reference(float(t), pos, vel, acc, task, rec)
    return Reference(pos, vel, acc, task)


def pose_program(rec: FloatArray) -> tuple[float, FloatArray]:
    """A pose record as a one-row program (offset 0, the row active from ``-inf``)."""
    row = np.zeros((1, SPK.ROW_SIZE))
    row[0, SPK.ROW_START] = -math.inf
    row[0, SPK.ROW_REC : SPK.ROW_REC + rec.shape[0]] = rec
    return 0.0, row


def program_of(traj) -> tuple[float, FloatArray] | None:
    """``(offset, rows)`` of a pose trajectory that the program kernel
    (:func:`cooplift.trajectories._spatial_kernels.program_eval`) evaluates as its
    ``__call__`` does, or ``None``."""
    fn = getattr(traj, "program", None)
    return fn() if callable(fn) else None


def programs_spec(progs) -> KernelSpec | None:
    """The trajectory slot of pose programs side by side
    (:func:`cooplift.trajectories._spatial_kernels.stacked_reference`), or ``None`` if one
    of them is ``None``."""
    if any(g is None for g in progs):
        return None
    nr = max(g[1].shape[0] for g in progs)
    rows = np.zeros((len(progs), nr, SPK.ROW_SIZE))
    for k, (_, r) in enumerate(progs):
        rows[k, : r.shape[0]] = r
    return KernelSpec(
        "trajectory",
        {"evaluate": "cooplift.trajectories._spatial_kernels:stacked_reference"},
        params=(
            np.array([g[0] for g in progs], dtype=float),
            np.array([g[1].shape[0] for g in progs], dtype=np.int64),
            rows,
        ),
        state=(np.zeros((3, 4)),),
    )


class _PoseKernel:
    """The compiled form shared by the pose trajectories (their record and its kernel)."""

    def kernel_record(self) -> FloatArray:
        raise NotImplementedError

    def program(self) -> tuple[float, FloatArray]:
        """This pose as a one-row program (:func:`program_of`)."""
        return pose_program(self.kernel_record())

    def compiled(self) -> KernelSpec:
        """:func:`cooplift.trajectories._spatial_kernels.pose_reference` on this record."""
        return KernelSpec(
            "trajectory",
            {"evaluate": "cooplift.trajectories._spatial_kernels:pose_reference"},
            params=(self.kernel_record(),),
        )


class HoldPose(_PoseKernel):
    """Stay at ``pose`` ``(x, y, z[, psi])``."""

    def __init__(self, pose: ArrayLike) -> None:
        self.pose = _pose(pose, "trajectory.pose")

    def __call__(self, t: float) -> Reference:
        return _evaluate(self.kernel_record(), t)

    def kernel_record(self) -> FloatArray:
        """The record of :func:`cooplift.trajectories._spatial_kernels.pose_eval`."""
        rec = np.zeros(SPK.TRAJ_SIZE)
        rec[0] = SPK.TRAJ_HOLD
        rec[1:5] = self.pose
        return rec


class QuinticPose(_PoseKernel):
    """Rest-to-rest quintic from ``start`` to ``goal`` over ``duration`` seconds,
    beginning at ``t0``; holds the end poses outside ``[t0, t0 + duration]``."""

    def __init__(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        duration: float,
        t0: float = 0.0,
    ) -> None:
        self.start = _pose(start, "trajectory.start")
        self.goal = _pose(goal, "trajectory.goal")
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError("trajectory.duration", "a positive duration (s)", duration)
        self.duration, self.t0 = float(duration), float(t0)
        self._rec = np.zeros(SPK.TRAJ_SIZE)
        self._rec[0:3] = SPK.TRAJ_QUINTIC, self.duration, self.t0
        self._rec[3:7] = self.start
        self._rec[7:11] = self.goal

    def __call__(self, t: float) -> Reference:
        return _evaluate(self._rec, t)

    def kernel_record(self) -> FloatArray:
        """The record of :func:`cooplift.trajectories._spatial_kernels.pose_eval`."""
        return self._rec.copy()


class Spiral(_PoseKernel):
    """Climbing helix (models.md §9): ``x = c_x + r cos(w t)``, ``y = c_y + r sin(w t)``,
    ``z = z0 + climb t``, constant yaw.

    Parameters
    ----------
    radius
        ``r`` [m] (default 1).
    angular_rate
        ``w`` [rad/s] (default 0.5).
    z0, climb
        Start height [m] (default 1) and climb rate [m/s] (default 0.1).
    center
        ``(c_x, c_y)`` [m].
    yaw
        Desired heading [rad].
    """

    def __init__(
        self,
        radius: float = 1.0,
        angular_rate: float = 0.5,
        z0: float = 1.0,
        climb: float = 0.1,
        center: Sequence[float] = (0.0, 0.0),
        yaw: float = 0.0,
    ) -> None:
        for name, v in (
            ("radius", radius),
            ("angular_rate", angular_rate),
            ("z0", z0),
            ("climb", climb),
            ("yaw", yaw),
        ):
            if not math.isfinite(v):
                raise ConfigError(f"trajectory.{name}", "a finite number", v)
        if radius < 0:
            raise ConfigError("trajectory.radius", "a non-negative radius (m)", radius)
        self.r, self.w, self.z0, self.climb = (
            float(radius),
            float(angular_rate),
            float(z0),
            float(climb),
        )
        self.cx, self.cy = (float(c) for c in center)
        self.yaw = float(yaw)
        self._rec = np.zeros(SPK.TRAJ_SIZE)
        self._rec[:8] = (
            SPK.TRAJ_SPIRAL,
            self.r,
            self.w,
            self.z0,
            self.climb,
            self.cx,
            self.cy,
            self.yaw,
        )

    def __call__(self, t: float) -> Reference:
        return _evaluate(self._rec, t)

    def kernel_record(self) -> FloatArray:
        """The record of :func:`cooplift.trajectories._spatial_kernels.pose_eval`."""
        return self._rec.copy()


class Stacked:
    """Several pose trajectories side by side (one per vehicle): positions,
    rates and accelerations concatenated (4 n), task = stacked ``(x, y, z)`` (3 n)."""

    def __init__(self, parts) -> None:
        self.parts = tuple(parts)
        if not self.parts:
            raise ConfigError("trajectory", "at least one trajectory")

    def __call__(self, t: float) -> Reference:
        refs = [p(t) for p in self.parts]
        return Reference(
            np.concatenate([r.position for r in refs]),
            np.concatenate([r.velocity for r in refs]),
            np.concatenate([r.acceleration for r in refs]),
            np.concatenate([r.task for r in refs]),
        )

    def compiled_reason(self) -> str:
        """Why :meth:`compiled` returns None (empty if it does not)."""
        for k, p in enumerate(self.parts):
            if program_of(p) is None:
                return f"its part {k} ({type(p).__qualname__}) is not a pose program"
        return ""

    def compiled(self) -> KernelSpec | None:
        """:func:`cooplift.trajectories._spatial_kernels.stacked_reference` on the parts'
        programs (poses, Hermite pieces, piecewise and time-shifted ones)."""
        return programs_spec([program_of(p) for p in self.parts])
