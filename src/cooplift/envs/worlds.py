"""N environment worlds of one scenario, one control period each per compiled call.

:class:`EnvWorlds` holds the worlds of a vector environment (or the one world of
:class:`~cooplift.envs.scenario.ScenarioEnv`) in a
:class:`~cooplift.sim.compiled.batch.Batch` whose controller slot is the
agent's action (plant-only mode) or the scenario's controller plus the action
(``residual``).  A step is one call of the composed loop of
:mod:`cooplift.sim.compiled.compose` per world (threads over worlds), followed
by the reference at the next step, so a world steps exactly as a single
environment and as ``scenario.run()`` does with a zero residual.  The
observation, reward, termination and requirement checks are those of
:class:`~cooplift.envs.scenario.ScenarioEnv`, computed for all worlds at once.

Reset of a world: with ``randomize=False`` the world's state records and initial
state are restored from a snapshot in one compiled call (no scenario rebuilt,
nothing sampled over the horizon); a world whose controller served a request
in Python (a Riccati solve) is rebuilt instead, since that request may change
state the snapshot does not hold.  With ``randomize=True`` a world gets a new
draw of the scenario's randomness: the scenario is prepared again with a new
seed (the cost of ``scenario.prepare()``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from cooplift.envs._action_kernels import spec_for
from cooplift.errors import ConfigError
from cooplift.sim import ExitStatus
from cooplift.sim.compiled import compose
from cooplift.sim.compiled.batch import Batch
from cooplift.sim.compiled.codes import RUN_CHUNK, RUN_NEED_SOLVE
from cooplift.sim.period import Stop

__all__ = ["EnvWorlds", "env_plan"]


def task_errors(y: np.ndarray, yd: np.ndarray) -> np.ndarray:
    """The task error ``||y - yd||`` of each row [m] (one definition for every environment)."""
    e = y - yd
    return np.sqrt((e * e).sum(axis=1))


def rewards(
    err: np.ndarray,
    u: np.ndarray,
    u_scale: np.ndarray,
    error_scale: float,
    effort_weight: float,
    dt: float,
) -> np.ndarray:
    """``-(err^2 / error_scale^2 + effort_weight ||u / u_scale||^2) dt`` of each row."""
    un = u / u_scale
    return -(err * err / error_scale**2 + effort_weight * (un * un).sum(axis=1)) * dt


def env_plan(prep: Any, a: np.ndarray, residual: bool) -> tuple[dict | None, str]:
    """The kernel plan of an environment world acting through ``a``, or ``(None, why)``."""
    plan, why = compose.kernel_plan(prep)
    if plan is None:
        return None, why
    plan = dict(plan)
    plan["controller"] = spec_for(plan["controller"], a, residual)
    return plan, why


class EnvWorlds:
    """The worlds of an environment and their step, reset and observation.

    Parameters
    ----------
    make
        ``make(w, seed)``: the prepared scenario of world ``w`` for scenario seed
        ``seed`` (``None``: the base scenario's own seed).
    seeds
        The scenario seed of each world's first episode (``None`` entries: base).
    residual, error_scale, effort_weight, error_limit, failure_cost, requirements
        As :class:`~cooplift.envs.scenario.ScenarioEnv`.
    requirements
        The scenario's resolved requirements, or ``None``.
    """

    def __init__(
        self,
        make: Callable[[int, int | None], Any],
        seeds: list[int | None],
        *,
        residual: bool,
        error_scale: float,
        effort_weight: float,
        error_limit: float | None,
        failure_cost: float,
        requirements: Any,
    ) -> None:
        self.make = make
        self.residual = residual
        W = len(seeds)
        preps = [make(w, s) for w, s in enumerate(seeds)]
        p0 = preps[0]
        m = p0.plant.n_inputs
        self.A = np.zeros((W, m))  # each world's action: its controller slot's parameter
        plans = []
        for w, prep in enumerate(preps):
            plan, why = env_plan(prep, self.A[w], residual)
            if plan is None:
                raise ConfigError("scenario", f"a scenario the compiled engine runs ({why})")
            plans.append(plan)
        self.batch = b = Batch(preps, plans, rows=1)
        self.W, self.N, self.dt = W, b.N, b.dt
        self.seeds = list(seeds)
        self.i = np.zeros(W, dtype=np.int64)
        self._all = np.ones(W, dtype=np.bool_)
        self.error_scale, self.effort_weight = error_scale, effort_weight
        self.error_limit, self.failure_cost = error_limit, failure_cost
        self.req = requirements
        plant = p0.plant
        lo, hi = plant.input_limits(np.asarray(p0.x0, float))
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.u_scale = np.maximum(0.5 * (self.hi - self.lo), 1e-12)
        self.input_names = tuple(plant.input_names)
        names = tuple(plant.task_names)
        self.zcols = [
            i
            for i, n in enumerate(names)
            if n == "z [m]" or n.endswith(".z [m]") or n.endswith(" z [m]")
        ]
        self.groups = list(plant.task_groups.items())
        self.bound = b.bound
        codes = b.observe(self._all, self.i)
        if np.any(codes != 0):
            raise ConfigError("trajectory", "a trajectory whose reference at t = 0 is valid")

    # ------------------------------------------------------------------ views
    @property
    def X(self) -> np.ndarray:
        return self.batch.X

    def reference(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.batch.scratch
        return s["qr"], s["qdr"]

    def obs(self) -> np.ndarray:
        """``[x, r.position, r.velocity]`` of every world, shape ``(W, n + 2 nq)``."""
        qr, qdr = self.reference()
        return np.concatenate([self.batch.X, qr, qdr], axis=1)

    def errors(self) -> np.ndarray:
        """The task error of every world [m] (0 where the reference has no task)."""
        if self.batch.task_nan:
            return np.zeros(self.W)
        s = self.batch.scratch
        return task_errors(s["y"], s["task"])

    def applied(self) -> np.ndarray:
        return self.batch.logs["input_applied"][:, 0, :]

    # ------------------------------------------------------------------ reset
    def reset(self, mask: np.ndarray, seeds: list[int | None] | None) -> None:
        """Start a new episode in every world of ``mask``.

        ``seeds`` (one per world of ``mask``, in order): a new draw for each;
        ``None``: restore each world's snapshot (rebuilt with its own seed when it
        served a request).
        """
        b = self.batch
        idx = np.flatnonzero(mask)
        restore = np.zeros(self.W, dtype=np.bool_)
        for k, w in enumerate(idx):
            if seeds is None and not b.served[w]:
                restore[w] = True
                continue
            seed = self.seeds[w] if seeds is None else seeds[k]
            prep = self.make(int(w), seed)
            plan, why = env_plan(prep, self.A[w], self.residual)
            if plan is None:
                raise ConfigError("scenario", f"a scenario the compiled engine runs ({why})")
            b.replace_world(int(w), prep, plan)
            self.seeds[w] = seed
        if restore.any():
            b.restore(restore)
        self.i[idx] = 0
        codes = b.observe(mask, self.i)
        if np.any(codes[idx] != 0):
            raise ConfigError("trajectory", "a trajectory whose reference at t = 0 is valid")

    # ------------------------------------------------------------------ step
    def step(
        self, actions: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, list[Stop | None]]:
        """One control period of every active world with ``actions`` (plant inputs).

        Returns the rewards, the ``terminated`` flags and, per world, the
        :class:`Stop` that ended it (``None`` for the worlds still running or
        ended by a verdict: their ``verdict`` is in :attr:`verdicts`).
        """
        b = self.batch
        W, dt = self.W, self.dt
        stops: list[Stop | None] = [None] * W
        self.verdicts: dict[int, str] = {}
        ok = np.all(np.isfinite(actions), axis=1)
        act = active & ok
        for w in np.flatnonzero(active & ~ok):
            t = self.i[w] * dt
            stops[w] = Stop(ExitStatus.NON_FINITE, t, f"non-finite action at t = {t:.4g} s")
        self.A[act] = actions[act]
        todo = act.copy()
        i = self.i
        while True:
            b.call(todo, i, i, i, True)
            need = todo & (b.codes == RUN_NEED_SOLVE)
            if not need.any():
                break
            for w in np.flatnonzero(need):
                stop = b.serve(int(w), float(i[w] * dt))
                if stop is not None:
                    stops[w] = stop
                    need[w] = False
            todo = need
        codes = b.codes
        ran = act & (codes == RUN_CHUNK)
        for w in np.flatnonzero(act & ~ran):
            if stops[w] is None:
                stops[w] = b.stop_of(int(w), int(codes[w]))
                self.i[w] = b.steps[w]
        self.i[ran] += 1
        err = self.errors()
        reward = rewards(
            err, self.applied(), self.u_scale, self.error_scale, self.effort_weight, dt
        )
        terminated = ~ran & active
        if self.error_limit is not None:
            over = ran & (err > self.error_limit)
            for w in np.flatnonzero(over):
                self.verdicts[int(w)] = f"task error {err[w]:.4g} m above error_limit"
            terminated |= over
        if self.req is not None:
            self._requirements(ran & ~terminated, err, stops)
            terminated |= np.array([w in self.verdicts for w in range(W)]) & ran
        for k, stop in enumerate(stops):
            if stop is not None:
                terminated[k] = True
                reward[k] = -float(self.N - self.i[k]) * dt * self.failure_cost
        self.err = err
        return reward, terminated, stops

    def _requirements(self, mask: np.ndarray, err: np.ndarray, stops: list[Stop | None]) -> None:
        """The first failed requirement of each world of ``mask`` after its step."""
        req, b = self.req, self.batch
        t1 = self.i * self.dt
        bad = np.zeros(self.W, dtype=np.bool_)
        why: dict[int, str] = {}
        if req.actuator_envelope:
            uc = b.logs["input_commanded"][:, 0, :]
            out = (uc < b.logs["input_lower"][:, 0, :]) | (uc > b.logs["input_upper"][:, 0, :])
            for w in np.flatnonzero(mask & out.any(axis=1)):
                j = int(np.flatnonzero(out[w])[0])
                t = (self.i[w] - 1) * self.dt
                why[int(w)] = (
                    f"commanded {self.input_names[j]} outside its actuator envelope "
                    f"at t = {t:.4g} s"
                )
                bad[w] = True
        y = b.scratch["y"]
        if req.ground_z is not None and self.zcols:
            z = np.min(y[:, self.zcols], axis=1)
            floor = req.ground_z - req.ground_tolerance
            for w in np.flatnonzero(mask & ~bad & (z < floor)):
                fl = f"{req.ground_z:g} m - {req.ground_tolerance:g} m"
                stops[w] = Stop(
                    ExitStatus.GROUND_CONTACT,
                    float(t1[w]),
                    f"the task went below the ground: z = {z[w]:.3f} m < {fl} at t = {t1[w]:.4g} s",
                )
                bad[w] = True
        if not b.task_nan:
            e = y - b.scratch["task"]
            late = mask & ~bad & (t1 >= req.error_after)
            for name, sl in self.groups:
                en = np.sqrt(np.sum(e[:, sl] ** 2, axis=1))
                for w in np.flatnonzero(late & (en > req.error_bound)):
                    why[int(w)] = (
                        f"task error of {name} {en[w] * 1e3:.3g} mm above E_max "
                        f"{req.error_bound * 1e3:.3g} mm at t = {t1[w]:.4g} s"
                    )
                    late[w] = False
        for k, text in why.items():
            if stops[k] is None:
                self.verdicts[k] = f"verdict fail: {text}"

    def truncated(self) -> np.ndarray:
        return self.i >= self.N

    def finite_obs(self, obs: np.ndarray) -> np.ndarray:
        return np.nan_to_num(obs, nan=0.0, posinf=self.bound, neginf=-self.bound)


def check_scales(
    error_scale: float,
    residual_scale: float,
    effort_weight: float,
    error_limit: float | None,
    failure_cost: float,
) -> None:
    """The environment's numbers, refused in one line each as :class:`ScenarioEnv` does."""
    for name, value in (("error_scale", error_scale), ("residual_scale", residual_scale)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(name, "a positive number", value)
    if not (math.isfinite(effort_weight) and effort_weight >= 0):
        raise ConfigError("effort_weight", "a non-negative number", effort_weight)
    if error_limit is not None and not error_limit > 0:
        raise ConfigError("error_limit", "a positive number of metres or None", error_limit)
    if not (math.isfinite(failure_cost) and failure_cost >= 0):
        raise ConfigError("failure_cost", "a non-negative number", failure_cost)
