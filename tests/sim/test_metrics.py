"""Metrics computed as the run goes (cooplift.sim.metrics) equal the metrics of every sample.

Independent checks: the exact sum against math.fsum of all values at once, any
split of a series into blocks against one block, and a run that keeps no time
series against the same run that keeps every row (both engines, a failing
verdict with saturation, the workspace and ground checks).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from cooplift.cli import main
from cooplift.requirements import Requirements, judge, workspace_exit
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.metrics import ExactSum, RunStats
from cooplift.sim.output import save_result
from cooplift.sim.result import ARRAYS, SimulationResult


def _splits(n: int, rng: np.random.Generator) -> list[int]:
    cuts = sorted(set(rng.integers(0, n, size=rng.integers(1, 12)).tolist()) | {0, n})
    return cuts


def test_exact_sum_is_independent_of_the_split():
    rng = np.random.default_rng(3)
    # small values among big ones that cancel: a rounded running sum loses the small ones
    big = rng.standard_normal(2000) * 1e10
    v = rng.permutation(np.concatenate([rng.random(20_000) * 1e-6, big, -big]))
    want = math.fsum(v.tolist())
    assert want != float(np.sum(v))  # the data is hard enough to tell sums apart
    for _ in range(5):
        s = ExactSum()
        cuts = _splits(v.size, rng)
        for a, b in itertools.pairwise(cuts):
            s.add(v[a:b])
        assert s.value == want


def test_exact_sum_non_finite_values():
    s = ExactSum()
    s.add(np.array([1.0, np.inf]))
    s.add(np.array([2.0]))
    assert s.value == math.inf
    s.add(np.array([np.nan]))
    assert math.isnan(s.value)
    t = ExactSum()
    t.add(np.array([np.inf]))
    t.add(np.array([-np.inf]))
    assert math.isnan(t.value)
    assert ExactSum().value == 0.0


def _synthetic(n: int, rng: np.random.Generator) -> SimulationResult:
    """A run with two task groups (x, y, z in metres), saturation bursts, NaN references."""
    t = np.arange(n) * 1e-3
    R = np.column_stack([np.sin(t), np.cos(t), 1.0 + 0.1 * t, np.sin(2 * t), 0.5 * t, 0.2 + t])
    Y = R + 1e-3 * rng.standard_normal(R.shape)
    Y[n // 2 :, 2] -= 2.0  # the first group dives below the ground half-way
    Y[int(0.8 * n) :, 3] += 50.0  # and the second leaves the workspace later
    R[:7, 4] = np.nan  # a reference that starts undefined in one column
    U = 10 * rng.standard_normal((n, 4))
    lo, hi = -np.full((n, 4), 12.0), np.full((n, 4), 12.0)
    hi[:, 3] = np.inf  # a one-sided envelope
    lo[:, 3] = -np.inf
    sat = np.abs(U) > 11.0
    UA = np.clip(U, lo, hi)
    UC = U.copy()
    UC[n // 3, 0] = 12.0  # an exact tie with the worst margin later
    UC[2 * n // 3, 0] = 12.0
    return SimulationResult(
        time=t,
        states=np.zeros((n, 2)),
        reference_position=np.zeros((n, 1)),
        reference_velocity=np.zeros((n, 1)),
        task=Y,
        task_reference=R,
        input_commanded=UC,
        input_applied=UA,
        saturated=sat,
        input_lower=lo,
        input_upper=hi,
        state_names=("a", "b"),
        input_names=("u1 [N m]", "u2 [N m]", "u3 [N m]", "u4 [N m]"),
        task_names=("l.x [m]", "l.y [m]", "l.z [m]", "r.x [m]", "r.y [m]", "r.z [m]"),
        input_groups={"l": slice(0, 2), "r": slice(2, 4)},
        task_groups={"l": slice(0, 3), "r": slice(3, 6)},
    )


def _stream(res: SimulationResult, req: Requirements | None, cuts: list[int]) -> SimulationResult:
    layout = dataclasses.replace(res, **{k: getattr(res, k)[:0] for k in ARRAYS})
    stats = RunStats(layout, req)
    for a, b in itertools.pairwise(cuts):
        stats.feed(dataclasses.replace(res, **{k: getattr(res, k)[a:b] for k in ARRAYS}))
    return stats.result(status=res.status, status_time=res.status_time, message=res.message)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_streamed_metrics_margins_and_workspace_equal_the_batch(seed):
    rng = np.random.default_rng(seed)
    res = _synthetic(9000, rng)
    req = Requirements(error_bound=0.05, error_after=2.0, ground_z=0.0, ground_tolerance=0.05)
    batch_exit = workspace_exit(res, req)
    assert batch_exit is not None and batch_exit[0].value == "ground_contact"
    req_ws = dataclasses.replace(req, ground_z=None)
    assert workspace_exit(res, req_ws)[0].value == "diverged"
    for _ in range(4):
        cuts = _splits(res.time.size, rng)
        s = _stream(res, req, cuts)
        assert not s.series_kept and s.time.size == 0
        assert json.dumps(s.metrics) == json.dumps(res.metrics)  # NaN-safe, exact
        assert judge(s, req) == judge(res, req)
        assert workspace_exit(s, req) == batch_exit
        s_ws = _stream(res, req_ws, cuts)
        assert workspace_exit(s_ws, req_ws) == workspace_exit(res, req_ws)


def test_streamed_margins_of_runs_that_stay_inside():
    rng = np.random.default_rng(5)
    res = _synthetic(5000, rng)
    res = dataclasses.replace(
        res, task=np.nan_to_num(res.task_reference), saturated=res.saturated * False
    )
    req = Requirements(error_bound=0.05, actuator_envelope=False)
    s = _stream(res, req, [0, 17, 4096, 5000])
    assert workspace_exit(s, req) is None and workspace_exit(res, req) is None
    assert judge(s, req) == judge(res, req)
    assert json.dumps(s.metrics) == json.dumps(res.metrics)  # NaN errors where R is NaN
    # kept for the workspace check: only the rows while a reference column was still
    # undefined (rows 1-6; row 0 is kept anyway), so memory does not grow with the run
    kept = np.concatenate(s.run_stats()._ws.cand_t)
    assert np.array_equal(kept, res.time[1:7])


def test_a_result_without_series_refuses_to_write_one(tmp_path):
    from cooplift.errors import ConfigError

    res = _synthetic(100, np.random.default_rng(0))
    s = _stream(res, None, [0, 100])
    with pytest.raises(ConfigError, match="kept no time series"):
        save_result(s, tmp_path / "x", timeseries="npz", plots=False)
    save_result(s, tmp_path / "y", timeseries="none", plots=False)
    saved = json.loads((tmp_path / "y" / "metrics.json").read_text())
    assert saved["samples"] == 100


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("mass", [3.1, 11.6])
def test_a_run_without_series_has_the_metrics_and_verdict_of_a_full_run(engine, mass):
    sc = with_overrides(
        load_scenario("single-arm-line"),
        {"sim.engine": engine, "payload.mass": mass, "sim.t_final": 5.0},
    )
    full = sc.run()
    lean = sc.run(keep_series=False)
    assert lean.metadata["engine"] == engine and not lean.series_kept
    assert full.time.size == 5001 > 4096  # more than one block
    assert lean.metrics == full.metrics
    assert lean.verdict == full.verdict
    assert judge(lean, sc.resolved_requirements()) == judge(full, sc.resolved_requirements())
    if mass > 11.3:  # above the arm's capacity: the elbow envelope binds
        assert not full.verdict.passed and full.metrics["saturation_events"]


def test_cli_run_without_series_writes_the_same_metrics(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    args = ["run", "single-arm-line", "--no-plots", "-q", "--set", "payload.mass=11.6"]
    assert main([*args, "--timeseries", "none", "--out", str(a)]) == 0
    assert main([*args, "--out", str(b)]) == 0
    ma = json.loads((a / "metrics.json").read_text())
    mb = json.loads((b / "metrics.json").read_text())
    for m in (ma, mb):  # the loops' wall times differ; every other key is the same
        for key in ("loop_seconds", "loop_steps_per_second", "real_time_factor"):
            assert m["metadata"].pop(key) > 0
    assert ma == mb
    assert not (a / "timeseries.npz").exists() and (b / "timeseries.npz").exists()


def test_every_kind_accepts_keep_series_false_and_says_what_it_kept():
    # the quadrotor team's extra metrics read the series: it keeps it, and says so
    for name, kept in (("paper-a-spiral", True), ("paper-b-cooperative", False)):
        sc = with_overrides(
            load_scenario(name), {"sim.t_final": 0.1, "requirements.error_after": 0.0}
        )
        full, lean = sc.run(), sc.run(keep_series=False)
        assert lean.series_kept is kept, name
        assert lean.metrics == full.metrics and lean.verdict == full.verdict, name
