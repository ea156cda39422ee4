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
import importlib
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cooplift.errors import ConfigError, CoopliftError
from cooplift.protocols import Controller, Disturbance, FloatArray, Plant, Trajectory
from cooplift.sim import SimSettings, SimulationResult, simulate

__all__ = [
    "KINDS",
    "Prepared",
    "ScenarioBase",
    "SimSection",
    "Strict",
    "builtin_names",
    "builtin_path",
    "builtin_text",
    "format_loc",
    "load_scenario",
    "parse_scenario",
    "with_overrides",
]

#: Scenario kinds and the module that implements each.
KINDS: dict[str, str] = {
    "single_arm": "cooplift.scenarios.single_arm",
    "dual_arm": "cooplift.scenarios.dual_arm",
    "quad_team": "cooplift.scenarios.quad_team",
}

BUILTIN_DIR = Path(__file__).parent / "builtin"


class Strict(BaseModel):
    """Base of every scenario section: unknown keys, NaN and inf are rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class SimSection(Strict):
    """``[sim]``: the fixed-step loop (see :class:`cooplift.sim.SimSettings`)."""

    t_final: float = Field(gt=0, le=3600, description="Duration of the run [s].")
    dt_control: float = Field(1e-3, gt=0, le=1.0, description="Control period [s].")
    dt_sim: float | None = Field(
        None, gt=0, le=1.0, description="RK4 step [s]; must divide dt_control; default dt_control."
    )
    state_bound: float = Field(
        1e4, gt=0, description="Stop as diverged when any state exceeds this magnitude."
    )
    log_every: int = Field(1, ge=1, description="Keep every k-th control sample in the log.")
    engine: Literal["auto", "python", "compiled"] = Field(
        "auto",
        description="Closed-loop engine: 'python' (the reference loop of cooplift.sim), "
        "'compiled' (a numba-compiled loop, where the kind has one) or 'auto' (compiled "
        "when available, else python).",
    )

    def settings(self) -> SimSettings:
        return SimSettings(
            t_final=self.t_final,
            dt_control=self.dt_control,
            dt_sim=self.dt_sim,
            state_bound=self.state_bound,
            log_every=self.log_every,
        )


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

    def run(self, progress: Callable[[float], None] | None = None) -> SimulationResult:
        res = simulate(
            self.plant,
            self.controller,
            self.trajectory,
            self.x0,
            self.settings,
            disturbance=self.disturbance,
            metadata=self.metadata,
            progress=progress,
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

    #: Controller names this kind accepts in ``[controller] type``.
    controller_types: ClassVar[tuple[str, ...]] = ()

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

    def run_compiled(self) -> SimulationResult | None:
        """Run with a compiled closed loop; ``None`` if this kind/configuration has none."""
        return None

    # -- shared ------------------------------------------------------------
    def run(self, progress: Callable[[float], None] | None = None) -> SimulationResult:
        """Run the scenario and return its result (check ``result.status``).

        ``sim.engine`` picks the reference Python loop or a compiled one; both
        produce the same :class:`SimulationResult` (the test suite checks that
        they agree).  ``sim.log_every = k > 1`` keeps every k-th sample of the
        time series; the loop itself logs every control sample, so the metrics
        stay exact (:meth:`SimulationResult.thinned`).
        """
        if self.sim.log_every > 1:
            every = self.sim.log_every
            full = self.model_copy(update={"sim": self.sim.model_copy(update={"log_every": 1})})
            return full.run(progress).thinned(every)
        if self.sim.engine != "python":
            res = self.run_compiled()
            if res is not None:
                return res
            if self.sim.engine == "compiled":
                raise ConfigError(
                    "sim.engine",
                    "'python' or 'auto' (no compiled loop for this scenario)",
                    "compiled",
                )
        prep = self.prepare()
        prep.metadata.setdefault("scenario", self.name)
        prep.metadata.setdefault("kind", self.kind)
        prep.metadata.setdefault("seed", self.seed)
        return prep.run(progress)

    def to_toml(self) -> str:
        """The scenario as a TOML document (comments are not kept)."""
        return dumps_toml(self.model_dump(mode="json", exclude_none=True))


# --------------------------------------------------------------------- loading
def format_loc(loc: Sequence[Any]) -> str:
    """``("arms", 1, "lengths", 2)`` -> ``"arms[1].lengths[2]"``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(document)"


def _explain(err: Mapping[str, Any]) -> str:
    typ = err.get("type", "")
    msg = str(err.get("msg", "invalid value"))
    ctx = err.get("ctx") or {}
    if typ == "extra_forbidden":
        return "a known key (check the spelling; `cooplift schema` lists them)"
    if typ == "missing":
        return "a value (this key is required)"
    if typ in ("finite_number",):
        return "a finite number"
    if typ == "greater_than":
        return f"a number > {ctx.get('gt')}"
    if typ == "greater_than_equal":
        return f"a number >= {ctx.get('ge')}"
    if typ == "less_than_equal":
        return f"a number <= {ctx.get('le')}"
    if typ == "less_than":
        return f"a number < {ctx.get('lt')}"
    if typ == "too_short":
        return f"a list of at least {ctx.get('min_length')} items"
    if typ == "too_long":
        return f"a list of at most {ctx.get('max_length')} items"
    if typ in ("model_type", "dict_type", "model_attributes_type"):
        return "a table of keys"
    if typ in ("list_type",):
        return "a list"
    if typ == "literal_error":
        return msg.replace("Input should be ", "")
    if typ == "value_error":
        return msg.removeprefix("Value error, ")
    return msg.replace("Input should be ", "").replace("input should be ", "")


def validation_to_config_error(err: ValidationError, prefix: Sequence[Any] = ()) -> ConfigError:
    """The first pydantic error as a :class:`ConfigError` naming the field path."""
    first = err.errors()[0]
    loc = [*prefix, *[p for p in first["loc"] if not _is_union_tag(p)]]
    got = first.get("input", ...)
    if first.get("type") in ("missing",):
        got = ...
    if isinstance(got, dict | list) and len(repr(got)) > 60:
        got = ...
    return ConfigError(format_loc(loc), _explain(first), got)


def _is_union_tag(p: Any) -> bool:
    return isinstance(p, str) and (p.startswith("function-") or ("[" in p and p.endswith("]")))


def scenario_class(kind: Any) -> type[ScenarioBase]:
    """The ``Scenario`` class of a kind."""
    if not isinstance(kind, str) or kind not in KINDS:
        raise ConfigError("kind", "one of " + ", ".join(repr(k) for k in KINDS), kind)
    try:
        module = importlib.import_module(KINDS[kind])
    except ModuleNotFoundError as err:  # pragma: no cover - a kind not built yet
        raise ConfigError("kind", f"an available kind ({kind!r} is not installed)", kind) from err
    return module.Scenario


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


def read_toml(path: Path, *, what: str = "SCENARIO") -> dict[str, Any]:
    """Read a TOML file, turning every failure into a one-line :class:`ConfigError`."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(what, "an existing file", str(path)) from None
    except IsADirectoryError:
        raise ConfigError(what, "a file, not a directory", str(path)) from None
    except OSError as err:
        raise ConfigError(what, f"a readable file ({err.strerror})", str(path)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(what, "a UTF-8 TOML text file", str(path)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(path), f"valid TOML ({err})") from None


def load_scenario(source: str | Path) -> ScenarioBase:
    """Load a scenario from a TOML file path or a built-in scenario name."""
    path = Path(source)
    if not path.is_file() and path.suffix != ".toml" and (BUILTIN_DIR / f"{source}.toml").is_file():
        path = BUILTIN_DIR / f"{source}.toml"  # a built-in name (even if a directory is so named)
    elif not path.exists() and path.suffix != ".toml":
        path = builtin_path(str(source))  # neither a file nor a built-in: say so
    return parse_scenario(read_toml(path))


def _set_path(doc: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    cur: Any = doc
    for i, key in enumerate(parts[:-1]):
        nxt = cur.get(key) if isinstance(cur, dict) else None
        if nxt is None:
            nxt = {}
            cur[key] = nxt
        if not isinstance(nxt, dict):
            raise ConfigError(".".join(parts[: i + 1]), "a table to descend into", nxt)
        cur = nxt
    cur[parts[-1]] = value


def with_overrides(scenario: ScenarioBase, overrides: Mapping[str, Any]) -> ScenarioBase:
    """A re-validated copy with dotted-path overrides, e.g. ``{"payload.mass": 3.0}``."""
    doc = copy.deepcopy(scenario.model_dump(mode="json", exclude_none=True))
    for key, value in overrides.items():
        _set_path(doc, key, value)
    return parse_scenario(doc)


# --------------------------------------------------------------------- TOML out
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise CoopliftError("cannot write a non-finite number to TOML")
        return repr(v)
    if isinstance(v, str):
        out = []
        for ch in v:
            if ch == "\\":
                out.append("\\\\")
            elif ch == '"':
                out.append('\\"')
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        return '"' + "".join(out) + '"'
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise CoopliftError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(doc: Mapping[str, Any], _prefix: str = "") -> str:
    """A small TOML writer for scenario documents (tables, arrays of tables, scalars)."""
    lines: list[str] = []
    tables: list[tuple[str, Any]] = []
    for k, v in doc.items():
        if isinstance(v, Mapping):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in tables:
        name = f"{_prefix}{k}"
        if isinstance(v, Mapping):
            lines.append("")
            lines.append(f"[{name}]")
            lines.append(dumps_toml(v, f"{name}.").strip("\n"))
        else:
            for item in v:
                lines.append("")
                lines.append(f"[[{name}]]")
                lines.append(dumps_toml(item, f"{name}.").strip("\n"))
    return "\n".join(line for line in lines if line is not None) + "\n"
