"""What a run must achieve, and whether it did: requirements, margins and the verdict.

One definition decides ``cooplift run``'s verdict (``--check``), a sweep row's
verdict and a payload's feasibility in the load-capacity search (models.md §8,
C1-C3): the engine (:mod:`cooplift.sim`) judges a run as it goes with it, and
:mod:`cooplift.capacity` searches on it.  It imports neither.

A constraint turns one :class:`~cooplift.sim.SimulationResult` into a
:class:`Margin`: a normalised number that is ``>= 0`` when the constraint holds
over the whole run and ``< 0`` when it was violated, with the time of the worst
sample and of the first violation.  Margins are computed from the arrays of the
result and its exit status, never from messages.

- **C1** :class:`InputEnvelope`: the *commanded* input of one actuator stays
  inside its envelope ``[input_lower, input_upper]`` (the torque-speed
  envelope of an arm motor, the rotor-speed range of a quadrotor), in units of
  the envelope's half-width (1 at the centre, 0 on the edge);
- **C2** :class:`ErrorBound`: the task error norm of one task group stays
  below ``E_max``, in units of ``E_max``;
- **C3** :class:`RunCompleted`: the run reached its final time (``+1``) or
  stopped with a recorded status (``-1``: diverged, non-finite, Riccati
  failure, controller error).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from cooplift.errors import ConfigError
from cooplift.status import ExitStatus

if TYPE_CHECKING:
    from cooplift.sim.result import SimulationResult

__all__ = [
    "Constraint",
    "ErrorBound",
    "InputEnvelope",
    "Margin",
    "Requirements",
    "RunCompleted",
    "StateBound",
    "Verdict",
    "actuator_label",
    "judge",
    "standard_constraints",
    "workspace_exit",
    "worst_margin",
]


@dataclass(frozen=True)
class Verdict:
    """Whether a run met its scenario's requirements (``[requirements]``).

    ``status`` says how the simulation ended; the verdict says whether the run
    did what was asked of it: the run completed, every commanded input stayed
    inside its actuator envelope and the task error stayed below ``E_max`` in
    the evaluation window.  ``reasons`` lists every requirement that failed.
    """

    passed: bool
    reasons: tuple[str, ...] = ()
    requirements: Mapping[str, Any] = field(default_factory=dict)

    @property
    def value(self) -> str:
        """``"pass"`` or ``"fail"``."""
        return "pass" if self.passed else "fail"

    def __bool__(self) -> bool:
        """A verdict has no truth value: ``if verdict:`` would read a failed run as a pass."""
        raise TypeError("a Verdict has no truth value: use verdict.passed (or verdict.value)")

    def to_dict(self) -> dict[str, Any]:
        return {
            "verdict": self.value,
            "verdict_reasons": list(self.reasons),
            "requirements": dict(self.requirements),
        }


@dataclass(frozen=True, slots=True)
class Margin:
    """How far one run stayed from violating one constraint.

    Attributes
    ----------
    name
        Stable constraint name, e.g. ``"torque_envelope[left.u2]"``,
        ``"error_bound[right]"``, ``"status"``.
    value
        Normalised margin: ``>= 0`` satisfied, ``< 0`` violated (``inf`` for
        an actuator without limits).
    time
        Time of the worst sample [s] (``nan`` if the run logged nothing).
    violation_time
        Time of the first violating sample [s], ``nan`` if never violated.
    cause
        The name to report when this margin is the binding one, if it differs
        from ``name`` (``"diverged"``, ``"riccati_failure"``, ...).
    """

    name: str
    value: float
    time: float = math.nan
    violation_time: float = math.nan
    cause: str = ""

    @property
    def violated(self) -> bool:
        """True when the constraint failed (``value < 0``)."""
        return self.value < 0

    @property
    def label(self) -> str:
        """The name reported as the binding constraint."""
        return self.cause or self.name

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form (non-finite numbers become ``None``)."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "name": self.name,
            "value": num(self.value),
            "time_s": num(self.time),
            "violation_time_s": num(self.violation_time),
            "cause": self.cause,
        }


@runtime_checkable
class Constraint(Protocol):
    """A feasibility condition on one simulation run."""

    @property
    def name(self) -> str: ...

    def margin(self, result: SimulationResult) -> Margin:
        """The normalised margin of ``result`` against this constraint."""
        ...


def worst_margin(t: np.ndarray, m: np.ndarray, name: str) -> Margin:
    """The worst :class:`Margin` of a per-sample margin series ``m`` at times ``t``.

    NaN samples are ignored; ``+inf`` counts as unconstrained.  The margin is the smallest
    sample, with its time and the time of the first negative sample (NaN if none): what a
    constraint of one's own returns from ``margin(result)``.
    """
    ok = np.isfinite(m) | np.isposinf(m)
    if not np.any(ok):
        return Margin(name, math.inf)
    mm = np.where(ok, m, np.inf)
    i = int(np.argmin(mm))
    bad = np.flatnonzero(mm < 0)
    first = float(t[bad[0]]) if bad.size else math.nan
    return Margin(name, float(mm[i]), float(t[i]), first)


@dataclass(frozen=True)
class InputEnvelope:
    """C1: the commanded input ``index`` stays within ``[input_lower, input_upper]``.

    The margin at one sample is ``min(upper - u, u - lower) / ((upper - lower) / 2)``.
    For an arm motor (Paper B eqs. 39-40) the half-width is the stall torque, so
    the margin is the fraction of stall torque left before the envelope.

    Parameters
    ----------
    index
        Column of the input in the result.
    name
        Reported name, e.g. ``"torque_envelope[arm.u2]"``.
    """

    index: int
    name: str

    def margin(self, result: SimulationResult) -> Margin:
        if not result.series_kept:  # computed block by block while the run went
            return result.run_stats().margin(self)
        u = result.input_commanded[:, self.index]
        lo = result.input_lower[:, self.index]
        hi = result.input_upper[:, self.index]
        fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
        with np.errstate(invalid="ignore"):
            half = 0.5 * (hi - lo)
            # a one-sided envelope is scaled by the magnitude of its finite bound
            one = np.maximum(np.abs(np.where(fin_hi, hi, np.where(fin_lo, lo, 1.0))), 1.0)
            scale = np.where(fin_lo & fin_hi & (half > 0), half, one)
            m = np.minimum(hi - u, u - lo) / scale
        m = np.where(fin_lo | fin_hi, m, np.inf)
        return worst_margin(result.time, m, self.name)


@dataclass(frozen=True)
class ErrorBound:
    """C2: the task error norm of ``group`` stays at or below ``e_max`` [m].

    The margin at one sample is ``(e_max - ||e(t)||) / e_max``; samples without a
    task reference (NaN) and samples before ``after`` are ignored.

    Parameters
    ----------
    group
        Task group name (``"arm"``, ``"left"``, ``"payload"``); ``None`` for all
        task outputs together.
    e_max
        The bound E_max [m], > 0.
    after
        Apply the bound from this time on [s] (default 0: the whole run), for
        trajectories whose start the team cannot follow exactly (a spiral
        entered from rest).
    """

    group: str | None
    e_max: float
    after: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.e_max) and self.e_max > 0):
            raise ConfigError("error_bound", "a positive number of metres", self.e_max)
        if not (math.isfinite(self.after) and self.after >= 0):
            raise ConfigError("error_after", "a time >= 0 s", self.after)

    @property
    def name(self) -> str:
        return f"error_bound[{self.group or 'task'}]"

    def margin(self, result: SimulationResult) -> Margin:
        if not result.series_kept:  # computed block by block while the run went
            return result.run_stats().margin(self)
        en = result.error_norm(self.group)
        m = (self.e_max - en) / self.e_max
        if self.after > 0:
            m = np.where(result.time >= self.after, m, np.nan)
        return worst_margin(result.time, m, self.name)


@dataclass(frozen=True)
class StateBound:
    """The state ``index`` stays within ``[lower, upper]`` (a joint's position limits).

    The margin at one sample is ``min(x - lower, upper - x) / ((upper - lower) / 2)``:
    1 in the middle of the range, 0 on a limit, negative beyond it.

    Parameters
    ----------
    index
        Column of the state in the result.
    lower, upper
        The bounds (finite, ``lower < upper``), in the state's unit.
    name
        Reported name, e.g. ``"joint_limit[arm0.panda_joint5]"``.
    """

    index: int
    lower: float
    upper: float
    name: str

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)):
            raise ConfigError(self.name, "finite bounds", (self.lower, self.upper))
        if not self.lower < self.upper:
            raise ConfigError(self.name, "lower < upper", (self.lower, self.upper))

    def margin(self, result: SimulationResult) -> Margin:
        if not result.series_kept:  # computed block by block while the run went
            return result.run_stats().margin(self)
        x = result.states[:, self.index]
        half = 0.5 * (self.upper - self.lower)
        m = np.minimum(x - self.lower, self.upper - x) / half
        return worst_margin(result.time, m, self.name)


@dataclass(frozen=True)
class RunCompleted:
    """C3: the run reached its final time; any other exit status fails.

    The binding name of a failed run is the status value (``"diverged"``,
    ``"non_finite"``, ``"riccati_failure"``, ``"controller_error"``).
    """

    name: str = "status"

    def margin(self, result: SimulationResult) -> Margin:
        if result.status is ExitStatus.INTERRUPTED:
            raise KeyboardInterrupt
        if result.status.ok:
            return Margin(self.name, 1.0)
        t = result.status_time
        return Margin(self.name, -1.0, t, t, cause=result.status.value)


_UNIT = re.compile(r"\s*\[[^\]]*\]\s*$")


def actuator_label(result: SimulationResult, index: int) -> str:
    """``"left.u2"`` for input 1 of group ``left`` named ``"u2 [N m]"`` or ``"left u2 [N m]"``.

    The unit in brackets is dropped; the group name is prefixed (once) unless
    the input name already carries a dotted prefix (``"q0.w1"``).
    """
    base = _UNIT.sub("", result.input_names[index]).strip() or f"u{index + 1}"
    if "." in base:
        return base
    n = len(result.input_names)
    for group, sl in result.input_groups.items():
        if index in range(n)[sl]:
            if base.startswith(group) and base[len(group) : len(group) + 1] in (" ", "_"):
                base = base[len(group) + 1 :].strip()
            return f"{group}.{base}"
    return base


def standard_constraints(
    result: SimulationResult,
    error_bound: float,
    *,
    kind: str = "torque_envelope",
    error_after: float = 0.0,
) -> list[Constraint]:
    """C1 per actuator, C2 per task group and C3 for the structure of ``result``.

    Parameters
    ----------
    result
        Any run of the scenario (only names and groups are read).
    error_bound
        E_max [m].
    kind
        Prefix of the C1 names: ``"torque_envelope"`` for motors with a
        torque-speed envelope, ``"rotor_envelope"`` for rotors.
    error_after
        C2 applies from this time on [s].
    """
    out: list[Constraint] = [
        InputEnvelope(i, f"{kind}[{actuator_label(result, i)}]")
        for i in range(len(result.input_names))
    ]
    groups: Sequence[str | None] = list(result.task_groups) or [None]
    out.extend(ErrorBound(g, error_bound, error_after) for g in groups)
    out.append(RunCompleted())
    return out


# ------------------------------------------------------------------ requirements
@dataclass(frozen=True)
class Requirements:
    """What a run must achieve: the one definition of *pass* for runs, sweeps and DLCC.

    Built from a scenario's ``[requirements]`` section with the defaults of its
    kind resolved (:meth:`cooplift.scenarios.base.RequirementsSection.resolve`),
    whose keys, defaults and descriptions are these fields.  From Python,
    ``workspace_margin = inf`` switches the workspace check off and
    ``ground_z = None`` means no ground.

    Attributes
    ----------
    error_bound
        E_max [m]: the task error norm of every task group stays at or below it (C2).
    error_after
        Apply E_max from this time on [s] (0: the whole run).
    actuator_envelope
        Every commanded input stays inside its actuator envelope (C1).
    envelope
        Name prefix of C1 (``"torque_envelope"``, ``"rotor_envelope"``).
    workspace_margin
        Workspace: the bounding box of the reference and the start, widened on
        every side by this times its diagonal (at least workspace_min); leaving
        it ends the run as diverged.
    workspace_min
        Smallest size used for the workspace margin [m].
    ground_z
        Ground height [m]: a task height (z) more than ground_tolerance below it
        ends the run as ground_contact.
    ground_tolerance
        Depth below ground_z that counts as ground contact [m].
    state_bounds
        Bounds on states (an arm team's joint position limits, from its URDF files),
        judged as constraints like the others.
    """

    error_bound: float
    error_after: float = 0.0
    actuator_envelope: bool = True
    envelope: str = "torque_envelope"
    workspace_margin: float = 1.0
    workspace_min: float = 1.0
    ground_z: float | None = None
    ground_tolerance: float = 0.05
    state_bounds: tuple[StateBound, ...] = ()

    def to_dict(self) -> dict[str, object]:
        out: dict[str, object] = {
            "error_bound_m": self.error_bound,
            "error_after_s": self.error_after,
            "actuator_envelope": self.actuator_envelope,
            "workspace_margin": self.workspace_margin
            if math.isfinite(self.workspace_margin)
            else None,
            "workspace_min_m": self.workspace_min,
            "ground_z_m": self.ground_z,
            "ground_tolerance_m": self.ground_tolerance,
        }
        if self.state_bounds:
            out["state_bounds"] = [b.name for b in self.state_bounds]
        return out

    def constraints(self, result: SimulationResult) -> list[Constraint]:
        """C1 (if ``actuator_envelope``), C2 and C3 for the structure of ``result``."""
        cons = standard_constraints(
            result, self.error_bound, kind=self.envelope, error_after=self.error_after
        )
        if not self.actuator_envelope:
            cons = [c for c in cons if not isinstance(c, InputEnvelope)]
        return cons[:-1] + list(self.state_bounds) + cons[-1:]  # the status stays last


_Z_NAME = re.compile(r"(^|[ .])z \[m\]$")


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def workspace_exit(
    result: SimulationResult, req: Requirements
) -> tuple[ExitStatus, float, str] | None:
    """The first sample at which the task left the workspace or went below the ground.

    Returns ``(status, time, message)`` or ``None`` when the task stayed inside.
    Only task outputs in metres are checked (all built-in kinds' task outputs
    are positions).  A run that kept no series is checked on the samples it
    kept for this (:meth:`cooplift.sim.metrics.RunStats.workspace_view`).
    """
    if not result.series_kept:
        result = result.run_stats().workspace_view()
    Y, R = result.task, result.task_reference
    if Y.size == 0:
        return None
    events: list[tuple[int, ExitStatus, str]] = []
    if req.ground_z is not None:
        zcols = [i for i, n in enumerate(result.task_names) if _Z_NAME.search(n)]
        if zcols:
            floor = req.ground_z - req.ground_tolerance
            with np.errstate(invalid="ignore"):
                below = np.any(Y[:, zcols] < floor, axis=1)
            k = _first(below)
            if k is not None:
                z = float(np.min(Y[k, zcols]))
                events.append(
                    (
                        k,
                        ExitStatus.GROUND_CONTACT,
                        f"the team went below the ground: z = {z:.3f} m < "
                        f"{req.ground_z:g} m - {req.ground_tolerance:g} m at t = "
                        f"{result.time[k]:.3f} s",
                    )
                )
    if math.isfinite(req.workspace_margin):
        cols = [i for i, n in enumerate(result.task_names) if n.endswith("[m]")]
        fin = np.isfinite(R[:, cols]) if cols else np.zeros((0, 0), bool)
        if cols and np.any(fin):
            lo = np.nanmin(np.where(fin, R[:, cols], np.nan), axis=0)
            hi = np.nanmax(np.where(fin, R[:, cols], np.nan), axis=0)
            lo = np.where(np.isfinite(lo), lo, 0.0)
            hi = np.where(np.isfinite(hi), hi, 0.0)
            y0 = Y[0, cols]  # the start counts as inside (a run may start off the path)
            lo = np.where(np.isfinite(y0), np.minimum(lo, y0), lo)
            hi = np.where(np.isfinite(y0), np.maximum(hi, y0), hi)
            size = max(float(np.linalg.norm(hi - lo)), req.workspace_min)
            pad = req.workspace_margin * size
            with np.errstate(invalid="ignore"):
                out = np.any((Y[:, cols] < lo - pad) | (Y[:, cols] > hi + pad), axis=1)
            k = _first(out)
            if k is not None:
                events.append(
                    (
                        k,
                        ExitStatus.DIVERGED,
                        f"the task left the workspace (the reference's bounding box widened "
                        f"by {pad:.3g} m) at t = {result.time[k]:.3f} s",
                    )
                )
    if not events:
        return None
    k, status, msg = min(events, key=lambda e: e[0])
    return status, float(result.time[k]), msg


def _describe(c: Constraint, m: Margin, result: SimulationResult) -> str:
    """One sentence on a violated constraint, with its numbers."""
    at = f" at t = {m.violation_time:.3f} s" if math.isfinite(m.violation_time) else ""
    if isinstance(c, ErrorBound):
        worst = c.e_max * (1.0 - m.value)
        window = f" after t = {c.after:g} s" if c.after > 0 else ""
        return (
            f"{m.name}: task error {worst * 1e3:.1f} mm exceeds E_max = {c.e_max * 1e3:g} mm"
            f"{window} (first{at})"
        )
    if isinstance(c, InputEnvelope):
        return (
            f"{m.name}: commanded input outside the actuator envelope (first{at}; worst "
            f"{-m.value:.3g} half-widths beyond the edge at t = {m.time:.3f} s)"
        )
    if isinstance(c, RunCompleted):
        msg = f": {result.message}" if result.message else ""
        return f"status: the run ended as {result.status.value}{at}{msg}"
    return f"{m.name}: violated{at} (margin {m.value:.3g})"


def judge(result: SimulationResult, req: Requirements):
    """The verdict of ``result`` against ``req`` and the margins it was judged on.

    Returns ``(Verdict, margins)``: the verdict passes when no margin is
    negative; its reasons describe every violated constraint.
    """
    cons = req.constraints(result)
    margins = tuple(c.margin(result) for c in cons)
    bad = [(c, m) for c, m in zip(cons, margins) if m.violated]

    def order(cm: tuple[Constraint, Margin]) -> tuple[int, float]:
        t = cm[1].violation_time
        return (0 if isinstance(cm[0], RunCompleted) else 1, t if math.isfinite(t) else math.inf)

    reasons = tuple(_describe(c, m, result) for c, m in sorted(bad, key=order))
    return Verdict(not reasons, reasons, req.to_dict()), margins
