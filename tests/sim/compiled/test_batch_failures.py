"""The batch engine's failures are per world, its timing is a single run's, its copies alias.

- a kernel that raises in one world ends that world alone, with the status, time and
  rows of its single run; the other worlds of the call go on and equal their single runs;
- a kernel that keeps asking for a request its ``on_request`` never satisfies ends its
  world (a recorded controller failure), where it would otherwise loop forever;
- a kernel compiled inside the run is compile time, not loop time (as for a single run);
- a state workspace shared between worlds is copied per world whatever its layout:
  strided and Fortran-ordered views keep their strides, their numba types and their
  aliasing.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from numba import njit

from cooplift.plugins import KernelController
from cooplift.protocols import MAX_REQUESTS_PER_STEP
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus
from cooplift.sim.compiled import batch as B
from cooplift.sim.compiled import compose
from cooplift.sim.period import ARRAYS


def _prep(t_final: float):
    sc = with_overrides(
        load_scenario("single-arm-line"),
        {"sim.t_final": t_final, "requirements.error_after": 0.0},
    )
    return sc.prepare()


@njit(cache=True)
def _pd_raising_at(t, x, q_r, qd_r, qdd_r, u, diag, kp, t_raise):
    if t >= t_raise[0]:
        raise ValueError("the test's kernel raises here")
    for j in range(3):
        u[j] = kp[j] * (q_r[j] - x[j]) - 0.1 * kp[j] * x[3 + j]
    return 0


def _raising(t_raise: float):
    prep = _prep(5.0)
    prep.controller = KernelController(
        _pd_raising_at, 3, params={"kp": np.full(3, 400.0), "t_raise": np.array([t_raise])}
    )
    return prep


def _single(prep):
    plan, why = compose.kernel_plan(prep)
    assert plan is not None, why
    return compose.run_composed(prep, plan)


def _same(one, many):
    assert many.status is one.status and many.message == one.message
    assert many.status_time == one.status_time or (
        np.isnan(many.status_time) and np.isnan(one.status_time)
    )
    for key in ARRAYS:
        np.testing.assert_array_equal(getattr(many, key), getattr(one, key), err_msg=key)


def test_a_kernel_raising_in_one_world_ends_that_world_alone_as_its_single_run():
    # 4.5 s is in the second chunk of CHUNK_STEPS steps: the chunk runs again step by
    # step, so the single run keeps every row before the raising step and names its time
    t_raise = 4.5
    assert B.CHUNK_STEPS * 0.001 < t_raise < 5.0
    one_bad, one_good = _single(_raising(t_raise)), _single(_raising(1e9))
    assert one_bad.status is ExitStatus.COMPONENT_ERROR and one_good.status.ok
    assert one_bad.time.size == 4500 and one_bad.status_time == 4.5
    assert "in the control step at t = 4.5 s" in one_bad.message
    bad, good, good2 = B.run_batch([_raising(t_raise), _raising(1e9), _raising(1e9)])
    _same(one_bad, bad)
    _same(one_good, good)
    _same(one_good, good2)
    assert bad.metadata["failure"]["role"] == "kernel"


@njit(cache=True)
def _asks_when(t, x, q_r, qd_r, qdd_r, u, diag, kp, ask):
    if ask[0] != 0.0:
        return 7  # a request its on_request never satisfies
    for j in range(3):
        u[j] = kp[j] * (q_r[j] - x[j])
    return 0


def test_a_request_asked_again_and_again_ends_its_world_with_a_recorded_failure():
    served: list[float] = []

    def prep(ask: float):
        p = _prep(0.02)
        p.controller = KernelController(
            _asks_when,
            3,
            params={"kp": np.full(3, 100.0)},
            state={"ask": np.array([ask])},
            on_request=lambda code, t: served.append(t),
        )
        return p

    stuck, fine = B.run_batch([prep(1.0), prep(0.0)])
    assert len(served) == MAX_REQUESTS_PER_STEP  # then the world ends, not before
    assert stuck.status is ExitStatus.COMPONENT_ERROR and stuck.status_time == 0.0
    assert stuck.metadata["failure"]["role"] == "controller"
    assert f"more than {MAX_REQUESTS_PER_STEP} times" in stuck.message
    assert stuck.time.size == 0  # no period ran, as no period had what it needed
    _same(_single(prep(0.0)), fine)


@njit  # not cached: compiled at its first call in each process, inside the run
def _cold_double(x):
    return x * 2.0


@njit(cache=True)
def _asks_once(t, x, q_r, qd_r, qdd_r, u, diag, kp, asked):
    if asked[0] == 0.0:
        return 1
    for j in range(3):
        u[j] = kp[j] * (q_r[j] - x[j])
    return 0


def test_a_kernel_compiled_inside_a_batch_is_compile_time_not_loop_time():
    def prep():
        asked = np.zeros(1)

        def serve(code, t):
            asked[0] = _cold_double(1.0)  # the first world's call compiles it

        p = _prep(0.01)
        p.controller = KernelController(
            _asks_once,
            3,
            params={"kp": np.full(3, 100.0)},
            state={"asked": asked},
            on_request=serve,
        )
        return p

    out = B.run_batch([prep(), prep()])
    for res in out:
        assert res.status is ExitStatus.COMPLETED
        meta = res.metadata
        assert meta["batch_compile_seconds"] > 0.0
        assert 0.0 < meta["batch_loop_seconds"] < meta["batch_compile_seconds"]
        assert meta["compile_seconds"] == pytest.approx(meta["batch_compile_seconds"] / 2)
        assert meta["loop_seconds"] == pytest.approx(meta["batch_loop_seconds"] / 2)


def test_a_shared_strided_workspace_is_copied_per_world_with_its_layout_and_aliasing():
    base = np.asfortranarray(np.arange(24.0).reshape(4, 6))  # not C-contiguous
    strided = base[:, ::2]  # a view with gaps
    row = base[1]  # another view of it (strided in a Fortran array)
    flipped = base[::-1, 1]  # negative strides
    params = (np.ones(3),)
    rec = (params, (strided, row, flipped), (), (), (), (), (), ())
    taken = B._state_roots(rec)  # as if another world held these bases
    own = B._own_state(rec, taken)
    assert own[0] is params  # parameters are never copied
    for old, new in zip(rec[1], own[1], strict=True):
        assert not np.shares_memory(old, new)
        np.testing.assert_array_equal(new, old)
        assert new.strides == old.strides and new.flags.writeable
        assert numba.typeof(new) == numba.typeof(old)
    # the copies alias one another exactly as the originals do
    new_strided, new_row, new_flipped = own[1]
    new_row[2] = -1.0  # base[1, 2]: in `strided` too (column 2 is kept)
    assert new_strided[1, 1] == -1.0 and base[1, 2] == 8.0
    new_flipped[2] = -5.0  # base[1, 1]: in `row` too
    assert new_row[1] == -5.0 and row[1] == 7.0
    assert B._own_state(rec, set()) is rec  # nothing taken: the world's own arrays kept
