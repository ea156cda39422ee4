"""The DLCC search of SPEC §8: step the payload up until a constraint fails, then bisect.

The search knows nothing about simulations: it asks a *feasibility callable*
``feasible(mass_kg) -> Evaluation | bool`` and assumes feasibility is monotone
in the mass (every mass below a feasible one is feasible).  It checks that
assumption on the masses it evaluated and reports a violation instead of
hiding it.

With ``batch = k > 1`` the callable is evaluated on ``k`` masses at once
through ``map_fn`` (e.g. a process pool's ``map``): the stepping phase tries
``k`` consecutive steps per round, and the refinement splits the bracket into
``k + 1`` parts per round instead of two (k-section), so the bracket shrinks
by ``k + 1`` per round of parallel runs.

When the evaluations carry margins, the refinement is *guided*: the margin of
the tightest constraint is nearly linear in the mass on the feasible side, so
a secant through the two heaviest feasible masses predicts the threshold and
the next round tries just below and just above it (safeguarded by k-section
rounds; see :func:`search_capacity`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from cooplift.capacity.constraints import Margin
from cooplift.errors import ConfigError

__all__ = ["CapacityResult", "Evaluation", "search_capacity"]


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
        ``None`` when even the smallest mass tried was infeasible.
    upper_kg
        The smallest mass found infeasible (``None`` if none was found below
        ``max_mass``).  ``upper_kg - capacity_kg <= tol`` when bounded.
    binding
        The binding constraint: the one that failed at ``upper_kg`` (or at the
        lightest mass when nothing was feasible); ``None`` when unbounded.
    evaluations
        Every evaluation, sorted by mass.
    monotone
        False when some evaluated feasible mass lies above an infeasible one:
        the bracket is then only one of possibly several transitions.
    bounded
        False when the search reached ``max_mass`` without a failure.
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

    @property
    def binding_constraint(self) -> str:
        """Name of the binding constraint (``"none"`` when unbounded)."""
        return "none" if self.binding is None else self.binding.label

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
            "rounds": self.rounds,
            "evaluations": [e.to_dict() for e in self.evaluations],
            "wall_s": self.wall_s,
        }


Feasibility = Callable[[float], "Evaluation | bool"]

#: A guided stepping round jumps at most this many steps ahead of the last feasible mass.
JUMP = 8
MapFn = Callable[[Callable[[float], Any], Sequence[float]], Iterable[Any]]


def _as_evaluation(mass: float, verdict: Evaluation | bool) -> Evaluation:
    if isinstance(verdict, Evaluation):
        return verdict
    if isinstance(verdict, bool):
        return Evaluation(mass, verdict)
    raise TypeError(f"feasibility callable returned {type(verdict).__name__}, not Evaluation/bool")


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        what = "a finite number >= 0 (kg)" if allow_zero else "a positive number (kg)"
        raise ConfigError(name, what, value)


def search_capacity(
    feasible: Feasibility,
    *,
    start: float = 0.0,
    step: float = 1.0,
    tol: float = 0.01,
    max_mass: float = 1000.0,
    batch: int = 1,
    map_fn: MapFn | None = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    guided: bool = True,
    known: Iterable[Evaluation] = (),
) -> CapacityResult:
    """Find the largest feasible payload mass (SPEC §8).

    Parameters
    ----------
    feasible
        ``feasible(mass_kg)`` returns an :class:`Evaluation` (or a bool).
    start
        First mass tried, m0 [kg].  If it is infeasible and positive, the
        search brackets downwards from 0.
    step
        Stepping increment Δm [kg].
    tol
        Bisection tolerance δ [kg]: the final bracket is narrower than this.
    max_mass
        Give up stepping beyond this mass [kg] (the result is then unbounded).
    batch
        Masses evaluated per round (use the number of parallel workers).
    map_fn
        ``map_fn(feasible, masses)`` evaluates several masses, e.g.
        ``ProcessPoolExecutor.map``; default: a plain loop.
    on_evaluation
        Called with each evaluation as it arrives (progress display).
    guided
        Use the margins to place refinement points: a secant through the
        tightest constraint's margin at the two heaviest feasible masses
        predicts where it reaches zero, and the round tries just below and
        just above that mass.  A round that does not at least halve the
        bracket is followed by a plain k-section round, so the search is
        never slower than bisection by more than a factor of two and keeps
        its guarantee (final bracket < ``tol``).  Feasibility callables that
        return plain bools are always bisected.
    known
        Evaluations already made (e.g. a probe run): not repeated.

    Returns
    -------
    CapacityResult
    """
    _check_positive("start", start, allow_zero=True)
    _check_positive("step", step)
    _check_positive("tol", tol)
    if tol < 1e-6:
        raise ConfigError("tol", "a tolerance >= 1e-6 kg", tol)
    _check_positive("max_mass", max_mass)
    if max_mass < start:
        raise ConfigError("max_mass", f"a mass >= start ({start} kg)", max_mass)
    if not (isinstance(batch, int) and batch >= 1):
        raise ConfigError("batch", "an integer >= 1", batch)

    t0 = time.perf_counter()
    seen: dict[float, Evaluation] = {round(e.mass_kg, 9): e for e in known}
    rounds = 0

    def evaluate(masses: Sequence[float]) -> list[Evaluation]:
        nonlocal rounds
        todo = [m for m in dict.fromkeys(masses) if m not in seen]
        if todo:
            rounds += 1
            raw = (
                list(map_fn(feasible, todo))
                if map_fn is not None and len(todo) > 1
                else [feasible(m) for m in todo]
            )
            for m, v in zip(todo, raw, strict=True):
                ev = _as_evaluation(m, v)
                seen[m] = ev
                if on_evaluation is not None:
                    on_evaluation(ev)
        return [seen[m] for m in masses]

    # --- stepping: m0, m0 + Δm, ... in rounds of `batch`.  Guided: once two feasible
    # masses predict the threshold, try just below/above it (at most `JUMP` steps ahead)
    lo: float | None = None  # largest feasible mass known
    hi: float | None = None  # smallest infeasible mass above lo
    guessed_at: float | None = None  # lo of the last guided round
    plain_next = False  # safeguard: one unguided round after a poor guided one

    def guess_now() -> float | None:
        nonlocal guessed_at
        if not guided or plain_next or lo is None or lo == guessed_at:
            return None  # same lo: the prediction would repeat
        g = _root_guess(seen, lo)
        if g is not None:
            guessed_at = lo
        return g

    while hi is None:
        guess = guess_now()
        if guess is not None and lo is not None:
            r = min(guess, lo + JUMP * step, max_mass)
            masses = _refine_points(lo, max_mass + 0.45 * tol, tol, min(batch, 2), r)
            masses += [lo + j * step for j in range(1, batch - len(masses) + 1)]
        else:
            first = start if lo is None else lo + step
            masses = [first + j * step for j in range(batch)]
        masses = sorted({round(m, 9) for m in masses if m <= max_mass + 1e-9})
        if not masses:
            break
        lo_before = lo
        for m, ev in zip(masses, evaluate(masses)):
            if ev.feasible:
                lo = m
            else:
                hi = m
                break
        # a guided round that advanced less than one step is followed by a plain one
        plain_next = guess is not None and (lo_before is None or lo - lo_before < step)
    if hi is not None and lo is None and hi > 0:
        # even m0 failed: bracket [0, m0]
        ev0 = evaluate([0.0])[0]
        if ev0.feasible:
            lo = 0.0

    if hi is None:  # never failed up to max_mass
        return _finish(seen, lo, None, False, t0, rounds, tol)
    if lo is None:  # nothing feasible
        lightest = seen[min(seen)]
        return _finish(seen, None, min(seen), True, t0, rounds, tol, binding=lightest)

    # --- refine [lo, hi] until narrower than tol
    while hi - lo > tol:
        width = hi - lo
        guess = guess_now()
        pts = _refine_points(lo, hi, tol, batch, guess)
        for m, ev in zip(pts, evaluate(pts)):
            if ev.feasible:
                lo = m
            else:
                hi = m
                break
        # safeguard: after a guided round that did not halve the bracket, a plain one
        plain_next = guess is not None and hi - lo > 0.5 * width
    return _finish(seen, lo, hi, True, t0, rounds, tol)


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


def _finish(
    seen: dict[float, Evaluation],
    lo: float | None,
    hi: float | None,
    bounded: bool,
    t0: float,
    rounds: int,
    tol: float,
    binding: Evaluation | None = None,
) -> CapacityResult:
    evs = [seen[m] for m in sorted(seen)]
    ok = [e.mass_kg for e in evs if e.feasible]
    bad = [e.mass_kg for e in evs if not e.feasible]
    monotone = not (ok and bad and max(ok) > min(bad))
    b_ev = binding if binding is not None else (seen[hi] if hi is not None else None)
    return CapacityResult(
        capacity_kg=lo,
        upper_kg=hi,
        binding=None if b_ev is None else b_ev.binding,
        evaluations=evs,
        monotone=monotone,
        bounded=bounded,
        wall_s=time.perf_counter() - t0,
        rounds=rounds,
        tol=tol,
    )
