"""Gymnasium environment speed: env steps per second against ``scenario.run()``.

For the single arm (``single-arm-line``) and Paper B Case 2
(``paper-b-cooperative``) the same number of control periods is run

- through the environment, ``residual=True`` with a zero action (the
  scenario's own controller in the loop, so the same work as a run) and, for
  the single arm, with direct torques (no controller: the cost of the
  environment itself);
- the same with ``cache_reference=True`` (the joint reference, whose inverse
  kinematics is the largest part of a step, kept from the first episode);
- through ``scenario.run()`` on the Python engine (the same loop, the
  baseline the environment reproduces sample for sample) and on the compiled
  engine (one numba kernel per run: the ceiling, with no per-step Python).

Figures are steps per second on one core (median of a few episodes); the
ratio is env steps/s over ``scenario.run()`` steps/s.  Target: >= 10,000
steps/s for the single arm (direct torques).

Run ``python bench/bench_env.py`` (or through ``bench/run_all.py``).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

try:
    from _common import Row
except ModuleNotFoundError:  # pragma: no cover - run from elsewhere
    sys.path.insert(0, os.path.dirname(__file__))
    from _common import Row

CASES = {"single_arm": "single-arm-line", "dual_arm": "paper-b-cooperative"}
TARGET = 10_000.0


def _episode_rate(env, action) -> float:
    env.reset(seed=0)
    n = 0
    t0 = time.perf_counter()
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(action)
        n += 1
        done = term or trunc
    return n / (time.perf_counter() - t0)


def _run_rate(scenario) -> float:
    t0 = time.perf_counter()
    res = scenario.run()
    wall = time.perf_counter() - t0
    return (res.time.size - 1) / wall


def run(quick: bool = False) -> list[Row]:
    from cooplift.envs.scenario import ScenarioEnv
    from cooplift.scenarios import load_scenario, with_overrides

    t_final = 0.5 if quick else 2.0
    repeat = 2 if quick else 5
    rows: list[Row] = []
    for label, name in CASES.items():
        over = {"sim.t_final": t_final, "requirements.error_after": 0.0}
        sc_py = with_overrides(load_scenario(name), {**over, "sim.engine": "python"})
        sc_c = with_overrides(load_scenario(name), {**over, "sim.engine": "compiled"})
        _run_rate(sc_c)  # load the cached kernels
        py = statistics.median(_run_rate(sc_py) for _ in range(repeat))
        comp = statistics.median(_run_rate(sc_c) for _ in range(repeat))
        env = ScenarioEnv(name, residual=True, randomize=False, overrides=over)
        zero = np.zeros(env.action_space.shape)
        _episode_rate(env, zero)
        res_rate = statistics.median(_episode_rate(env, zero) for _ in range(repeat))
        rows.append(
            Row(f"env.{label}.residual_steps_per_s", res_rate, "1/s", "scenario.run() python",
                py, res_rate / py,
                note=f"compiled scenario.run(): {comp:,.0f} steps/s "
                     f"(env/compiled = {res_rate / comp:.3f})")
        )  # fmt: skip
        if label == "single_arm":
            env = ScenarioEnv(name, residual=False, randomize=False, overrides=over)
            hold = env.plant.arm.gravity(env.x0[:3])  # a fixed torque: hold the start pose
            _episode_rate(env, hold)
            direct = statistics.median(_episode_rate(env, hold) for _ in range(repeat))
            met = "met" if direct >= TARGET else "NOT met"
            rows.append(
                Row(f"env.{label}.direct_steps_per_s", direct, "1/s", "scenario.run() python",
                    py, direct / py,
                    note=f"target >= {TARGET:,.0f} steps/s: {met}; compiled scenario.run(): "
                         f"{comp:,.0f} steps/s")
            )  # fmt: skip
            env = ScenarioEnv(name, residual=False, randomize=False, overrides=over,
                              cache_reference=True)  # fmt: skip
            _episode_rate(env, hold)  # the first episode fills the cache
            cached = statistics.median(_episode_rate(env, hold) for _ in range(repeat))
            met = "met" if cached >= TARGET else "NOT met"
            rows.append(
                Row(f"env.{label}.direct_cached_steps_per_s", cached, "1/s",
                    "scenario.run() python", py, cached / py,
                    note=f"cache_reference=True; target >= {TARGET:,.0f} steps/s: {met}")
            )  # fmt: skip
    return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        ratio = "" if row.ratio is None else f"  x{row.ratio:.2f} vs {row.baseline}"
        print(f"{row.figure:40s} {row.value:12,.0f} {row.unit}{ratio}  ({row.note})")
