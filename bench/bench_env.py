"""Gymnasium speed: the single environment and the native vector environment.

Issue 21, the single environment (:class:`~cooplift.envs.scenario.ScenarioEnv`)
on the compiled period: the single arm >= 80,000 steps/s, Paper B Case 2 >=
30,000 and the quadrotor team >= 30,000 in the default mode (plant-only
actions), and its ``residual`` mode's rate.  Beside each: the same environment
on the Python period (``sim.engine = "python"``, what every step was before),
measured in the same run, and the floor: the bare compiled call of the env's
own world (one period plus the next reference, no Python of the environment),
called through its compiled entry point as the environment calls it, and
beside it the same call through numba's dispatcher (which types all 46
arguments first: the environment's own calls skip that, so its rate may pass
this second figure).

Issue 22, the vector environment (:class:`~cooplift.envs.vector.ScenarioVectorEnv`)
at N worlds: the quadrotor team plant-only >= 300,000 world-steps/s, the single
arm plant-only >= 1,000,000 and residual with its SDRE >= 200,000, Case 2
residual >= 50,000; beside each the single-world rate (the compiled
ScenarioEnv) and the floor: the time of the same steps inside the batch's
compiled calls alone (the threads over worlds, the autoresets' snapshot
restores; no Python of the environment), so the floor is tight: the env's rate
is at most its floor, and their ratio is the share of the env's Python.  A
target above its floor is reported *blocked* with the floor: the environment
cannot reach it whatever its Python costs.

Reset, in steps of the environment it resets: the single env's reset and one
world's reset inside the vector env (``randomize=False``: the snapshot restored
in one compiled call), at ``sim.t_final`` 5 s and 3600 s (it must not grow with
it); beside it a new draw (``randomize=True``: the scenario prepared again).

Build: seconds to build the vector env of N identical worlds (prepared once,
records shared, each world its own state) and per world of N different draws.

If ``crazyflow`` is importable its engine is not run here (not installed on
this machine when written); the bench says so.  Run ``python bench/bench_env.py
[--quick]`` (``--quick``: N = 64); the machine may be shared: figures are
indicative, the ratios within one run are the measure.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import importlib.util  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

try:
    from _common import Row
except ModuleNotFoundError:  # pragma: no cover - run from elsewhere
    sys.path.insert(0, os.path.dirname(__file__))
    from _common import Row

#: label: (scenario, residual, target steps/s of the single env)
SINGLE = {
    "single_arm.plant_only": ("single-arm-line", False, 80_000.0),
    "dual_arm.plant_only": ("paper-b-cooperative", False, 30_000.0),
    "quad_team.plant_only": ("paper-a-point-to-point", False, 30_000.0),
    "single_arm.residual": ("single-arm-line", True, None),
    "dual_arm.residual": ("paper-b-cooperative", True, None),
    "quad_team.residual": ("paper-a-point-to-point", True, None),
}

#: label: (scenario, residual, target world-steps/s of the vector env)
VECTOR = {
    "quad_team.plant_only": ("paper-a-point-to-point", False, 300_000.0),
    "single_arm.plant_only": ("single-arm-line", False, 1_000_000.0),
    "single_arm.residual": ("single-arm-line", True, 200_000.0),
    "dual_arm.residual": ("paper-b-cooperative", True, 50_000.0),
}

OVER = {"sim.t_final": 2.0, "requirements.error_after": 0.0}


def _action(space, name: str, residual: bool) -> np.ndarray:
    if residual:
        return np.zeros(space.shape, dtype=space.dtype)
    if name == "single-arm-line":
        from cooplift.scenarios import load_scenario

        prep = load_scenario(name).prepare()
        return np.asarray(prep.plant.arm.gravity(np.asarray(prep.x0)[:3]), dtype=space.dtype)
    return (0.5 * (space.low + space.high)).astype(space.dtype)


def _single_rate(env, a: np.ndarray, steps: int) -> float:
    env.reset(seed=0)
    for _ in range(20):  # warm
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    env.reset()  # and a reset with a new draw: its one-time compile is not a step's cost
    env.reset(seed=0)
    n = 0
    t0 = time.perf_counter()
    while n < steps:
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def _floor(batch, steps: int, entry: bool = False) -> float:
    """World-steps/s of bare compiled calls of every world of ``batch`` (one period each).

    ``entry``: through numba's compiled entry point with the arguments bound
    (:func:`~cooplift.envs.worlds.bound_entry`, as the single environment calls
    its period) instead of the dispatcher, which types every argument first.
    """
    from cooplift.envs.worlds import bound_entry

    W = batch.W
    active = np.ones(W, dtype=np.bool_)
    i = np.ones(W, dtype=np.int64)
    x = batch.X.copy()
    args = (W, active, i, i, i, *batch._head, batch.reqs, True, *batch._tail)
    fn, args = bound_entry(batch._run, args) if entry else (batch._run, args)
    fn(*args)
    t0 = time.perf_counter()
    for _ in range(steps):
        batch.X[:] = x
        fn(*args)
    rate = steps * W / (time.perf_counter() - t0)
    batch.X[:] = x
    return rate


#: The bound compiled calls of ``EnvWorlds`` (``(f, args)`` pairs) a reset makes.
_BOUND = ("_restore_calls", "_observe_calls", "_rewind", "_started")


class _Timed:
    """Wraps a batch's compiled calls (step, restore, observe) and the environment's bound
    calls of a reset, and adds up their time."""

    def __init__(self, batch, worlds=None) -> None:
        self.batch, self.seconds = batch, 0.0
        self.calls = {k: getattr(batch, k) for k in ("call", "call_bound", "restore", "observe")}
        for name, fn in self.calls.items():
            setattr(batch, name, self._timed(fn))
        self.worlds = worlds
        self.bound = {k: getattr(worlds, k) for k in _BOUND} if worlds is not None else {}
        for name, value in self.bound.items():
            if isinstance(value[0], tuple):  # (on the team, in the calling thread)
                setattr(worlds, name, tuple((self._timed(f), a) for f, a in value))
            else:
                setattr(worlds, name, (self._timed(value[0]), value[1]))

    def _timed(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        return timed

    def close(self) -> None:
        for name in self.calls:
            delattr(self.batch, name)
        for name, value in self.bound.items():
            setattr(self.worlds, name, value)


def _vector_rate(venv, a: np.ndarray, steps: int, repeat: int = 5) -> tuple[float, float]:
    """World-steps/s of the vector env and its tight floor, each the best of ``repeat`` blocks.

    The floor is the same blocks' time inside the batch's compiled calls alone
    (the period of every active world, the snapshot restores of autoresets, the
    first references): the work of exactly these steps (worlds ended and reset
    included) without the environment's Python.
    """
    venv.reset(seed=0)
    acts = np.tile(a, (venv.num_envs, 1))
    venv.step(acts)
    timed = _Timed(venv.worlds.batch, venv.worlds)
    best, best_kernel = math.inf, math.inf
    try:
        for _ in range(repeat):
            timed.seconds = 0.0
            t0 = time.perf_counter()
            for _ in range(steps):
                venv.step(acts)
            best = min(best, time.perf_counter() - t0)
            best_kernel = min(best_kernel, timed.seconds)
    finally:
        timed.close()
    n = steps * venv.num_envs
    return n / best, n / best_kernel


def _median(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _verdict(value: float, target: float | None, floor: float) -> str:
    if target is None:
        return "no target"
    if value >= target:
        return f"target >= {target:,.0f}: met"
    if floor < target:
        return f"target >= {target:,.0f}: blocked (floor {floor:,.0f})"
    return f"target >= {target:,.0f}: NOT met"


def single_rows(quick: bool) -> tuple[list[Row], dict[str, float]]:
    from cooplift.envs.scenario import ScenarioEnv

    steps = 500 if quick else 5000
    rows, rates = [], {}
    for label, (name, residual, target) in SINGLE.items():
        env = ScenarioEnv(name, residual=residual, overrides=OVER, randomize=False)
        old = ScenarioEnv(
            name, residual=residual, overrides={**OVER, "sim.engine": "python"}, randomize=False
        )
        a = _action(env.action_space, name, residual).astype(float)
        new = rates[label] = _single_rate(env, a, steps)
        ref = _single_rate(old, a, max(steps // 10, 100))
        called = _floor(env._wd.batch, steps)
        floor = _floor(env._wd.batch, steps, entry=True)
        rows.append(
            Row(
                f"env.single.{label}.steps_per_s",
                new,
                "1/s",
                "ScenarioEnv on the Python period (same run)",
                ref,
                new / ref,
                note=f"floor (bare compiled call of its world, through its entry point as the "
                f"env calls it) {floor:,.0f}/s; through numba's dispatcher {called:,.0f}/s; "
                f"{_verdict(new, target, floor)}; engine {env.engine}",
            )
        )
    return rows, rates


def vector_rows(quick: bool, single: dict[str, float]) -> list[Row]:
    from cooplift.envs.vector import ScenarioVectorEnv

    n_envs = 64 if quick else 1024
    steps = 20 if quick else 100
    rows = []
    for label, (name, residual, target) in VECTOR.items():
        t0 = time.perf_counter()
        venv = ScenarioVectorEnv(n_envs, name, residual=residual, overrides=OVER, randomize=False)
        build = time.perf_counter() - t0
        a = _action(venv.single_action_space, name, residual)
        vec, floor = _vector_rate(venv, a, steps)
        one = single.get(label, float("nan"))
        rows.append(
            Row(
                f"env.vector.{label}.steps_per_s",
                vec,
                "1/s",
                "ScenarioEnv (one world, compiled period)",
                one,
                vec / one,
                note=f"N = {n_envs}; floor (these steps' compiled calls alone) {floor:,.0f}/s; "
                f"{_verdict(vec, target, floor)}; "
                f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'all')}",
            )
        )
        rows.append(
            Row(
                f"env.vector.{label}.build_s",
                build,
                "s",
                "",
                None,
                None,
                note=f"N = {n_envs} identical worlds; records shared: {venv.worlds.shared}",
            )
        )
    return rows


def reset_rows(quick: bool, single: dict[str, float]) -> list[Row]:
    from cooplift.envs.scenario import ScenarioEnv
    from cooplift.envs.vector import ScenarioVectorEnv

    rows = []
    for label in ("single_arm.plant_only", "dual_arm.plant_only", "quad_team.plant_only"):
        name, residual, _ = SINGLE[label]
        for t_final in (5.0, 3600.0):
            ov = {**OVER, "sim.t_final": t_final}
            env = ScenarioEnv(name, residual=residual, overrides=ov, randomize=False)
            env.reset(seed=0)
            a = _action(env.action_space, name, residual).astype(float)
            step_s = 1.0 / _single_rate(env, a, 300 if quick else 3000)
            reset = _median(env.reset, 50) / step_s
            draw = ScenarioEnv(name, residual=residual, overrides=ov, randomize=True)
            draw.reset(seed=0)
            redraw = _median(draw.reset, 3) / step_s
            venv = ScenarioVectorEnv(8, name, residual=residual, overrides=ov, randomize=False)
            venv.reset(seed=0)
            acts = np.tile(a, (8, 1))
            vstep = _median(lambda venv=venv, acts=acts: venv.step(acts), 30)
            mask = np.zeros(8, dtype=np.bool_)
            mask[0] = True
            wd = venv.worlds
            vreset = _median(lambda wd=wd, mask=mask: wd.reset(mask, None), 30) / (vstep / 8)
            rows.append(
                Row(
                    f"env.reset.{label}.t_final_{t_final:g}_steps",
                    reset,
                    "steps",
                    "",
                    None,
                    None,
                    note=f"ScenarioEnv reset (snapshot restore) in its steps; target <= 2; "
                    f"a new draw (prepare): {redraw:,.0f} steps; one world's reset in the "
                    f"vector env (N = 8): {vreset:.2f} world-steps",
                )
            )
    return rows


_FIRST_DRAW = """
import time
from cooplift.envs.scenario import ScenarioEnv
env = ScenarioEnv("single-arm-line", overrides={"sim.t_final": 5.0})
t0 = time.perf_counter()
env.reset(seed=1)
print(time.perf_counter() - t0)
"""


def first_draw_row() -> Row:
    """The first reset with a new draw in a fresh process (it compiled numba's typed list
    methods, ~4 s, before they were cached with the batch's code)."""
    import subprocess

    out = subprocess.run(
        [sys.executable, "-c", _FIRST_DRAW], capture_output=True, text=True, check=True
    )
    seconds = float(out.stdout.strip().splitlines()[-1])
    return Row(
        "env.reset.single_arm.first_new_draw_s",
        seconds,
        "s",
        "",
        None,
        None,
        note="the first reset with a new draw in a fresh process (scenario prepared again)",
    )


def run(quick: bool = False) -> list[Row]:
    rows, single = single_rows(quick)
    rows += vector_rows(quick, single)
    rows += reset_rows(quick, single)
    rows.append(first_draw_row())
    note = (
        "crazyflow not installed: no ratio"
        if importlib.util.find_spec("crazyflow") is None
        else "crazyflow installed but not driven by this bench"
    )
    rows.append(Row("env.crazyflow", float("nan"), "", "", None, None, note=note))
    return rows


if __name__ == "__main__":
    only = [a for a in sys.argv[1:] if not a.startswith("--")]
    quick = "--quick" in sys.argv
    if only == ["single"]:
        out = single_rows(quick)[0]
    elif only == ["reset"]:
        out = [*reset_rows(quick, {}), first_draw_row()]
    else:
        out = run(quick=quick)
    for row in out:
        ratio = "" if row.ratio is None else f"  x{row.ratio:.2f} vs {row.baseline}"
        print(f"{row.figure:52s} {row.value:14,.1f} {row.unit}{ratio}  ({row.note})")
