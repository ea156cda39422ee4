"""Sweep files (TOML, validated by pydantic) and the seeded case generator.

A sweep file names a base scenario, fixed overrides and one or more axes,
each a dotted path into the scenario with its values::

    name = "arm-robustness"
    scenario = "single-arm-line"     # a built-in name or a path relative to this file
    sampling = "grid"                # or "random" (then `samples = N`)
    seed = 0                         # seed of the random sampling
    error_bound = 0.04               # E_max [m] of the pass criterion (default by kind)

    [overrides]                      # applied to every case
    sim.t_final = 2.0
    uncertainty.gamma0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]

    [[axes]]
    path = "payload.mass"
    values = [1.0, 3.0, 5.0]         # or: low = 1.0, high = 5.0, count = 5 (grid)
                                     #     low/high alone: uniform draws (random)
    [[axes]]
    path = "uncertainty.seed"
    seeds = 8                        # the integers 0 .. 7

    [[axes]]                         # a table value sets several keys of one table at once
    path = "controller"
    values = [{ type = "robust_sdre", policy = "overall" }, { type = "miss" }]

Grid sampling takes the Cartesian product (first axis outermost); random
sampling draws ``samples`` distinct cases with ``numpy.random.default_rng(seed)``.
Each case is the fully resolved scenario document; its *case key* is the
SHA-256 of its canonical JSON (with the error bound and ``error_after``), so two cases never
share a row of the results store and a re-run finds the finished ones.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationError, model_validator

from cooplift import _arguments
from cooplift.budgets import MAX_AXIS_COUNT, MAX_AXIS_SEEDS, MAX_CASES
from cooplift.errors import ConfigError, InfeasibleLoadError, UnreachablePoseError
from cooplift.scenarios.base import (
    ScenarioBase,
    Strict,
    builtin_path,
    parse_scenario,
    read_toml,
    scenario_class,
    validation_to_config_error,
    with_overrides,
)

__all__ = [
    "MAX_CASES",
    "Axis",
    "Case",
    "FieldError",
    "SweepPlan",
    "SweepSpec",
    "build_case",
    "canonical_json",
    "case_key",
    "check_cases",
    "expand_params",
    "load_spec",
    "plan_scenario",
    "plan_sweep",
]

# MAX_CASES: most cases one sweep may plan (cooplift.budgets, the one table of limits).
# Planning keeps every case key and the store holds the whole plan, so a larger study
# is split into several sweeps (several files; ``cooplift sweep report`` reads each).


class FieldError(ValueError):
    """A check across fields that names the one at fault (``field_path`` inside its table).

    :func:`~cooplift.scenarios.base.validation_to_config_error` appends the path
    to the table's own, so the one-line error says ``axes[1].path``.
    """

    def __init__(self, field_path: tuple[str | int, ...], expected: str, got: Any = ...) -> None:
        super().__init__(expected)
        self.field_path = field_path
        self.got = got


class Axis(Strict):
    """``[[axes]]``: one swept field; exactly one of ``values``, ``low``/``high``, ``seeds``."""

    path: str = Field(
        pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$",
        description="Dotted path into the scenario, e.g. payload.mass, uncertainty.seed.",
    )
    values: list[Any] | None = Field(
        None, min_length=1, max_length=MAX_CASES, description="Explicit values."
    )
    low: float | None = Field(None, description="Lower end of a numeric range.")
    high: float | None = Field(None, description="Upper end of a numeric range.")
    count: int | None = Field(
        None, ge=1, le=MAX_AXIS_COUNT, description="Grid points in [low, high]."
    )
    seeds: int | None = Field(
        None, ge=1, le=MAX_AXIS_SEEDS, description="The integers 0 .. seeds-1."
    )

    @model_validator(mode="after")
    def _one_kind(self):
        given = [self.values is not None, self.low is not None or self.high is not None]
        given.append(self.seeds is not None)
        if sum(given) != 1:
            raise ValueError("exactly one of values, low/high, seeds")
        if (self.low is None) != (self.high is None):
            missing = "low" if self.low is None else "high"
            raise FieldError((missing,), "a value (low and high go together)")
        if self.low is not None and self.high is not None and not self.high >= self.low:
            raise FieldError(("high",), f"a number >= low ({self.low})", self.high)
        if self.count is not None and self.low is None:
            raise FieldError(("count",), "no count without low/high", self.count)
        if self.values is not None:
            seen: set[str] = set()
            for j, v in enumerate(self.values):
                c = canonical_json(v)
                if c in seen:
                    raise FieldError(("values", j), "a value not given before in values", v)
                seen.add(c)
        return self

    def size(self) -> int:
        """Number of grid values of this axis (without building them)."""
        if self.values is not None:
            return len(self.values)
        if self.seeds is not None:
            return self.seeds
        if self.count == 1 or self.low == self.high:
            return 1
        return int(self.count or 1)

    def grid_values(self) -> list[Any]:
        """The values of this axis on a grid."""
        if self.values is not None:
            return list(self.values)
        if self.seeds is not None:
            return list(range(self.seeds))
        assert self.low is not None and self.high is not None and self.count is not None
        if self.count == 1 or self.low == self.high:
            return [float(self.low)]
        return [float(v) for v in np.linspace(self.low, self.high, self.count)]

    def draw(self, rng: np.random.Generator) -> Any:
        """One random value of this axis."""
        if self.values is not None:
            return self.values[int(rng.integers(len(self.values)))]
        if self.seeds is not None:
            return int(rng.integers(self.seeds))
        assert self.low is not None and self.high is not None
        return float(rng.uniform(self.low, self.high))


class SweepSpec(Strict):
    """A Monte Carlo or grid study over one base scenario."""

    name: str = Field("", description="Short name of the study.")
    description: str = Field("", description="One or two sentences for humans.")
    scenario: str = Field(
        min_length=1,
        max_length=4096,
        description="Built-in scenario name or TOML path (relative to the file).",
    )
    sampling: Literal["grid", "random"] = Field("grid", description="grid or random.")
    samples: int | None = Field(
        None, ge=1, le=MAX_CASES, description=f"Random: number of cases (at most {MAX_CASES:,})."
    )
    seed: int = Field(0, ge=0, description="Seed of the random sampling.")
    error_bound: float | None = Field(
        None,
        gt=0,
        description="E_max of the pass criterion [m]; default: the scenario's [requirements].",
    )
    error_after: float | None = Field(
        None,
        ge=0,
        description="Apply E_max from this time of each run on [s]; default: the scenario's "
        "[requirements] (0 unless it says otherwise).",
    )
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="Dotted-path overrides applied to every case."
    )
    axes: list[Axis] = Field(min_length=1, description="The swept fields.")

    @model_validator(mode="after")
    def _sampling(self):
        if self.sampling == "random" and self.samples is None:
            raise FieldError(("samples",), "a number of cases N (sampling = 'random' needs it)")
        if self.sampling == "grid" and self.samples is not None:
            raise FieldError(("samples",), "no samples with sampling = 'grid'", self.samples)
        seen: set[str] = set()
        for i, a in enumerate(self.axes):
            if a.path in seen:
                raise FieldError(("axes", i, "path"), "a path no other axis has", a.path)
            seen.add(a.path)
        for i, a in enumerate(self.axes):
            if self.sampling == "random" and a.count is not None:
                raise FieldError(("axes", i, "count"), "no count with sampling = 'random'", a.count)
            if self.sampling == "grid" and a.low is not None and a.count is None:
                raise FieldError(("axes", i, "count"), "a number of grid points over low/high")
        return self


def canonical_json(obj: Any) -> str:
    """Sorted-key, compact JSON; non-finite numbers are rejected."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _flatten(doc: Mapping[str, Any], prefix: str = "", *, where: str = "") -> dict[str, Any]:
    """Nested tables as dotted keys; with ``where``, a key given twice (``sim.t_final``
    and ``"sim.t_final"``) is refused naming it (``overrides.sim.t_final``)."""
    out: dict[str, Any] = {}
    for k, v in doc.items():
        key = f"{prefix}{k}"
        flat = _flatten(v, key + ".", where=where) if isinstance(v, Mapping) else {key: v}
        for fk, fv in flat.items():
            if where and fk in out:
                raise ConfigError(f"{where}.{fk}", "a key given once (it is given twice)", fv)
            out[fk] = fv
    return out


@dataclass(frozen=True)
class Case:
    """One simulation of a sweep.

    Attributes
    ----------
    index
        Position in the sweep (0-based, generation order).
    key
        SHA-256 (hex, 32 characters) of the canonical JSON of ``doc`` and the
        error bound.
    params
        The axis values of this case (dotted path -> value).
    doc
        The fully resolved scenario document, or ``None`` in a plan made by
        :func:`plan_sweep`, which keeps only the key (a document is about 16 kB
        in memory; :meth:`SweepPlan.doc` rebuilds it).
    error_bound
        E_max of the pass criterion [m].
    error_after
        E_max applies from this time on [s].
    scenario
        A scenario object to run instead of rebuilding the case (``None`` in a
        plan: workers build each case from :attr:`SweepPlan.base`).
    """

    index: int
    key: str
    params: dict[str, Any]
    doc: dict[str, Any] | None
    error_bound: float
    error_after: float = 0.0
    scenario: Any = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class SweepPlan:
    """A validated sweep: its spec, cases and identity."""

    spec: SweepSpec
    source: str
    kind: str
    error_bound: float
    cases: list[Case]
    error_after: float = 0.0
    base: Any = field(default=None, compare=False, repr=False)
    """The base scenario object (its class and plugin references); a case is
    :func:`build_case` of it with ``spec.overrides`` and the case's ``params``."""

    def doc(self, case: Case) -> dict[str, Any]:
        """The fully resolved scenario document of ``case`` (the one its key hashes)."""
        if case.doc is not None:
            return case.doc
        return plan_scenario(self, case).model_dump(mode="json", exclude_none=True)

    @property
    def plan_hash(self) -> str:
        """SHA-256 of the ordered case keys: two plans are the same sweep iff equal."""
        h = hashlib.sha256()
        for c in self.cases:
            h.update(c.key.encode())
        return h.hexdigest()

    @property
    def axes(self) -> list[str]:
        return [a.path for a in self.spec.axes]


def load_spec(path: str | Path) -> tuple[SweepSpec, Path]:
    """Read and validate a sweep file; errors name the field (``axes[1].values``)."""
    path = _arguments.path("path", path)
    doc = read_toml(path, what="SPEC")
    if "overrides" in doc and isinstance(doc["overrides"], Mapping):
        doc = {**doc, "overrides": _flatten(doc["overrides"], where="overrides")}
    try:
        spec = SweepSpec.model_validate(doc)
    except ValidationError as err:
        raise validation_to_config_error(err) from None
    return spec, path.parent


def _base_scenario(spec: SweepSpec, root: Path | None) -> tuple[ScenarioBase, str]:
    ref = spec.scenario
    candidate = (root / ref) if root is not None else Path(ref)
    if candidate.suffix == ".toml" or candidate.exists():
        return parse_scenario(read_toml(candidate, what="scenario")), str(candidate)
    try:
        return parse_scenario(read_toml(builtin_path(ref))), ref
    except ConfigError as err:
        raise ConfigError("scenario", err.expected, ref) from None


def expand_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Axis values as dotted-path overrides: a table value sets each of its keys.

    ``{"controller": {"type": "miss", "policy": "overall"}}`` becomes
    ``{"controller.type": "miss", "controller.policy": "overall"}``, so a table
    value changes only the keys it names (the rest of ``[controller]`` stays).
    """
    out: dict[str, Any] = {}
    for path, value in params.items():
        if isinstance(value, Mapping) and value:
            out.update(_flatten(value, path + "."))
        else:
            out[path] = value
    return out


def _apply(base: ScenarioBase, overrides: Mapping[str, Any]) -> ScenarioBase:
    return with_overrides(base, expand_params(overrides))


def build_case(
    base: ScenarioBase, overrides: Mapping[str, Any], params: Mapping[str, Any]
) -> ScenarioBase:
    """The scenario of one case: ``base`` with the sweep's overrides and the case's axis values.

    The one place a case is made, by the planner (for its key) and by every
    worker (to run it), so both build the same scenario.
    """
    return _apply(base, {**overrides, **params})


def case_key(doc: Mapping[str, Any], error_bound: float, error_after: float) -> str:
    """The case key: SHA-256 (32 hex digits) of the resolved document and the pass window."""
    ident = {"scenario": doc, "error_bound": error_bound, "error_after": error_after}
    return hashlib.sha256(canonical_json(ident).encode()).hexdigest()[:32]


def plan_sweep(spec: SweepSpec, root: Path | None = None, *, check: bool = True) -> SweepPlan:
    """Validate every case of ``spec`` and compute its key.

    Every error is raised before any simulation, naming the sweep-file field:
    ``overrides.<path>``, ``axes[i].path``, ``axes[i].values[j]``,
    ``axes[i].low``/``high`` or ``samples``.  With ``check`` every case is
    also built as ``cooplift run`` builds it (:func:`check_cases`); a grid of
    more than :data:`MAX_CASES` cases is refused before any case is made.
    """
    if not isinstance(spec, SweepSpec):
        raise TypeError(f"spec: expected a SweepSpec (load_spec), got {type(spec).__name__}")
    if root is not None:
        root = _arguments.path("root", root)
    base, source = _base_scenario(spec, root)
    try:
        fixed = _apply(base, spec.overrides)
    except ConfigError as err:
        raise ConfigError(f"overrides.{err.field}", err.expected, err.got) from None
    req = fixed.resolved_requirements()
    e_max = spec.error_bound if spec.error_bound is not None else req.error_bound
    e_after = spec.error_after if spec.error_after is not None else req.error_after

    # each axis value on its own, so that an error names the axis and the entry
    for i, ax in enumerate(spec.axes):
        if ax.values is not None:
            probes = [(f"axes[{i}].values[{j}]", v) for j, v in enumerate(ax.values)]
        elif ax.seeds is not None:
            probes = [(f"axes[{i}].seeds", 0), (f"axes[{i}].seeds", ax.seeds - 1)]
        else:
            probes = [(f"axes[{i}].low", ax.low), (f"axes[{i}].high", ax.high)]
        for where, value in probes:
            try:
                _apply(fixed, {ax.path: value})
            except ConfigError as err:
                if "known key" in err.expected or "table to descend" in err.expected:
                    raise ConfigError(f"axes[{i}].path", err.expected, ax.path) from None
                raise ConfigError(where, f"{err.field}: {err.expected}", value) from None

    if spec.sampling == "grid":
        n = math.prod(ax.size() for ax in spec.axes)
        if n > MAX_CASES:
            sizes = " x ".join(str(ax.size()) for ax in spec.axes)
            raise ConfigError(
                "axes",
                f"a grid of at most {MAX_CASES:,} cases; this one has {sizes} = {n:,} "
                "(split it into several sweeps)",
            )
        combos = itertools.product(*[ax.grid_values() for ax in spec.axes])
        param_sets = [dict(zip([a.path for a in spec.axes], c)) for c in combos]
    else:
        param_sets = _random_params(spec)

    cases: list[Case] = []
    seen: set[str] = set()
    overrides = dict(spec.overrides)
    for params in param_sets:
        try:
            sc = build_case(base, overrides, params)
        except ConfigError as err:
            where = ", ".join(f"{k}={v!r}" for k, v in params.items())
            raise ConfigError(f"axes ({where})", f"{err.field}: {err.expected}", err.got) from None
        doc = sc.model_dump(mode="json", exclude_none=True)
        key = case_key(doc, e_max, e_after)
        if key in seen:  # two axis values that give the same scenario
            raise ConfigError(
                "axes", "values that give distinct scenarios (duplicate case)", params
            )
        seen.add(key)
        if check:
            _check_case(sc, params)
        # neither the scenario nor its document is kept (memory of a large plan): a
        # worker rebuilds the case from the base (build_case) and checks its key
        cases.append(Case(len(cases), key, params, None, e_max, e_after))
    return SweepPlan(spec, source, base.kind, e_max, cases, e_after, base)


def check_cases(plan: SweepPlan) -> None:
    """Build every case of ``plan`` as ``cooplift run`` would; the first that cannot run raises."""
    for c in plan.cases:
        _check_case(plan_scenario(plan, c), c.params)


def plan_scenario(plan: SweepPlan, case: Case) -> ScenarioBase:
    """The scenario object of one planned case."""
    if case.scenario is not None:
        return case.scenario
    if plan.base is None:
        if case.doc is None:
            raise ValueError(f"case {case.index}: neither a document nor a base scenario")
        return parse_scenario(case.doc)
    return build_case(plan.base, plan.spec.overrides, case.params)


def _check_case(sc: ScenarioBase, params: Mapping[str, Any]) -> None:
    """Build the case as ``cooplift run`` would (without running it); refuse what cannot run.

    A payload the actuators cannot hold at rest is a result of the sweep (its
    row says ``rejected``/``static_hold``), not a mistake in the file; any other
    refusal (a ``t_final`` that is not a whole number of control periods, a
    path outside the workspace, a run too large for memory, a ``path.t_start``
    at or past ``sim.t_final``) stops the sweep before its first case, naming
    the case.  The last is a sweep's check, not the schema's: a short run that
    only holds is a valid single run (the tests run many), but in a sweep it
    measures a hold and calls it the move.
    """
    from cooplift.capacity.scenario import payload_fields

    t_start = getattr(getattr(sc, "path", None), "t_start", None)
    if t_start is not None and t_start >= sc.sim.t_final:  # a case that would only hold
        where = ", ".join(f"{k}={_short(v)}" for k, v in params.items())
        raise ConfigError(
            f"case ({where}): path.t_start",
            f"a time before sim.t_final = {sc.sim.t_final:g} s (the move would not start "
            "within the run)",
            t_start,
        )
    try:
        sc.check_budget(sc.prepare())
    except InfeasibleLoadError:
        return
    except ConfigError as err:
        if err.field in payload_fields(sc):
            return
        where = ", ".join(f"{k}={_short(v)}" for k, v in params.items())
        raise ConfigError(f"case ({where}): {err.field}", err.expected, err.got) from None
    except UnreachablePoseError as err:
        where = ", ".join(f"{k}={_short(v)}" for k, v in params.items())
        raise ConfigError(f"case ({where})", f"a reachable path ({err})") from None


def _short(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


def _bound(kind: str) -> float:
    try:
        return scenario_class(kind).default_error_bound
    except ConfigError:
        raise ConfigError("error_bound", f"a value (no default for kind {kind!r})") from None


def _random_params(spec: SweepSpec) -> list[dict[str, Any]]:
    assert spec.samples is not None
    rng = np.random.default_rng(spec.seed)
    out: list[dict[str, Any]] = []
    seen: set[str] = set()
    attempts = 0
    limit = 100 * spec.samples + 1000
    while len(out) < spec.samples:
        attempts += 1
        if attempts > limit:
            raise ConfigError(
                "samples",
                f"at most the number of distinct cases the axes allow (found {len(out)})",
                spec.samples,
            )
        params = {ax.path: ax.draw(rng) for ax in spec.axes}
        c = canonical_json(params)
        if c in seen:
            continue
        seen.add(c)
        out.append(params)
    return out
