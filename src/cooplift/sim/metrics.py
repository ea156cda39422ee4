"""Metrics and margins of a run, computed as it goes: :class:`RunStats`.

A loop that keeps no time series (``cooplift run --timeseries none --no-plots``,
sweeps, the capacity search) feeds its rows to a :class:`RunStats` block by
block (a block is what one compiled chunk or a Python-loop buffer holds, at
most :data:`BLOCK_ROWS` rows) and then holds only block-sized buffers: memory
is flat in simulated time.  The same class computes the metrics of a result
that kept its arrays (fed in one block), so the two are equal *exactly*:

- maxima, minima and counts do not depend on how the rows are split;
- sums (the RMS errors) are kept as an exact expansion of floats
  (:class:`ExactSum`, built on :func:`math.fsum`) and rounded once at the end,
  so any split gives the correctly rounded sum of every sample;
- the margins of the per-sample requirements (actuator envelopes, error
  bounds) are each constraint's own ``margin`` on every block, combined as the
  minimum over the whole series would pick it (first worst sample, first
  violation);
- the workspace and ground checks need the reference's bounding box over the
  whole run, known only at the end: every sample that leaves the box of the
  reference seen *so far* (a smaller box with a smaller margin, so a superset
  of the samples that leave the final one) or goes below the ground is kept
  (time and task output), and :func:`~cooplift.requirements.workspace_exit`
  runs at the end on those samples with the final box (:meth:`RunStats.workspace_view`).
  A run that stays in its workspace keeps none.

For a loop author (how the dual-arm and quadrotor-team loops adopt it):

1. build a zero-row :class:`~cooplift.sim.SimulationResult` with the plant's
   names and groups (the *layout*) and ``stats = RunStats(layout, requirements)``
   (``requirements`` from ``scenario.resolved_requirements()``, or ``None`` for
   metrics only);
2. log into buffers of at most :data:`BLOCK_ROWS` rows; whenever they are full,
   and once at the end, call ``stats.feed(layout_with_the_rows)`` (see
   :meth:`RunStats.block`) and reuse the buffers;
3. return ``stats.result(layout, status=..., ...)``: a result whose arrays are
   empty (``series_kept`` False) and whose ``metrics``, verdict and margins
   come from ``stats``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from cooplift.sim.result import ARRAYS

if TYPE_CHECKING:
    from cooplift.requirements import Constraint, Margin, Requirements
    from cooplift.sim.result import SimulationResult

__all__ = ["BLOCK_ROWS", "ExactSum", "RunStats"]

#: Rows a loop buffers before feeding them (the compiled loops' chunk of control steps).
BLOCK_ROWS = 4096


class ExactSum:
    """The sum of every value added, rounded once: independent of how they were split.

    The running total is kept as a short list of floats whose exact sum is the
    exact sum of everything added (each step peels the correctly rounded
    :func:`math.fsum` off the remainder); :attr:`value` is the correctly rounded
    total, equal to ``math.fsum`` of all values at once.  A NaN among the values
    makes the total NaN, an infinity (of one sign) infinite, as NumPy's sum would.
    """

    __slots__ = ("_parts", "_special")

    def __init__(self) -> None:
        self._parts: list[float] = []
        self._special: float | None = None

    def add(self, values: np.ndarray) -> None:
        v = np.asarray(values, dtype=float).ravel()
        if not v.size or (self._special is not None and math.isnan(self._special)):
            return
        if not np.all(np.isfinite(v)):
            bad = v[~np.isfinite(v)]
            if np.any(np.isnan(bad)) or (np.any(bad > 0) and np.any(bad < 0)):
                self._special = math.nan
            else:
                s = math.inf if bad[0] > 0 else -math.inf
                same = self._special is None or self._special == s
                self._special = s if same else math.nan
            return
        items = self._parts + v.tolist()
        parts: list[float] = []
        while True:
            p = math.fsum(items)
            if p == 0.0:
                break
            parts.append(p)
            items.append(-p)
            if len(parts) > 64:  # cannot happen for finite doubles (about 40 at most)
                raise ArithmeticError("exact sum did not converge")
        self._parts = parts

    @property
    def value(self) -> float:
        if self._special is not None:
            return self._special
        return math.fsum(self._parts)


def _nanmax(a: float, b: float) -> float:
    """``max`` that propagates NaN (as ``np.max`` over the concatenation would)."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return max(a, b)


@dataclasses.dataclass
class _MarginAcc:
    """A constraint's margin over the blocks seen so far (see :meth:`RunStats.margin`)."""

    value: float = math.inf
    time: float = math.nan
    first: float = math.nan
    any_ok: bool = False


class RunStats:
    """Metrics, per-sample margins and workspace candidates of a run, fed block by block.

    Parameters
    ----------
    layout
        A result with the run's names and groups (its arrays are not read).
    requirements
        The scenario's resolved requirements
        (:class:`~cooplift.requirements.Requirements`): their per-sample
        constraints are tracked (:meth:`margin`) and the samples the workspace
        and ground checks need are kept (:meth:`workspace_view`).  ``None``:
        metrics only.
    """

    def __init__(self, layout: SimulationResult, requirements: Requirements | None = None):
        self.layout = layout
        self.requirements = requirements
        self.samples = 0
        self.t_first = math.nan
        self.t_last = math.nan
        names_t = list(layout.task_groups)
        names_u = list(layout.input_groups)
        self._err_max = {g: -math.inf for g in [None, *names_t]}
        self._err_sq = {g: ExactSum() for g in [None, *names_t]}
        self._u_max = {g: -math.inf for g in [None, *names_u]}
        self._sat_rows = {g: 0 for g in [None, *names_u]}
        self._onsets = np.zeros(len(layout.input_names), dtype=np.int64)
        self._sat_last: np.ndarray | None = None
        self._margins: dict[Any, _MarginAcc] = {}
        self._tracked: list[Constraint] = []
        self._ws: _Workspace | None = None
        if requirements is not None:
            from cooplift.requirements import ErrorBound, InputEnvelope

            self._tracked = [
                c
                for c in requirements.constraints(layout)
                if isinstance(c, InputEnvelope | ErrorBound)
            ]
            self._margins = {c: _MarginAcc() for c in self._tracked}
            self._ws = _Workspace(layout, requirements)

    # ------------------------------------------------------------------ feeding
    def block(self, n: int, arrays: dict[str, np.ndarray]) -> SimulationResult:
        """The layout with the first ``n`` rows of ``arrays`` (buffers named like its fields)."""
        rows: dict[str, Any] = {k: arrays[k][:n] for k in ARRAYS}
        return dataclasses.replace(self.layout, **rows, extras={}, stats=None)

    def feed(self, block: SimulationResult) -> None:
        """Add the rows of ``block`` (the next rows of the run, in order)."""
        n = int(block.time.size)
        if n == 0:
            return
        if self.samples == 0:
            self.t_first = float(block.time[0])
        self.t_last = float(block.time[-1])
        for g in self._err_max:
            en = block.error_norm(g)
            self._err_max[g] = _nanmax(self._err_max[g], float(np.max(en)))
            self._err_sq[g].add(en**2)
        for g in self._u_max:
            un = block.input_norm(g)
            self._u_max[g] = _nanmax(self._u_max[g], float(np.max(un)))
            sat = block.saturated if g is None else block.saturated[:, block.input_groups[g]]
            if sat.size:
                self._sat_rows[g] += int(np.count_nonzero(np.any(sat, axis=1)))
        sat = block.saturated.astype(np.int8)
        if sat.size:  # onsets: the first row, then every rising edge (across blocks too)
            if self._sat_last is None:
                self._onsets += sat[0]
                edges = sat
            else:
                edges = np.vstack([self._sat_last[None, :], sat])
            self._onsets += np.sum(np.diff(edges, axis=0) == 1, axis=0)
            self._sat_last = sat[-1].copy()
        for c in self._tracked:
            self._combine(self._margins[c], c.margin(block))
        if self._ws is not None:
            self._ws.feed(block, first=self.samples == 0)
        self.samples += n

    @staticmethod
    def _combine(acc: _MarginAcc, m: Margin) -> None:
        ok = not (m.value == math.inf and math.isnan(m.time))  # the block had judged samples
        if ok and (not acc.any_ok or m.value < acc.value):
            acc.value, acc.time = m.value, m.time
        acc.any_ok = acc.any_ok or ok
        if math.isnan(acc.first) and not math.isnan(m.violation_time):
            acc.first = m.violation_time

    # ------------------------------------------------------------------ results
    def margin(self, constraint: Constraint) -> Margin:
        """The margin of a tracked per-sample constraint over every sample fed."""
        from cooplift.errors import ConfigError
        from cooplift.requirements import Margin

        acc = self._margins.get(constraint)
        if acc is None:
            raise ConfigError(
                "timeseries",
                f"a kept time series to judge {constraint.name} (this run streamed only the "
                "requirements it was started with)",
                "none",
            )
        if not acc.any_ok:
            return Margin(constraint.name, math.inf)
        t = acc.time if acc.value < math.inf else self.t_first
        return Margin(constraint.name, acc.value, t, acc.first)

    def workspace_view(self) -> SimulationResult:
        """A short result on which ``workspace_exit`` gives the answer it gives on the whole run."""
        from cooplift.errors import ConfigError

        if self._ws is None:
            raise ConfigError(
                "timeseries", "a kept time series (or requirements) to check the workspace", "none"
            )
        return self._ws.view()

    def group_metrics(self) -> dict[str, dict[str, float]]:
        """Per-group metrics (see :meth:`cooplift.sim.SimulationResult.group_metrics`)."""
        n = self.samples
        out: dict[str, dict[str, float]] = {}
        for name in self.layout.task_groups:
            d = out.setdefault(name, {})
            d["max_error_m"] = self._err_max[name] if n else math.nan
            d["rms_error_m"] = math.sqrt(self._err_sq[name].value / n) if n else math.nan
        for name in self.layout.input_groups:
            d = out.setdefault(name, {})
            d["max_input_norm"] = self._u_max[name] if n else math.nan
            d["saturated_fraction"] = self._sat_rows[name] / n if n else 0.0
        return out

    def saturation_events(self) -> dict[str, int]:
        """Onsets of saturation per input (see :meth:`SimulationResult.saturation_events`)."""
        return {n: int(c) for n, c in zip(self.layout.input_names, self._onsets) if c}

    def metrics(self) -> dict[str, Any]:
        """The array part of :attr:`cooplift.sim.SimulationResult.metrics`."""
        n = self.samples
        return {
            "duration_s": self.t_last - self.t_first if n else 0.0,
            "samples": n,
            "max_error_m": self._err_max[None] if n else math.nan,
            "rms_error_m": math.sqrt(self._err_sq[None].value / n) if n else math.nan,
            "max_input_norm": self._u_max[None] if n else math.nan,
            "saturated_fraction": self._sat_rows[None] / n if n else 0.0,
            "saturation_events": self.saturation_events(),
            "groups": self.group_metrics(),
        }

    def result(self, **fields: Any) -> SimulationResult:
        """The run's result without its series: empty arrays, ``stats`` set to this object."""
        empty = {k: getattr(self.layout, k)[:0] for k in ARRAYS}
        return dataclasses.replace(
            self.layout, **empty, **fields, extras={}, stats=self, series_kept=False
        )


class _Workspace:
    """The samples ``workspace_exit`` needs, kept while the run goes (see the module notes)."""

    #: The candidate test uses a pad this much smaller than the box seen so far gives,
    #: so rounding differences can only add candidates, never drop one.
    SHRINK = 1.0 - 1e-9

    def __init__(self, layout: SimulationResult, req: Requirements) -> None:
        import re

        z = re.compile(r"(^|[ .])z \[m\]$")  # the same rule as workspace_exit
        self.req = req
        self.cols = [i for i, n in enumerate(layout.task_names) if n.endswith("[m]")]
        self.zcols = [i for i, n in enumerate(layout.task_names) if z.search(n)]
        self.check_box = math.isfinite(req.workspace_margin) and bool(self.cols)
        self.check_ground = req.ground_z is not None and bool(self.zcols)
        k = len(self.cols)
        self.lo = np.full(k, np.nan)  # finite reference seen so far, per column
        self.hi = np.full(k, np.nan)
        self.y0: np.ndarray | None = None
        self.row0: tuple[float, np.ndarray, np.ndarray] | None = None
        self.cand_t: list[np.ndarray] = []
        self.cand_y: list[np.ndarray] = []
        self.layout = layout

    def feed(self, block: SimulationResult, first: bool) -> None:
        Y, R, t = block.task, block.task_reference, block.time
        if first:
            self.row0 = (float(t[0]), Y[0].copy(), R[0].copy())
            self.y0 = Y[0, self.cols].copy()
            self.lo = np.fmin(self.lo, R[0, self.cols])
            self.hi = np.fmax(self.hi, R[0, self.cols])
            Y, R, t = Y[1:], R[1:], t[1:]  # row 0 is kept as itself
        if not t.size:
            return
        flag = np.zeros(t.size, dtype=bool)
        if self.check_ground:
            floor = self.req.ground_z - self.req.ground_tolerance  # type: ignore[operator]
            with np.errstate(invalid="ignore"):
                flag |= np.any(Y[:, self.zcols] < floor, axis=1)
        if self.check_box:
            Rc = R[:, self.cols]
            lo = np.fmin.accumulate(np.vstack([self.lo, Rc]), axis=0)[1:]
            hi = np.fmax.accumulate(np.vstack([self.hi, Rc]), axis=0)[1:]
            self.lo, self.hi = lo[-1].copy(), hi[-1].copy()
            unknown = np.any(np.isnan(lo), axis=1)  # a column without a finite reference yet
            y0 = self.y0 if self.y0 is not None else np.full(len(self.cols), np.nan)
            fin0 = np.isfinite(y0)
            lo = np.where(fin0, np.minimum(lo, y0), lo)
            hi = np.where(fin0, np.maximum(hi, y0), hi)
            with np.errstate(invalid="ignore"):
                size = np.maximum(np.sqrt(np.sum((hi - lo) ** 2, axis=1)), self.req.workspace_min)
                pad = (self.req.workspace_margin * size * self.SHRINK)[:, None]
                Yc = Y[:, self.cols]
                out = np.any((Yc < lo - pad) | (Yc > hi + pad), axis=1)
            flag |= out | unknown
        if np.any(flag):
            self.cand_t.append(t[flag].copy())
            self.cand_y.append(Y[flag].copy())

    def view(self) -> SimulationResult:
        lay = self.layout
        ny = len(lay.task_names)
        if self.row0 is None:
            return dataclasses.replace(lay, **{k: getattr(lay, k)[:0] for k in ARRAYS}, stats=None)
        t0, y0, r0 = self.row0
        box_lo = np.full(ny, np.nan)
        box_hi = np.full(ny, np.nan)
        box_lo[self.cols] = self.lo
        box_hi[self.cols] = self.hi
        nan_row = np.full(ny, np.nan)
        times = [np.array([t0, t0, t0]), *self.cand_t]
        ys = [np.vstack([y0, nan_row, nan_row]), *self.cand_y]
        rs = [
            np.vstack([r0, box_lo, box_hi]),
            *(np.full((c.size, ny), np.nan) for c in self.cand_t),
        ]
        T = np.concatenate(times)
        rows = T.size
        m = len(lay.input_names)
        zeros_m = np.zeros((rows, m))
        return dataclasses.replace(
            lay,
            time=T,
            states=np.zeros((rows, lay.states.shape[1])),
            reference_position=np.zeros((rows, lay.reference_position.shape[1])),
            reference_velocity=np.zeros((rows, lay.reference_velocity.shape[1])),
            task=np.vstack(ys),
            task_reference=np.vstack(rs),
            input_commanded=zeros_m,
            input_applied=zeros_m,
            saturated=np.zeros((rows, m), dtype=bool),
            input_lower=zeros_m,
            input_upper=zeros_m,
            extras={},
            stats=None,
        )
