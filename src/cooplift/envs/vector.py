"""A native Gymnasium vector environment: N worlds of a scenario in one compiled call.

``gymnasium.make_vec("cooplift/Scenario-v0", num_envs=N, scenario=..., ...)`` (and
the kind ids) returns :class:`ScenarioVectorEnv` when the scenario runs on the
compiled engine, else Gymnasium's ``SyncVectorEnv`` of
:class:`~cooplift.envs.scenario.ScenarioEnv`.  Every world is a
:class:`ScenarioEnv` (same observation, action, reward, termination and
options), stepped together by :class:`~cooplift.envs.worlds.EnvWorlds`.

Autoreset
    Gymnasium 1.x *next-step* mode: the step after a world ended resets it
    (its action is ignored; reward 0, not terminated, not truncated, and the
    observation is the new episode's first).
Randomisation
    ``reset(seed=s)`` seeds world ``w``'s generator with ``s + w`` (as
    ``SyncVectorEnv`` seeds its environments); with ``randomize=True`` every
    episode of a world draws a new scenario seed from its generator, so each
    world has its own draw of the scenario's uncertainty, wind and noise, and
    world ``w`` steps exactly as ``ScenarioEnv`` reset with seed ``s + w``.
    ``randomize=False`` restores each world's first episode (a snapshot, no
    rebuild).
dtype
    ``float64`` (default) or ``float32`` observations and actions
    (``float32``: what most learning libraries expect).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space

from cooplift.budgets import num_envs_from
from cooplift.envs.worlds import EnvWorlds, check_scales
from cooplift.errors import ConfigError
from cooplift.sim import ExitStatus

__all__ = ["ScenarioVectorEnv", "make_vector", "space_dtype"]


def space_dtype(dtype: Any) -> type[np.floating]:
    """``np.float64`` or ``np.float32`` from a ``dtype`` option, or a one-line refusal."""
    try:
        dt = np.dtype(dtype)
    except TypeError:
        dt = None
    if dt not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise ConfigError("dtype", "float64 or float32", dtype)
    return np.float64 if dt == np.float64 else np.float32


def _load(scenario: Any, overrides: dict[str, Any] | None):
    from cooplift.envs.scenario import _load as load

    return load(scenario, overrides)


def _scenario_for(base: Any, seed: int | None):
    if seed is None:
        return base
    from cooplift.envs.scenario import scenario_for_seed

    return scenario_for_seed(base, seed)


class ScenarioVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` worlds of one scenario, stepped by one compiled call.

    Parameters are those of :class:`~cooplift.envs.scenario.ScenarioEnv`, plus
    ``num_envs``.  ``cache_reference`` is accepted for the same keywords to work
    with either vector env, and has nothing to do here: every world's reference
    is evaluated by the trajectory's kernel inside the compiled call (the
    inverse kinematics included), so there is no Python evaluation to keep
    (:class:`ScenarioEnv` on the compiled period ignores it for the same reason;
    it keeps its effect on the Python period and the ``SyncVectorEnv`` fallback).
    """

    metadata = {"render_modes": [], "autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self,
        num_envs: int = 1,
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
        if render_mode is not None:
            raise ConfigError("render_mode", "None (use `cooplift run --animate`)", render_mode)
        num_envs = num_envs_from("num_envs", num_envs)  # before anything is allocated
        check_scales(error_scale, residual_scale, effort_weight, error_limit, failure_cost)
        self.dtype = space_dtype(dtype)
        self.base = _load(scenario, overrides)
        self.num_envs = int(num_envs)
        self.residual, self.randomize = bool(residual), bool(randomize)
        self.cache_reference = bool(cache_reference)  # nothing to keep: see the docstring
        self.render_mode = None
        req = None
        resolve = getattr(self.base, "resolved_requirements", None)
        if requirements and callable(resolve):
            req = resolve()
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self.worlds = EnvWorlds(
            lambda w, seed: _scenario_for(self.base, seed).prepare(),
            [None] * self.num_envs,
            residual=self.residual,
            error_scale=float(error_scale),
            effort_weight=float(effort_weight),
            error_limit=None if error_limit is None else float(error_limit),
            failure_cost=float(failure_cost),
            requirements=req,
        )
        wd = self.worlds
        lo, hi, m = wd.lo, wd.hi, wd.A.shape[1]
        self._normalize = bool(normalize_actions)
        self._a_mid = np.zeros(m) if self.residual else 0.5 * (lo + hi)
        self._a_half = wd.u_scale * (residual_scale if self.residual else 1.0)
        f = self.dtype
        if self._normalize:
            single = gym.spaces.Box(-1.0, 1.0, shape=(m,), dtype=f)
        elif self.residual:
            half = residual_scale * wd.u_scale
            single = gym.spaces.Box(-half.astype(f), half.astype(f), dtype=f)
        else:
            single = gym.spaces.Box(lo.astype(f), hi.astype(f), dtype=f)
        self.single_action_space = single
        n_obs = wd.obs().shape[1]
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=f)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._done = np.zeros(self.num_envs, dtype=np.bool_)
        self._started = False

    # ------------------------------------------------------------------ helpers
    def _seeds(self, mask: np.ndarray) -> list[int | None] | None:
        """A new scenario seed for each world of ``mask`` from its own generator."""
        if not self.randomize:
            return None
        return [int(self._rngs[w].integers(0, 2**31 - 1)) for w in np.flatnonzero(mask)]

    def _info(self, stops: list, verdicts: dict[int, str], mask: np.ndarray) -> dict[str, Any]:
        wd = self.worlds
        info: dict[str, Any] = {"t": wd.i * wd.dt, "task_error_m": wd.err.copy()}
        ended = np.flatnonzero(mask)
        if ended.size:
            status = np.full(self.num_envs, "", dtype=object)
            verdict = np.full(self.num_envs, "", dtype=object)
            for w in ended:
                stop = stops[w]
                if stop is not None:
                    status[w], verdict[w] = stop.status.value, stop.message
                else:
                    status[w] = ExitStatus.COMPLETED.value
                    verdict[w] = verdicts.get(int(w), "reached t_final")
            info["status"], info["_status"] = status, mask.copy()
            info["verdict"], info["_verdict"] = verdict, mask.copy()
        return info

    def _obs(self) -> np.ndarray:
        obs = self.worlds.obs()
        return obs.astype(self.dtype, copy=False)

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        seeds: list[int | None]
        if isinstance(seed, list | tuple):
            seeds = list(seed)
        else:
            seeds = [None if seed is None else int(seed) + w for w in range(self.num_envs)]
        if len(seeds) != self.num_envs:
            raise ConfigError("seed", f"one seed per world ({self.num_envs})", len(seeds))
        for w, s in enumerate(seeds):
            if s is not None:
                self._rngs[w] = np.random.default_rng(s)
        all_ = np.ones(self.num_envs, dtype=np.bool_)
        self.worlds.reset(all_, self._seeds(all_))
        self._done[:] = False
        self._started = True
        return self._obs(), {
            "t": self.worlds.i * self.worlds.dt,
            "task_error_m": self.worlds.err.copy(),
        }

    def step(self, actions):
        if not self._started:
            raise ConfigError("step", "reset() before the first step")
        wd = self.worlds
        a = np.ascontiguousarray(np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1))
        if self._normalize:
            a = self._a_mid + self._a_half * a
        again = self._done.copy()
        if again.any():  # next-step autoreset: these worlds start over and ignore the action
            wd.reset(again, self._seeds(again))
        active = ~again
        reward, terminated, stops = wd.step(a, active)
        truncated = active & wd.truncated()  # as ScenarioEnv: at the horizon, ended or not
        reward[again] = 0.0
        # (the reset worlds' task errors in wd.err are those of their reset observation:
        # the checks compute every world's error from its task and reference)
        terminated &= active
        obs = self._obs()
        if terminated.any():  # a failed world's observation made finite
            bad = terminated & np.array([s is not None for s in stops])
            if bad.any():
                obs[bad] = wd.finite_obs(obs[bad])
        self._done = terminated | truncated
        info = self._info(stops, wd.verdicts, self._done)
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        pass


def make_vector(
    num_envs: int = 1,
    scenario: Any = "single-arm-line",
    vectorization_mode: Any = None,
    vector_kwargs: Any = None,
    **kwargs: Any,
) -> gym.vector.VectorEnv:
    """``gymnasium.make_vec``'s entry point: the native vector env, else ``SyncVectorEnv``.

    A scenario that does not run on the compiled engine (a component without
    kernels) gets Gymnasium's ``SyncVectorEnv`` of single environments; its
    ``metadata["cooplift_vector"]`` says why.
    """
    from cooplift.envs.worlds import env_plan

    num_envs = num_envs_from("num_envs", num_envs)  # before a scenario is prepared
    base = _load(scenario, kwargs.get("overrides"))
    prep = base.prepare()
    plan, why = env_plan(prep, np.zeros(prep.plant.n_inputs), bool(kwargs.get("residual")))
    if plan is not None:
        env: gym.vector.VectorEnv = ScenarioVectorEnv(num_envs, scenario, **kwargs)
        env.metadata = {**env.metadata, "cooplift_vector": "native (compiled batch)"}
        return env
    from cooplift.envs.scenario import ScenarioEnv

    sync = gym.vector.SyncVectorEnv([lambda: ScenarioEnv(scenario, **kwargs)] * num_envs)
    sync.metadata = {**sync.metadata, "cooplift_vector": f"SyncVectorEnv: {why}"}
    return sync
