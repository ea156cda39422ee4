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
state are restored from a snapshot by a few compiled calls (no scenario rebuilt,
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

from cooplift.envs import _post_kernels as _post
from cooplift.envs._action_kernels import spec_for
from cooplift.errors import ConfigError, CoopliftError
from cooplift.protocols import MAX_REQUESTS_PER_STEP
from cooplift.sim import ExitStatus
from cooplift.sim.compiled import compose
from cooplift.sim.compiled.batch import Batch, unbatchable
from cooplift.sim.compiled.codes import RUN_CHUNK, RUN_NEED_SOLVE
from cooplift.sim.period import Stop, failure, kernel_raised

__all__ = ["Checks", "EnvWorlds", "RequestLoopError", "env_plan"]

#: The code a world holds until its compiled call finishes (a raise leaves it).
RUN_UNFINISHED = -1

#: Fewer worlds than this reset in the calling thread (each world's restore and first
#: reference cost microseconds; starting numba's thread team costs tens to hundreds).
SERIAL_RESETS = 32


class RequestLoopError(CoopliftError):
    """A controller kernel asked for requests without end in one control period."""


def bound_entry(fn: Any, args: tuple) -> tuple[Callable[..., Any], tuple]:
    """``(f, args)`` with ``f(*args)`` the call ``fn(*args)`` of a jitted ``fn``, made cheap.

    ``f`` is numba's compiled entry point of ``fn`` for the types of ``args``
    (``Dispatcher.compile``: loaded from the cache or compiled, once), so a
    call skips the dispatcher's typing of every argument and its search of
    the overloads (46 arguments for the period: a large share of a single
    world's step; ``bench/bench_env.py`` times the call both ways).  Only for arguments
    whose objects never change type (the caller's buffers, updated in
    place); a plain function (``NUMBA_DISABLE_JIT``) is returned as is.
    """
    if not hasattr(fn, "compile") or not hasattr(fn, "typeof_pyval"):
        return fn, args
    return fn.compile(tuple(fn.typeof_pyval(a) for a in args)), args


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
    if unbatchable(plan):
        return None, unbatchable(plan)
    if residual and plan["controller"].named:
        return None, "residual mode wraps controller kernels of positional records only"
    plan = dict(plan)
    plan["controller"] = spec_for(plan["controller"], a, residual)
    return plan, why


class Checks:
    """What ends an episode after a control period, and its reward: one definition.

    The task error, the reward, ``error_limit`` and the scenario's requirements
    (the actuator envelope C1, the ground, each task group's error bound C2) of
    ``W`` worlds, computed by :func:`~cooplift.envs._post_kernels.post` on the
    arrays given (updated in place by the caller before each :meth:`run`), and
    the verdict or stop of a world they end (:meth:`verdict`).  The vector env
    and :class:`~cooplift.envs.scenario.ScenarioEnv` on either period use it.

    Parameters
    ----------
    plant
        The plant (its task names and groups, its input names).
    requirements
        The scenario's resolved requirements, or ``None``.
    y, task, ua, uc, lo, hi
        Per world: the task after the period and its reference, the applied
        and commanded input, the actuator envelope (shape ``(W, k)``).
    task_nan
        The reference has no task (error 0, no group checks).
    """

    def __init__(
        self,
        plant: Any,
        requirements: Any,
        *,
        dt: float,
        u_scale: np.ndarray,
        error_scale: float,
        effort_weight: float,
        error_limit: float | None,
        task_nan: bool,
        y: np.ndarray,
        task: np.ndarray,
        ua: np.ndarray,
        uc: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> None:
        req = self.req = requirements
        W = y.shape[0]
        self.input_names = tuple(plant.input_names)
        names = tuple(plant.task_names)
        zcols = [
            i
            for i, n in enumerate(names)
            if n == "z [m]" or n.endswith(".z [m]") or n.endswith(" z [m]")
        ]
        self.groups = list(plant.task_groups.items()) if req is not None else []
        ground = req is not None and req.ground_z is not None and bool(zcols)
        out, out_i = np.zeros((3, W)), np.zeros((2, W), dtype=np.int64)
        self.err, self.reward, self.value = out[0], out[1], out[2]
        self.flag, self.which = out_i[0], out_i[1]
        k = np.zeros(10)
        k[_post.K_TASK_NAN] = float(bool(task_nan))
        k[_post.K_ES2] = error_scale**2
        k[_post.K_EFFORT] = float(effort_weight)
        k[_post.K_DT] = float(dt)
        k[_post.K_LIMIT] = math.inf if error_limit is None else float(error_limit)
        k[_post.K_ENVELOPE] = float(bool(req is not None and req.actuator_envelope))
        k[_post.K_FLOOR] = float(req.ground_z - req.ground_tolerance) if ground else -math.inf
        k[_post.K_AFTER] = float(req.error_after) if req is not None else math.inf
        k[_post.K_BOUND] = float(req.error_bound) if req is not None else math.inf
        k[_post.K_CHUNK] = float(RUN_CHUNK)
        self.dt = float(dt)
        self.args = (
            y,
            task,
            ua,
            uc,
            lo,
            hi,
            u_scale,
            k,
            np.array(zcols if ground else [], dtype=np.int64),
            np.array(
                [[sl.start for _, sl in self.groups], [sl.stop for _, sl in self.groups]],
                dtype=np.int64,
            ).reshape(2, -1),
            out,
            out_i,
        )

    def run(self, todo: np.ndarray, codes: np.ndarray, i: np.ndarray) -> int:
        """Error, reward and flag of every world (``i[w] += 1`` where its period ran,
        code ``RUN_CHUNK``); the number of worlds whose flag is not ``OK``."""
        return _post.post(todo, codes, i, *self.args)

    def verdict(self, w: int, i: int) -> tuple[Stop | None, str]:
        """The stop (ground contact) or the verdict of world ``w`` ended by its flag at step
        ``i`` (after the period); ``(None, "")`` for ``OK`` and ``STOPPED``."""
        f, t1 = int(self.flag[w]), float(i * self.dt)
        if f == _post.OVER_LIMIT:
            return None, f"task error {self.err[w]:.4g} m above error_limit"
        if f == _post.ENVELOPE:
            name = self.input_names[int(self.which[w])]
            t = (i - 1) * self.dt
            return None, (
                f"verdict fail: commanded {name} outside its actuator envelope at t = {t:.4g} s"
            )
        if f == _post.GROUND:
            req = self.req
            fl = f"{req.ground_z:g} m - {req.ground_tolerance:g} m"
            why = (
                f"the task went below the ground: z = {self.value[w]:.3f} m < {fl} "
                f"at t = {t1:.4g} s"
            )
            return Stop(ExitStatus.GROUND_CONTACT, t1, why), ""
        if f == _post.GROUP:
            name = self.groups[int(self.which[w])][0]
            return None, (
                f"verdict fail: task error of {name} {self.value[w] * 1e3:.3g} mm above E_max "
                f"{self.req.error_bound * 1e3:.3g} mm at t = {t1:.4g} s"
            )
        return None, ""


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
        p0 = make(0, seeds[0])
        m = p0.plant.n_inputs
        self.A = np.zeros((W, m))  # each world's action: its controller slot's parameter
        plan0, why = compose.kernel_plan(p0)
        if plan0 is None:
            raise ConfigError("scenario", f"a scenario the compiled engine runs ({why})")
        # worlds of the same seed are the same prepared run: prepared once, their records
        # shared (the batch gives each world its own copy of every state array), unless a
        # component serves requests in Python on its own objects (each world needs its own)
        same = all(s == seeds[0] for s in seeds)
        ctrl0 = spec_for(plan0["controller"], self.A[0], residual)
        self.shared = (
            same
            and all(sp.on_request is None for role, sp in plan0.items() if role != "controller")
            and ctrl0.on_request is None
        )
        preps, plans = [], []
        for w in range(W):
            if w == 0 or self.shared:
                prep, plan = p0, dict(plan0)
                plan["controller"] = (
                    ctrl0 if w == 0 else spec_for(plan0["controller"], self.A[w], residual)
                )
            else:
                prep = make(w, seeds[w])
                own, why = env_plan(prep, self.A[w], residual)
                if own is None:
                    raise ConfigError("scenario", f"a scenario the compiled engine runs ({why})")
                plan = own
            preps.append(prep)
            plans.append(plan)
        self.batch = b = Batch(preps, plans, rows=1)
        self.W, self.N, self.dt = W, b.N, b.dt
        self.seeds = list(seeds)
        self.i = np.zeros(W, dtype=np.int64)
        self._all = np.ones(W, dtype=np.bool_)
        self.error_scale, self.effort_weight = error_scale, effort_weight
        self.error_limit, self.failure_cost = error_limit, failure_cost
        self.req = requirements
        plant = self._plant = p0.plant
        lo, hi = plant.input_limits(np.asarray(p0.x0, float))
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.u_scale = np.maximum(0.5 * (self.hi - self.lo), 1e-12)
        self.input_names = tuple(plant.input_names)
        self.bound = b.bound
        self._todo = np.zeros(W, dtype=np.bool_)  # active, with a finite action (take)
        self.verdicts: dict[int, str] = {}  # the verdict of each world a step ended
        self._x_before = np.zeros_like(b.X)
        self._post_setup()
        i = self.i
        b.bind(self._todo, i, i, i, True)
        self._post_call = (self._todo, b.codes, i, *self._post_args)
        codes = b.observe(self._all, self.i)
        if np.any(codes != 0):
            raise ConfigError("trajectory", "a trajectory whose reference at t = 0 is valid")
        self._bind_resets()
        if W == 1:
            self._bind_one()

    def _bind_resets(self) -> None:
        """The compiled calls of :meth:`reset`, their arguments bound (mask in a buffer)."""
        b = self.batch
        s = b.scratch
        m = self._reset_mask = np.zeros(self.W, dtype=np.bool_)
        n_obs = b.X.shape[1] + 2 * s["qr"].shape[1]
        self.obs_rows = np.zeros((self.W, n_obs))  # each world's observation at its reset
        mod = b.module  # the batch's kernels, on the thread team and in the calling thread
        pair = (mod.restore, mod.restore_serial), (mod.observe, mod.observe_serial)
        if not b.threads:  # one world: never the thread team
            pair = (mod.restore_serial,) * 2, (mod.observe_serial,) * 2
        self._restore_calls = tuple(bound_entry(f, (self.W, m, b.worlds, b.snaps)) for f in pair[0])
        self._observe_calls = tuple(
            bound_entry(f, (self.W, m, self.i, b.dt, b.X, b.codes, b.worlds, *s.values()))
            for f in pair[1]
        )
        self._rewind = bound_entry(_post.rewind, (m, b.X, b.X0, self.i))
        c = self.checks
        k = c.args[7]  # the checks' constants (whether the reference has a task)
        self._started = bound_entry(
            _post.started,
            (m, b.codes, s["y"], s["task"], k, c.err, b.X, s["qr"], s["qdr"], self.obs_rows),
        )

    def _bind_one(self) -> None:
        """The three compiled calls of :meth:`step_one`, their arguments bound (one world).

        The action goes into :attr:`act` (shape ``(1, m)``); after the step
        :attr:`obs_one` holds the world's observation and :attr:`applied_one` its
        applied input (views of buffers the next step overwrites).
        """
        b = self.batch
        s = b.scratch
        self.act = np.zeros_like(self.A)
        self.obs_one = self.obs_rows[0]  # the world's observation after a step or reset
        self.applied_one = b.logs["input_applied"][0, 0]
        self._err_live = self.checks.err
        todo = self._todo
        self._take_one = bound_entry(
            _post.take,
            (self.act, self._all, self.A, b.X, self._x_before, todo, b.codes, RUN_UNFINISHED),
        )
        self._run_one = bound_entry(b._run, b._bound)
        self._post_one = bound_entry(
            _post.post_one, (*self._post_call, b.X, s["qr"], s["qdr"], self.obs_one)
        )

    def _post_setup(self) -> None:
        """The :class:`Checks` of the worlds, on the batch's buffers."""
        b = self.batch
        logs, s = b.logs, b.scratch
        self.checks = c = Checks(
            self._plant,
            self.req,
            dt=self.dt,
            u_scale=self.u_scale,
            error_scale=self.error_scale,
            effort_weight=self.effort_weight,
            error_limit=self.error_limit,
            task_nan=bool(b.task_nan),
            y=s["y"],
            task=s["task"],
            ua=logs["input_applied"][:, 0, :],
            uc=logs["input_commanded"][:, 0, :],
            lo=logs["input_lower"][:, 0, :],
            hi=logs["input_upper"][:, 0, :],
        )
        self._post = {
            "err": c.err,
            "reward": c.reward,
            "value": c.value,
            "flag": c.flag,
            "which": c.which,
        }
        self._post_args = c.args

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
        served a request).  Then, for every world of ``mask``: its snapshot
        restored (a rebuilt world's is its new records: nothing changes), its
        state and step rewound, its reference at step 0 and task observed, its
        task error (:attr:`err`, also in the checks' buffer) and observation
        (:attr:`obs_rows`) computed: four compiled calls with their arguments
        bound, in the calling thread when fewer than :data:`SERIAL_RESETS` worlds
        reset (an autoreset: starting the thread team costs more than their work),
        on the thread team otherwise.
        """
        b = self.batch
        idx = None
        if seeds is not None or b.served.any():
            idx = np.flatnonzero(mask)
            for k, w in enumerate(idx):
                if seeds is None and not b.served[w]:
                    continue  # its snapshot is restored below
                seed = self.seeds[w] if seeds is None else seeds[k]
                prep = self.make(int(w), seed)
                plan, why = env_plan(prep, self.A[w], self.residual)
                if plan is None:
                    raise ConfigError("scenario", f"a scenario the compiled engine runs ({why})")
                b.replace_world(int(w), prep, plan)
                self.seeds[w] = seed
        m = self._reset_mask
        np.copyto(m, mask)
        serial = int((idx.size if idx is not None else np.count_nonzero(m)) < SERIAL_RESETS)
        restore, observe = self._restore_calls[serial], self._observe_calls[serial]
        f, args = restore
        f(*args)
        f, args = self._rewind
        f(*args)
        f, args = observe
        f(*args)
        f, args = self._started
        if f(*args):
            raise ConfigError("trajectory", "a trajectory whose reference at t = 0 is valid")
        self.err = self.checks.err.copy()

    # ------------------------------------------------------------------ step
    def step(
        self, actions: np.ndarray, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, list[Stop | None]]:
        """One control period of every active world with ``actions`` (plant inputs).

        Returns the rewards, the ``terminated`` flags and, per world, the
        :class:`Stop` that ended it (``None`` for the worlds still running or
        ended by a verdict: their ``verdict`` is in :attr:`verdicts`).

        A world's failure is that world's: a kernel that raised (numba's
        ``raise``) ends the worlds that had not finished their period when it
        raised, each found by stepping them again one by one from their state
        before the step (``component_error``, as the composed loop records it),
        and a controller that keeps asking Python for a request ends with
        :class:`RequestLoopError` recorded as its failure.
        """
        b = self.batch
        W = self.W
        stops: list[Stop | None] = [None] * W
        self.verdicts = {}
        todo = self._todo
        if _post.take(actions, active, self.A, b.X, self._x_before, todo, b.codes, RUN_UNFINISHED):
            self._non_finite(active, todo, stops)
        self._period(todo, stops)
        bad = _post.post(*self._post_call)
        p = self._post
        terminated = np.zeros(W, dtype=np.bool_)
        if bad:
            self._ended(active, todo, p["flag"], stops)
            terminated = active & (p["flag"] != _post.OK)
            self._charge(stops, terminated)
        self.err = p["err"].copy()
        return p["reward"].copy(), terminated, stops

    def step_one(self) -> tuple[float, float, int, tuple[bool, Stop | None, bool] | None]:
        """:meth:`step` of the one world of a single environment, its action in :attr:`act`.

        Three compiled calls with their arguments bound (:func:`bound_entry`):
        the action taken, the period (a raise and a request handled as
        :meth:`step` handles them), the checks with the observation into
        :attr:`obs_one`.  Returns the reward, the task error, the step after
        the period and ``None`` while the episode goes on, else ``(terminated,
        stop, ran)``: whether it ended, the :class:`Stop` that ended the world
        (or ``None``: a verdict, in :attr:`verdicts`) and whether the period ran
        (``False``: the action was not finite).
        """
        b = self.batch
        stops: list[Stop | None] | None = None
        todo = self._todo
        f, args = self._take_one
        if f(*args):
            stops = [None]
            self._non_finite(self._all, todo, stops)
        else:  # the first call of _period, inline (a raise and a request as there)
            f, args = self._run_one
            try:
                f(*args)
            except Exception as raised:
                stops = [None]
                self._raised(todo, stops, raised)
            else:
                if b.codes[0] == RUN_NEED_SOLVE:
                    stops = [None]
                    self._period(todo, stops, called=True)
        f, args = self._post_one
        bad, reward, err, i = f(*args)
        self.err = self._err_live
        if not bad:
            return reward, err, i, None
        if stops is None:
            stops = [None]
        self.verdicts = {}
        c = self.checks
        flag = c.flag
        self._ended(self._all, todo, flag, stops)
        terminated = self._all & (flag != _post.OK)
        self._charge(stops, terminated)
        self.err = c.err.copy()
        end = (bool(terminated[0]), stops[0], bool(todo[0]))
        return float(c.reward[0]), float(c.err[0]), int(self.i[0]), end

    def _non_finite(self, active: np.ndarray, todo: np.ndarray, stops: list[Stop | None]) -> None:
        for w in np.flatnonzero(active & ~todo):
            t = self.i[w] * self.dt
            stops[w] = Stop(ExitStatus.NON_FINITE, t, f"non-finite action at t = {t:.4g} s")

    def _charge(self, stops: list[Stop | None], terminated: np.ndarray) -> None:
        """A failed world's reward: ``-failure_cost`` per second of its episode left."""
        reward = self._post["reward"]
        for k, stop in enumerate(stops):
            if stop is not None:
                terminated[k] = True
                reward[k] = -float(self.N - self.i[k]) * self.dt * self.failure_cost

    def _period(self, todo: np.ndarray, stops: list[Stop | None], called: bool = False) -> None:
        """The compiled call of the worlds of ``todo``, their requests served (bounded).

        ``called``: the first call is made (by :meth:`step_one`).
        """
        b, i, dt = self.batch, self.i, self.dt
        served = 0
        while True:
            if not called:
                self._call(todo, stops, served > 0)
            called = False
            if self.W == 1 and b.codes[0] != RUN_NEED_SOLVE:
                return
            need = todo & (b.codes == RUN_NEED_SOLVE)
            if not need.any():
                return
            served += 1
            for w in np.flatnonzero(need):
                t = float(i[w] * dt)
                stop: Stop | None
                if served > MAX_REQUESTS_PER_STEP:
                    err = RequestLoopError(
                        f"the controller asked for request {int(b.reqs[w])} again after "
                        f"{MAX_REQUESTS_PER_STEP} served in one control period at t = {t:.4g} s"
                    )
                    stop = failure("controller", b.preps[w].controller, t, err)
                else:
                    stop = b.serve(int(w), t)
                if stop is not None:
                    stops[w] = stop
                    need[w] = False
            if not need.any():  # every world that asked has failed: no call left
                return
            todo = need

    def _call(self, todo: np.ndarray, stops: list[Stop | None], again: bool) -> None:
        """``batch.call`` of ``todo``; a kernel's raise recorded for the worlds it stopped."""
        b, i = self.batch, self.i
        codes = b.codes
        if again:  # the first call's are set by take; the worlds not asking keep theirs
            codes[todo] = RUN_UNFINISHED
            np.copyto(self._x_before, b.X)
        try:
            if todo is self._todo:
                b.call_bound()  # batch.call(todo, i, i, i, True), its arguments kept
            else:
                b.call(todo, i, i, i, True)
            return
        except Exception as err:  # numba's raise: the worlds without a code did not finish
            self._raised(todo, stops, err)

    def _raised(self, todo: np.ndarray, stops: list[Stop | None], first: Exception) -> None:
        """After ``batch.call`` of ``todo`` raised ``first``: the stop of each world that raised."""
        b, i = self.batch, self.i
        codes = b.codes
        left = np.flatnonzero(todo & (codes == RUN_UNFINISHED))
        b.X[left] = self._x_before[left]  # as the loop leaves a world whose component failed
        one = np.zeros(self.W, dtype=np.bool_)
        for w in left:
            raised: BaseException = first
            if left.size > 1:  # which of them raised: each again, alone
                one[:] = False
                one[w] = True
                try:
                    b.call(one, i, i, i, True)
                    continue
                except Exception as again:  # this world's kernel raised
                    raised = again
                    b.X[w] = self._x_before[w]
            stops[w] = kernel_raised(b.plans[w], float(i[w] * self.dt), raised)
            codes[w] = RUN_UNFINISHED

    def _ended(
        self, active: np.ndarray, todo: np.ndarray, flag: np.ndarray, stops: list[Stop | None]
    ) -> None:
        """The stop or verdict of every active world whose flag is not ``OK``."""
        b = self.batch
        for w in np.flatnonzero(active & (flag != _post.OK)):
            if flag[w] == _post.STOPPED:
                if stops[w] is None and todo[w]:
                    stops[w] = b.stop_of(int(w), int(b.codes[w]))
                    self.i[w] = b.steps[w]
                continue
            stop, why = self.checks.verdict(int(w), int(self.i[w]))
            if stop is not None:
                stops[w] = stop
            else:
                self.verdicts[int(w)] = why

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
