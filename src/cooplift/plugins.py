"""Components from outside cooplift: a scenario file names them, cooplift builds them.

A scenario section whose ``type`` is not a built-in name refers to a *factory*:

- ``type = "package.module:factory"``: an import path (module, colon, attribute);
- ``type = "pd-gravity"``: a short name registered by an installed package in the
  entry-point group of the role (:data:`GROUPS`), e.g. in its ``pyproject.toml``::

      [project.entry-points."cooplift.controllers"]
      pd-gravity = "mypkg.control:pd_gravity"

The factory is called as ``factory(context, params)``: ``context`` is a
:class:`BuildContext` (the nominal model, the plant, the trajectory, the
disturbance, the control period, the seed) and ``params`` the section's
``params`` table.  If the factory declares ``Params`` (a pydantic model class,
as an attribute or as the annotation of its second argument), the table is
validated with it and the factory receives the model instance; errors name
the field, e.g. ``controller.params.kp[1]``.  Otherwise it receives a plain
dict.

Which roles take a plugin depends on the scenario kind (its class's
``plugin_roles``).  ``single_arm`` takes all four, built in the order
trajectory, plant, disturbance, controller: each factory's context holds the
components already built and, for its own role, the built-in component it
replaces (so a plugin may wrap it).  ``dual_arm`` takes a controller (its
context's ``model`` is the nominal :class:`~cooplift.plants.dual_arm.DualArm`), and
``quad_team`` in carry mode a controller of the whole team (``model``: the nominal
:class:`~cooplift.plants.quad_team.TeamParams`).

Loading a plugin imports its module, which runs that module's code, as any
Python import does: only name modules you trust.  :func:`cooplift.scenarios.plugin_modules` lists
the modules a scenario document would import without importing them
(``cooplift validate`` prints them).  The module must be importable in every
process that runs the scenario (install it, or put its folder on ``PYTHONPATH``):
worker processes of the capacity search and of sweeps import it by name.
"""

from __future__ import annotations

import importlib
import inspect
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from cooplift.errors import ConfigError, CoopliftError
from cooplift.protocols import FloatArray

__all__ = [
    "GROUPS",
    "BuildContext",
    "KernelController",
    "KernelPlant",
    "PluginRef",
    "build",
    "build_plugin",
    "builtin_factory",
    "check_type",
    "is_plugin_type",
    "module_of",
    "register_builtin",
    "registered_builtins",
    "resolve",
]

#: Entry-point group of each plugin role.
GROUPS: dict[str, str] = {
    "controller": "cooplift.controllers",
    "plant": "cooplift.plants",
    "trajectory": "cooplift.trajectories",
    "disturbance": "cooplift.disturbances",
}


@dataclass(frozen=True)
class BuildContext:
    """What a plugin factory receives besides its own parameters.

    Attributes
    ----------
    kind
        Scenario kind (``"single_arm"``, ...).
    model
        The controller's nominal model (for ``single_arm``: the
        :class:`~cooplift.plants.arm.PlanarArm` with the payload, nominal
        parameters even when the plant is perturbed).
    plant, trajectory, disturbance
        The simulation plant, the trajectory and the disturbance of the run
        (``None``: none), as far as they are built; for the factory's own role,
        the built-in component it replaces.
    dt_control
        Control period [s].
    seed
        The scenario seed (for a component that draws random numbers).
    scenario
        The validated scenario document being built (read it, do not change it), or
        ``None``.
    """

    kind: str
    model: Any
    plant: Any
    trajectory: Any
    dt_control: float
    seed: int
    disturbance: Any = None
    scenario: Any = None


@dataclass(frozen=True)
class PluginRef:
    """A resolved plugin reference: ``module:attr`` (and the name it was given by)."""

    module: str
    attr: str
    name: str

    @property
    def path(self) -> str:
        return f"{self.module}:{self.attr}"


def is_plugin_type(name: str) -> bool:
    """True if ``name`` is an import path (``module:attr``) rather than a short name."""
    return ":" in name


def module_of(name: str, field: str) -> str:
    """The module an import-path plugin ``name`` (``package.module:factory``) names,
    checked for syntax only (not imported); ``field`` is named in the error."""
    return _split(name, field, name)[0]


def _split(path: str, field: str, name: str) -> tuple[str, str]:
    module, _, attr = path.partition(":")
    parts = module.split(".")
    if (
        not attr
        or not all(p.isidentifier() for p in parts)
        or not all(a.isidentifier() for a in attr.split("."))
    ):
        raise ConfigError(field, "an import path 'package.module:factory'", name)
    return module, attr


def resolve(name: str, role: str, field: str) -> PluginRef:
    """Resolve ``name`` (import path or registered short name) without importing it."""
    if is_plugin_type(name):
        return PluginRef(*_split(name, field, name), name)
    group = GROUPS[role]
    from importlib.metadata import entry_points  # slow to import; only for named plugins

    found = [ep for ep in entry_points(group=group) if ep.name == name]
    if not found:
        raise ConfigError(
            field,
            f"a built-in {role}, 'package.module:factory' or a name registered in "
            f"the entry-point group {group!r}",
            name,
        )
    return PluginRef(*_split(found[0].value, field, name), name)


def _params_model(factory: Any) -> type[BaseModel] | None:
    declared = getattr(factory, "Params", None)
    if isinstance(declared, type) and issubclass(declared, BaseModel):
        return declared
    try:
        hints = typing.get_type_hints(factory)
        sig = inspect.signature(factory)
    except (TypeError, ValueError, NameError):
        return None
    names = [p.name for p in sig.parameters.values()]
    if len(names) >= 2:
        ann = hints.get(names[1])
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            return ann
    return None


def _no_unknown_keys(model: type[BaseModel], params: Mapping[str, Any], role: str) -> None:
    """A key the model does not declare is a typo, not a default: refuse it in one line.

    pydantic drops unknown keys unless the model says ``extra="forbid"`` (then it reports
    them itself) or ``extra="allow"`` (then the model wants them), so a misspelt parameter
    would otherwise run the factory's default silently.
    """
    if model.model_config.get("extra") in ("allow", "forbid"):
        return
    known = set(model.model_fields)
    for info in model.model_fields.values():
        for alias in (info.alias, info.validation_alias):
            if isinstance(alias, str):
                known.add(alias)
    for key in params:
        if key not in known:
            raise ConfigError(
                f"{role}.params.{key}",
                f"a key of {model.__name__} ({', '.join(sorted(model.model_fields)) or 'none'})",
                params[key],
            )


def _raised(err: BaseException) -> str:
    """``Type: first line`` of a plugin's exception (``SystemExit(code)`` for sys.exit)."""
    if isinstance(err, SystemExit):
        return f"SystemExit({err.code!r}) raised"
    text = str(err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0]}" if text else type(err).__name__


def _where(err: BaseException) -> str:
    """`` at file:line`` of the innermost frame of ``err`` in the plugin's code, or ``""``."""
    from cooplift.sim.period import user_frames

    frames = user_frames(err, limit=1)
    return f" at {frames[0].split(' in ')[0]}" if frames else ""


def load(ref: PluginRef, field: str) -> Any:
    """Import the plugin's module and return its factory (a one-line error if it fails)."""
    try:
        obj: Any = importlib.import_module(ref.module)
    except ImportError as err:
        raise ConfigError(
            field,
            f"an importable module ({err}; install it or add its folder to PYTHONPATH)",
            ref.name,
        ) from None
    except (Exception, SystemExit) as err:  # the module's own code failed (sys.exit included)
        raise ConfigError(
            field,
            f"a module that imports without error ({_raised(err)} while importing "
            f"{ref.module!r}{_where(err)})",
            ref.name,
        ) from None
    for part in ref.attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(field, f"a name defined in module {ref.module!r}", ref.name)
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(field, "a callable factory", ref.name)
    return obj


def build_plugin(
    name: str, role: str, field: str, context: BuildContext, params: Mapping[str, Any]
) -> Any:
    """Resolve, import, validate ``params`` and call the factory; return what it builds."""
    from cooplift._validation import validation_to_config_error

    ref = resolve(name, role, field)
    factory = load(ref, field)
    model = _params_model(factory)
    if model is not None:
        _no_unknown_keys(model, params, role)
        try:
            arg: Any = model.model_validate(dict(params))
        except ValidationError as err:
            raise validation_to_config_error(err, prefix=(role, "params")) from None
    else:
        arg = dict(params)
    try:
        built = factory(context, arg)
    except ConfigError:
        raise
    except (Exception, SystemExit) as err:  # the plugin's own failure (sys.exit included)
        raise ConfigError(
            field,
            f"a factory called as factory(context, params) ({_raised(err)}{_where(err)})",
            ref.name,
        ) from None
    verb = {
        "controller": "update",
        "plant": "derivative",
        "trajectory": "__call__",
        "disturbance": "force",
    }[role]
    if not callable(getattr(built, verb, None)):
        raise ConfigError(field, f"a factory that returns a {role} (with {verb}())", ref.name)
    return built


#: Factories of the built-in components by ``(scenario kind, role, type name)``, called
#: as ``factory(context, section)`` with the validated scenario section (register_builtin).
_BUILTINS: dict[tuple[str, str, str], Callable[[BuildContext, Any], Any]] = {}

_F = typing.TypeVar("_F", bound=Callable[[BuildContext, Any], Any])


def register_builtin(kind: str, role: str, name: str) -> Callable[[_F], _F]:
    """Register ``factory(context, section)`` as the built-in ``name`` of ``role`` in ``kind``.

    Built-in and plugin components are then built by one function, :func:`build`; the
    built-in's section is the scenario's own (validated) section rather than a ``params``
    table.  Registering a name twice is a programming error.
    """
    if role not in GROUPS:
        raise ValueError(f"unknown role {role!r} (one of {sorted(GROUPS)})")

    def add(factory: _F) -> _F:
        key = (kind, role, name)
        if key in _BUILTINS:
            raise ValueError(f"built-in {role} {name!r} of {kind} registered twice")
        _BUILTINS[key] = factory
        return factory

    return add


def builtin_factory(kind: str, role: str, name: str) -> Callable[[BuildContext, Any], Any] | None:
    """The registered built-in factory of ``name`` (None if ``name`` is not a built-in)."""
    return _BUILTINS.get((kind, role, name))


def registered_builtins(kind: str, role: str) -> tuple[str, ...]:
    """The built-in type names registered for ``role`` in ``kind``, sorted."""
    return tuple(sorted(n for k, r, n in _BUILTINS if k == kind and r == role))


def build(
    name: str,
    role: str,
    field: str,
    context: BuildContext,
    params: Mapping[str, Any],
    section: Any = None,
) -> Any:
    """Build the component ``name`` of ``role``: the built-in registered for
    ``context.kind`` (called with ``section``), else the plugin (:func:`build_plugin`)."""
    factory = builtin_factory(context.kind, role, name)
    if factory is not None:
        return factory(context, section)
    return build_plugin(name, role, field, context, params)


def check_type(name: str, role: str, builtins: tuple[str, ...]) -> str:
    """A section's ``type``: a built-in name, or a plugin reference that resolves (not imported).

    Raises ``ValueError`` (for a pydantic validator) naming what is expected.
    """
    if name in builtins:
        return name
    try:
        resolve(name, role, f"{role}.type")  # syntax / registration only
    except ConfigError as err:
        other = err.expected.removeprefix(f"a built-in {role}, ")
        raise ValueError(" or ".join(repr(b) for b in builtins) + f" or {other}") from None
    return name


def _kernel_path(fn: Any) -> str:
    """``package.module:function`` of an ``njit`` kernel (checked to import back to it)."""
    py = getattr(fn, "py_func", fn)
    module, name = getattr(py, "__module__", None), getattr(py, "__qualname__", "")
    if not module or not name.isidentifier():
        raise ConfigError("kernel", "a module-level numba.njit(cache=True) function", fn)
    try:
        back = getattr(importlib.import_module(module), name, None)
    except ImportError:
        back = None
    if back is not fn:
        raise ConfigError("kernel", f"a function importable as {module}:{name}", fn)
    return f"{module}:{name}"


class KernelController:
    """A controller whose law is one kernel: its Python ``update`` derived from its spec.

    ``KernelController(update, n_inputs, params=..., state=...)``: ``update`` is
    an ``numba.njit(cache=True)`` function with the standard controller
    signature ``update(t, x, q_r, qd_r, qdd_r, u, diag, <records>) -> int``,
    its records named by its own parameters after ``diag`` and found by name in
    ``params`` (read-only) and ``state`` (updated in place).  :meth:`compiled`
    offers it to the compiled engine; :meth:`update` calls the same kernel with
    the same records, so both engines run one law and agree to the last bit.

    Attributes
    ----------
    spec
        The :class:`~cooplift.protocols.KernelSpec` (named records).
    """

    def __init__(
        self,
        update: Any,
        n_inputs: int,
        *,
        params: Mapping[str, Any],
        state: Mapping[str, Any] | None = None,
        diagnostics: Mapping[str, int] | None = None,
        on_request: Any = None,
    ) -> None:
        from cooplift.protocols import KernelSpec

        self.spec = KernelSpec(
            "controller",
            {"update": _kernel_path(update)},
            params=dict(params),
            state=dict(state or {}),
            diagnostics=dict(diagnostics or {}),
            on_request=on_request,
        )
        self.n_inputs = int(n_inputs)
        self._fn = update
        self._records = self.spec.arguments("update")  # the kernel's names, checked once
        self._diag = np.zeros(sum(int(v) for v in self.spec.diagnostics.values()))

    def update(self, t: float, state: FloatArray, reference: Any) -> FloatArray:
        """The kernel's command at ``t`` (a request is served by ``on_request``, then again).

        ``u`` starts as NaN, so an entry the kernel does not write ends the run as a
        non-finite command rather than passing memory on as torque.
        """
        from cooplift.protocols import MAX_REQUESTS_PER_STEP

        u = np.full(self.n_inputs, np.nan)
        served = 0
        while True:
            req = self._fn(
                t,
                state,
                reference.position,
                reference.velocity,
                reference.acceleration,
                u,
                self._diag,
                *self._records,
            )
            if not req:
                return u
            if self.spec.on_request is None:
                raise CoopliftError(
                    f"controller kernel {self.spec.functions['update']} "
                    f"returned request {req} and has no on_request"
                )
            if served == MAX_REQUESTS_PER_STEP:
                raise CoopliftError(
                    f"controller kernel {self.spec.functions['update']} still returned "
                    f"request {req} after {served} on_request calls at t = {t:g} s"
                )
            self.spec.on_request(int(req), t)
            served += 1

    @property
    def diagnostics(self) -> dict[str, FloatArray]:
        """The kernel's logged diagnostics of the last ``update``, by name."""
        out, col = {}, 0
        for name, size in self.spec.diagnostics.items():
            out[name] = self._diag[col : col + int(size)].copy()
            col += int(size)
        return out

    def compiled(self) -> Any:
        return self.spec


#: Attributes a :class:`KernelPlant` copies from the plant it is ``like``.
PLANT_FACTS = (
    "n_states",
    "n_inputs",
    "n_disturbance",
    "state_names",
    "input_names",
    "task_names",
    "input_groups",
    "task_groups",
)


class KernelPlant:
    """A plant whose model is three kernels: its Python methods derived from its spec.

    ``KernelPlant(derivative, actuate, task, like=plant, params=..., state=...)``:
    ``numba.njit(cache=True)`` functions with the standard plant signatures
    (``derivative(t, x, u, d, xdot, ...)``, ``actuate(x, u_cmd, u_app, lo, hi,
    ...)``, ``task(x, y, ...)``), each taking the records it names from
    ``params`` and ``state``.  The dimensions, names and groups are those of
    ``like`` (e.g. the built-in plant the factory receives as ``context.plant``)
    unless given in ``facts``.  An input is saturated when the applied value
    differs from the command (as the compiled loop logs it).
    """

    def __init__(
        self,
        derivative: Any,
        actuate: Any,
        task: Any,
        *,
        like: Any = None,
        params: Mapping[str, Any],
        state: Mapping[str, Any] | None = None,
        facts: Mapping[str, Any] | None = None,
    ) -> None:
        from cooplift.protocols import KernelSpec

        given = dict(facts or {})
        for name in PLANT_FACTS:
            if name not in given:
                if like is None:
                    raise ConfigError(f"plant.{name}", "a value in facts, or a plant to be like")
                given[name] = getattr(like, name)
        for name, value in given.items():
            setattr(self, name, value)
        fns = {"derivative": derivative, "actuate": actuate, "task": task}
        self.spec = KernelSpec(
            "plant",
            {k: _kernel_path(f) for k, f in fns.items()},
            params=dict(params),
            state=dict(state or {}),
        )
        self._fns = fns
        self._records = {slot: self.spec.arguments(slot) for slot in fns}

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        xdot = np.full(int(self.n_states), np.nan)  # type: ignore[attr-defined]
        self._fns["derivative"](t, x, u, d, xdot, *self._records["derivative"])
        return xdot

    def _actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, ...]:
        m = int(self.n_inputs)  # type: ignore[attr-defined]
        ua, lo, hi = np.full(m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
        self._fns["actuate"](
            x, np.asarray(u_cmd, dtype=float), ua, lo, hi, *self._records["actuate"]
        )
        return ua, lo, hi

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, Any]:
        ua, _, _ = self._actuate(x, u_cmd)
        return ua, ua != u_cmd

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        _, lo, hi = self._actuate(x, np.zeros(int(self.n_inputs)))  # type: ignore[attr-defined]
        return lo, hi

    def task_output(self, x: FloatArray) -> FloatArray:
        y = np.full(len(self.task_names), np.nan)  # type: ignore[attr-defined]
        self._fns["task"](x, y, *self._records["task"])
        return y

    def compiled(self) -> Any:
        return self.spec
