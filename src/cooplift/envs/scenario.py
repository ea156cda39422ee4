"""A Gymnasium environment around any cooplift scenario.

One control period per ``step``, exactly as ``scenario.run()`` runs it.  When
every component offers kernels the step is the compiled period: the one world
of :class:`~cooplift.envs.worlds.EnvWorlds`, the composed loop of
:mod:`cooplift.sim.compiled.compose` that the vector environment steps for N
worlds (one definition of the period, in the calling thread).  Otherwise, or
with ``sim.engine = "python"``, it is :class:`cooplift.sim.period.PythonPeriod`,
with the checks and statuses of :func:`cooplift.sim.simulate`; the two agree
step for step, bit for bit (the suite checks it).  ``env.engine`` says which and
``env.engine_reason`` why.  The action (or the scenario's controller plus the action, with
``residual=True``) goes through the plant's actuator model, is held for the
control period and the plant is integrated with the same RK4 steps
(on ``plant.derivative``, whose built-in versions are the compiled kernels),
with the scenario's disturbance.  With
``residual=True`` and a zero action a rollout reproduces ``scenario.run()``
on the Python engine sample for sample (the test suite checks it).

Observation
    ``[x, r.position, r.velocity]``: the plant state and the reference
    (desired generalised coordinates and rates) at the current time,
    float64.  ``info`` also carries the time, the task error and the applied
    input.
Action
    The plant input (joint torques [N m] or rotor speeds [rad/s]) inside the
    actuator envelope at rest, or with ``residual=True`` a correction added
    to the scenario's own controller, within ``+-residual_scale`` times the
    half-width of that envelope.  The actuator model still clips the sum.
Reward
    ``-(||e||^2 / error_scale^2 + effort_weight ||u / u_scale||^2) dt``, with
    ``e`` the task error after the step [m] (end effector or payload),
    ``u`` the applied input, ``u_scale`` the half-width of the actuator
    envelope at rest per input and ``dt`` the control period: the negative
    tracking error and input effort, integrated over the step, so an
    episode's return does not depend on ``dt``.
Termination
    ``terminated`` when the run ends as the simulation loop would end it
    (state non-finite or beyond ``sim.state_bound``, a Riccati failure or
    another numerical error of the controller, a non-finite command or action,
    a component that raised or returned a value of the wrong type or shape:
    ``component_error``, ``info["failure"]`` names it), or when
    ``error_limit`` is set and the task error exceeds it, or the scenario's
    requirements fail (see ``requirements``); ``info["status"]``
    is the :class:`~cooplift.sim.ExitStatus` value and ``info["verdict"]``
    says why; the failing step's reward is ``-failure_cost`` per second of
    the episode left.  ``truncated`` at ``sim.t_final``.
Reset
    ``reset(seed=...)`` seeds the environment's generator; each reset draws a
    new scenario seed from it (``randomize=True``), so the scenario's
    parametric uncertainty, wind and sensor noise are redrawn as the scenario
    defines them, and rebuilds the plant, controller, trajectory and initial
    state with :meth:`ScenarioBase.prepare`.  With ``randomize=False`` on the
    compiled period a reset restores the first episode's snapshot (a few bound
    compiled calls, see :meth:`EnvWorlds.reset`: nothing rebuilt, nothing
    sampled over the horizon).

Speed
    On the compiled period a step is three compiled calls through numba's
    entry points with their arguments bound
    (:func:`~cooplift.envs.worlds.bound_entry`); the observation and
    ``info["input_applied"]`` are fresh copies of the world's buffers.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from cooplift.envs.worlds import task_errors
from cooplift.errors import ConfigError
from cooplift.protocols import NoDisturbance
from cooplift.sim import ExitStatus
from cooplift.sim.period import BadReturn, PythonPeriod, Stop, non_finite_command

__all__ = ["ScenarioEnv"]

_COMPLETED = ExitStatus.COMPLETED.value


def _load(scenario: Any, overrides: dict[str, Any] | None):
    from cooplift.scenarios import ScenarioBase, load_scenario, with_overrides

    sc = scenario if isinstance(scenario, ScenarioBase) else load_scenario(scenario)
    if overrides:
        sc = with_overrides(sc, overrides)
    if getattr(sc, "mode", None) == "mission":  # an env steps one closed loop
        from cooplift.errors import ConfigError

        raise ConfigError(
            "scenario",
            "a scenario of one closed loop (mode = 'mission' is three, joined by the grasp "
            "and release maps; an environment would see only the approach)",
            sc.name,
        )
    return sc


def scenario_for_seed(base: Any, seed: int):
    """``base`` with scenario seed ``seed`` (and its uncertainty's seed, when it has one)."""
    update: dict[str, Any] = {"seed": seed}
    unc = getattr(base, "uncertainty", None)
    if unc is not None and getattr(unc, "seed", None) is not None:
        update["uncertainty"] = unc.model_copy(update={"seed": seed})
    return base.model_copy(update=update)


class ScenarioEnv(gym.Env):
    """``gymnasium.make("cooplift/Scenario-v0", scenario="single-arm-line")``.

    Parameters
    ----------
    scenario
        A built-in scenario name, a TOML path or a scenario object (any kind,
        with the plant and controller it builds, user components included).
    residual
        Act on top of the scenario's controller instead of replacing it.
    overrides
        Dotted-path overrides applied once, e.g. ``{"sim.t_final": 1.0}``.
    randomize
        Draw a new scenario seed at every reset (default); ``False`` keeps
        the scenario's own seed, so every episode is the same run.
    error_scale
        Task error that costs 1 per second [m] (default 0.01 m).
    effort_weight
        Weight of the normalised input effort (default 1e-3).
    residual_scale
        Residual action bound as a fraction of the actuator half-width.
    error_limit
        Terminate once the task error exceeds this [m] (default: never).
    requirements
        Also end the episode on the scenario's ``[requirements]`` (when the
        scenario has them): a commanded input outside its actuator envelope
        (C1, if required) or a task group's error above ``E_max`` after
        ``error_after`` (C2) terminates with ``verdict`` "verdict fail: ...",
        as ``scenario.run()`` would judge the run failed; a task below the
        ground terminates with status ``ground_contact``.  The workspace
        exit that ``scenario.run()`` judges after the run (the reference's
        bounding box) is not checked per step.
    cache_reference
        Keep the reference of every step from the first episode and reuse it
        in later ones instead of evaluating the trajectory again (the joint
        references of the arms solve the inverse kinematics at every step).
        Only valid when the reference does not depend on the scenario seed,
        which holds for the built-in kinds (their references use the nominal
        model; the test suite checks it); default off.  On the compiled period
        the trajectory's kernel evaluates the reference (the inverse kinematics
        included) inside the step, so there is nothing to keep and the option
        has no effect there.
    normalize_actions
        Actions in ``[-1, 1]`` per input, mapped affinely onto the bounds
        above (what most learning libraries expect).
    dtype
        ``float64`` (default) or ``float32`` observation and action spaces
        (the simulation runs in float64 either way).
    failure_cost
        Reward per second of the episode left when the run fails (status not
        completed): ``-failure_cost * (t_final - t)`` (default 100, the cost
        of an error of 10 ``error_scale``).
    """

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        scenario: Any = "single-arm-line",
        *,
        residual: bool = False,
        overrides: dict[str, Any] | None = None,
        randomize: bool = True,
        cache_reference: bool = False,
        requirements: bool = True,
        error_scale: float = 0.01,
        effort_weight: float = 1e-3,
        residual_scale: float = 0.2,
        error_limit: float | None = None,
        failure_cost: float = 100.0,
        normalize_actions: bool = False,
        dtype: Any = np.float64,
        render_mode: str | None = None,
    ) -> None:
        from cooplift.envs.vector import space_dtype

        f = self._dtype = space_dtype(dtype)
        if render_mode is not None:
            raise ConfigError("render_mode", "None (use `cooplift run --animate`)", render_mode)
        for name, value in (("error_scale", error_scale), ("residual_scale", residual_scale)):
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(name, "a positive number", value)
        if not (math.isfinite(effort_weight) and effort_weight >= 0):
            raise ConfigError("effort_weight", "a non-negative number", effort_weight)
        if error_limit is not None and not error_limit > 0:
            raise ConfigError("error_limit", "a positive number of metres or None", error_limit)
        self.base = _load(scenario, overrides)
        self.residual = bool(residual)
        self.randomize = bool(randomize)
        self._refs: list | None = [] if cache_reference else None
        self.use_requirements = bool(requirements)
        self.error_scale = float(error_scale)
        self.effort_weight = float(effort_weight)
        self.error_limit = None if error_limit is None else float(error_limit)
        if not (math.isfinite(failure_cost) and failure_cost >= 0):
            raise ConfigError("failure_cost", "a non-negative number", failure_cost)
        self.failure_cost = float(failure_cost)
        self.render_mode = None
        self._wd: Any = None  # the compiled world (EnvWorlds of one world), when it runs
        self._m = 0
        self._build(self.base)
        self.engine, self.engine_reason = self._compile()
        n, m = self.plant.n_states, self.plant.n_inputs
        self._m = m
        self._shape = (m,)
        nq = self._ref.position.shape[0]
        lo, hi = self.plant.input_limits(self.x0)
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ConfigError(
                "scenario", "a plant with finite input limits (an actuator envelope) for the action"
            )
        self._u_scale = np.maximum(0.5 * (hi - lo), 1e-12)
        self._normalize = bool(normalize_actions)
        self._a_mid = np.zeros(m) if self.residual else 0.5 * (lo + hi)
        self._a_half = self._u_scale * (residual_scale if self.residual else 1.0)
        if self._normalize:
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(m,), dtype=f)
        elif self.residual:
            half = (residual_scale * self._u_scale).astype(f)
            self.action_space = gym.spaces.Box(-half, half, dtype=f)
        else:
            self.action_space = gym.spaces.Box(lo.astype(f), hi.astype(f), dtype=f)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n + 2 * nq,), dtype=f)

    # ------------------------------------------------------------------ state
    @property
    def x(self) -> np.ndarray:
        """The plant state (a copy of the compiled world's, on the compiled period)."""
        if self._wd is not None:
            return self._wd.X[0].copy()
        return self._x

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self._x = value

    def _applied(self) -> np.ndarray:
        """A copy of the input applied in the last period (zeros before the first)."""
        if self._wd is not None:  # the world's log row holds the last period's
            return self._wd.applied_one.copy() if self.i > 0 else np.zeros(self._m)
        return self._u.copy()

    # ------------------------------------------------------------------ setup
    def _build(self, sc) -> None:
        prep = self._prep = sc.prepare()
        self.scenario = sc
        self._seed = int(sc.seed)
        self.plant = prep.plant
        self.controller = prep.controller
        self.trajectory = prep.trajectory
        self.x0 = np.asarray(prep.x0, dtype=float)
        self.disturbance = (
            prep.disturbance
            if prep.disturbance is not None
            else NoDisturbance(self.plant.n_disturbance)
        )
        st = prep.settings
        self.dt = st.dt_control
        self._sub = st.substeps
        self._h = self.dt / self._sub
        self._N = st.n_control_steps
        self._bound = st.state_bound
        self._per = PythonPeriod(
            self.plant, self.controller, self.trajectory, self.disturbance, self._sub, self._h
        )
        self.x = self.x0.copy()
        self.i = 0
        try:
            self._ref = self._reference(0)
        except BadReturn as err:  # a reset has no status to record: one line, as bad input
            raise ConfigError(
                "trajectory", f"a trajectory whose reference at t = 0 is valid (it {err.what})"
            ) from None
        self._req = None
        resolve = getattr(sc, "resolved_requirements", None)
        if self.use_requirements and callable(resolve):
            self._req = resolve()
        self._checks: Any = None  # the Python period's Checks, made at its first step
        self._u = np.zeros(self.plant.n_inputs)
        self._done = False

    def _compile(self) -> tuple[str, str]:
        """Step the compiled period (one world of :class:`EnvWorlds`) when the scenario can.

        Returns the engine (``"compiled"`` or ``"python"``) and why.  ``sim.engine =
        "python"`` keeps the Python period; ``"compiled"`` refuses a scenario whose
        components offer no kernels, as ``scenario.run()`` does.
        """
        from cooplift.envs.worlds import EnvWorlds, env_plan

        engine = getattr(self.base.sim, "engine", "auto")
        if engine == "python":
            return "python", "sim.engine = 'python'"
        prep = self._prep
        plan, why = env_plan(prep, np.zeros(self.plant.n_inputs), False)
        if plan is not None and self.residual and plan["controller"].named:
            plan, why = None, "residual mode on a controller kernel of named records"
        if plan is None:
            if engine == "compiled":
                raise ConfigError("sim.engine", f"'auto' or 'python' ({why})", "compiled")
            return "python", why
        first = [prep]

        def make(w: int, seed: int | None) -> Any:
            if first:  # the world of __init__: the scenario prepared by _build
                return first.pop()
            sc = self.base if seed is None else self._scenario_for(seed)
            self._next = sc
            return sc.prepare()

        self._wd = EnvWorlds(
            make,
            [None],
            residual=self.residual,
            error_scale=self.error_scale,
            effort_weight=self.effort_weight,
            error_limit=self.error_limit,
            failure_cost=self.failure_cost,
            requirements=self._req,
        )
        self._one = np.ones(1, dtype=np.bool_)
        self._wd.err = self._wd.errors()
        self._refs = None  # the kernel evaluates the reference: nothing to keep
        return "compiled", "every component offers kernels"

    def _adopt(self, sc: Any, prep: Any) -> None:
        """Take the compiled world's prepared run as the environment's components."""
        self.scenario = sc
        self._seed = int(sc.seed)
        self.plant = prep.plant
        self.controller = prep.controller
        self.trajectory = prep.trajectory
        self.x0 = np.asarray(prep.x0, dtype=float)
        self.disturbance = (
            prep.disturbance
            if prep.disturbance is not None
            else NoDisturbance(self.plant.n_disturbance)
        )
        self._per = PythonPeriod(
            self.plant, self.controller, self.trajectory, self.disturbance, self._sub, self._h
        )

    def _reference(self, i: int):
        """The reference at step ``i`` (kept across episodes with ``cache_reference``)."""
        refs = self._refs
        if refs is None:
            return self._per.reference(i * self.dt)
        if i < len(refs):
            return refs[i]
        ref = self._per.reference(i * self.dt)
        if i == len(refs):
            refs.append(ref)
        return ref

    def _scenario_for(self, seed: int):
        return scenario_for_seed(self.base, seed)

    def _obs(self) -> np.ndarray:
        r = self._ref
        return np.concatenate([self.x, r.position, r.velocity]).astype(self._dtype, copy=False)

    def _error(self) -> float:
        y = self.plant.task_output(self.x)
        yd = self._ref.task
        if yd.shape != y.shape:
            return 0.0
        return float(task_errors(y[None, :], yd[None, :])[0])

    def _info(
        self,
        status: ExitStatus,
        verdict: str,
        err: float | None = None,
        u: np.ndarray | None = None,
    ) -> dict[str, Any]:
        return {
            "t": self.i * self.dt,
            "status": status.value,
            "verdict": verdict,
            "task_error_m": self._error() if err is None else err,
            "input_applied": self._applied() if u is None else u,
            "scenario_seed": self._seed,
        }

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self._wd is not None:
            return self._reset_compiled()
        if self.randomize:
            self._build(self._scenario_for(int(self.np_random.integers(0, 2**31 - 1))))
        else:
            self._build(self.base)
        return self._obs(), self._info(ExitStatus.COMPLETED, "running")

    def _reset_compiled(self):
        wd = self._wd
        if self.randomize:
            seed = int(self.np_random.integers(0, 2**31 - 1))
            wd.reset(self._one, [seed])
            self._adopt(self._next, wd.batch.preps[0])
        else:  # the first episode again: a snapshot restored (or the base rebuilt)
            if wd.batch.served[0]:
                self._next = self.base
            wd.reset(self._one, None)
            if wd.batch.preps[0] is not self._prep:
                self._adopt(self.base, wd.batch.preps[0])
        self._prep = wd.batch.preps[0]
        self.i = 0
        self._done = False
        info = self._info(ExitStatus.COMPLETED, "running", float(wd.err[0]), np.zeros(self._m))
        if self._dtype is np.float64:
            return wd.obs_one.copy(), info
        return wd.obs_one.astype(self._dtype), info

    def _obs_compiled(self) -> np.ndarray:
        return self._wd.obs()[0].astype(self._dtype, copy=False)

    def _step_compiled(self):
        """One control period of the compiled world (the period of ``scenario.run()``).

        The action is in the world's action buffer (``EnvWorlds.act``).
        """
        wd = self._wd
        i_before = self.i
        reward, err, i, end = wd.step_one()
        if end is None:  # the episode goes on (or reaches t_final)
            self.i = i
            if i >= self._N:
                self._done = truncated = True
                verdict = "reached t_final"
            else:
                truncated, verdict = False, "running"
            info = {
                "t": i * self.dt,
                "status": _COMPLETED,
                "verdict": verdict,
                "task_error_m": err,
                "input_applied": wd.applied_one.copy(),
                "scenario_seed": self._seed,
            }
            if self._dtype is np.float64:
                return wd.obs_one.copy(), reward, False, truncated, info
            return wd.obs_one.astype(self._dtype), reward, False, truncated, info
        term, stop, ran = end
        if not ran:  # a non-finite action: nothing stepped
            assert stop is not None
            return self._fail(stop)
        self.i = i
        u = wd.applied_one.copy()
        if stop is not None:
            self._done = True
            if stop.status is not ExitStatus.GROUND_CONTACT:  # the state reached, against
                err = self._failed_error(i_before)  # the reference the step started from
            obs = np.nan_to_num(
                self._obs_compiled(), nan=0.0, posinf=self._bound, neginf=-self._bound
            )
            info = self._info(stop.status, stop.message, err, u)
            if stop.failure is not None:
                info["failure"] = dict(stop.failure)
            return obs, reward, True, False, info
        verdict = wd.verdicts.get(0, "running") if term else "running"
        truncated = i >= self._N
        if truncated and not term:
            verdict = "reached t_final"
        self._done = term or truncated
        info = self._info(ExitStatus.COMPLETED, verdict, err, u)
        return wd.obs_one.astype(self._dtype), reward, term, truncated, info

    def _failed_error(self, i: int) -> float:
        """The task error of the state after a failed step against the reference at step ``i``."""
        try:
            ref = self._per.reference(i * self.dt)
            y = self.plant.task_output(self.x)
        except (Exception, SystemExit):  # the task or reference of a failed state: none
            return float(self._wd.err[0])
        if ref.task.shape != y.shape:
            return 0.0
        return float(task_errors(y[None, :], ref.task[None, :])[0])

    def step(self, action):
        if self._done:
            raise ConfigError("step", "reset() after the episode ended")
        wd = self._wd
        if wd is not None:  # the action's finiteness is checked in the compiled step
            if type(action) is not np.ndarray or action.shape != self._shape:
                action = np.asarray(action, dtype=float).reshape(self._m)
            if self._normalize:
                action = self._a_mid + self._a_half * np.asarray(action, dtype=float)
            wd.act[0] = action  # as float64: the conversion of np.asarray(action, float)
            return self._step_compiled()
        if type(action) is np.ndarray and action.dtype == np.float64 and action.ndim == 1:
            a = action if action.shape[0] == self._m else action.reshape(self._m)
        else:
            a = np.asarray(action, dtype=float).reshape(self._m)
        if self._normalize:
            a = self._a_mid + self._a_half * a
        t = self.i * self.dt
        status, verdict = ExitStatus.COMPLETED, "running"
        per, ref = self._per, self._ref
        if not np.all(np.isfinite(a)):
            return self._fail(Stop(ExitStatus.NON_FINITE, t, f"non-finite action at t = {t:.4g} s"))
        req = self._req
        c = self._checks if self._checks is not None else self._new_checks()
        y, task, ua, uc, lo, hi = c.args[:6]
        try:  # the control period of cooplift.sim.period, as simulate() runs it
            if self.residual:
                u_cmd = per.command(t, self.x, ref) + a
                if not np.all(np.isfinite(u_cmd)):
                    r = (ref.position, ref.velocity, ref.acceleration)
                    return self._fail(non_finite_command(self.controller, self.trajectory, t, r))
            else:
                u_cmd = a
            if req is not None and req.actuator_envelope:
                per.who = "plant"
                lo[0], hi[0] = self.plant.input_limits(self.x)
            u_app, _ = per.actuate(self.x, u_cmd)
            self._u = u = np.asarray(u_app, dtype=float)
            x = per.integrate(t, self.x, u)
        except KeyboardInterrupt:
            raise
        except (Exception, SystemExit) as exc:  # a component's failure: the loop's status
            return self._fail(per.fail(exc, t))
        x_prev = self.x
        i = self.i
        self.x = x
        t1 = (i + 1) * self.dt
        stop = per.check_state(x, t1, self._bound, (t, x_prev, u))
        if stop is not None:
            self.i = i + 1
            return self._fail(stop)
        try:
            self._ref = self._reference(i + 1)
        except KeyboardInterrupt:
            raise
        except (Exception, SystemExit) as exc:
            self.i = i + 1
            return self._fail(per.fail(exc, t1))
        # what ends the episode and its reward: the compiled period's Checks, on this world
        y[0] = self.plant.task_output(x)
        if not self._task_nan:
            task[0] = self._ref.task
        ua[0], uc[0] = u, u_cmd
        self._step_i[0] = i
        bad = c.run(self._todo1, self._chunk1, self._step_i)
        self.i = int(self._step_i[0])
        err, reward = float(c.err[0]), float(c.reward[0])
        terminated = False
        if bad:
            stop, why = c.verdict(0, self.i)
            if stop is not None:
                return self._fail(stop)
            terminated, verdict = True, why
        truncated = self.i >= self._N
        if truncated and not terminated:
            verdict = "reached t_final"
        self._done = terminated or truncated
        return self._obs(), reward, terminated, truncated, self._info(status, verdict, err)

    def _new_checks(self) -> Any:
        """The :class:`~cooplift.envs.worlds.Checks` of the Python period's one world."""
        from cooplift.envs.worlds import Checks
        from cooplift.sim.compiled.codes import RUN_CHUNK

        ny, m = len(self.plant.task_names), self.plant.n_inputs
        self._task_nan = self._ref.task.shape[0] != ny
        self._todo1 = np.ones(1, dtype=np.bool_)
        self._chunk1 = np.full(1, RUN_CHUNK, dtype=np.int64)
        self._step_i = np.zeros(1, dtype=np.int64)
        z = np.zeros
        self._checks = Checks(
            self.plant,
            self._req,
            dt=self.dt,
            u_scale=self._u_scale,
            error_scale=self.error_scale,
            effort_weight=self.effort_weight,
            error_limit=self.error_limit,
            task_nan=self._task_nan,
            y=z((1, ny)),
            task=z((1, ny)),
            ua=z((1, m)),
            uc=z((1, m)),
            lo=z((1, m)),
            hi=z((1, m)),
        )
        return self._checks

    def _fail(self, stop: Stop):
        """End the episode with ``stop`` (a status of :mod:`cooplift.sim.period`)."""
        self._done = True
        penalty = -float(self._N - self.i) * self.dt * self.failure_cost
        if self._wd is not None:
            obs, err = self._obs_compiled(), float(self._wd.err[0])
        else:
            obs, err = self._obs(), None
        obs = np.nan_to_num(obs, nan=0.0, posinf=self._bound, neginf=-self._bound)
        info = self._info(stop.status, stop.message, err)
        if stop.failure is not None:
            info["failure"] = dict(stop.failure)
        return obs, penalty, True, False, info
