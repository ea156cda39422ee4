"""Joint references of two arms holding one object (Paper B Case 2)."""

from __future__ import annotations

import math

import numpy as np

from cooplift.protocols import FloatArray, Reference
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
        raw = np.array(
            [np.concatenate([r(i * anchor_dt).position for r in refs]) for i in range(n)]
        )
        self._anchor = np.unwrap(raw, axis=0)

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
        a = self.refs[0](t)
        b = self.refs[1](t)
        return Reference(
            self._unwrap(np.concatenate([a.position, b.position]), t),
            np.concatenate([a.velocity, b.velocity]),
            np.concatenate([a.acceleration, b.acceleration]),
            np.concatenate([a.task, b.task]),
        )
