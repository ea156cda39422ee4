"""The scenario contract: TOML files validated by pydantic, one module per *kind*.

A scenario file names its ``kind``; the module ``cooplift.scenarios.<kind>``
defines ``Scenario``, a subclass of :class:`ScenarioBase` with
``kind: Literal["<kind>"]``, which knows how to build its plant, controller,
trajectory and initial state (:meth:`ScenarioBase.prepare`) and how to run
(:meth:`ScenarioBase.run`, a single closed loop unless the kind overrides it).

Every validation failure becomes one :class:`~cooplift.errors.ConfigError`
whose field is the path in the file, e.g. ``arm.lengths[2]``.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import importlib
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Self

import numpy as np
from pydantic import BaseModel, Field, ValidationError, model_validator

from cooplift import plugins
from cooplift._validation import format_loc, validation_to_config_error
from cooplift.budgets import MAX_CONTROL_STEPS, MAX_INTEGRATION_STEPS, MAX_LOG_EVERY, check_count
from cooplift.errors import ConfigError, CoopliftError
from cooplift.protocols import Controller, Disturbance, FloatArray, Plant, Trajectory
from cooplift.requirements import Requirements
from cooplift.scenarios._strict import Strict
from cooplift.scenarios.derive import section_of
from cooplift.sim import SimSettings, SimulationResult, simulate

__all__ = [
    "KINDS",
    "Prepared",
    "RequirementsSection",
    "ScenarioBase",
    "SimSection",
    "Strict",
    "builtin_names",
    "builtin_path",
    "builtin_text",
    "draw_seed",
    "format_loc",
    "load_scenario",
    "parse_scenario",
    "plugin_modules",
    "with_overrides",
]

#: Scenario kinds and the module that implements each.
KINDS: dict[str, str] = {
    "single_arm": "cooplift.scenarios.single_arm",
    "dual_arm": "cooplift.scenarios.dual_arm",
    "quad_team": "cooplift.scenarios.quad_team",
    "cable_team": "cooplift.scenarios.cable_team",
    "arm_team": "cooplift.scenarios.arm_team",
}

BUILTIN_DIR = Path(__file__).parent / "builtin"


#: Ranges of the ``[sim]`` values.
SIM_BOUNDS: dict[str, dict[str, float]] = {
    "t_final": {"gt": 0, "le": 3600},
    "dt_control": {"gt": 0, "le": 1.0},
    "dt_sim": {"gt": 0, "le": 1.0},
    "state_bound": {"gt": 0, "le": 1e9},
    "log_every": {"ge": 1, "le": MAX_LOG_EVERY},
}


#: The fields of :class:`SimSection` (a base built at run time: typed ``Any``).
_SimSectionBase: Any = section_of(SimSettings, bounds=SIM_BOUNDS)


class SimSection(_SimSectionBase):
    """``[sim]``: the fixed-step loop.

    Every key but ``engine`` is a field of :class:`cooplift.sim.SimSettings`.
    """

    engine: Literal["auto", "python", "compiled"] = Field(
        "auto",
        description="Closed-loop engine: 'python' (the reference loop of cooplift.sim), "
        "'compiled' (a numba-compiled loop composed of the components' kernels; an error "
        "if a component offers none) or 'auto' (compiled when every component offers "
        "kernels, else python; metadata.engine and engine_reason record which and why).",
    )

    @model_validator(mode="after")
    def _run_size(self):
        """Refuse, as the file is read, what the loop refuses or what exceeds the run budget.

        The budget (:mod:`cooplift.budgets`): at most ``MAX_CONTROL_STEPS``
        control periods and ``MAX_INTEGRATION_STEPS`` integration steps.
        """
        self.settings()  # SimSettings checks the periods (a whole number, t_final >= dt)
        t, dt, h = self.t_final, self.dt_control, self.dt_sim
        periods = t / dt
        check_count(
            "sim.dt_control",
            periods,
            MAX_CONTROL_STEPS,
            f"run {{}} control periods (sim.t_final = {t:g} s at {dt:g} s)",
        )
        if h is not None:
            check_count(
                "sim.dt_sim",
                periods * max(dt / h, 1.0),
                MAX_INTEGRATION_STEPS,
                f"take {{}} integration steps ({periods:,.0f} control periods of "
                f"{max(dt / h, 1.0):,.0f} steps of {h:g} s)",
            )
        return self

    def settings(self) -> SimSettings:
        # every engine logs every sample; the result thins what it saves (SimulationResult)
        return SimSettings(**{**self.values(), "log_every": 1})


#: Ranges of the ``[requirements]`` values.
REQUIREMENT_BOUNDS: dict[str, dict[str, float]] = {
    "error_bound": {"gt": 0},
    "error_after": {"ge": 0},
    "workspace_margin": {"ge": 0},
    "workspace_min": {"gt": 0},
    "ground_tolerance": {"ge": 0},
}


#: The fields of :class:`RequirementsSection` (a base built at run time: typed ``Any``).
_RequirementsSectionBase: Any = section_of(
    Requirements,
    exclude=("envelope", "state_bounds"),  # the envelope and state bounds follow from the kind
    bounds=REQUIREMENT_BOUNDS,
    optional={
        "error_bound": "Default: 0.04 (arms) or 0.1 (quadrotor teams).",
        "ground_z": "Default: 0 for quad_team, none for arms.",
    },
)


class RequirementsSection(_RequirementsSectionBase):
    """``[requirements]``: what a run must achieve to *pass* (its verdict).

    The same definition decides ``cooplift run``'s verdict (``--check``), a
    sweep row's ``verdict`` and a payload's feasibility in the DLCC search.
    Every key, default and description is a field of
    :class:`~cooplift.requirements.Requirements`; the envelope follows
    from the kind.  Defaults per kind: E_max = 0.04 m for arms, 0.1 m for
    quadrotor teams (models.md §8), over the whole run; commanded inputs inside their
    actuator envelopes; the workspace is the bounding box of the task reference
    and the start, widened by its diagonal (at least 1 m) on every side;
    quadrotor teams have the ground at z = 0.
    """

    def resolve(
        self, *, error_bound: float, envelope: str, ground_z: float | None = None
    ) -> Requirements:
        """The :class:`~cooplift.requirements.Requirements`, with a kind's defaults
        (``error_bound`` [m], ``ground_z`` [m]) where the section gives none and the
        kind's ``envelope`` name prefix (:attr:`ScenarioBase.envelope_kind`)."""
        values = self.values()
        if values["error_bound"] is None:
            values["error_bound"] = error_bound
        if values["ground_z"] is None:
            values["ground_z"] = ground_z
        return Requirements(**values, envelope=envelope)


@dataclass
class Prepared:
    """Everything :func:`cooplift.sim.simulate` needs for one closed loop."""

    plant: Plant
    controller: Controller
    trajectory: Trajectory
    x0: FloatArray
    settings: SimSettings
    disturbance: Disturbance | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    finalize: Callable[[SimulationResult], None] | None = None
    """Called on the result to add scenario-specific metrics (``extra_metrics``)."""

    def run(
        self,
        progress: Callable[[float], None] | None = None,
        *,
        keep_series: bool = True,
        requirements: Any = None,
    ) -> SimulationResult:
        """The closed loop on the Python reference engine (:func:`cooplift.sim.simulate`).

        ``Scenario.run`` is the one that picks the engine (``sim.engine``, the
        compiled one under ``"auto"`` when it is available).
        """
        res = simulate(
            self.plant,
            self.controller,
            self.trajectory,
            self.x0,
            self.settings,
            disturbance=self.disturbance,
            metadata=self.metadata,
            progress=progress,
            keep_series=keep_series or self.finalize is not None,
            requirements=requirements,
        )
        if self.finalize is not None:
            self.finalize(res)
        return res


class ScenarioBase(Strict):
    """Fields every scenario has; subclasses add their sections."""

    kind: str = Field(description="Scenario kind: " + ", ".join(KINDS))
    name: str = Field("", description="Short name, used in reports.")
    description: str = Field("", description="One or two sentences for humans.")
    seed: int = Field(0, ge=0, description="Seed of every random draw in the scenario.")
    sim: SimSection
    requirements: RequirementsSection = RequirementsSection()

    # -- facts about the kind, one place each (the engine, the verdict, the capacity
    # search and sweeps read them from here) ---------------------------------
    #: Ground height of this kind when ``requirements.ground_z`` is not given (None: no ground).
    default_ground_z: ClassVar[float | None] = None

    #: E_max of this kind when ``requirements.error_bound`` is not given [m] (models.md §8:
    #: 0.04 m for arms, 0.1 m for quadrotor teams).
    default_error_bound: ClassVar[float] = 0.04

    #: Name prefix of the actuator-envelope requirement C1 of this kind:
    #: ``"torque_envelope"`` (motors with a torque-speed envelope) or
    #: ``"rotor_envelope"`` (rotor speeds).
    envelope_kind: ClassVar[str] = "torque_envelope"

    #: Load-sharing policies of a kind that declares no ``policy_types`` /
    #: ``with_policy``: ``{policy: {dotted path: value}}``, the overrides that select
    #: each (used by the capacity search's ``--compare``).
    policy_overrides: ClassVar[dict[str, dict[str, Any]]] = {}

    #: Controller names this kind accepts in ``[controller] type``.
    controller_types: ClassVar[tuple[str, ...]] = ()

    #: Roles whose section may name a plugin (:mod:`cooplift.plugins`), each with its
    #: built-in names; a kind without an entry takes no plugin for that role.
    plugin_roles: ClassVar[dict[str, tuple[str, ...]]] = {}

    @model_validator(mode="after")
    def _requirements_check_something(self) -> Self:
        """A requirement that could check nothing is refused, naming it (not passed silently)."""
        req = self.requirements
        if req.error_after >= self.sim.t_final:
            raise ConfigError(
                "requirements.error_after",
                f"a time before sim.t_final = {self.sim.t_final:g} s (from error_after on, "
                "E_max would check no sample; lower it with sim.t_final)",
                req.error_after,
            )
        if req.ground_z is not None and type(self).default_ground_z is None:
            raise ConfigError(
                "requirements.ground_z",
                f"no ground for kind {self.kind!r} (its task has no height: nothing to check)",
                req.ground_z,
            )
        return self

    # -- to be provided by each kind --------------------------------------
    def prepare(self) -> Prepared:
        """Build plant, controller, trajectory and initial state."""
        raise NotImplementedError

    @property
    def payload_kg(self) -> float:
        """The payload mass this scenario carries [kg]."""
        raise NotImplementedError

    def with_payload(self, mass_kg: float) -> Self:
        """A copy carrying ``mass_kg`` (used by the load-capacity search)."""
        raise NotImplementedError

    def with_controller(self, name: str) -> Self:
        """A copy using controller ``name`` (one of ``controller_types``)."""
        raise NotImplementedError

    def random_sources(self) -> tuple[str, ...]:
        """The fields whose random draws this scenario switches on (its seed's effect).

        E.g. ``("uncertainty.gamma0",)`` for an arm with parametric
        uncertainty, ``("uncertainty", "wind", "controller.sensor_noise")`` for a
        team; empty when every seed gives the same run (a kind that declares
        nothing is taken to have no randomness).  The capacity search with a
        confidence bound refuses a scenario without any.
        """
        return ()

    def with_draw(self, index: int) -> Self:
        """A copy whose every random draw is draw ``index`` of this scenario's seed.

        The seed becomes :func:`draw_seed` ``(seed, index)``; an ``[uncertainty]``
        section with its own ``seed`` (the arms') has it derived the same way.
        """
        update: dict[str, Any] = {"seed": draw_seed(self.seed, index)}
        unc: Any = getattr(self, "uncertainty", None)
        own = getattr(unc, "seed", None)
        if isinstance(own, int):
            update["uncertainty"] = unc.model_copy(update={"seed": draw_seed(own, index)})
        return self.model_copy(update=update)

    def compiled_loop(
        self, prep: Prepared, *, keep_series: bool = True
    ) -> tuple[Callable[[], SimulationResult | None] | None, str]:
        """The compiled closed loop for ``prep``'s components, or ``(None, why not)``.

        Default: the loop composed of the components' own kernels
        (:mod:`cooplift.sim.compiled.compose`), available when every component
        offers them (``compiled()``).  The runner may still return ``None``
        (the loop does not cover the configuration); the Python loop then runs.
        ``keep_series=False`` asks for a run that keeps only its metrics
        (:class:`~cooplift.sim.metrics.RunStats`); a loop may keep the series anyway.
        """
        from cooplift.sim.compiled.compose import kernel_plan, run_composed

        plan, why = kernel_plan(prep)
        if plan is None:
            return None, why

        keep = keep_series or prep.finalize is not None  # extra metrics read the series
        stream = None if keep else self.resolved_requirements()

        def runner() -> SimulationResult:
            res = run_composed(prep, plan, keep_series=keep, requirements=stream)
            if prep.finalize is not None:
                prep.finalize(res)
            return res

        return runner, why

    # -- shared ------------------------------------------------------------
    def _prepared(self) -> Prepared:
        prep = self.prepare()
        prep.metadata.setdefault("scenario", self.name)
        prep.metadata.setdefault("kind", self.kind)
        prep.metadata.setdefault("seed", self.seed)
        return prep

    def run(
        self, progress: Callable[[float], None] | None = None, *, keep_series: bool = True
    ) -> SimulationResult:
        """Run the scenario and return its result (check ``result.status``).

        ``sim.engine`` picks the reference Python loop or a compiled one; both
        produce the same :class:`SimulationResult` (the test suite checks that
        they agree).  ``auto`` compiles when every component offers kernels;
        ``metadata["engine"]`` and ``metadata["engine_reason"]`` say which ran and why.
        ``compiled`` refuses, naming the component, when that is not possible.
        The result is then judged against ``[requirements]`` (:meth:`judge`):
        leaving the workspace or hitting the ground sets the status, and
        ``result.verdict`` says whether the run passed.

        ``keep_series=False`` keeps no time series: metrics, margins and the
        verdict are computed as the run goes and are the same (memory stays flat
        in simulated time; ``result.series_kept`` says which it was).
        """
        return self.judge(self._run_engine(progress, keep_series=keep_series))

    def resolved_requirements(self, **overrides: Any):
        """The scenario's requirements with kind defaults (and ``overrides``) filled in."""
        cls = type(self)
        req = self.requirements.resolve(
            error_bound=cls.default_error_bound,
            envelope=cls.envelope_kind,
            ground_z=cls.default_ground_z,
        )
        return dataclasses.replace(req, **overrides) if overrides else req

    def judge(self, res: SimulationResult) -> SimulationResult:
        """Apply the workspace/ground status and set ``res.verdict`` (see ``[requirements]``)."""
        from cooplift.requirements import judge, workspace_exit
        from cooplift.sim.result import ExitStatus

        req = self.resolved_requirements()
        if res.status is ExitStatus.COMPLETED:
            exit_ = workspace_exit(res, req)
            if exit_ is not None:
                res.status, res.status_time, res.message = exit_
        if res.status is not ExitStatus.INTERRUPTED:
            res.verdict = judge(res, req)[0]
        return res

    def _run_engine(
        self, progress: Callable[[float], None] | None = None, *, keep_series: bool = True
    ) -> SimulationResult:
        if keep_series and self.sim.t_final / self.sim.dt_control > 1e6:  # short runs fit
            self.check_budget()
        prep = self._prepared()
        if self.sim.engine == "python":
            reason = "sim.engine = 'python'"
        else:
            runner, reason = self._compiled_runner(prep, keep_series)
            res = runner() if runner is not None else None
            if res is not None:
                res.metadata.update(engine="compiled", engine_reason=reason)
                res.log_every = self.sim.log_every
                return res
            if runner is not None:
                reason = (
                    f"the compiled {self.kind} loop does not cover these components or "
                    "settings (it runs the built-in ones)"
                )
            if self.sim.engine == "compiled":
                raise ConfigError("sim.engine", f"'auto' or 'python' ({reason})", "compiled")
            if runner is not None:  # the loop declined: start again from fresh components
                prep = self._prepared()
        stream = None if keep_series else self.resolved_requirements()
        res = prep.run(progress, keep_series=keep_series, requirements=stream)
        res.metadata.update(engine="python", engine_reason=reason)
        res.log_every = self.sim.log_every
        return res

    def _compiled_runner(self, prep: Prepared, keep_series: bool):
        """:meth:`compiled_loop`, asked for a run without series where the kind's loop can."""
        import inspect

        if keep_series or "keep_series" not in inspect.signature(self.compiled_loop).parameters:
            return self.compiled_loop(prep)  # a loop that always keeps its series
        return self.compiled_loop(prep, keep_series=False)

    def budget(self, prepared: Prepared | None = None) -> RunBudget:
        """What a run of this scenario will hold in memory (from its sizes, nothing is run).

        Every engine logs every control sample of the state, references, task
        output and inputs as float64 arrays, and copies them once into the
        result; ``prepared`` (from :meth:`prepare`) gives the sizes.
        """
        prep = prepared if prepared is not None else self.prepare()
        st = prep.settings
        steps = st.n_control_steps + 1
        nq = int(np.asarray(prep.trajectory(0.0).position).size)
        nk = len(prep.plant.task_names)
        m, n = prep.plant.n_inputs, prep.plant.n_states
        signals = 1 + n + 2 * nq + 2 * nk + 5 * m
        return RunBudget(
            steps=steps, substeps=st.substeps, signals=signals, bytes=2 * 8 * steps * signals
        )

    def check_budget(self, prepared: Prepared | None = None) -> RunBudget:
        """:meth:`budget`; a run that cannot fit in memory is a one-line :class:`ConfigError`."""
        b = self.budget(prepared)
        avail = available_memory()
        if avail is not None and b.bytes > 0.8 * avail:
            raise ConfigError(
                "sim.t_final",
                f"a run that fits in memory: {_count(b.steps)} control samples x {b.signals} "
                f"logged signals need about {_gib(b.bytes)} of arrays, {_gib(avail)} is available "
                "(shorten sim.t_final or lengthen sim.dt_control)",
                self.sim.t_final,
            )
        return b

    def to_toml(self) -> str:
        """The scenario as a TOML document (comments are not kept)."""
        return dumps_toml(self.model_dump(mode="json", exclude_none=True))


def draw_seed(seed: int, index: int) -> int:
    """The seed of draw ``index`` of a study seeded with ``seed`` (a 63-bit integer).

    NumPy's ``SeedSequence([seed, index])`` hashes the pair, so the draws of
    one seed are independent streams and the same pair always gives the same seed.
    """
    if not (isinstance(index, int) and index >= 0):
        raise ConfigError("draw", "an integer >= 0", index)
    state = np.random.SeedSequence([int(seed), index]).generate_state(1, dtype=np.uint64)
    return int(state[0]) >> 1


@dataclass(frozen=True)
class RunBudget:
    """Size of one run: control samples, RK4 substeps per sample, logged signals, bytes."""

    steps: int
    substeps: int
    signals: int
    bytes: int


def _count(n: int) -> str:
    return f"{n:,}" if n < 10**12 else f"{float(n):.3g}"


def _gib(n: float) -> str:
    if n >= 2**40:  # a mistyped period can ask for 1e300 bytes: keep the line short
        return f"{n / 2**40:.3g} TiB"
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"


def available_memory() -> int | None:
    """Bytes this process can still allocate (``MemAvailable``, capped by a cgroup limit)."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    try:
        raw = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        if raw != "max":
            left = int(raw) - used
            avail = left if avail is None else min(avail, left)
    except (OSError, ValueError):
        pass
    return avail


# --------------------------------------------------------------------- loading
def scenario_class(kind: Any) -> type[ScenarioBase]:
    """The ``Scenario`` class of a kind."""
    if not isinstance(kind, str) or kind not in KINDS:
        raise ConfigError("kind", "one of " + ", ".join(repr(k) for k in KINDS), kind)
    try:
        module = importlib.import_module(KINDS[kind])
    except ModuleNotFoundError as err:  # pragma: no cover - a kind not built yet
        raise ConfigError("kind", f"an available kind ({kind!r} is not installed)", kind) from err
    return module.Scenario


def plugin_modules(doc: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """``(field, name, module)`` of every plugin a scenario document names (not imported).

    The roles a kind accepts plugins for, and their built-in names, are the
    ``plugin_roles`` of its scenario class; a document of another kind names none.
    """
    kind = doc.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        return []
    roles = scenario_class(kind).plugin_roles
    out: list[tuple[str, str, str]] = []
    for role, builtins in roles.items():
        section = doc.get(role)
        if not isinstance(section, Mapping):
            continue
        name = section.get("type")
        if not isinstance(name, str) or name in builtins:
            continue
        field = f"{role}.type"
        if plugins.is_plugin_type(name):
            out.append((field, name, plugins.module_of(name, field)))
            continue
        from importlib.metadata import entry_points

        for ep in entry_points(group=plugins.GROUPS[role]):
            if ep.name == name:
                out.append((field, name, ep.value.partition(":")[0]))
    return out


def parse_scenario(doc: Mapping[str, Any]) -> ScenarioBase:
    """Validate a parsed TOML/JSON document and return its scenario object."""
    if not isinstance(doc, Mapping):
        raise ConfigError("(document)", "a table of scenario keys", type(doc).__name__)
    if "kind" not in doc:
        raise ConfigError("kind", "a scenario kind: " + ", ".join(KINDS))
    cls = scenario_class(doc["kind"])
    try:
        return cls.model_validate(dict(doc))
    except ValidationError as err:
        raise validation_to_config_error(err) from None


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (files under ``scenarios/builtin``)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def builtin_path(name: str) -> Path:
    path = BUILTIN_DIR / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(
            "SCENARIO", "a TOML file or a built-in scenario: " + ", ".join(builtin_names()), name
        )
    return path


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scenario, comments included."""
    return builtin_path(name).read_text()


#: Largest scenario or sweep file read [bytes] (a built-in scenario is about 2 kB).
MAX_FILE_BYTES = 16 * 2**20
#: Deepest nesting of tables and arrays accepted in a file or a --set value.
MAX_NESTING = 32


def read_toml(path: Path, *, what: str = "SCENARIO") -> dict[str, Any]:
    """Read a TOML file, turning every failure into a one-line :class:`ConfigError`.

    Only regular files are read (a FIFO, a device such as ``/dev/zero`` or a
    socket is refused before it is opened), of at most :data:`MAX_FILE_BYTES`,
    nested at most :data:`MAX_NESTING` deep.
    """
    import os
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(what, "an existing file", str(path)) from None
    except OSError as err:
        raise ConfigError(what, f"a readable file ({err.strerror})", str(path)) from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(what, "a file, not a directory", str(path))
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(what, "a regular file (not a FIFO, device or socket)", str(path))
    if st.st_size > MAX_FILE_BYTES:
        raise ConfigError(
            what,
            f"a file of at most {MAX_FILE_BYTES // 2**20} MiB ({st.st_size:,} bytes)",
            str(path),
        )
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):  # swapped since the stat
                raise ConfigError(what, "a regular file", str(path))
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ConfigError(what, f"a readable file ({err.strerror})", str(path)) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(what, f"a file of at most {MAX_FILE_BYTES // 2**20} MiB", str(path))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(what, "a UTF-8 TOML text file", str(path)) from None
    return loads_toml(text, where=str(path))


def loads_toml(text: str, *, where: str) -> dict[str, Any]:
    """Parse TOML text with the nesting limit; errors name ``where``."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(where, f"valid TOML ({err}{_toml_line_of(text, str(err))})") from None
    except RecursionError:
        raise ConfigError(where, f"TOML nested at most {MAX_NESTING} deep") from None
    if _doc_depth(doc) > MAX_NESTING:
        raise ConfigError(where, f"TOML nested at most {MAX_NESTING} deep")
    return doc


def _toml_line_of(text: str, message: str) -> str:
    """``: <the line>`` of a TOML error's ``(at line N, ...)``: the key given twice is named."""
    m = re.search(r"at line (\d+)", message)
    if m is None:
        return ""
    lines = text.split("\n")
    n = int(m.group(1))
    if not 1 <= n <= len(lines):
        return ""
    line = lines[n - 1].strip()
    line = line if len(line) <= 80 else line[:77] + "..."
    return f": {line!r}" if line else ""


def _doc_depth(doc: Any) -> int:
    """Nesting depth of a parsed document (iterative: no recursion limit)."""
    best = 0
    stack = [(doc, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            best = max(best, d)
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, list):
            best = max(best, d)
            stack.extend((x, d + 1) for x in v)
    return best


def load_scenario(source: str | Path) -> ScenarioBase:
    """Load a scenario from a TOML file path or a built-in scenario name."""
    from cooplift import _arguments as check

    check.path("source", source)
    if len(str(source)) > 4096 or "\0" in str(source):
        raise ConfigError("SCENARIO", "a file path or a built-in scenario name", str(source))
    path = Path(source)
    if not path.is_file() and path.suffix != ".toml" and (BUILTIN_DIR / f"{source}.toml").is_file():
        path = BUILTIN_DIR / f"{source}.toml"  # a built-in name (even if a directory is so named)
    elif not path.exists() and path.suffix != ".toml":
        path = builtin_path(str(source))  # neither a file nor a built-in: say so
    return parse_scenario(read_toml(path))


_PART = re.compile(r"^(?P<key>[A-Za-z_][\w-]*)(?P<idx>(?:\[\d+\])*)$")


def _split_path(dotted: str) -> list[str | int]:
    """``"quadrotors[0].position"`` -> ``["quadrotors", 0, "position"]``."""
    out: list[str | int] = []
    for part in dotted.split("."):
        m = _PART.match(part.strip())
        if m is None:
            raise ConfigError(
                "--set",
                "KEY=VALUE with a dotted KEY, e.g. payload.mass or quadrotors[0].yaw",
                dotted,
            )
        out.append(m["key"])
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m["idx"])]
    return out


def _set_path(doc: dict[str, Any], dotted: str, value: Any) -> None:
    parts = _split_path(dotted)
    cur: Any = doc
    for i, key in enumerate(parts[:-1]):
        where = format_loc(parts[: i + 1])
        if isinstance(key, int):
            if not isinstance(cur, list):
                raise ConfigError(where, "a key, not an index (this is not a list)", cur)
            if not key < len(cur):
                raise ConfigError(where, f"an index below {len(cur)} (the list's length)", key)
            cur = cur[key]
            continue
        nxt = cur.get(key) if isinstance(cur, dict) else None
        if nxt is None:
            if isinstance(parts[i + 1], int):
                raise ConfigError(where, "a list of tables to index (none is given here)", key)
            nxt = {}
            cur[key] = nxt
        if not isinstance(nxt, dict | list):
            raise ConfigError(where, "a table to descend into", nxt)
        cur = nxt
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(cur, list) or not last < len(cur):
            n = len(cur) if isinstance(cur, list) else 0
            raise ConfigError(format_loc(parts), f"an index below {n}", last)
        cur[last] = value
    elif isinstance(cur, dict):
        cur[last] = value
    else:
        raise ConfigError(format_loc(parts[:-1]), "a table (use an index for a list)", last)


def with_overrides(scenario: ScenarioBase, overrides: Mapping[str, Any]) -> ScenarioBase:
    """A re-validated copy with dotted-path overrides, e.g. ``{"payload.mass": 3.0}``."""
    from cooplift import _arguments as check

    check.scenario("scenario", scenario)
    check.mapping("overrides", overrides)
    doc = copy.deepcopy(scenario.model_dump(mode="json", exclude_none=True))
    for key, value in overrides.items():
        _set_path(doc, key, value)
    cls = type(scenario)
    if doc.get("kind") != scenario.kind:
        return parse_scenario(doc)
    try:  # keep the scenario's own class (a user's subclass stays itself)
        return cls.model_validate(doc)
    except ValidationError as err:
        raise validation_to_config_error(err) from None


# --------------------------------------------------------------------- TOML out
def _plain_value(v: Any, where: str) -> Any:
    """``v`` as the types TOML writes (NumPy values and enums unwrapped); non-finite refused."""
    if isinstance(v, enum.Enum):
        v = v.value
    if isinstance(v, np.ndarray):
        v = v.tolist()
    elif isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bool | int | str):
        return v
    if isinstance(v, float):
        if not math.isfinite(v):
            raise CoopliftError(f"cannot write a non-finite number to TOML ({where} = {v})")
        return v
    if isinstance(v, list | tuple):
        return [_plain_value(x, f"{where}[{i}]") for i, x in enumerate(v)]
    if isinstance(v, Mapping):
        return {str(k): _plain_value(x, f"{where}.{k}" if where else str(k)) for k, x in v.items()}
    raise CoopliftError(f"cannot write {type(v).__name__} to TOML ({where})")


def dumps_toml(doc: Mapping[str, Any]) -> str:
    """A scenario (or any) document as TOML text, written by ``tomli-w``.

    Keys that need quoting (spaces, dots, ``]``, ``=``, non-ASCII) are quoted
    and strings escaped, so the text parses back (``tomllib``) to ``doc``.
    NumPy values are written as plain numbers; a non-finite number (which a
    scenario cannot hold) or a value TOML has no type for is a
    :class:`~cooplift.errors.CoopliftError`.
    """
    import tomli_w

    return tomli_w.dumps(_plain_value(doc, ""))


def _toml_key(key: str) -> str:
    """One key as tomli-w writes it (bare, or quoted and escaped)."""
    import tomli_w

    return tomli_w.dumps({key: 0})[: -len(" = 0\n")]


def _toml_literal(v: Any) -> str:
    """A value on one line: scalars as tomli-w writes them, arrays and tables inline."""
    import tomli_w

    if isinstance(v, list):
        return "[" + ", ".join(_toml_literal(x) for x in v) + "]"
    if isinstance(v, dict):
        items = ", ".join(f"{_toml_key(k)} = {_toml_literal(x)}" for k, x in v.items())
        return "{ " + items + " }" if items else "{}"
    return tomli_w.dumps({"v": v})[len("v = ") : -1]


def _toml_line(key: str, value: Any) -> str:
    """``key = value`` on one line (a scalar written by tomli-w; an array inline)."""
    return f"{_toml_key(key)} = {_toml_literal(_plain_value(value, key))}"


def _toml_table(path: Sequence[str], value: Any) -> str:
    """A table (or array of tables) at the dotted ``path``, with its header, by tomli-w."""
    import tomli_w

    doc: Any = _plain_value(value, ".".join(path))
    for part in reversed(path):
        doc = {part: doc}
    return tomli_w.dumps(doc).rstrip("\n")


# --------------------------------------------------------------- commented TOML
#: The built-in scenario each kind's defaults were calibrated on (``cooplift new KIND``).
KIND_REFERENCE: dict[str, str] = {
    "single_arm": "single-arm-line",
    "dual_arm": "paper-b-cooperative",
    "quad_team": "paper-a-spiral",
    "cable_team": "cable-lift-4",
    "arm_team": "two-panda-box",
}


_COMMENT_BAD = re.compile(r"[\x00-\x08\x0a-\x1f\x7f\u2028\u2029\x85]")


def _comment_text(text: str) -> str:
    """Text as the body of one TOML comment (control characters shown as escapes)."""
    return _COMMENT_BAD.sub(lambda m: repr(m.group())[1:-1], text)


def _comment(info: Any) -> str:
    desc = (getattr(info, "description", None) or "").strip()
    return f"  # {_comment_text(desc)}" if desc else ""


def _is_table(value: Any) -> bool:
    return isinstance(value, Mapping) or (
        isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)
    )


def _commented(model: BaseModel, path: tuple[str, ...] = ()) -> list[str]:
    """Lines of ``model``'s table: its keys with their descriptions, then its sub-tables.

    Values are written by tomli-w (:func:`_toml_line`); a plain table value (a
    plugin's ``params``) becomes a sub-table written by tomli-w (:func:`_toml_table`).
    """
    lines: list[str] = []
    tables: list[tuple[str, Any, Any]] = []
    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            tables.append((name, value, info))
        elif isinstance(value, list) and value and all(isinstance(v, BaseModel) for v in value):
            tables.append((name, value, info))
        elif value is None:
            lines.append(f"# {name} = (not set: computed){_comment(info)}")
        elif _is_table(value):
            tables.append((name, value, info))
        else:
            lines.append(f"{_toml_line(name, value)}{_comment(info)}")
    for name, value, info in tables:
        full = (*path, name)
        header = ".".join(_toml_key(p) for p in full)
        if not isinstance(value, BaseModel) and not (
            isinstance(value, list) and isinstance(value[0], BaseModel)
        ):
            lines += ["", _toml_table(full, value)]
            continue
        desc = _comment(info) or _comment(type(value[0] if isinstance(value, list) else value))
        if isinstance(value, list):
            for item in value:
                lines += ["", f"[[{header}]]{desc}", *_commented(item, full)]
        else:
            doc = (type(value).__doc__ or "").strip().splitlines()
            first = re.sub(r"^``\[[^\]]*\]``(?: / ``\[[^\]]*\]``)?:\s*", "", doc[0]) if doc else ""
            head = f"  # {_comment_text(first)}" if first else desc
            lines += ["", f"[{header}]{head}", *_commented(value, full)]
    return lines


def commented_toml(scenario: ScenarioBase, *, header: str = "") -> str:
    """The scenario as TOML with every key, resolved, and each key's description as a comment.

    Keys whose default is computed from others (``None`` in the model, e.g. the
    link inertias of a uniform bar) are written as comments.  The text parses
    back to the same scenario.
    """
    out = [f"# {_comment_text(line)}" if line else "#" for line in header.split("\n")]
    return "\n".join([*(out if header else []), *_commented(scenario)]) + "\n"
