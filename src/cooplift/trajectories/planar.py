"""Planar task-space paths and their joint-space references for arms."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from cooplift.errors import ConfigError, UnreachablePoseError
from cooplift.plants.arm import PlanarArm
from cooplift.protocols import FloatArray, KernelSpec, Reference
from cooplift.trajectories import _planar_kernels as PK
from cooplift.trajectories.profiles import LiteralPaperB, Quintic

__all__ = ["ArmJointReference", "Hold", "StraightLine", "TaskPose"]

TWO_PI = 2.0 * math.pi

Profile = Callable[[float], tuple[float, float, float]]

#: Sampled anchors of recent references (see ``ArmJointReference._anchor_key``),
#: oldest first; at most ``_ANCHORS_KEPT`` (each at most 20,001 x 3 floats, 0.5 MB).
_ANCHORS: dict[tuple, tuple[np.ndarray, float]] = {}
_ANCHORS_KEPT = 16
_ANCHORS_LOCK = threading.Lock()  # dlcc's and the batch's threads build references


@dataclass(frozen=True)
class TaskPose:
    """Planar pose with derivatives: position ``(x, y, phi)`` [m, m, rad] and its rates."""

    pose: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


@dataclass(frozen=True)
class StraightLine:
    """Straight task-space line from ``start`` to ``end`` at constant orientation.

    ``pose(t) = start + (end - start) s(t)`` with the time scaling ``profile``
    (a rest-to-rest :class:`~cooplift.trajectories.profiles.Quintic` by
    default).  Paper B's path is ``(0, -0.5) -> (0, 0.5)`` m in 5 s (models.md §9).

    Attributes
    ----------
    start, end
        End points ``(x, y)`` [m].
    phi
        Constant orientation [rad].
    profile
        Time scaling ``t -> (s, s', s'')``.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    phi: float = 0.0
    profile: Profile = field(default_factory=lambda: Quintic(5.0))

    def __call__(self, t: float) -> TaskPose:
        s, ds, dds = self.profile(t)
        a = np.asarray(self.start, float)
        d = np.asarray(self.end, float) - a
        pos = a + d * s
        return TaskPose(
            np.array([pos[0], pos[1], self.phi]),
            np.array([d[0] * ds, d[1] * ds, 0.0]),
            np.array([d[0] * dds, d[1] * dds, 0.0]),
        )

    def offset(self, dx: float, dy: float, dphi: float = 0.0) -> StraightLine:
        """The same motion shifted by ``(dx, dy)`` and rotated in orientation by ``dphi``."""
        return StraightLine(
            (self.start[0] + dx, self.start[1] + dy),
            (self.end[0] + dx, self.end[1] + dy),
            self.phi + dphi,
            self.profile,
        )


@dataclass(frozen=True)
class Hold:
    """Stay at one planar pose ``(x, y, phi)``."""

    pose: tuple[float, float, float]

    def __call__(self, t: float) -> TaskPose:
        z = np.zeros(3)
        return TaskPose(np.asarray(self.pose, float), z, z.copy())


class ArmJointReference:
    """Turn a planar task-space motion into joint references for one arm.

    ``q_d`` from closed-form IK on a fixed elbow branch, ``qd_d = J^-1 xd_d``,
    ``qdd_d = J^-1 (xdd_d - Jdot qd_d)``.  The ``task`` field of the reference is
    the desired end-effector position ``(x, y)``.

    Parameters
    ----------
    arm
        The kinematic model (nominal parameters).
    path
        Callable ``t -> TaskPose``.
    elbow
        IK branch, ``"up"`` or ``"down"``.
    t_check
        If given, the path is sampled on ``[0, t_check]`` at construction and
        an :class:`UnreachablePoseError` naming the time is raised if any
        pose is out of reach or singular.
    check_samples
        Minimum number of samples on ``[0, t_check]`` (at least one every
        20 ms is taken).

    Notes
    -----
    Closed-form IK returns ``q1`` wrapped to ``(-pi, pi]`` and ``q3 = phi - q1 -
    q2``, which jumps by ``2 pi`` when a joint crosses ``+-pi`` (an arm whose
    base is to the right of its target does so when the path crosses the
    base height).  The reference is kept continuous by shifting each joint by
    the multiple of ``2 pi`` nearest to an unwrapped anchor: the samples taken
    at construction (or ``q(0)`` alone when ``t_check`` is None), so the
    reference stays a pure function of ``t``.
    """

    def __init__(
        self,
        arm: PlanarArm,
        path: Callable[[float], TaskPose],
        *,
        elbow: str = "up",
        t_check: float | None = None,
        check_samples: int = 201,
    ) -> None:
        self.arm = arm
        self.path = path
        self.elbow = elbow
        self._J = np.zeros((3, 3))
        self._Jinv = np.zeros((3, 3))
        self._v3 = np.zeros(3)
        if t_check is not None and t_check > 0:
            n = int(min(max(check_samples, math.ceil(t_check / 0.02) + 1), 20001))
            key = self._anchor_key(float(t_check), n)
            with _ANCHORS_LOCK:
                hit = _ANCHORS.get(key) if key is not None else None
            if hit is None:
                times = np.linspace(0.0, float(t_check), n)
                raw = np.array([self._evaluate(float(t)).position for t in times])
                hit = (np.unwrap(raw, axis=0), float(times[1] - times[0]))
                if key is not None:
                    with _ANCHORS_LOCK:
                        while len(_ANCHORS) >= _ANCHORS_KEPT:
                            _ANCHORS.pop(next(iter(_ANCHORS)))
                        _ANCHORS[key] = hit
            self.anchor = hit[0].copy()  # each reference owns its anchor (a kernel parameter)
            self.anchor_dt = hit[1]
        else:
            self.anchor = self._evaluate(0.0).position[None, :].copy()
            self.anchor_dt = math.inf

    def _anchor_key(self, t_check: float, n: int) -> tuple | None:
        """What the sampled anchor depends on, when the path is a known value (else None).

        A :class:`StraightLine` with a built-in profile is a frozen value, and the
        anchor is a pure function of it, the arm's parameters, the branch and the
        sampling: so a reference built again for the same arm and path (an
        environment's reset with a new draw, a sweep's next case) reuses it
        instead of sampling the horizon again.  Any other path is sampled anew.
        """
        line = self.path
        if type(line) is not StraightLine:
            return None
        prof = line.profile
        if not isinstance(prof, Quintic | LiteralPaperB) or type(prof) not in (
            Quintic,
            LiteralPaperB,
        ):
            return None
        return (
            type(prof).__qualname__,
            tuple(float(v) for v in prof.kernel_record()),
            tuple(map(float, line.start)),
            tuple(map(float, line.end)),
            float(line.phi),
            np.asarray(self.arm.kernel_params, dtype=float).tobytes(),
            self.elbow,
            t_check,
            n,
        )

    def anchor_index(self, t: float) -> int:
        """Row of :attr:`anchor` used at time ``t`` (nearest sample, clamped)."""
        if not math.isfinite(self.anchor_dt):
            return 0
        return int(min(max(np.round(t / self.anchor_dt), 0.0), self.anchor.shape[0] - 1.0))

    def __call__(self, t: float) -> Reference:
        ref = self._evaluate(t)
        PK.unwrap_to_anchor(ref.position, self.anchor, self.anchor_dt, float(t))
        return ref

    def _evaluate(self, t: float) -> Reference:
        """The reference with IK angles as the closed form returns them (wrapped)."""
        tp = self.path(t)
        x, y, phi = (float(v) for v in tp.pose)
        q, qd, qdd = np.empty(3), np.empty(3), np.empty(3)
        code = PK.joint_reference(
            self.arm.kernel_params,
            tp.pose,
            tp.velocity,
            tp.acceleration,
            self.elbow == "up",
            q,
            qd,
            qdd,
            self._J,
            self._Jinv,
            self._v3,
        )
        if code == PK.REF_UNREACHABLE:
            try:  # the arm's own message
                self.arm.inverse_kinematics(x, y, phi, self.elbow)  # type: ignore[arg-type]
            except UnreachablePoseError as err:
                raise UnreachablePoseError(f"at t = {t:.3g} s: {err}") from None
        if code != PK.REF_OK:
            raise UnreachablePoseError(
                f"at t = {t:.3g} s the pose ({x:.4g}, {y:.4g}, {phi:.4g}) is singular (det J = 0)"
            )
        return Reference(q, qd, qdd, np.array([x, y]))

    def compiled(self) -> KernelSpec | None:
        """Kernels of this reference when its path is a :class:`StraightLine` (else None)."""
        line = self.path
        if not isinstance(line, StraightLine) or not hasattr(line.profile, "kernel_record"):
            return None
        rec = np.zeros(PK.PATH_SIZE)
        rec[PK.PATH_X0], rec[PK.PATH_Y0] = line.start
        rec[PK.PATH_X1], rec[PK.PATH_Y1] = line.end
        rec[PK.PATH_PHI] = line.phi
        rec[PK.PATH_PROFILE], rec[PK.PATH_T], rec[PK.PATH_EXTRAP] = line.profile.kernel_record()
        return KernelSpec(
            "trajectory",
            {"evaluate": "cooplift.trajectories._planar_kernels:arm_line_evaluate"},
            params=(rec, self.arm.kernel_params, self.elbow == "up", self.anchor, self.anchor_dt),
            state=(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), np.zeros(3)),
        )

    def compiled_reason(self) -> str:
        return "its path is not a StraightLine with a kernel time scaling"


def check_finite_path(name: str, points) -> None:
    """Raise :class:`ConfigError` if any coordinate in ``points`` is not finite."""
    for i, v in enumerate(points):
        if not math.isfinite(float(v)):
            raise ConfigError(f"{name}[{i}]", "a finite number (m)", v)
