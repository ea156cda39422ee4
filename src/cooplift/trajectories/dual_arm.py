"""Joint references of two arms holding one object (Paper B Case 2)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from cooplift.protocols import FloatArray, KernelSpec, Reference
from cooplift.trajectories import _planar_kernels as PK
from cooplift.trajectories.planar import ArmJointReference

__all__ = ["DualArmReference"]


class DualArmReference:
    """Joint references of both arms for an object path: ``Reference`` of 6 joints, task 4.

    ``position = [qL, qR]`` etc.; ``task = [xL, yL, xR, yR]``, the desired
    end-effector positions.

    The closed-form IK returns angles wrapped to ``(-pi, pi]`` (and ``q3 = phi -
    q1 - q2``), which jumps by ``2 pi`` when a joint crosses ``+-pi``.  Each
    joint angle is therefore shifted by the multiple of ``2 pi`` that puts it
    nearest to an unwrapped anchor sampled every ``anchor_dt`` seconds on
    ``[0, t_final]`` at construction (so the reference stays a pure function
    of ``t``).  Evaluated references are memoised by ``t`` (the same instance
    serves every run of a scenario family, see
    :func:`cooplift.scenarios.dual_arm._shared_reference`).
    """

    def __init__(
        self,
        refs: tuple[ArmJointReference, ArmJointReference],
        t_final: float = 5.0,
        anchor_dt: float = 0.005,
    ) -> None:
        self.refs = refs
        self._memo: dict[float, Reference] = {}
        self._dt = float(anchor_dt)
        n = max(2, math.ceil(t_final / anchor_dt) + 2)
        specs: list[Any] = [
            r.compiled() if callable(getattr(r, "compiled", None)) else None for r in refs
        ]
        # the arms' line kernels, when both offer one
        lines = all(
            sp is not None
            and sp.functions.get("evaluate") == _LINE
            and len(sp.params) == 5
            and len(sp.state) == 4
            for sp in specs
        )
        self._arm_specs: list[Any] | None = specs if lines else None
        raw = np.empty((n, 6))
        done = 0
        if self._arm_specs is not None:  # the arms' line kernels, sample by sample
            for k, sp in enumerate(self._arm_specs):
                ok = arm_line_samples(n, self._dt, raw[:, 3 * k : 3 * k + 3], *sp.params, *sp.state)
                done = ok if k == 0 else min(done, ok)
        for i in range(done, n):  # each arm reference itself (and its error, if any)
            raw[i] = np.concatenate([r(i * anchor_dt).position for r in refs])
        self._anchor = np.unwrap(raw, axis=0)
        if self._arm_specs is not None:
            a, b = self._arm_specs
            self._kargs = (
                self._anchor,
                self._dt,
                *a.params,
                *b.params,
                *a.state,
                *b.state,
                np.zeros(3),
                np.zeros(3),
                np.zeros(3),
                np.zeros(2),
            )

    @property
    def anchor(self) -> FloatArray:
        """The unwrapped anchor samples (rows every :attr:`anchor_dt` seconds, 6 joints)."""
        return self._anchor

    @property
    def anchor_dt(self) -> float:
        return self._dt

    def __call__(self, t: float) -> Reference:
        ref = self._memo.get(t)
        if ref is None:
            ref = self._evaluate(t)
            if len(self._memo) < 200_000:
                self._memo[t] = ref
        return ref

    def _unwrap(self, q: FloatArray, t: float) -> FloatArray:
        i = min(max(round(t / self._dt), 0), self._anchor.shape[0] - 1)
        a = self._anchor[i]
        return q + 2.0 * np.pi * np.round((a - q) / (2.0 * np.pi))

    def _evaluate(self, t: float) -> Reference:
        if self._arm_specs is not None:
            q, qd, qdd, task = np.empty(6), np.empty(6), np.empty(6), np.empty(4)
            if dual_line_evaluate(float(t), q, qd, qdd, task, *self._kargs):
                return Reference(q, qd, qdd, task)
            # unreachable: the arm reference raises its own message below
        a = self.refs[0](t)
        b = self.refs[1](t)
        return Reference(
            self._unwrap(np.concatenate([a.position, b.position]), t),
            np.concatenate([a.velocity, b.velocity]),
            np.concatenate([a.acceleration, b.acceleration]),
            np.concatenate([a.task, b.task]),
        )

    def compiled_reason(self) -> str:
        return "" if self._arm_specs is not None else "an arm reference offers no line kernel"

    def compiled(self) -> KernelSpec | None:
        """:func:`dual_line_evaluate` when both arm references are lines with kernels."""
        if self._arm_specs is None:
            return None
        return KernelSpec(
            "trajectory",
            {"evaluate": "cooplift.trajectories.dual_arm:dual_line_evaluate"},
            params=self._kargs[:12],
            state=self._kargs[12:],
        )


_LINE = "cooplift.trajectories._planar_kernels:arm_line_evaluate"


# params = (anchor, anchor_dt, *left arm_line_evaluate params (5), *right params (5)),
# state = (*left state (4), *right state (4), q3, qd3, qdd3, task2)
@njit(cache=True)
def dual_line_evaluate(
    t,
    q,
    qd,
    qdd,
    task,
    anchor,
    adt,
    pa0,
    pa1,
    pa2,
    pa3,
    pa4,
    pb0,
    pb1,
    pb2,
    pb3,
    pb4,
    sa0,
    sa1,
    sa2,
    sa3,
    sb0,
    sb1,
    sb2,
    sb3,
    q3,
    qd3,
    qdd3,
    task2,
):  # pragma: no cover - compiled
    """Standard trajectory slot: both arms' references, unwrapped against ``anchor``."""
    for k in range(2):
        # each arm's line reference before its own unwrapping: the joint angles are
        # unwrapped once, against the two-arm anchor (params 3, 4 of an arm: its anchor)
        if k == 0:
            ok = PK.line_reference(
                pa0, 0.0, 0.0, 0.0, t, pa1, pa2, q3, qd3, qdd3, task2, sa0, sa1, sa2, sa3
            )
        else:
            ok = PK.line_reference(
                pb0, 0.0, 0.0, 0.0, t, pb1, pb2, q3, qd3, qdd3, task2, sb0, sb1, sb2, sb3
            )
        if not ok:
            return False
        for j in range(3):
            q[3 * k + j] = q3[j]
            qd[3 * k + j] = qd3[j]
            qdd[3 * k + j] = qdd3[j]
        task[2 * k] = task2[0]
        task[2 * k + 1] = task2[1]
    PK.unwrap_to_anchor(q, anchor, adt, t)
    return True


@njit(cache=True)
def arm_line_samples(
    n, dt, out, path, p_kin, elbow_up, anchor, adt, J, Jinv, s3, v3
):  # pragma: no cover - compiled
    """``out[i]``: one arm's unwrapped joint reference at ``t = i dt`` for ``i < n``.

    What the arm reference returns at those times (``arm_line_evaluate`` with its
    params and state); returns how many rows were filled (``n``, or the index of
    the first time with no reference).
    """
    q, qd, qdd, task = np.empty(3), np.empty(3), np.empty(3), np.empty(2)
    for i in range(n):
        if not PK.arm_line_evaluate(
            i * dt, q, qd, qdd, task, path, p_kin, elbow_up, anchor, adt, J, Jinv, s3, v3
        ):
            return i
        for j in range(3):
            out[i, j] = q[j]
    return n


from cooplift import _kernelcache  # noqa: E402

_kernelcache.refresh(globals())
