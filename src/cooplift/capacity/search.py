"""The DLCC search of models.md §8: probe, scan a coarse grid, refine every transition.

The search knows nothing about simulations: it asks a *feasibility callable*
``feasible(mass_kg) -> Evaluation | bool``.  It does not assume that
feasibility is monotone in the mass: it probes from the start mass, steps up
until a mass fails, scans the rest of a coarse grid from 0 to an upper bound,
and refines both ends of every feasible interval it found.  The capacity is
the heaviest feasible mass; the result lists the intervals and says whether
the measured feasibility was monotone.

With ``batch = k > 1`` the callable is evaluated on ``k`` masses at once
through ``map_fn`` (e.g. a process pool's ``map``): the grid is evaluated
``k`` masses per round, and a refinement splits its bracket into ``k + 1``
parts per round instead of two (k-section).

When the evaluations carry margins, the refinement of an interval's upper end
is *guided*: the margin of the tightest constraint is nearly linear in the
mass on the feasible side, so a secant through the heaviest feasible masses
predicts the threshold and the next round tries just below and just above it
(safeguarded by k-section rounds; see :func:`search_capacity`).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from cooplift.budgets import DLCC_MAX_GRID, DLCC_MAX_MASS_KG, DLCC_MIN_TOL_KG, check_count, count
from cooplift.errors import ConfigError
from cooplift.requirements import Margin

__all__ = [
    "CapacityResult",
    "Evaluation",
    "check_search",
    "feasible_intervals",
    "grid_size",
    "search_capacity",
]


@dataclass(frozen=True)
class Evaluation:
    """The verdict on one payload mass.

    Attributes
    ----------
    mass_kg
        Payload mass [kg].
    feasible
        True when every constraint held.
    margins
        One :class:`Margin` per constraint (empty for a synthetic verdict).
    wall_s
        Time spent evaluating [s].
    message
        Free text (the run's status message, a rejection reason).
    """

    mass_kg: float
    feasible: bool
    margins: tuple[Margin, ...] = ()
    wall_s: float = 0.0
    message: str = ""

    @property
    def binding(self) -> Margin | None:
        """The constraint that decides: the first violated one, or the tightest if feasible.

        Among violated constraints the one violated earliest wins (ties: the
        most negative margin), because later violations are usually its
        consequences (a saturated motor lets the error grow).
        """
        if not self.margins:
            return None if self.feasible else Margin("infeasible", -1.0)
        bad = [m for m in self.margins if m.violated]
        if bad:

            def key(m: Margin) -> tuple[float, float]:
                t = m.violation_time if math.isfinite(m.violation_time) else math.inf
                return (t, m.value)

            return min(bad, key=key)
        return min(self.margins, key=lambda m: m.value)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        b = self.binding
        return {
            "mass_kg": self.mass_kg,
            "feasible": self.feasible,
            "binding": None if b is None else b.label,
            "margins": [m.to_dict() for m in self.margins],
            "wall_s": self.wall_s,
            "message": self.message,
        }


@dataclass
class CapacityResult:
    """Outcome of a DLCC search.

    Attributes
    ----------
    capacity_kg
        The largest mass found feasible (the lower end of the final bracket);
        ``None`` when no mass tried was feasible.
    upper_kg
        The smallest mass found infeasible (``None`` if none was found below
        ``max_mass``).  ``upper_kg - capacity_kg <= tol`` when bounded.
    binding
        The binding constraint: the one that failed at ``upper_kg`` (or at the
        lightest mass when nothing was feasible); ``None`` when unbounded.
    evaluations
        Every evaluation, sorted by mass.
    monotone
        True only when the evaluated masses show one feasible interval that
        starts at the lightest mass tried (measured, not assumed).
    bounded
        False when the heaviest mass of the scan was feasible (the capacity
        is then at least ``capacity_kg``).
    intervals
        Feasible intervals ``[(lightest, heaviest), ...]`` among the evaluated
        masses, each end refined to ``tol`` (except at 0 and the scan's end).
    scan_upper_kg
        Upper end of the coarse scan [kg].
    wall_s
        Total wall time of the search [s].
    rounds
        Number of (possibly parallel) rounds of evaluations.
    """

    capacity_kg: float | None
    upper_kg: float | None
    binding: Margin | None
    evaluations: list[Evaluation] = field(default_factory=list)
    monotone: bool = True
    bounded: bool = True
    wall_s: float = 0.0
    rounds: int = 0
    tol: float = 0.01
    intervals: list[tuple[float, float]] = field(default_factory=list)
    scan_upper_kg: float | None = None

    @property
    def lightest(self) -> Evaluation | None:
        """The evaluation at the lightest mass tried."""
        return self.evaluations[0] if self.evaluations else None

    @property
    def lightest_fails(self) -> bool:
        """True when the lightest mass tried was infeasible."""
        return bool(self.evaluations) and not self.evaluations[0].feasible

    @property
    def binding_constraint(self) -> str:
        """Name of the binding constraint (``"none"`` when unbounded)."""
        return "none" if self.binding is None else self.binding.label

    def notes(self) -> list[str]:
        """Plain sentences on what the scan measured beyond the capacity itself."""
        out: list[str] = []
        lt = self.lightest
        if lt is not None and not lt.feasible:
            b = lt.binding
            why = "" if b is None else f" ({b.label})"
            out.append(f"the lightest payload tried, {lt.mass_kg:g} kg, fails{why}")
        if len(self.intervals) > 1 or (self.intervals and not self.monotone):
            spans = ", ".join(f"[{a:.3f}, {b:.3f}] kg" for a, b in self.intervals)
            out.append(f"feasibility is not monotone in the payload: feasible on {spans}")
        if not self.bounded and self.scan_upper_kg is not None:
            out.append(f"still feasible at the end of the scan, {self.scan_upper_kg:g} kg")
        return out

    @property
    def binding_time_s(self) -> float | None:
        """First violation time of the binding constraint [s]."""
        if self.binding is None:
            return None
        t = self.binding.violation_time
        if not math.isfinite(t):
            t = self.binding.time
        return float(t) if math.isfinite(t) else None

    def summary(self) -> dict[str, Any]:
        """``{capacity_kg, binding_constraint, binding_time_s}`` (the dlcc.json entry)."""
        return {
            "capacity_kg": self.capacity_kg,
            "binding_constraint": self.binding_constraint,
            "binding_time_s": self.binding_time_s,
        }

    def to_dict(self) -> dict[str, Any]:
        """Full JSON-ready record, evaluations included."""
        return {
            **self.summary(),
            "upper_kg": self.upper_kg,
            "tolerance_kg": self.tol,
            "bounded": self.bounded,
            "monotone": self.monotone,
            "feasible_intervals_kg": [list(iv) for iv in self.intervals],
            "scan_upper_kg": self.scan_upper_kg,
            "lightest_feasible": None if self.lightest is None else self.lightest.feasible,
            "notes": self.notes(),
            "rounds": self.rounds,
            "evaluations": [e.to_dict() for e in self.evaluations],
            "wall_s": self.wall_s,
        }


Feasibility = Callable[[float], "Evaluation | bool"]

MapFn = Callable[[Callable[[float], Any], Sequence[float]], Iterable[Any]]


def _as_evaluation(mass: float, verdict: Evaluation | bool) -> Evaluation:
    if isinstance(verdict, Evaluation):
        return verdict
    if isinstance(verdict, bool):
        return Evaluation(mass, verdict)
    raise TypeError(f"feasibility callable returned {type(verdict).__name__}, not Evaluation/bool")


def _check_mass(name: str, value: object, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"{name}: expected a number of kg, got {type(value).__name__}")
    v = float(value)
    ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        what = "a finite number >= 0 (kg)" if allow_zero else "a positive number (kg)"
        raise ConfigError(name, what, value)
    if v > DLCC_MAX_MASS_KG:
        raise ConfigError(name, f"at most {count(DLCC_MAX_MASS_KG)} kg", value)
    return v


#: The names of :func:`search_capacity`'s arguments, as :func:`check_search` reports them.
ARGUMENTS = {"start": "start", "step": "step", "tol": "tol", "max_mass": "max_mass"}


def grid_size(start: float, step: float, max_mass: float | None) -> float:
    """Masses on the coarse grid of a search (an upper bound; no grid is built).

    The grid is ``{0} ∪ {start ± j step}`` on ``[0, upper]``, where ``upper``
    is ``max_mass`` or at most ``start + 64 step`` (see :func:`search_capacity`).
    """
    upper = start + 64 * step if max_mass is None else max_mass
    return math.floor(start / step + 1e-9) + math.floor(max(upper - start, 0.0) / step + 1e-9) + 2


def check_search(
    start: float,
    step: float,
    tol: float,
    max_mass: float | None = None,
    *,
    names: dict[str, str] | None = None,
    given: tuple[str, ...] = ("start", "step", "max_mass"),
) -> tuple[float, float, float, float | None]:
    """Check a search's settings before anything is evaluated; return them as floats.

    Every mass is finite, at least 0 and at most
    :data:`~cooplift.budgets.DLCC_MAX_MASS_KG`; ``step`` and ``tol`` are
    positive, ``tol >= DLCC_MIN_TOL_KG``; the coarse grid has at most
    :data:`~cooplift.budgets.DLCC_MAX_GRID` masses (:class:`BudgetError`
    naming the settings that make it, among ``given``).  ``names`` maps each
    argument to the name an error shows (default: the argument's own, the
    CLI gives its options).
    """
    nm = {**ARGUMENTS, **(names or {})}
    start = _check_mass(nm["start"], start, allow_zero=True)
    step = _check_mass(nm["step"], step)
    tol = _check_mass(nm["tol"], tol)
    if tol < DLCC_MIN_TOL_KG:
        raise ConfigError(nm["tol"], f"a tolerance >= {DLCC_MIN_TOL_KG:g} kg", tol)
    if max_mass is not None:
        max_mass = _check_mass(nm["max_mass"], max_mass)
        if max_mass < start:
            raise ConfigError(
                nm["max_mass"], f"a mass >= the first payload ({start:g} kg)", max_mass
            )
    n = grid_size(start, step, max_mass)
    if n > DLCC_MAX_GRID:
        upper = start + 64 * step if max_mass is None else max_mass
        parts = ("step", "start") if max_mass is None else ("step", "max_mass")
        blamed = [nm[k] for k in parts if k in given] or [nm["step"]]
        check_count(
            ", ".join(blamed),
            n,
            DLCC_MAX_GRID,
            f"evaluate {{}} masses on the coarse grid (0 to {upper:g} kg in steps of {step:g} kg)",
        )
    return start, step, tol, max_mass


def search_capacity(
    feasible: Feasibility,
    *,
    start: float = 0.0,
    step: float = 1.0,
    tol: float = 0.01,
    max_mass: float | None = None,
    batch: int = 1,
    map_fn: MapFn | None = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    guided: bool = True,
    known: Iterable[Evaluation] = (),
) -> CapacityResult:
    """Find the largest feasible payload mass and every feasible interval (models.md §8).

    The search does not assume that feasibility is monotone in the mass; it
    measures it:

    1. *Probe and step*: ``start``, ``start + step``, ... until a mass fails
       (or ``max_mass`` is reached: the result is then unbounded).
    2. *Coarse grid*: the rest of the grid ``{0} ∪ {start + j step}`` on
       ``[0, upper]``, where ``upper`` is ``max_mass`` or, by default, twice the
       first failing mass (at most ``start + 64 step``); when the top of a
       default scan is feasible again, stepping goes on until a mass fails.
    3. *Refine* every change of feasibility between neighbouring grid masses
       to ``tol``: both ends of every feasible interval.

    The capacity is the heaviest feasible mass found; ``intervals`` are the
    runs of feasible masses among all evaluated ones, and ``monotone`` is true
    only when those show one interval starting at the lightest mass tried.

    Parameters
    ----------
    feasible
        ``feasible(mass_kg)`` returns an :class:`Evaluation` (or a bool).
    start
        First mass tried, m0 [kg] (the scenario's own payload for a scenario search).
    step
        Grid spacing Δm [kg].
    tol
        Refinement tolerance δ [kg]: every reported interval end is within δ of
        an evaluated mass on the other side.
    max_mass
        Upper end of the scan [kg] (default: see 2. above).
    batch
        Masses evaluated per round (use the number of parallel workers).
    map_fn
        ``map_fn(feasible, masses)`` evaluates several masses, e.g.
        ``ProcessPoolExecutor.map``; default: a plain loop.
    on_evaluation
        Called with each evaluation as it arrives (progress display).
    guided
        Use the margins to place refinement points at the upper end of an
        interval: a secant (a quadratic through three points, when it has a
        root ahead) through the tightest constraint's margin at the heaviest
        feasible masses predicts where it reaches zero, and the round tries just
        below and just above that mass.  A round that does not halve the
        bracket is followed by a plain k-section round, so the final bracket is
        always below ``tol``.  Feasibility callables that return plain bools
        are always bisected.
    known
        Evaluations already made (e.g. a probe run): not repeated.

    Returns
    -------
    CapacityResult
    """
    if not callable(feasible):
        raise TypeError(f"feasible: expected a callable, got {type(feasible).__name__}")
    start, step, tol, max_mass = check_search(start, step, tol, max_mass)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ConfigError("batch", "an integer >= 1", batch)
    if map_fn is not None and not callable(map_fn):
        raise TypeError(f"map_fn: expected a callable or None, got {type(map_fn).__name__}")
    if on_evaluation is not None and not callable(on_evaluation):
        raise TypeError(
            f"on_evaluation: expected a callable or None, got {type(on_evaluation).__name__}"
        )
    known = list(known)
    if not all(isinstance(e, Evaluation) for e in known):
        raise TypeError("known: expected Evaluation objects")

    t0 = time.perf_counter()
    seen: dict[float, Evaluation] = {round(e.mass_kg, 9): e for e in known}
    rounds = 0

    def evaluate(masses: Sequence[float]) -> list[Evaluation]:
        nonlocal rounds
        masses = [round(m, 9) for m in masses]
        todo = [m for m in dict.fromkeys(masses) if m not in seen]
        for i in range(0, len(todo), batch):
            chunk = todo[i : i + batch]
            rounds += 1
            raw = (
                list(map_fn(feasible, chunk))
                if map_fn is not None and len(chunk) > 1
                else [feasible(m) for m in chunk]
            )
            for m, v in zip(chunk, raw, strict=True):
                ev = _as_evaluation(m, v)
                seen[m] = ev
                if on_evaluation is not None:
                    on_evaluation(ev)
        return [seen[m] for m in masses]

    # --- 1. probe at m0 and step up until a mass fails (or the scan's end)
    cap = start + 64 * step if max_mass is None else max_mass
    first_fail: float | None = None
    j = 0
    while first_fail is None:
        masses = [start + (j + i) * step for i in range(batch)]
        masses = [m for m in masses if m <= cap + 1e-9]
        if not masses:
            break
        for m, ev in zip(masses, evaluate(masses)):
            if not ev.feasible:
                first_fail = m
                break
        j += batch
    # --- 2. the rest of the coarse grid on [0, upper]
    if max_mass is not None:
        upper = max_mass
    elif first_fail is not None:
        upper = min(max(2.0 * first_fail, first_fail + step), cap)
    else:
        upper = cap
    n_below = math.floor(start / step + 1e-9)
    grid = {0.0} | {start - i * step for i in range(1, n_below + 1)}
    grid |= {start + i * step for i in range(math.floor((upper - start) / step + 1e-9) + 1)}
    grid_sorted = sorted(round(m, 9) for m in grid if -1e-12 <= m <= upper + 1e-9)
    grid_sorted = [max(m, 0.0) for m in grid_sorted]
    evaluate(grid_sorted)
    # feasible again at the top of a default scan: keep stepping until a mass fails
    while max_mass is None and seen[grid_sorted[-1]].feasible:
        nxt = [grid_sorted[-1] + (i + 1) * step for i in range(batch)]
        nxt = [round(m, 9) for m in nxt if m <= cap + 1e-9]
        if not nxt:
            break
        for m, ev in zip(nxt, evaluate(nxt)):
            grid_sorted.append(m)
            if not ev.feasible:
                break
    upper = grid_sorted[-1]

    # --- 3. refine every change of feasibility between neighbouring grid masses
    guessed_at: set[float] = set()
    for a, b in itertools.pairwise(grid_sorted):
        fa, fb = seen[a].feasible, seen[b].feasible
        if fa == fb:
            continue
        lo, hi = a, b  # lo: the side with feasibility fa
        plain_next = False
        while hi - lo > tol:
            width = hi - lo
            guess = None
            if fa and guided and not plain_next and lo not in guessed_at:
                guess = _root_guess(seen, lo)
                if guess is not None:
                    guessed_at.add(lo)
            pts = _refine_points(lo, hi, tol, batch, guess)
            for m, ev in zip(pts, evaluate(pts)):
                if ev.feasible == fa:
                    lo = m
                else:
                    hi = m
                    break
            plain_next = guess is not None and hi - lo > 0.5 * width
    return _finish(seen, upper, t0, rounds, tol)


def _margin_of(ev: Evaluation, name: str) -> float | None:
    for m in ev.margins:
        if m.name == name:
            return m.value if math.isfinite(m.value) else None
    return None


def _root_guess(seen: dict[float, Evaluation], lo: float) -> float | None:
    """Where the binding margin at ``lo`` is predicted to reach zero.

    Uses the constraint that is tightest at ``lo`` (the largest feasible mass)
    and its margin at the lighter feasible masses: a quadratic through the
    three heaviest when it has a root beyond ``lo`` (it follows the curvature
    of a margin that falls faster near the limit), else the secant through
    the two heaviest.  ``None`` without two such points or when that margin
    does not decrease with the mass.
    """
    ev_lo = seen[lo]
    b = ev_lo.binding
    if b is None or not ev_lo.margins or not math.isfinite(b.value):
        return None
    pts = [(lo, b.value)]
    for m in sorted((m for m in seen if m < lo and seen[m].feasible), reverse=True)[:2]:
        g = _margin_of(seen[m], b.name)
        if g is None:
            break
        pts.append((m, g))
    if len(pts) < 2 or not pts[1][1] > pts[0][1]:
        return None
    (x0, g0), (x1, g1) = pts[0], pts[1]
    secant = x0 + g0 * (x0 - x1) / (g1 - g0)
    if len(pts) == 3:
        x2, g2 = pts[2]
        # Newton form g(x) = g0 + d1 (x - x0) + d2 (x - x0)(x - x1)
        d1 = (g1 - g0) / (x1 - x0)
        d2 = ((g2 - g1) / (x2 - x1) - d1) / (x2 - x0)
        # in u = x - x0: d2 u^2 + (d1 + d2 (x0 - x1)) u + g0 = 0
        a, bq, c = d2, d1 + d2 * (x0 - x1), g0
        if abs(a) > 1e-12:
            disc = bq * bq - 4 * a * c
            if disc >= 0:
                roots = [(-bq + sgn * math.sqrt(disc)) / (2 * a) for sgn in (1.0, -1.0)]
                ahead = [u for u in roots if u > 0]
                if ahead:
                    return x0 + min(ahead)
    return secant


def _refine_points(
    lo: float, hi: float, tol: float, batch: int, guess: float | None
) -> list[float]:
    """Masses to evaluate in one round, increasing.

    Without a guess: the ``batch`` points splitting ``[lo, hi]`` evenly
    (bisection for one).  With a guess ``r``: ``r -/+ 0.45 tol`` (if both
    confirm, the bracket is narrower than ``tol``); with one slot, the side of
    ``r`` not yet confirmed; slots left over split the widest remaining gap.
    """
    width = hi - lo
    if guess is None:
        pts = [lo + width * (j + 1) / (batch + 1) for j in range(batch)]
    else:
        r = min(max(guess, lo + 0.45 * tol), hi - 0.45 * tol)
        pair = [r - 0.45 * tol, r + 0.45 * tol]
        if batch == 1:
            pts = [pair[1]] if pair[0] - lo < 0.1 * tol else [pair[0]]
        else:
            pts = [m for m in pair if lo + 0.1 * tol < m < hi - 0.1 * tol]
            while len(pts) < batch:
                edges = [lo, *sorted(pts), hi]
                k = max(range(len(edges) - 1), key=lambda i: edges[i + 1] - edges[i])
                pts.append(0.5 * (edges[k] + edges[k + 1]))
    out = sorted({round(m, 9) for m in pts if lo < m < hi})
    return out or [round(lo + 0.5 * width, 9)]


def feasible_intervals(evaluations: Sequence[Evaluation]) -> list[tuple[float, float]]:
    """Runs of consecutive feasible masses in ``evaluations``: ``[(lightest, heaviest), ...]``."""
    out: list[tuple[float, float]] = []
    cur: list[float] | None = None
    for ev in sorted(evaluations, key=lambda e: e.mass_kg):
        if ev.feasible:
            if cur is None:
                cur = [ev.mass_kg, ev.mass_kg]
            else:
                cur[1] = ev.mass_kg
        elif cur is not None:
            out.append((cur[0], cur[1]))
            cur = None
    if cur is not None:
        out.append((cur[0], cur[1]))
    return out


def _finish(
    seen: dict[float, Evaluation], upper: float, t0: float, rounds: int, tol: float
) -> CapacityResult:
    evs = [seen[m] for m in sorted(seen)]
    intervals = feasible_intervals(evs)
    lightest = evs[0]
    monotone = len(intervals) == 0 or (len(intervals) == 1 and intervals[0][0] == lightest.mass_kg)
    if not intervals:
        return CapacityResult(
            capacity_kg=None,
            upper_kg=lightest.mass_kg,
            binding=lightest.binding,
            evaluations=evs,
            monotone=monotone,
            bounded=True,
            wall_s=time.perf_counter() - t0,
            rounds=rounds,
            tol=tol,
            intervals=[],
            scan_upper_kg=upper,
        )
    lo = intervals[-1][1]
    above = [e for e in evs if e.mass_kg > lo and not e.feasible]
    hi_ev = above[0] if above else None
    return CapacityResult(
        capacity_kg=lo,
        upper_kg=None if hi_ev is None else hi_ev.mass_kg,
        binding=None if hi_ev is None else hi_ev.binding,
        evaluations=evs,
        monotone=monotone,
        bounded=hi_ev is not None,
        wall_s=time.perf_counter() - t0,
        rounds=rounds,
        tol=tol,
        intervals=intervals,
        scan_upper_kg=upper,
    )
