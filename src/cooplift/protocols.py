"""The contracts between cooplift's components, one verb each.

The signal flows trajectory -> controller -> actuator -> plant, with a
disturbance acting on the plant::

    ref = trajectory(t)                       # Trajectory.__call__
    u_cmd = controller.update(t, x_meas, ref) # Controller.update
    u_app, sat = plant.actuate(x, u_cmd)      # Plant.actuate (actuator model)
    xdot = plant.derivative(t, x, u_app, d)   # Plant.derivative, d = disturbance.force(t, x)

The simulation loop (:mod:`cooplift.sim`) holds ``u_app`` constant over a
control period (zero-order hold) and integrates ``derivative`` with RK4.

Any object with the right methods satisfies a protocol; no inheritance is
needed.  :func:`cooplift.sim.check_components` is the conformance check that
the test suite runs over every built-in plant and controller.

Compiled speed (optional).  A component may also define ``compiled()``,
returning a :class:`KernelSpec` (its law as ``numba.njit`` functions with the
standard signature of its role, named by import path, and the arrays they
read and update) or ``None``.  The compiled engine
(:mod:`cooplift.sim.compiled.compose`) runs a closed loop compiled only when
every component of the loop offers kernels; ``sim.engine = "auto"`` otherwise
runs the Python loop and records why.  The standard signatures are listed in
:data:`KERNEL_SIGNATURES` and described in ``docs/extending.md``.  A component whose
kernel reads values drawn beforehand (e.g. turbulence samples) may accept
``compiled(horizon=...)``: the engine then passes the run's length [s].
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ADVANCE_DISTURBANCE",
    "KERNEL_SIGNATURES",
    "MAX_REQUESTS_PER_STEP",
    "STANDARD_ARGS",
    "Controller",
    "Disturbance",
    "FloatArray",
    "KernelSpec",
    "NoDisturbance",
    "Plant",
    "Reference",
    "ReportsDiagnostics",
    "Trajectory",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired motion at one instant.

    Attributes
    ----------
    position
        Desired generalised coordinates in the controller's coordinates
        (joint angles in rad for an arm, ``(x, y, z, psi)`` in m and rad for a
        flying team).
    velocity
        Their first time derivative.
    acceleration
        Their second time derivative (the feed-forward a controller may use).
    task
        Desired task-space output used for error metrics (end-effector
        position in m, payload position in m).  Compared with
        :meth:`Plant.task_output`.
    """

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    task: FloatArray = field(default_factory=lambda: np.zeros(0))


#: The standard kernel signatures, per role and slot (``n`` states, ``m`` inputs,
#: ``nq`` reference coordinates, ``ny`` task outputs, ``nd`` disturbance inputs).
#: Outputs are preallocated arrays the kernel writes; ``*params, *state`` are the
#: entries of the :class:`KernelSpec` tuples, passed as separate arguments (the
#: engine unpacks the tuples once per run, not in the loop).
KERNEL_SIGNATURES: dict[str, dict[str, str]] = {
    "controller": {
        "update": "update(t, x[n], q_r[nq], qd_r[nq], qdd_r[nq], u[m], diag[k], *params, "
        "*state) -> int  (0: done; > 0: a request the component's on_request serves, "
        "then update is called again for the same step)",
    },
    "plant": {
        "derivative": "derivative(t, x[n], u[m], d[nd], xdot[n], *params, *state) -> None",
        "actuate": "actuate(x[n], u_cmd[m], u_app[m], lo[m], hi[m], *params, *state) -> None",
        "task": "task(x[n], y[ny], *params, *state) -> None",
        "monitor": "optional: monitor(t, x[n], out[k], *params, *state) -> None  (the "
        "plant's logged diagnostics, named with their lengths in the spec's diagnostics)",
        "advance": "optional: advance(t, x[n], u[m], d0[nd], d1[nd], d2[nd], h, *params, "
        "*state) -> int  (one physics step of h from t in place, instead of the loop's RK4: "
        "a hybrid plant's own event location, impulses and discrete mode in x; d0, d1, d2 "
        "the disturbance at t, t + h/2, t + h read at the step's start state; 0: done, "
        "> 0: a failure the spec's on_request(code, t) raises)",
    },
    "trajectory": {
        "evaluate": "evaluate(t, q[nq], qd[nq], qdd[nq], task[ny], *params, *state) -> bool  "
        "(False: no reference at t, e.g. an unreachable pose)",
    },
    "disturbance": {"force": "force(t, x[n], d[nd], *params, *state) -> None"},
}


#: Why a plant that steps itself (``advance``) refuses a disturbance read off the state: it
#: reads the disturbance once per physics step, at the step's start state.
ADVANCE_DISTURBANCE = (
    "a disturbance that does not depend on the state (a plant that steps itself reads "
    "it at each physics step's start state)"
)

#: Arguments of each slot before its records (the ones of :data:`KERNEL_SIGNATURES`).
STANDARD_ARGS: dict[tuple[str, str], int] = {
    ("controller", "update"): 7,
    ("plant", "derivative"): 5,
    ("plant", "actuate"): 5,
    ("plant", "task"): 2,
    ("plant", "monitor"): 3,
    ("plant", "advance"): 7,
    ("trajectory", "evaluate"): 5,
    ("disturbance", "force"): 3,
}


#: Requests (``update`` returning ``code > 0``) one control step may make; the next one
#: is the component's failure: an ``on_request`` that does not change what the kernel
#: asks for would otherwise loop for ever.
MAX_REQUESTS_PER_STEP = 8


@dataclass(frozen=True)
class KernelSpec:
    """The compiled form of a component, returned by its optional ``compiled()``.

    Attributes
    ----------
    role
        ``"controller"``, ``"plant"``, ``"trajectory"`` or ``"disturbance"``.
    functions
        Slot name -> ``"package.module:function"`` of an ``@njit(cache=True)``
        function with the slot's standard signature (:data:`KERNEL_SIGNATURES`).
        The engine imports them by name into a generated loop module, so the
        loop is cached on disk like any numba function.
    params
        Read-only records (arrays, floats, integers) passed to the slots after
        their standard arguments.  Either a mapping name -> value (*named*
        records: each kernel lists the names it reads as its parameters after
        the standard ones, in any order, and gets exactly those) or a tuple
        passed whole, in order, to every slot (the positional form of the
        built-in kernels).
    state
        Arrays the kernels update (integrator states, warm starts, workspaces),
        named or positional like ``params`` (one form for both); the component
        keeps references to them, so the Python object sees the state the
        compiled loop leaves.
    diagnostics
        Controllers: name -> length of each logged diagnostic; ``update`` writes
        them, in this order, into its ``diag`` argument.  Plants with the
        optional ``monitor`` slot: the same for what ``monitor`` writes.
    on_request
        Controllers: ``on_request(code, t)`` is called in Python when ``update``
        returns ``code > 0`` (e.g. a Riccati solve the kernel cannot do); it
        updates ``state`` and may raise a :class:`~cooplift.errors.CoopliftError`
        (which ends the run with the matching status, as in the Python loop).
        A step whose kernel still requests after :data:`MAX_REQUESTS_PER_STEP`
        served requests ends the run as a controller failure (no endless loop).
        Plants with the optional ``advance`` slot: ``on_request(code, t)`` is called
        when ``advance`` returns ``code > 0`` and raises the plant's error (the run
        ends with its status, as when the Python plant raises it).
    finish
        Called once after the run (e.g. to copy the last solution back).
    """

    role: str
    functions: Mapping[str, str]
    params: tuple | Mapping[str, Any] = ()
    state: tuple | Mapping[str, Any] = ()
    diagnostics: Mapping[str, int] = field(default_factory=dict)
    on_request: Callable[[int, float], None] | None = None
    finish: Callable[[], None] | None = None

    def __post_init__(self) -> None:
        if self.named:  # one form for both: an empty tuple is no records
            for name in ("params", "state"):
                value = getattr(self, name)
                if isinstance(value, tuple) and not value:
                    object.__setattr__(self, name, {})
                elif not isinstance(value, Mapping):
                    raise TypeError(
                        f"KernelSpec.{name}: named records (a mapping) like the "
                        f"other, got {type(value).__name__}"
                    )
            both = [v for v in self.params if v in self.state]  # type: ignore[operator]
            bad = [v for v in [*self.params, *self.state] if not str(v).isidentifier()]
            if both or bad:
                raise TypeError(
                    f"KernelSpec: record names must be distinct identifiers ({both + bad})"
                )

    @property
    def named(self) -> bool:
        """The records are named (mappings), not positional tuples."""
        return isinstance(self.params, Mapping) or isinstance(self.state, Mapping)

    def kernel(self, slot: str) -> Any:
        """The kernel function of ``slot`` (its ``package.module:function`` imported)."""
        import importlib

        module, _, attr = self.functions[slot].partition(":")
        return getattr(importlib.import_module(module), attr)

    def records(self, slot: str) -> list[str]:
        """The record names the kernel of ``slot`` takes after its standard arguments.

        Named records only.  Read off the kernel's own signature; a name that
        is neither in ``params`` nor in ``state`` is a
        :class:`~cooplift.errors.ConfigError` naming the kernel.
        """
        import inspect

        from cooplift.errors import ConfigError

        ref = self.functions[slot]
        fn = self.kernel(slot)
        try:
            params = list(inspect.signature(getattr(fn, "py_func", fn)).parameters.values())
        except (TypeError, ValueError):
            raise ConfigError(f"{self.role} kernel {ref}", "a Python function", fn) from None
        std = STANDARD_ARGS[(self.role, slot)]
        plain = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        if len(params) < std or any(p.kind not in plain for p in params):
            raise ConfigError(
                f"{self.role} kernel {ref}",
                f"the {slot} signature ({std} standard arguments, then named "
                "records; no *args or keyword-only arguments)",
                [p.name for p in params],
            )
        names = [p.name for p in params[std:]]
        known = [*self.params, *self.state]
        unknown = [v for v in names if v not in known]
        if unknown:
            raise ConfigError(
                f"{self.role} kernel {ref}",
                f"records named in its KernelSpec ({', '.join(known) or 'none'})",
                unknown,
            )
        return names

    def arguments(self, slot: str) -> tuple:
        """The records passed to ``slot``'s kernel after its standard arguments, in order."""
        if not self.named:
            return (*self.params, *self.state)
        rec = {**self.params, **self.state}  # type: ignore[dict-item]
        return tuple(rec[v] for v in self.records(slot))

    def call(self, slot: str, *standard: Any) -> Any:
        """Call ``slot``'s kernel with its ``standard`` arguments and its records.

        What a component's Python method does with its kernel (see
        :func:`cooplift.plugins.kernel_controller`): the same function, the same
        records, so the Python and the compiled loop run one law.
        """
        return self.kernel(slot)(*standard, *self.arguments(slot))


@runtime_checkable
class Trajectory(Protocol):
    """A desired motion; evaluating it at ``t`` (s) gives a :class:`Reference`."""

    def __call__(self, t: float) -> Reference: ...


@runtime_checkable
class Controller(Protocol):
    """A feedback law.

    ``update`` is called once per control period, in time order, with the
    measured state; it may keep internal state (integrators, warm starts).
    Build a fresh controller for each run.
    """

    def update(self, t: float, state: FloatArray, reference: Reference) -> FloatArray: ...


@runtime_checkable
class ReportsDiagnostics(Protocol):
    """Optional: a controller whose internal signals the simulation logs.

    After every ``update`` the loop copies ``diagnostics`` (name -> 1-D array of
    fixed length) into the result's ``extras``.
    """

    @property
    def diagnostics(self) -> Mapping[str, FloatArray]: ...


@runtime_checkable
class Disturbance(Protocol):
    """An external input acting on a plant (force, wind velocity, ...).

    The meaning and length of the returned vector are defined by the plant it
    is paired with (``Plant.n_disturbance``).
    """

    def force(self, t: float, state: FloatArray) -> FloatArray: ...


class NoDisturbance:
    """The default disturbance: a zero vector of the requested length."""

    def __init__(self, size: int = 0) -> None:
        self._zero = np.zeros(size)

    def force(self, t: float, state: FloatArray) -> FloatArray:
        return self._zero

    def compiled(self) -> KernelSpec:
        return KernelSpec("disturbance", {"force": "cooplift.disturbances._kernels:no_force"})


@runtime_checkable
class Plant(Protocol):
    """A continuous-time model with an actuator.

    Attributes
    ----------
    n_states, n_inputs, n_disturbance
        Dimensions of ``x``, ``u`` and the disturbance vector.
    state_names, input_names, task_names
        Labels (with units in brackets) for logs and plots.
    input_groups, task_groups
        Named slices, e.g. ``{"left": slice(0, 3), "right": slice(3, 6)}``:
        metrics are computed per group.

    Optionally a plant may define ``monitor(t, x) -> Mapping[str, ndarray]``
    (e.g. a closed-chain constraint violation); the loop logs it into the
    result's ``extras`` at every control sample.
    """

    # read-only members: a plant may hold them as plain attributes of narrower types
    @property
    def n_states(self) -> int: ...
    @property
    def n_inputs(self) -> int: ...
    @property
    def n_disturbance(self) -> int: ...
    @property
    def state_names(self) -> Sequence[str]: ...
    @property
    def input_names(self) -> Sequence[str]: ...
    @property
    def task_names(self) -> Sequence[str]: ...
    @property
    def input_groups(self) -> Mapping[str, slice]: ...
    @property
    def task_groups(self) -> Mapping[str, slice]: ...

    def derivative(self, t: float, x: FloatArray, u: FloatArray, d: FloatArray) -> FloatArray:
        """Time derivative of the state for applied input ``u``."""
        ...

    def actuate(self, x: FloatArray, u_cmd: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Apply the actuator model: ``(applied input, per-input saturated flag)``.

        Saturation lives here, in the plant's actuator model; the simulation
        logs both the command and the applied input.
        """
        ...

    def task_output(self, x: FloatArray) -> FloatArray:
        """Task-space output (end-effector or payload position) for error metrics."""
        ...

    def input_limits(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Actuator envelope at state ``x``: ``(lower, upper)`` per input."""
        ...
