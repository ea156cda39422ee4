"""Gymnasium speed: the native vector environment against the single environment.

For each case the same scenario is stepped

- through :class:`~cooplift.envs.vector.ScenarioVectorEnv` with ``N`` worlds
  (one compiled call per step, threads over worlds: ``NUMBA_NUM_THREADS``),
  counting world-steps per second (autoresets included; ``randomize=False``, so
  a reset restores the world's snapshot);
- through :class:`~cooplift.envs.scenario.ScenarioEnv`, one world per Python
  call: the baseline measured in the same run.

Cases (targets of issue 22): the 4-quadrotor team with its payload, plant-only
actions (rotor speeds at the middle of their envelope), N = 1024, >= 300,000
steps/s; the single arm plant-only (gravity-holding torques) >= 1,000,000 and in
``residual`` mode with its SDRE >= 200,000; Paper B Case 2 residual >= 50,000.

Reset cost, in world-steps: one world reset inside the vector env (snapshot
restore, and a new draw with ``randomize=True``, which prepares the scenario
again), for two horizons ``sim.t_final`` (it must not grow with it).

If ``crazyflow`` is importable its engine is not run here (not installed on
this machine when written); the bench says so.  Run ``python bench/bench_env.py
[--quick]``; the machine may be shared: figures are indicative.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import importlib.util  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

try:
    from _common import Row
except ModuleNotFoundError:  # pragma: no cover - run from elsewhere
    sys.path.insert(0, os.path.dirname(__file__))
    from _common import Row

#: label: (scenario, residual, target world-steps/s of the vector env)
CASES = {
    "quad_team.plant_only": ("paper-a-point-to-point", False, 300_000.0),
    "single_arm.plant_only": ("single-arm-line", False, 1_000_000.0),
    "single_arm.residual": ("single-arm-line", True, 200_000.0),
    "dual_arm.residual": ("paper-b-cooperative", True, 50_000.0),
}


def _action(env, name: str, residual: bool) -> np.ndarray:
    space = env.single_action_space if hasattr(env, "single_action_space") else env.action_space
    if residual:
        return np.zeros(space.shape, dtype=space.dtype)
    if name == "single-arm-line":
        from cooplift.scenarios import load_scenario

        prep = load_scenario(name).prepare()
        return np.asarray(prep.plant.arm.gravity(np.asarray(prep.x0)[:3]), dtype=space.dtype)
    return (0.5 * (space.low + space.high)).astype(space.dtype)


def _single_rate(env, a: np.ndarray, steps: int) -> float:
    env.reset(seed=0)
    n = 0
    t0 = time.perf_counter()
    while n < steps:
        _, _, term, trunc, _ = env.step(a)
        n += 1
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def _vector_rate(venv, a: np.ndarray, steps: int) -> float:
    venv.reset(seed=0)
    acts = np.tile(a, (venv.num_envs, 1))
    venv.step(acts)
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(acts)
    return steps * venv.num_envs / (time.perf_counter() - t0)


def _reset_cost(venv, step_s: float, redraw: bool, repeat: int) -> float:
    """Median time of resetting one world, in world-steps of ``step_s`` seconds."""
    wd = venv.worlds
    mask = np.zeros(venv.num_envs, dtype=np.bool_)
    mask[0] = True
    times = []
    for k in range(repeat):
        t0 = time.perf_counter()
        wd.reset(mask, [1000 + k] if redraw else None)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / step_s


def run(quick: bool = False) -> list[Row]:
    from cooplift.envs.scenario import ScenarioEnv
    from cooplift.envs.vector import ScenarioVectorEnv

    n_envs = 64 if quick else 1024
    steps = 20 if quick else 100
    rows: list[Row] = []
    over = {"sim.t_final": 2.0, "requirements.error_after": 0.0}
    for label, (name, residual, target) in CASES.items():
        venv = ScenarioVectorEnv(n_envs, name, residual=residual, overrides=over, randomize=False)
        a = _action(venv, name, residual)
        vec = _vector_rate(venv, a, steps)
        env = ScenarioEnv(name, residual=residual, overrides=over, randomize=False)
        one = _single_rate(env, a.astype(float), 200 if quick else 2000)
        met = "met" if vec >= target else "NOT met"
        rows.append(
            Row(
                f"env.vector.{label}.steps_per_s",
                vec,
                "1/s",
                "ScenarioEnv (one world per call)",
                one,
                vec / one,
                note=f"N = {n_envs}; target >= {target:,.0f}: {met}; "
                f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'all')}",
            )
        )
        if label.endswith("plant_only") or label == "dual_arm.residual":
            step_s = 1.0 / vec
            for t_final in (2.0, 20.0):
                ov = {**over, "sim.t_final": t_final}
                v = ScenarioVectorEnv(
                    min(n_envs, 64), name, residual=residual, overrides=ov, randomize=False
                )
                v.reset(seed=0)
                restore = _reset_cost(v, step_s, False, 20)
                redraw = _reset_cost(v, step_s, True, 3)
                rows.append(
                    Row(
                        f"env.vector.{label}.reset_steps.t_final_{t_final:g}",
                        restore,
                        "steps",
                        "",
                        None,
                        None,
                        note=f"snapshot restore; a new draw (prepare): {redraw:,.0f} "
                        "steps; target <= 2",
                    )
                )
    if importlib.util.find_spec("crazyflow") is None:
        rows.append(
            Row(
                "env.crazyflow",
                float("nan"),
                "",
                "",
                None,
                None,
                note="crazyflow not installed: no ratio",
            )
        )
    else:
        rows.append(
            Row(
                "env.crazyflow",
                float("nan"),
                "",
                "",
                None,
                None,
                note="crazyflow installed but not driven by this bench",
            )
        )
    return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        ratio = "" if row.ratio is None else f"  x{row.ratio:.2f} vs {row.baseline}"
        print(f"{row.figure:52s} {row.value:14,.1f} {row.unit}{ratio}  ({row.note})")
