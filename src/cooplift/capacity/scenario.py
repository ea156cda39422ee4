"""DLCC of a scenario: the search of :mod:`cooplift.capacity.search` on closed-loop runs.

Everything goes through the :class:`~cooplift.scenarios.base.ScenarioBase`
API (``with_payload``, ``with_controller``, ``run``), so it works for every
scenario kind.  Policies (independent / cooperative load sharing) are found
generically: a kind that has them declares ``policy_types`` (or a ``policy``
field whose type is a ``Literal``) and optionally ``with_policy(name)``; for
kinds that do not (yet), the scenario class's ``policy_overrides`` lists the
dotted-path overrides that select each policy.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
import typing
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from cooplift import _arguments as check
from cooplift.budgets import workers_from
from cooplift.capacity.batched import can_batch
from cooplift.capacity.search import CapacityResult, Evaluation, check_search, search_capacity
from cooplift.errors import ConfigError, InfeasibleLoadError
from cooplift.requirements import Constraint, Margin, judge
from cooplift.sim.result import ExitStatus, SimulationResult

if typing.TYPE_CHECKING:
    from cooplift.scenarios.base import ScenarioBase

__all__ = [
    "ScenarioFeasibility",
    "check_requirement_options",
    "compare_capacity",
    "controller_names",
    "current_policy",
    "policy_types",
    "resolve_search",
    "scenario_capacity",
    "select",
]

#: ``workers=None``: use a process pool only when one closed-loop run takes longer
#: than this [s]; below it, starting the spawn workers costs more than it saves.
AUTO_POOL_RUN_S = 1.0


# ------------------------------------------------------------------ policies
def _registered(scenario: ScenarioBase) -> dict[str, dict[str, Any]] | None:
    cls = type(scenario)
    if getattr(cls, "policy_types", None) or callable(getattr(scenario, "with_policy", None)):
        return None  # the kind knows its policies
    return dict(cls.policy_overrides) or None


def _get(doc: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(doc, dict) or part not in doc:
            return None
        doc = doc[part]
    return doc


def policy_types(scenario: ScenarioBase) -> tuple[str, ...]:
    """Load-sharing policies a scenario can switch between (empty if it has none)."""
    cls = type(scenario)
    declared = getattr(cls, "policy_types", None)
    if declared:
        return tuple(declared)
    reg = _registered(scenario)
    if reg:
        return tuple(reg)
    f = cls.model_fields.get("policy")
    if f is not None:
        args = typing.get_args(f.annotation)
        if args and all(isinstance(a, str) for a in args):
            return tuple(args)
    return ()


def current_policy(scenario: ScenarioBase) -> str:
    """The policy a scenario uses: its ``policy`` field, else its run metadata's ``policy``."""
    p = getattr(scenario, "policy", None)
    if isinstance(p, str):
        return p
    reg = _registered(scenario)
    if reg:
        doc = scenario.model_dump(mode="json")
        for name, over in reg.items():
            if all(_get(doc, k) == v for k, v in over.items()):
                return name
    try:
        return str(scenario.prepare().metadata.get("policy", "single"))
    except ConfigError:
        return "single"


def _with_policy(scenario: ScenarioBase, policy: str) -> ScenarioBase:
    fn = getattr(scenario, "with_policy", None)
    if callable(fn):
        return fn(policy)
    from cooplift.scenarios.base import with_overrides

    reg = _registered(scenario)
    if reg:
        return with_overrides(scenario, reg[policy])
    return with_overrides(scenario, {"policy": policy})


def select(
    scenario: ScenarioBase, controller: str | None = None, policy: str | None = None
) -> ScenarioBase:
    """A copy of ``scenario`` using ``controller`` and ``policy`` (None: keep)."""
    check.scenario("scenario", scenario)
    check.text("controller", controller, optional=True)
    check.text("policy", policy, optional=True)
    sc = scenario
    if controller is not None:
        names = controller_names(sc)
        if controller not in names:
            raise ConfigError("--controller", " or ".join(names), controller)
        sc = sc.with_controller(controller)
    if policy is not None:
        kinds = policy_types(sc)
        if kinds:
            if policy not in kinds:
                raise ConfigError("--policy", " or ".join(kinds), policy)
            sc = _with_policy(sc, policy)
        elif policy != current_policy(sc):
            raise ConfigError(
                "--policy", f"{current_policy(sc)!r} (this scenario has no other policy)", policy
            )
    return sc


def controller_names(scenario: ScenarioBase) -> tuple[str, ...]:
    """The built-in controllers of the kind, and the scenario's own if it is a plugin."""
    names = tuple(scenario.controller_types)
    own = getattr(getattr(scenario, "controller", None), "type", None)
    if isinstance(own, str) and own not in names:
        names = (own, *names)
    return names


# --------------------------------------------------------------- feasibility
def check_requirement_options(error_bound: Any = None, error_after: Any = None) -> None:
    """Refuse an ``--error-bound`` that is not a positive length or an ``--error-after`` < 0."""
    for name, v, ok, what in (
        ("--error-bound", error_bound, lambda x: x > 0, "a positive number of metres"),
        ("--error-after", error_after, lambda x: x >= 0, "a time >= 0 s"),
    ):
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise TypeError(f"{name}: expected a number, got {type(v).__name__}")
        if not (math.isfinite(v) and ok(v)):
            raise ConfigError(name, what, v)


def resolve_search(
    scenario: ScenarioBase,
    *,
    start: float | None = None,
    step: float | None = None,
    tol: float = 0.01,
    max_mass: float | None = None,
    names: dict[str, str] | None = None,
) -> tuple[float, float]:
    """``(start, step)`` of a search on ``scenario``, every setting checked (nothing is run).

    ``start`` defaults to the scenario's payload and ``step`` to it too (1 kg
    when that is zero); :func:`~cooplift.capacity.search.check_search` checks
    them, ``tol`` and ``max_mass`` and the size of the coarse grid.  The first
    payload must be one the scenario accepts.
    """
    given = tuple(
        k for k, v in (("start", start), ("step", step), ("max_mass", max_mass)) if v is not None
    )
    payload = float(scenario.payload_kg)
    if start is None:
        start = payload
    if step is None:
        step = payload if payload > 0 else 1.0
    start, step, _, _ = check_search(start, step, tol, max_mass, names=names, given=given)
    if "start" in given:
        try:
            scenario.with_payload(start)
        except (ConfigError, ValueError) as err:  # pydantic's ValidationError included
            label = (names or {}).get("start", "start")
            raise ConfigError(
                label, f"a payload this scenario accepts ({_first_line(err)})", start
            ) from None
    return start, step


def _first_line(err: BaseException) -> str:
    from pydantic import ValidationError

    if isinstance(err, ValidationError) and err.errors():
        e = err.errors()[0]
        return f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}"
    return str(err).splitlines()[0] if str(err) else type(err).__name__


class ScenarioFeasibility:
    """Feasibility of a scenario at a payload mass: run it and check C1-C3.

    Picklable (it carries the scenario object, whose class a worker imports by
    name), so a process pool can evaluate several masses at once.  A worker returns an
    :class:`Evaluation` (margins only), never the time series.

    Parameters
    ----------
    scenario
        The scenario, with its controller and policy already chosen.
    error_bound
        E_max [m]; default: the scenario's ``requirements.error_bound`` (by kind, models.md §8).
    constraints
        Override the requirements' C1 (per actuator), C2 (per task group), C3 set.
    error_after
        C2 applies from this time on [s]; default: ``requirements.error_after``.
    """

    def __init__(
        self,
        scenario: ScenarioBase,
        error_bound: float | None = None,
        constraints: Sequence[Constraint] | None = None,
        *,
        error_after: float | None = None,
    ) -> None:
        check.scenario("scenario", scenario)
        self.kind = scenario.kind
        check_requirement_options(error_bound, error_after)
        over: dict[str, float] = {}
        if error_bound is not None:
            over["error_bound"] = float(error_bound)
        if error_after is not None:
            over["error_after"] = float(error_after)
        #: The scenario's ``[requirements]`` (kind defaults, CLI overrides): the same
        #: definition of *pass* as a run's verdict and a sweep row's.
        self.requirements = scenario.resolved_requirements(**over)
        self.error_bound = self.requirements.error_bound
        self.error_after = self.requirements.error_after
        self.constraints = None if constraints is None else tuple(constraints)
        # the scenario object itself travels to the workers (pickled with a reference to
        # its class), so a worker rebuilds exactly its components, a user's subclass
        # or plugin controller included, never a built-in re-parsed from its document
        self.scenario = scenario
        self.payload_fields = payload_fields(scenario)
        #: Numba threads of :meth:`map`'s batches (``None``: numba's setting).
        self.threads: int | None = None

    def for_draw(self, index: int) -> ScenarioFeasibility:
        """The same requirements on draw ``index`` of the scenario's random draws
        (:meth:`~cooplift.scenarios.base.ScenarioBase.with_draw`)."""
        other = copy.copy(self)
        other.scenario = self.scenario.with_draw(index)
        return other

    def __call__(self, mass_kg: float) -> Evaluation:
        t0 = time.perf_counter()
        sc = self.scenario.with_payload(mass_kg)
        try:
            outcome: SimulationResult | Exception = sc.run()
        except (InfeasibleLoadError, ConfigError) as err:
            outcome = err
        return self.evaluation(mass_kg, outcome, time.perf_counter() - t0)

    def map(self, feasible: Callable[[float], Any], masses: Sequence[float]) -> list[Evaluation]:
        """``map_fn`` of :func:`search_capacity`: the masses of a round in one batch.

        ``feasible`` is this object (the search passes it); the runs go through
        :func:`~cooplift.capacity.batched.run_scenarios` on :attr:`threads`
        numba threads, and each :class:`Evaluation` is the one ``self(mass)`` gives.
        """
        return self.evaluate_scenarios(
            [(m, self.scenario.with_payload(m)) for m in masses], threads=self.threads
        )

    def evaluate_scenarios(
        self, items: Sequence[tuple[float, ScenarioBase]], *, threads: int | None = None
    ) -> list[Evaluation]:
        """The :class:`Evaluation` of each ``(mass, scenario)``, the runs batched where they can.

        Each equals ``self(mass)`` of a feasibility whose scenario is that one
        (:func:`~cooplift.capacity.batched.run_scenarios` gives every run the
        result of its own ``run()``); ``wall_s`` is each run's share of the batch.
        """
        from cooplift.capacity.batched import run_scenarios

        if not items:
            return []
        t0 = time.perf_counter()
        evs = run_scenarios(  # each result judged as it comes (its series dropped)
            [sc for _, sc in items],
            threads=threads,
            then=lambda k, outcome: self.evaluation(items[k][0], outcome, 0.0),
        )
        share = (time.perf_counter() - t0) / len(items)
        return [dataclasses.replace(e, wall_s=share) for e in evs]

    def evaluation(
        self, mass_kg: float, outcome: SimulationResult | Exception, wall_s: float
    ) -> Evaluation:
        """The :class:`Evaluation` of a run at ``mass_kg`` that gave ``outcome``.

        ``outcome`` is the run's result or what its ``run()`` raised: a payload
        the actuators cannot hold is a failed evaluation (``static_hold``),
        another exception is raised again.
        """
        if isinstance(outcome, InfeasibleLoadError):
            return _static_failure(mass_kg, str(outcome), wall_s)
        if isinstance(outcome, ConfigError) and outcome.field in self.payload_fields:
            return _static_failure(mass_kg, str(outcome), wall_s)  # cannot hold it at rest
        if isinstance(outcome, BaseException):
            raise outcome
        res = outcome
        if res.status is ExitStatus.INTERRUPTED:
            raise KeyboardInterrupt
        if self.constraints is None:
            verdict, margins = judge(res, self.requirements)
            ok = verdict.passed
        else:
            margins = tuple(c.margin(res) for c in self.constraints)
            ok = not any(m.violated for m in margins)
        return Evaluation(mass_kg, ok, margins, wall_s=wall_s, message=res.message)


def _leaves(doc: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(doc, dict):
        out: dict[str, Any] = {}
        for k, v in doc.items():
            out.update(_leaves(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: doc}


def payload_fields(scenario: ScenarioBase) -> frozenset[str]:
    """Dotted paths that ``with_payload`` changes (``payload.mass``, ``object.mass``, ...).

    A :class:`ConfigError` naming one of them while a scenario is built means
    the actuators cannot hold that payload at rest: an infeasible mass, not a
    configuration mistake.
    """
    a = _leaves(scenario.with_payload(1.0).model_dump(mode="json"))
    b = _leaves(scenario.with_payload(2.0).model_dump(mode="json"))
    return frozenset(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))


def _static_failure(mass: float, message: str, wall_s: float) -> Evaluation:
    m = Margin("static_hold", -1.0, 0.0, 0.0)
    return Evaluation(mass, False, (m,), wall_s=wall_s, message=message)


# -------------------------------------------------------------------- search
def scenario_capacity(
    scenario: ScenarioBase,
    *,
    controller: str | None = None,
    policy: str | None = None,
    error_bound: float | None = None,
    error_after: float | None = None,
    start: float | None = None,
    step: float | None = None,
    tol: float = 0.01,
    max_mass: float | None = None,
    workers: int | None = 1,
    pool: Any = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    guided: bool = True,
    known: Iterable[Evaluation] = (),
) -> CapacityResult:
    """DLCC of one scenario with one controller and policy.

    Parameters
    ----------
    scenario
        Any scenario; its ``payload`` is replaced at each evaluation.
    controller, policy
        Choose them (default: the scenario's own).
    error_bound
        E_max [m] (default: the scenario's requirements; 0.04 for arms, 0.1 for
        quadrotor teams).
    error_after
        Apply E_max from this time on [s] (default: the scenario's requirements).
    start, step, tol
        m0, Δm and δ of models.md §8 [kg].  ``start`` and ``step`` default to the
        scenario's own payload (``step``: 1 kg if that is zero).
    max_mass
        Upper end of the coarse scan [kg]; default twice the first failing mass
        (see :func:`~cooplift.capacity.search.search_capacity`).
    workers
        Parallel simulations per round: one batch of the compiled engine on
        ``workers`` threads where the composition allows
        (:func:`~cooplift.capacity.batched.can_batch`), else a spawn-safe
        process pool (unless ``pool`` is given); the same masses and answers
        either way.  ``None``: run ``start`` in this process
        first and use all cores only if that run took longer than
        :data:`AUTO_POOL_RUN_S`.
    pool
        An existing :class:`concurrent.futures.Executor` to evaluate on.
    on_evaluation
        Progress callback, called with each :class:`Evaluation`.
    guided
        Margin-guided stepping and refinement (see :func:`search_capacity`).
    known
        Evaluations of this very search made earlier (a resumed search, see
        :mod:`cooplift.capacity.journal`): not run again.
    """
    check.scenario("scenario", scenario)
    sc = select(scenario, controller, policy)
    start, step = resolve_search(sc, start=start, step=step, tol=tol, max_mass=max_mass)
    if workers is not None:
        workers = workers_from("workers", workers)
    feas = ScenarioFeasibility(sc, error_bound, error_after=error_after)
    known = list(known)
    if workers is None:  # probe: is a run long enough for a pool to pay off?
        probe = next((e for e in known if round(e.mass_kg, 9) == round(start, 9)), None)
        if probe is None:
            probe = feas(start)
            known.append(probe)
            if on_evaluation is not None:
                on_evaluation(probe)
        workers = auto_workers(probe.wall_s) if pool is None else _pool_size(pool)
    kwargs: dict[str, Any] = dict(
        start=start,
        step=step,
        tol=tol,
        max_mass=max_mass,
        on_evaluation=on_evaluation,
        guided=guided,
        known=known,
    )
    if pool is None and workers > 1 and can_batch(sc):
        # a round's masses step together on `workers` threads: the same masses and
        # evaluations as on a pool of `workers` processes, without starting them
        feas.threads = workers
        result = search_capacity(feas, batch=workers, map_fn=feas.map, **kwargs)
    elif pool is None and workers > 1:
        from cooplift.parallel import spawn_pool

        with spawn_pool(workers) as own:
            result = search_capacity(feas, batch=workers, map_fn=own.map, **kwargs)
    elif pool is not None and workers > 1:
        result = search_capacity(feas, batch=workers, map_fn=pool.map, **kwargs)
    else:
        result = search_capacity(feas, **kwargs)
    result.wall_s += sum(e.wall_s for e in known)  # the probe run
    return result


def auto_workers(run_s: float) -> int:
    """Workers for runs of ``run_s`` seconds: all cores if a run is long, else 1."""
    from cooplift.parallel import default_workers

    return default_workers() if run_s > AUTO_POOL_RUN_S else 1


def _pool_size(pool: Any) -> int:
    return int(getattr(pool, "_max_workers", 1) or 1)


#: Keyword arguments :func:`compare_capacity` passes on to :func:`scenario_capacity`.
_SEARCH_KEYS = frozenset(
    {"error_bound", "error_after", "start", "step", "tol", "max_mass", "guided"}
)


def compare_capacity(
    scenario: ScenarioBase,
    *,
    controllers: Sequence[str] | None = None,
    policies: Sequence[str] | None = None,
    workers: int | None = 1,
    on_start: Callable[[str, str], None] | None = None,
    on_evaluation: Callable[[Evaluation], None] | None = None,
    known_for: Callable[[str, str, ScenarioBase], Iterable[Evaluation]] | None = None,
    **search: Any,
) -> dict[str, dict[str, CapacityResult]]:
    """DLCC for every controller and policy of a scenario.

    Returns ``{controller: {policy: CapacityResult}}``.  The policy key is the
    policy actually used (for a kind without a policy switch, the policy
    recorded in its run metadata, e.g. ``"single"`` or ``"decentralised"``).
    ``workers=None`` times one run of ``scenario`` and uses all cores only if
    it took longer than :data:`AUTO_POOL_RUN_S`.  ``known_for(controller,
    policy, scenario)`` gives the evaluations already made for one search (a
    resumed comparison).  Remaining keyword arguments go to
    :func:`scenario_capacity`.
    """
    check.scenario("scenario", scenario)
    if workers is not None:
        workers = workers_from("workers", workers)
    unknown = set(search) - _SEARCH_KEYS
    if unknown:
        raise TypeError(f"compare_capacity: unexpected keyword argument {sorted(unknown)[0]!r}")
    resolve_search(
        scenario, **{k: search[k] for k in ("start", "step", "tol", "max_mass") if k in search}
    )
    check_requirement_options(search.get("error_bound"), search.get("error_after"))
    ctrls = list(controllers) if controllers else list(controller_names(scenario))
    for c in ctrls:
        if c not in controller_names(scenario):
            raise ConfigError("controllers", " or ".join(controller_names(scenario)), c)
    out: dict[str, dict[str, CapacityResult]] = {}
    if workers is None:  # one probe run of the scenario decides for every search
        t0 = time.perf_counter()
        scenario.run()
        workers = auto_workers(time.perf_counter() - t0)

    def body(pool: Any) -> None:
        for c in ctrls:
            base = select(scenario, c, None)
            pols: list[str | None] = list(policies) if policies else list(policy_types(base))
            for p in pols or [None]:
                sc = select(base, None, p)
                name = p if p is not None else current_policy(sc)
                if on_start is not None:
                    on_start(c, name)
                prior = known_for(c, name, sc) if known_for is not None else ()
                out.setdefault(c, {})[name] = scenario_capacity(
                    sc,
                    workers=workers,
                    pool=pool,
                    on_evaluation=on_evaluation,
                    known=prior,
                    **search,
                )

    if workers > 1 and not can_batch(scenario):
        from cooplift.parallel import spawn_pool

        with spawn_pool(workers) as pool:
            body(pool)
    else:  # (each search batches its rounds, or starts a pool of its own if it cannot)
        body(None)
    return out
