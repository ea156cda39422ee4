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
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "KERNEL_SIGNATURES",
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
    },
    "trajectory": {
        "evaluate": "evaluate(t, q[nq], qd[nq], qdd[nq], task[ny], *params, *state) -> bool  "
        "(False: no reference at t, e.g. an unreachable pose)",
    },
    "disturbance": {"force": "force(t, x[n], d[nd], *params, *state) -> None"},
}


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
        Tuple of read-only arguments (arrays, floats, integers) passed to every slot
        after its standard arguments.
    state
        Tuple of arrays the kernels update (integrator states, warm starts,
        workspaces); the component keeps references to them, so the Python
        object sees the state the compiled loop leaves.
    diagnostics
        Controllers: name -> length of each logged diagnostic; ``update`` writes
        them, in this order, into its ``diag`` argument.  Plants with the
        optional ``monitor`` slot: the same for what ``monitor`` writes.
    on_request
        Controllers: ``on_request(code, t)`` is called in Python when ``update``
        returns ``code > 0`` (e.g. a Riccati solve the kernel cannot do); it
        updates ``state`` and may raise a :class:`~cooplift.errors.CoopliftError`
        (which ends the run with the matching status, as in the Python loop).
    finish
        Called once after the run (e.g. to copy the last solution back).
    """

    role: str
    functions: Mapping[str, str]
    params: tuple = ()
    state: tuple = ()
    diagnostics: Mapping[str, int] = field(default_factory=dict)
    on_request: Callable[[int, float], None] | None = None
    finish: Callable[[], None] | None = None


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
