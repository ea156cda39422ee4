"""cooplift.load_result: a saved run directory reads back as the same SimulationResult."""

from __future__ import annotations

import json

import numpy as np
import pytest

import cooplift
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.output import save_result
from cooplift.sim.result import ARRAYS, _jsonable

SHORT = {
    "single-arm-line": 0.3,
    "paper-b-cooperative": 0.2,
    "paper-a-grasp": 0.1,
}


def assert_same(a, b) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert x.shape == y.shape, name
        # bit for bit, NaN where NaN (np.array_equal with equal_nan is exact otherwise)
        assert np.array_equal(x, y, equal_nan=True), name
    assert a.state_names == b.state_names
    assert a.input_names == b.input_names
    assert a.task_names == b.task_names
    assert dict(a.input_groups) == dict(b.input_groups)
    assert dict(a.task_groups) == dict(b.task_groups)
    assert a.extras.keys() == b.extras.keys()
    for k in a.extras:
        assert a.extras[k].shape == b.extras[k].shape, k
        assert np.array_equal(a.extras[k], b.extras[k], equal_nan=True), k
    assert a.status is b.status
    assert a.message == b.message
    assert _jsonable(a.metadata) == b.metadata
    assert _jsonable(a.metrics) == _jsonable(b.metrics)


@pytest.fixture(scope="module", params=sorted(SHORT))
def result(request):
    sc = with_overrides(load_scenario(request.param), {"sim.t_final": SHORT[request.param]})
    return sc.run()


@pytest.mark.parametrize("fmt", ["csv", "npz", "parquet"])
def test_round_trip_is_exact(result, fmt, tmp_path):
    out = save_result(result, tmp_path / "run", plots=False, timeseries=fmt)
    back = cooplift.load_result(out)
    assert_same(result, back)
    # the reloaded metrics are the ones written to metrics.json
    saved = json.loads((out / "metrics.json").read_text())
    saved.pop("metadata")
    assert _jsonable(back.metrics) == saved


def test_partial_run_round_trips(tmp_path):
    # a payload the arm cannot carry along the line: the run ends early (or saturates)
    sc = with_overrides(
        load_scenario("single-arm-line"), {"sim.t_final": 0.3, "sim.state_bound": 0.5}
    )
    res = sc.run()
    assert res.partial
    back = cooplift.load_result(save_result(res, tmp_path / "run", plots=False))
    assert_same(res, back)
    assert back.partial and back.status_time == res.status_time


def test_cli_run_directory_loads(tmp_path):
    from cooplift.cli import main

    out = tmp_path / "cli"
    assert (
        main(
            [
                "run",
                "single-arm-line",
                "--set",
                "sim.t_final=0.2",
                "--out",
                str(out),
                "--no-plots",
                "-q",
            ]
        )
        == 0
    )
    back = cooplift.load_result(out)
    assert back.metadata["scenario"] == "single-arm-line"
    assert back.states.shape == (201, 6)


def test_bad_directories_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="DIR"):
        cooplift.load_result(tmp_path / "missing")
    with pytest.raises(ConfigError, match=r"metrics\.json"):
        cooplift.load_result(tmp_path)
    res = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.05}).run()
    out = save_result(res, tmp_path / "none", plots=False, timeseries="none")
    with pytest.raises(ConfigError, match="layout.json"):
        cooplift.load_result(out)


def test_top_level_names_stay_lazy():
    """`import cooplift` and its top-level helpers pull in no optional heavy package."""
    import subprocess
    import sys

    code = (
        "import sys, cooplift; cooplift.load_result; cooplift.linearize; "
        "import cooplift.report.animate, cooplift.report.html; "
        "heavy = {'control', 'gymnasium', 'matplotlib', 'pandas', 'dask'} & set(sys.modules); "
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_thinned_run_reloads_with_its_exact_metrics(tmp_path):
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.2, "sim.log_every": 7})
    res = sc.run()
    save_result(res, tmp_path / "r", plots=False, timeseries="npz")
    back = cooplift.load_result(tmp_path / "r")
    np.testing.assert_array_equal(back.time, res.time[::7])
    saved = json.loads((tmp_path / "r" / "metrics.json").read_text())
    for key in ("samples", "max_error_m", "rms_error_m", "groups", "log_every", "logged_samples"):
        assert back.metrics[key] == saved[key], key
    assert back.metrics["samples"] == res.time.size  # every control sample, not the kept rows
