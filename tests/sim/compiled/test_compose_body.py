"""The one loop body (compiled or as Python), named kernel records, compile time kept apart."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from cooplift.errors import ConfigError
from cooplift.plugins import KernelController
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus, simulate
from cooplift.sim.compiled import compose


def _prep(t_final: float = 0.01):
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": t_final})
    return sc._prepared()


def test_simulate_runs_the_generated_loop_body_as_python(monkeypatch):
    bodies: list[str] = []
    real = compose.python_loop

    def spy(body, slots):
        bodies.append(body)
        return real(body, slots)

    monkeypatch.setattr(compose, "python_loop", spy)
    prep = _prep()
    res = simulate(prep.plant, prep.controller, prep.trajectory, prep.x0, prep.settings)
    assert res.status is ExitStatus.COMPLETED and res.time.size == 11
    # one body, the compiled loop's text: the same function, the same checks
    assert len(bodies) == 1 and "def loop(i0, i1, r0, N, sub, dt, bound, x," in bodies[0]
    assert "plant_derivative(tt, x, ua, d, k1)" in bodies[0]


@njit(cache=True)
def _reads_a_missing_record(t, x, q_r, qd_r, qdd_r, u, diag, kp, gain):
    for j in range(3):
        u[j] = kp[j] * gain
    return 0


def test_a_kernel_naming_a_record_its_spec_lacks_is_one_line_naming_it():
    with pytest.raises(
        ConfigError,
        match=r"^controller kernel .*_reads_a_missing_record: "
        r"expected records named in its KernelSpec \(kp\), got \['gain'\]$",
    ):
        KernelController(_reads_a_missing_record, 3, params={"kp": np.ones(3)})


@njit(cache=True)
def _mistyped_update(t, x, q_r, qd_r, qdd_r, u, diag, kp):
    for j in range(3):
        u[j] = kp[j] + "a string"  # the user's bug: numba cannot add a string to a float
    return 0


def test_a_mistyped_kernel_shows_numbas_full_typing_error():
    prep = _prep()
    prep.controller = KernelController(_mistyped_update, 3, params={"kp": np.ones(3)})
    plan, why = compose.kernel_plan(prep)
    assert plan is not None, why
    with pytest.raises(compose.KernelCompileError) as err:
        compose.run_composed(prep, plan)
    first, *rest = str(err.value).splitlines()
    assert first.startswith("sim.engine: expected kernels that compile together (")
    assert "_mistyped_update" in first
    # the lines after it are numba's own, whole: which function, which line of the kernel
    assert rest and err.value.details in str(err.value)
    assert "_mistyped_update" in err.value.details and '"a string"' in err.value.details


@njit  # not cached: compiled at its first call in each process, inside the run
def _cold_solve(x):
    return x * 2.0


@njit(cache=True)
def _asks_once(t, x, q_r, qd_r, qdd_r, u, diag, kp, asked):
    if asked[0] == 0.0:
        return 1  # the first step asks Python (e.g. a Riccati solve) once
    for j in range(3):
        u[j] = kp[j] * (q_r[j] - x[j])
    return 0


def test_a_kernel_compiled_inside_the_run_is_not_loop_time():
    asked = np.zeros(1)

    def serve(code, t):
        asked[0] = _cold_solve(1.0)  # compiles here, on the run's first step

    prep = _prep()
    prep.controller = KernelController(
        _asks_once, 3, params={"kp": np.full(3, 100.0)}, state={"asked": asked}, on_request=serve
    )
    plan, why = compose.kernel_plan(prep)
    assert plan is not None, why
    res = compose.run_composed(prep, plan)
    assert res.status is ExitStatus.COMPLETED
    compile_s, loop_s = res.metadata["compile_seconds"], res.metadata["loop_seconds"]
    # the cold kernel's compile (tenths of a second) is recorded, not counted as loop time
    # (10 control periods of a three-line law: far below it)
    assert compile_s > 0.0 and 0.0 < loop_s < compile_s, (compile_s, loop_s)
    assert res.metadata["real_time_factor"] == pytest.approx(0.01 / loop_s, rel=1e-6)
