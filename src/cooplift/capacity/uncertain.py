"""A load capacity with a confidence bound: the DLCC search over a pass probability.

At each payload mass, ``N`` draws of the scenario's random draws are run
(parametric uncertainty, random wind, sensor noise: whatever the kind switches
on; draw ``i`` is :meth:`~cooplift.scenarios.base.ScenarioBase.with_draw`
``(i)``, the same ``N`` seeds at every mass).  With ``k`` passes, the exact
one-sided Clopper-Pearson lower bound ``P_L(k, N)`` on the pass probability
(:mod:`cooplift.capacity.confidence`) decides the mass: *feasible* when
``P_L >= p``, i.e. when ``k >= k_min(N, c, p)``.  That verdict is the
feasibility callable of the ordinary search
(:func:`~cooplift.capacity.search.search_capacity`), so the capacity is the
heaviest mass whose lower bound stays at or above ``p``.

A mass stops early once it cannot be feasible any more: as soon as the draws
``0 .. j`` hold more than ``N - k_min`` failures (the verdict is then the one
all ``N`` draws give).  Which draws decide is fixed by their index, not by the
order in which parallel workers finish, so the result is the same with any
number of workers.  Every draw is journaled as it finishes
(:meth:`~cooplift.capacity.journal.EvaluationJournal.record_draw`), so a resumed
search runs none of them again.  See docs/dlcc.md, "A capacity with a
confidence bound".
"""

from __future__ import annotations

import itertools
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cooplift import budgets
from cooplift.capacity.batched import can_batch
from cooplift.capacity.confidence import lower_bound, min_draws, passes_needed, upper_bound
from cooplift.capacity.scenario import ScenarioFeasibility, auto_workers, select
from cooplift.capacity.search import CapacityResult, Evaluation, _as_evaluation, search_capacity
from cooplift.errors import ConfigError
from cooplift.parallel import default_workers
from cooplift.requirements import Margin

if TYPE_CHECKING:
    from cooplift.scenarios.base import ScenarioBase
    from cooplift.sweeps.executors import Executor

__all__ = [
    "MAX_DRAWS",
    "ScenarioDraw",
    "UncertainCapacity",
    "UncertainEvaluation",
    "UncertainFeasibility",
    "plot_pass_probability",
    "uncertain_capacity",
]

#: Largest ``N`` (draws per mass) accepted (:data:`cooplift.budgets.DLCC_MAX_DRAWS`).
MAX_DRAWS = budgets.DLCC_MAX_DRAWS

#: Name of the margin an uncertain evaluation carries: the ``k_min``-th largest of its
#: draws' binding margins, ``>= 0`` exactly when at least ``k_min`` draws pass (the verdict).
COUNT_MARGIN = "pass_count"

DrawKey = tuple[float, int]

#: Draws run together in one batch of the compiled engine (where the composition allows),
#: per thread: a mass decided early has run fewer than this many draws per thread more than
#: it needed (as an executor keeps two tasks per worker in flight).
BATCH_DRAWS_PER_THREAD = 2


def _key(mass: float) -> float:
    return round(float(mass), 9)


def check_settings(draws: int, confidence: float, pass_probability: float) -> int:
    """Validate ``N``, ``c``, ``p`` (one :class:`ConfigError` naming the option) and return
    ``k_min``, the passes of ``N`` that make a mass feasible."""
    if not (isinstance(draws, int) and 1 <= draws <= MAX_DRAWS):
        raise ConfigError("--uncertain", f"an integer number of draws in [1, {MAX_DRAWS}]", draws)
    if not (
        isinstance(confidence, float | int) and math.isfinite(confidence) and 0.0 < confidence < 1.0
    ):
        raise ConfigError("--confidence", "a confidence level in (0, 1)", confidence)
    if not (
        isinstance(pass_probability, float | int)
        and math.isfinite(pass_probability)
        and 0.0 < pass_probability < 1.0
    ):
        raise ConfigError("--pass-probability", "a probability in (0, 1)", pass_probability)
    k = passes_needed(draws, float(confidence), float(pass_probability))
    if k is None:
        n_min = min_draws(float(confidence), float(pass_probability))
        raise ConfigError(
            "--uncertain",
            f"at least {n_min} draws for a lower bound >= {pass_probability:g} at confidence "
            f"{confidence:g} (with {draws} passes of {draws} it is "
            f"{lower_bound(draws, draws, float(confidence)):.3f})",
            draws,
        )
    return k


@dataclass(frozen=True)
class UncertainEvaluation(Evaluation):
    """The verdict on one mass from ``N`` draws: ``feasible`` is ``lower >= required``.

    Attributes
    ----------
    draws
        The draws run, in index order (``draws[i]`` is draw ``i``): all ``N``, or
        the first ``j + 1`` when draw ``j`` made the mass infeasible whatever
        the rest give (``stopped_early``).
    n_draws
        ``N``, the draws asked for.
    passes
        Passing draws among ``draws``.
    lower, upper
        One-sided Clopper-Pearson bounds at ``confidence`` from ``draws``.
    confidence, required
        ``c`` and ``p``.
    """

    draws: tuple[Evaluation, ...] = ()
    n_draws: int = 0
    passes: int = 0
    lower: float = 0.0
    upper: float = 1.0
    confidence: float = 0.95
    required: float = 0.9

    @property
    def n_run(self) -> int:
        """Draws run at this mass."""
        return len(self.draws)

    @property
    def stopped_early(self) -> bool:
        """True when fewer than ``N`` draws decided the mass (infeasible)."""
        return self.n_run < self.n_draws

    @property
    def estimate(self) -> float:
        """Fraction of the draws run that passed."""
        return self.passes / self.n_run if self.draws else math.nan

    def failures_by_constraint(self) -> dict[str, int]:
        """How often each constraint was the binding one in a failed draw (first violated)."""
        return _counts(d for d in self.draws if not d.feasible)

    def tightest_by_constraint(self) -> dict[str, int]:
        """How often each constraint was the tightest one in a passing draw."""
        return _counts(d for d in self.draws if d.feasible)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, with no wall times (the same seed gives the same bytes)."""
        return {
            "mass_kg": self.mass_kg,
            "feasible": self.feasible,
            "passes": self.passes,
            "draws_run": self.n_run,
            "stopped_early": self.stopped_early,
            "pass_fraction": self.estimate,
            "lower_bound": self.lower,
            "upper_bound": self.upper,
            "failures_by_constraint": self.failures_by_constraint(),
            "tightest_by_constraint": self.tightest_by_constraint(),
            "draws": [
                {
                    "index": i,
                    "feasible": d.feasible,
                    "binding": None if d.binding is None else d.binding.label,
                    "binding_margin": None if d.binding is None else _num(d.binding.value),
                }
                for i, d in enumerate(self.draws)
            ],
        }


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _counts(evs: Iterable[Evaluation]) -> dict[str, int]:
    c = Counter("none" if e.binding is None else e.binding.label for e in evs)
    return dict(sorted(c.items(), key=lambda kv: (-kv[1], kv[0])))


def aggregate(
    mass: float,
    draws: Mapping[int, Evaluation],
    n: int,
    confidence: float,
    required: float,
    k_min: int,
) -> UncertainEvaluation | None:
    """The verdict on ``mass`` from the draws known, or ``None`` while undecided.

    Walks the draws in index order: more than ``n - k_min`` failures among the
    first ``j + 1`` decide *infeasible* (the rest are not needed); otherwise
    all ``n`` draws are needed.
    """
    allowance = n - k_min
    run: list[Evaluation] = []
    fails = 0
    for i in range(n):
        ev = draws.get(i)
        if ev is None:
            return None
        run.append(ev)
        if not ev.feasible:
            fails += 1
            if fails > allowance:
                break
    passes = len(run) - fails
    lo = lower_bound(passes, len(run), confidence)
    hi = upper_bound(passes, len(run), confidence)
    ok = len(run) == n and passes >= k_min
    margin = Margin(COUNT_MARGIN, count_margin(run, n, k_min))
    return UncertainEvaluation(
        mass,
        ok,
        (margin,),
        wall_s=sum(d.wall_s for d in run),
        message=f"{passes} of {len(run)} draws passed",
        draws=tuple(run),
        n_draws=n,
        passes=passes,
        lower=lo,
        upper=hi,
        confidence=confidence,
        required=required,
    )


def _draw_margin(ev: Evaluation) -> float:
    """A draw's binding margin, with the sign of its verdict (>= 0 passes, < 0 fails).

    A draw with no binding constraint, or whose binding margin is NaN, says nothing about
    its distance from the threshold: it counts as ``+inf`` if it passed and ``-inf`` if it
    failed (as the draws not run count as ``+inf``), never as a number near 0."""
    b = ev.binding
    if b is None or math.isnan(b.value):
        return math.inf if ev.feasible else -math.inf
    return max(b.value, 0.0) if ev.feasible else min(b.value, -1e-12)


def count_margin(run: Sequence[Evaluation], n: int, k_min: int) -> float:
    """The ``k_min``-th largest binding margin of the ``n`` draws (the draws not run count as
    ``+inf``): ``>= 0`` exactly when ``k_min`` or more draws pass.

    Each draw's margin is nearly linear in the mass, and so is this order
    statistic between the masses where the draws swap places, so the search's
    margin-guided refinement can predict where it reaches zero.
    """
    vals = sorted((_draw_margin(d) for d in run), reverse=True)
    unknown = n - len(vals)
    j = k_min - 1 - unknown  # index among the known, after the unknown ones (+inf)
    return math.inf if j < 0 else vals[j]


def missing_draws(draws: Mapping[int, Evaluation], n: int, k_min: int) -> list[int]:
    """Draw indices still needed to decide a mass, given the draws known (in index order).

    Known failures, counted in index order, bound the deciding index: once
    they exceed ``n - k_min`` at index ``J``, only unknown draws below ``J``
    can matter.
    """
    allowance = n - k_min
    fails = 0
    out: list[int] = []
    for i in range(n):
        ev = draws.get(i)
        if ev is None:
            out.append(i)
        elif not ev.feasible:
            fails += 1
            if fails > allowance:
                break
    return out


class ScenarioDraw:
    """One closed-loop run of a scenario: ``draw((mass, index))`` is draw ``index`` at
    ``mass`` (picklable, so a worker process or a Dask task can run it)."""

    def __init__(self, base: ScenarioFeasibility) -> None:
        self.base = base

    def __call__(self, item: DrawKey) -> Evaluation:
        mass, index = item
        return self.base.for_draw(index)(mass)

    def many(self, items: Sequence[DrawKey], *, threads: int | None = None) -> list[Evaluation]:
        """``[self(item) for item in items]``, the runs stepped in batches where they can
        (:meth:`ScenarioFeasibility.evaluate_scenarios`)."""
        sc = self.base.scenario
        pairs = [(m, sc.with_draw(i).with_payload(m)) for m, i in items]
        return self.base.evaluate_scenarios(pairs, threads=threads)


class UncertainFeasibility:
    """Feasibility of a mass from ``N`` draws: ``lower bound >= p`` (see the module).

    Parameters
    ----------
    draw
        ``draw((mass, index))`` runs draw ``index`` at ``mass`` and returns an
        :class:`Evaluation` (or a bool); :class:`ScenarioDraw` for a scenario,
        any callable for a synthetic study.  Picklable to run on an executor.
    draws, confidence, pass_probability
        ``N``, ``c`` and ``p``.
    executor
        Where the draws run (:mod:`cooplift.sweeps.executors`; default: this process).
    known_draws
        ``{(mass, index): Evaluation}`` already run (a resumed search).
    on_draw
        Called with ``(mass, index, evaluation)`` as each draw finishes (the journal).
    """

    def __init__(
        self,
        draw: Callable[[DrawKey], Evaluation | bool],
        draws: int,
        confidence: float = 0.95,
        pass_probability: float = 0.9,
        *,
        executor: Executor | None = None,
        known_draws: Mapping[DrawKey, Evaluation] | None = None,
        on_draw: Callable[[float, int, Evaluation], None] | None = None,
    ) -> None:
        self.k_min = check_settings(draws, confidence, pass_probability)
        self.draw = draw
        self.n = draws
        self.confidence = float(confidence)
        self.required = float(pass_probability)
        self.executor = executor
        self.on_draw = on_draw
        self.batch_threads: int | None = None
        """With no executor and a draw that runs many at once (``draw.many``, e.g.
        :class:`ScenarioDraw`): numba threads of the batches it runs (``None``: numba's
        setting).  Set by :func:`uncertain_capacity` when the composition batches."""
        self.batched = False
        """Run the draws through ``draw.many``, :data:`BATCH_DRAWS_PER_THREAD` per thread
        at a time."""
        self.runs = 0
        """Draws run by this object (resumed ones not counted)."""
        self._draws: dict[float, dict[int, Evaluation]] = {}
        for (m, i), ev in (known_draws or {}).items():
            self._draws.setdefault(_key(m), {})[int(i)] = ev

    def run_one(self, mass: float, index: int) -> Evaluation:
        """Run (or recall) one draw in this process."""
        known = self._draws.setdefault(_key(mass), {})
        if index not in known:
            self._store(_key(mass), index, self.draw((_key(mass), index)))
        return known[index]

    def _store(self, key: float, index: int, raw: Any) -> None:
        ev = _as_evaluation(key, raw)
        self.runs += 1
        self._draws[key][index] = ev
        if self.on_draw is not None:
            self.on_draw(key, index, ev)

    def known_evaluations(self) -> list[UncertainEvaluation]:
        """The masses already decided by the known draws (a resumed search)."""
        out = []
        for m, dr in sorted(self._draws.items()):
            ev = aggregate(m, dr, self.n, self.confidence, self.required, self.k_min)
            if ev is not None:
                out.append(ev)
        return out

    def __call__(self, mass_kg: float) -> UncertainEvaluation:
        return self.evaluate([mass_kg])[0]

    def map_masses(
        self, feasible: Callable[[float], Any], masses: Sequence[float]
    ) -> list[UncertainEvaluation]:
        """``map_fn`` for :func:`search_capacity`: the draws of all ``masses`` in one go."""
        return self.evaluate(masses)

    def evaluate(self, masses: Sequence[float]) -> list[UncertainEvaluation]:
        """Run the draws still needed for ``masses`` and return their verdicts."""
        keys = [_key(m) for m in masses]
        for k in keys:
            self._draws.setdefault(k, {})
        while True:
            todo = [(k, i) for k in dict.fromkeys(keys) for i in self._missing(k)]
            if not todo:
                break
            self._run(todo)
        out = []
        for k in keys:
            ev = aggregate(k, self._draws[k], self.n, self.confidence, self.required, self.k_min)
            assert ev is not None  # every needed draw is known now
            out.append(ev)
        return out

    def _missing(self, key: float) -> list[int]:
        return missing_draws(self._draws[key], self.n, self.k_min)

    def _items(self, todo: list[DrawKey]) -> Iterator[DrawKey]:
        for k, i in todo:  # pulled lazily: a mass decided meanwhile needs no more draws
            if i in self._missing(k):
                yield (k, i)

    def _run(self, todo: list[DrawKey]) -> None:
        fn = self.draw
        many = getattr(fn, "many", None)
        if self.executor is None and self.batched and many is not None:
            items = self._items(todo)
            # (pulled a batch at a time: a mass decided meanwhile needs no more draws)
            size = BATCH_DRAWS_PER_THREAD * (self.batch_threads or default_workers())
            while chunk := list(itertools.islice(items, size)):
                for (k, i), ev in zip(chunk, many(chunk, threads=self.batch_threads), strict=True):
                    self._store(k, i, ev)
            return
        if self.executor is None:
            pairs: Iterable[tuple[DrawKey, Any]] = ((it, fn(it)) for it in self._items(todo))
        else:
            pairs = self.executor.imap_unordered(fn, self._items(todo))
        for (k, i), ev in pairs:
            if isinstance(ev, BaseException):
                raise ev
            self._store(k, i, ev)


@dataclass
class UncertainCapacity:
    """Outcome of a capacity search with a confidence bound.

    Attributes
    ----------
    search
        The search's :class:`CapacityResult` (its evaluations are
        :class:`UncertainEvaluation`).
    draws, confidence, pass_probability
        ``N``, ``c``, ``p``.
    passes_needed
        ``k_min``: the passes of ``N`` that make a mass feasible.
    sources
        The random draws the scenario switches on.
    runs
        Closed-loop runs made (resumed ones not counted).
    """

    search: CapacityResult
    draws: int
    confidence: float
    pass_probability: float
    passes_needed: int
    sources: tuple[str, ...] = ()
    runs: int = 0
    wall_s: float = 0.0
    evaluations: list[UncertainEvaluation] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.evaluations = [
            e for e in self.search.evaluations if isinstance(e, UncertainEvaluation)
        ]

    def _at(self, mass: float | None) -> UncertainEvaluation | None:
        if mass is None:
            return None
        return next((e for e in self.evaluations if _key(e.mass_kg) == _key(mass)), None)

    @property
    def capacity_kg(self) -> float | None:
        """Heaviest mass with ``lower bound >= p`` (``None``: none)."""
        return self.search.capacity_kg

    @property
    def at_capacity(self) -> UncertainEvaluation | None:
        return self._at(self.capacity_kg)

    @property
    def above(self) -> UncertainEvaluation | None:
        """The lightest mass found failing above the capacity (the lightest one if none passes)."""
        return self._at(self.search.upper_kg)

    @property
    def binding_counts(self) -> dict[str, int]:
        """How often each constraint bound the failed draws just above the capacity."""
        ab = self.above
        return {} if ab is None else ab.failures_by_constraint()

    @property
    def binding_constraint(self) -> str:
        """The constraint that bound most failed draws just above the capacity (``"none"``)."""
        counts = self.binding_counts
        return next(iter(counts)) if counts else "none"

    def notes(self) -> list[str]:
        """The notes of the search, in terms of the pass probability."""
        out = []
        for n in self.search.notes():
            out.append(n.replace("fails (pass_count)", "fails the bound"))
        return out

    def summary(self) -> dict[str, Any]:
        """The dlcc.json entry."""
        cap, ab = self.at_capacity, self.above
        return {
            "capacity_kg": self.capacity_kg,
            "lower_bound_at_capacity": None if cap is None else cap.lower,
            "passes_at_capacity": None if cap is None else cap.passes,
            "draws": self.draws,
            "confidence": self.confidence,
            "pass_probability": self.pass_probability,
            "binding_constraint": self.binding_constraint,
            "binding_counts": self.binding_counts,
            "upper_kg": self.search.upper_kg,
            "lower_bound_above": None if ab is None else ab.lower,
        }

    def to_dict(self) -> dict[str, Any]:
        """The full record (deterministic: no wall times)."""
        s = self.search
        cap = self.at_capacity
        return {
            **self.summary(),
            "passes_needed": self.passes_needed,
            "random_sources": list(self.sources),
            "failures_at_capacity": None if cap is None else cap.failures_by_constraint(),
            "tightest_at_capacity": None if cap is None else cap.tightest_by_constraint(),
            "tolerance_kg": s.tol,
            "bounded": s.bounded,
            "monotone": s.monotone,
            "feasible_intervals_kg": [list(iv) for iv in s.intervals],
            "scan_upper_kg": s.scan_upper_kg,
            "notes": self.notes(),
            "masses": len(self.evaluations),
            "evaluations": [e.to_dict() for e in self.evaluations],
        }


def uncertain_capacity(
    scenario: ScenarioBase,
    *,
    draws: int,
    confidence: float = 0.95,
    pass_probability: float = 0.9,
    controller: str | None = None,
    policy: str | None = None,
    error_bound: float | None = None,
    error_after: float | None = None,
    start: float | None = None,
    step: float | None = None,
    tol: float = 0.01,
    max_mass: float | None = None,
    workers: int | None = 1,
    executor: Executor | None = None,
    executor_for: Callable[[int], Executor] | None = None,
    batch: int = 1,
    guided: bool = True,
    known_draws: Mapping[DrawKey, Evaluation] | None = None,
    on_draw: Callable[[float, int, Evaluation], None] | None = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
) -> UncertainCapacity:
    """The heaviest payload whose pass probability has a lower bound >= ``pass_probability``.

    Parameters
    ----------
    scenario
        Any scenario with random draws switched on.
    draws, confidence, pass_probability
        ``N`` draws per mass, the confidence ``c`` of the one-sided lower bound
        and the required pass probability ``p``.
    controller, policy, error_bound, error_after, start, step, tol, max_mass
        As for :func:`~cooplift.capacity.scenario.scenario_capacity`.
    workers
        More than 1 (or ``None``) where the composition batches
        (:func:`~cooplift.capacity.batched.can_batch`): numba threads of this
        process that step :data:`BATCH_DRAWS_PER_THREAD` draws per thread at a
        time (``None``: every core).  Otherwise local processes for the draws;
        ``None``: run draw 0 at ``start`` here and use all cores when ``N``
        such runs take longer than :data:`~cooplift.capacity.scenario.AUTO_POOL_RUN_S`.
        Ignored with ``executor``.  The answer is the same with any of them.
    executor
        An executor of :mod:`cooplift.sweeps.executors` (e.g. Dask); not closed here.
    executor_for
        ``executor_for(k)``: an executor of ``k`` local workers, used (and closed)
        when ``workers`` asks for more than one, e.g.
        :func:`cooplift.sweeps.executors.make_executor` (the capacity layer does not
        import the sweeps').
    batch
        Masses per round of the search (their draws run together); 1 bisects,
        which needs the fewest runs when ``N`` already fills the workers.
    guided
        Margin-guided refinement on ``P_L - p`` (see :func:`search_capacity`).
    known_draws, on_draw
        Draws already run / a callback per finished draw (the journal).
    on_evaluation
        Called with each mass's :class:`UncertainEvaluation`.
    """
    t0 = time.perf_counter()
    sc = select(scenario, controller, policy)
    if start is None:
        start = sc.payload_kg
    if step is None:
        step = sc.payload_kg if sc.payload_kg > 0 else 1.0
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ConfigError("--workers", "an integer >= 1", workers)
    sources = sc.random_sources()
    if not sources:
        raise ConfigError(
            "--uncertain",
            "a scenario with random draws switched on (e.g. [uncertainty] gamma0 > 0 for an "
            f"arm); {sc.name or sc.kind!r} has none, so its {draws} draws would all be the "
            "same run",
            draws,
        )
    base = ScenarioFeasibility(sc, error_bound, error_after=error_after)
    feas = UncertainFeasibility(
        ScenarioDraw(base),
        draws,
        confidence,
        pass_probability,
        known_draws=known_draws,
        on_draw=on_draw,
    )
    if not (math.isfinite(start) and start >= 0):
        raise ConfigError("start", "a finite number >= 0 (kg)", start)
    own = None
    if executor is None and workers != 1 and can_batch(sc):
        # the draws step together in batches on `workers` threads of this process
        # (every core when not given): nothing to start, the same answer (one worker:
        # one draw at a time, as before, so a mass decided early runs no draw it need not)
        feas.batched = True
        feas.batch_threads = workers
    elif executor is None:
        if workers is None and executor_for is None:
            workers = 1  # no way to start workers: in this process, whatever a run costs
        elif workers is None:  # probe: one draw at the first mass, kept for the search
            run_s = feas.run_one(start, 0).wall_s
            workers = auto_workers(run_s * draws)  # N such runs per mass
        if workers > 1:
            if executor_for is None:
                raise ConfigError(
                    "workers",
                    "1, or an executor_for (e.g. cooplift.sweeps.executors.make_executor) "
                    "to run the draws on several workers",
                    workers,
                )
            own = executor = executor_for(workers)
    feas.executor = executor
    try:
        result = search_capacity(
            feas,
            start=start,
            step=step,
            tol=tol,
            max_mass=max_mass,
            batch=batch,
            map_fn=feas.map_masses,
            on_evaluation=on_evaluation,
            guided=guided,
            known=feas.known_evaluations(),
        )
    finally:
        if own is not None:
            own.close()
    return UncertainCapacity(
        result,
        draws,
        feas.confidence,
        feas.required,
        feas.k_min,
        sources,
        runs=feas.runs,
        wall_s=time.perf_counter() - t0,
    )


def plot_pass_probability(result: UncertainCapacity, path: Path, *, title: str = "") -> Path:
    """Write ``path`` (PNG): the pass fraction at every mass with its Clopper-Pearson band.

    The band runs from the one-sided lower to the one-sided upper bound at
    ``c`` (together a two-sided ``2c - 1`` interval) over the masses with all ``N``
    draws; masses stopped early (fewer draws) are hollow, with their bounds as bars.
    The required ``p`` and the capacity are marked.
    """
    import numpy as np

    from cooplift.sim.plots import new_figure, save_figure

    evs = sorted(result.evaluations, key=lambda e: e.mass_kg)
    m = np.array([e.mass_kg for e in evs])
    fig, axes = new_figure(size=(9, 5))
    ax = axes[0, 0]
    if evs:
        lo = np.array([e.lower for e in evs])
        hi = np.array([e.upper for e in evs])
        est = np.array([e.estimate for e in evs])
        c = result.confidence
        full = np.array([not e.stopped_early for e in evs])
        ax.fill_between(
            m[full],
            lo[full],
            hi[full],
            color="C0",
            alpha=0.2,
            label=f"one-sided bounds at {c:g} (two-sided {2 * c - 1:g})",
        )
        ax.plot(m[full], lo[full], "-", color="C0", lw=0.8)
        ax.plot(m[full], est[full], "o", color="C0", ms=4, label=f"pass fraction of {result.draws}")
        if (~full).any():
            part = ~full
            ax.errorbar(
                m[part],
                est[part],
                yerr=[est[part] - lo[part], hi[part] - est[part]],
                fmt="o",
                mfc="none",
                color="C0",
                ms=4,
                lw=0.8,
                capsize=2,
                label="stopped early: fewer draws, their bounds",
            )
    ax.axhline(
        result.pass_probability,
        color="k",
        ls="--",
        lw=0.9,
        label=f"required p = {result.pass_probability:g}",
    )
    if result.capacity_kg is not None:
        ax.axvline(
            result.capacity_kg,
            color="black",
            ls="-.",
            lw=1.2,
            label=f"capacity {result.capacity_kg:.3f} kg",
        )
    ax.set_xlabel("payload mass [kg]")
    ax.set_ylabel("pass probability")
    ax.set_ylim(-0.03, 1.03)
    sub = f"N = {result.draws} draws per mass, binding: {result.binding_constraint}"
    ax.set_title(f"{title}\n{sub}" if title else sub, fontsize=10)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return save_figure(fig, Path(path))
