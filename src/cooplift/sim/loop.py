"""Fixed-step closed-loop simulation.

The controller runs at the control period ``dt_control`` and its output is held
constant (zero-order hold) while the plant is integrated with the classical
fourth-order Runge-Kutta method at ``dt_sim`` (which must divide
``dt_control``).  No adaptive integrator is used: the controllers contain
switching laws and saturations, across which an adaptive step controller
would chatter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cooplift.errors import ConfigError
from cooplift.protocols import (
    Controller,
    Disturbance,
    FloatArray,
    NoDisturbance,
    Plant,
    Reference,
    Trajectory,
)
from cooplift.sim.period import rk4_step
from cooplift.sim.result import SimulationResult

if TYPE_CHECKING:
    from cooplift.requirements import Requirements

__all__ = ["SimSettings", "check_components", "rk4_step", "simulate"]


@dataclass(frozen=True)
class SimSettings:
    """Settings of the fixed-step loop.

    Attributes
    ----------
    t_final
        Duration of the run [s].
    dt_control
        Control period: the controller is called every ``dt_control`` seconds [s].
    dt_sim
        Integration step; ``None`` means ``dt_control``.  Must divide
        ``dt_control`` exactly [s].
    state_bound
        The run stops with ``ExitStatus.DIVERGED`` once any state component
        exceeds this magnitude [state units].
    log_every
        Keep every ``log_every``-th control sample in the *saved* time series
        (1 = all).  The result holds every sample, so metrics, margins and
        verdicts never depend on it.
    """

    t_final: float
    dt_control: float = 1e-3
    dt_sim: float | None = None
    state_bound: float = 1e4
    log_every: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_final) and self.t_final > 0):
            raise ConfigError("sim.t_final", "a positive number of seconds", self.t_final)
        if not (math.isfinite(self.dt_control) and self.dt_control > 0):
            raise ConfigError("sim.dt_control", "a positive number of seconds", self.dt_control)
        if self.dt_control > self.t_final:
            raise ConfigError(
                "sim.dt_control", "a period no longer than sim.t_final", self.dt_control
            )
        periods = self.t_final / self.dt_control
        if abs(periods - round(periods)) > 1e-9 * max(1.0, periods):
            raise ConfigError(
                "sim.t_final",
                f"a whole number of control periods (sim.dt_control = {self.dt_control:g} s)",
                self.t_final,
            )
        if self.dt_sim is not None:
            if not (math.isfinite(self.dt_sim) and self.dt_sim > 0):
                raise ConfigError("sim.dt_sim", "a positive number of seconds", self.dt_sim)
            ratio = self.dt_control / self.dt_sim
            if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
                raise ConfigError(
                    "sim.dt_sim", "a step that divides sim.dt_control exactly", self.dt_sim
                )
        if not self.state_bound > 0:
            raise ConfigError("sim.state_bound", "a positive number", self.state_bound)
        if self.log_every < 1:
            raise ConfigError("sim.log_every", "an integer >= 1", self.log_every)

    @property
    def n_control_steps(self) -> int:
        """Number of control periods in the run."""
        return round(self.t_final / self.dt_control)

    @property
    def substeps(self) -> int:
        """Integration steps per control period."""
        return 1 if self.dt_sim is None else round(self.dt_control / self.dt_sim)


def simulate(
    plant: Plant,
    controller: Controller,
    trajectory: Trajectory,
    x0: FloatArray,
    settings: SimSettings,
    *,
    disturbance: Disturbance | None = None,
    metadata: Mapping[str, object] | None = None,
    progress: Callable[[float], None] | None = None,
    keep_series: bool = True,
    requirements: Requirements | None = None,
) -> SimulationResult:
    """Run a closed loop on its Python components and return a :class:`SimulationResult`.

    The loop is the one body of :func:`cooplift.sim.compiled.compose.loop_source`,
    run as plain Python with every slot calling the Python component
    (:func:`~cooplift.sim.compiled.compose.run_python`): the reference the
    compiled engine reproduces to the last bit.

    Parameters
    ----------
    plant
        The true plant (possibly with perturbed parameters).
    controller
        The feedback law (built from nominal parameters).  It receives the
        plant state as measurement; measurement noise, if any, is the
        controller's business.
    trajectory
        Desired motion.
    x0
        Initial plant state.
    settings
        Step sizes and duration.
    disturbance
        External input passed to ``plant.derivative``; zero by default.
    metadata
        Stored in the result (scenario name, seed, ...).
    progress
        Optional callback receiving the fraction of the run completed.
    keep_series
        False: keep no time series; the metrics (and the margins of
        ``requirements``) are computed block by block as the run goes
        (:class:`~cooplift.sim.metrics.RunStats`), so memory does not grow with
        the simulated time.  They equal those of a run that kept its series.
    requirements
        With ``keep_series=False``: the requirements the result will be judged
        on (:meth:`cooplift.scenarios.ScenarioBase.resolved_requirements`).

    Returns
    -------
    SimulationResult
        Always returned, also when the run stops early; check ``status``.
        Numerical failures (divergence, NaN, Riccati failure) end the run with
        the matching :class:`ExitStatus` and the time; the samples up to the
        last good state are kept.  A component that raises (``SystemExit``
        included) or returns a value of the wrong type or shape ends it too
        (``component_error``, naming it; ``metadata["failure"]``): the one map
        of :mod:`cooplift.sim.period`, which the compiled loop and the
        Gymnasium step share.  ``metadata`` also gets the loop's timing
        (:data:`cooplift.sim.period.TIMING_KEYS`).
    """
    from cooplift.sim.compiled.compose import run_python

    x = np.array(x0, dtype=float)
    if x.shape != (plant.n_states,):
        raise ConfigError("x0", f"a vector of length {plant.n_states}", x.shape)
    if not np.all(np.isfinite(x)):
        raise ConfigError("x0", "finite numbers", x.tolist())
    dist = disturbance if disturbance is not None else NoDisturbance(plant.n_disturbance)
    return run_python(
        plant,
        controller,
        trajectory,
        x,
        settings,
        disturbance=dist,
        metadata=metadata,
        progress=progress,
        keep_series=keep_series,
        requirements=requirements,
    )


def check_components(
    plant: Plant,
    controller: Controller | None = None,
    trajectory: Trajectory | None = None,
    x0: FloatArray | None = None,
) -> None:
    """Conformance check for user-written plants, controllers and trajectories.

    Raises ``AssertionError``-free :class:`~cooplift.errors.ConfigError` with a
    message naming the method and what was wrong.  Calls each method once at
    ``x0`` (zeros by default) and checks shapes, dtypes and finiteness.
    """
    n, m = int(plant.n_states), int(plant.n_inputs)
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
    for attr in ("state_names", "input_names", "task_names"):
        names = getattr(plant, attr)
        want = {"state_names": n, "input_names": m}.get(attr)
        if want is not None and len(names) != want:
            raise ConfigError(f"plant.{attr}", f"{want} names", len(names))
    d = np.zeros(plant.n_disturbance)
    u = np.zeros(m)
    u_app, sat = plant.actuate(x, u)
    if np.shape(u_app) != (m,) or np.shape(sat) != (m,):
        raise ConfigError("plant.actuate", f"two arrays of shape ({m},)", np.shape(u_app))
    xd = plant.derivative(0.0, x, np.asarray(u_app, float), d)
    if np.shape(xd) != (n,) or not np.all(np.isfinite(xd)):
        raise ConfigError("plant.derivative", f"a finite array of shape ({n},)", np.shape(xd))
    y = plant.task_output(x)
    if np.shape(y) != (len(plant.task_names),):
        raise ConfigError("plant.task_output", f"shape ({len(plant.task_names)},)", np.shape(y))
    for name, sl in {**plant.input_groups}.items():
        if not isinstance(sl, slice) or len(range(m)[sl]) == 0:
            raise ConfigError(f"plant.input_groups.{name}", "a non-empty slice of the inputs", sl)
    if trajectory is not None:
        ref = trajectory(0.0)
        if not isinstance(ref, Reference):
            raise ConfigError("trajectory(0.0)", "a cooplift.protocols.Reference", type(ref))
        if controller is not None:
            cmd = np.asarray(controller.update(0.0, x, ref), dtype=float)
            if cmd.shape != (m,) or not np.all(np.isfinite(cmd)):
                raise ConfigError("controller.update", f"a finite array of shape ({m},)", cmd.shape)
