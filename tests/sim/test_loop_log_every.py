"""sim.log_every thins what is saved, never the science (issue 15, item 4)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from cooplift.capacity import scenario_capacity
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.scenarios.base import builtin_names
from cooplift.sim.output import save_result


def _metrics_equal(a: dict, b: dict) -> None:
    for key in (
        "status",
        "max_error_m",
        "rms_error_m",
        "max_input_norm",
        "saturated_fraction",
        "samples",
        "saturation_events",
        "groups",
    ):
        assert a[key] == b[key], key


# the mission cannot be cut to 0.05 s (its phases need their times):
# tests/scenarios/test_quad_mission.py
# checks log_every on a short mission
@pytest.mark.parametrize("name", [n for n in builtin_names() if n != "paper-a-mission"])
def test_metrics_are_independent_of_log_every(name):
    base = load_scenario(name)
    dt = base.sim.dt_control
    t_final = round(0.05 / dt) * dt
    over = {"sim.t_final": t_final, "requirements.error_after": 0.0}  # a window of the run
    runs = {k: with_overrides(base, {**over, "sim.log_every": k}).run() for k in (1, 7)}
    _metrics_equal(runs[1].metrics, runs[7].metrics)
    assert runs[7].metrics["samples"] == round(t_final / dt) + 1 or runs[7].partial
    np.testing.assert_array_equal(runs[1].states, runs[7].states)


def test_dlcc_and_verdicts_are_independent_of_log_every():
    """The issue's case: log_every = 500 gave 11.282 kg instead of 11.242 kg."""
    base = load_scenario("single-arm-line")
    caps = {k: scenario_capacity(with_overrides(base, {"sim.log_every": k})) for k in (1, 500)}
    assert caps[1].capacity_kg == caps[500].capacity_kg
    assert caps[1].binding_constraint == caps[500].binding_constraint
    ev1 = [(e.mass_kg, e.feasible) for e in caps[1].evaluations]
    ev500 = [(e.mass_kg, e.feasible) for e in caps[500].evaluations]
    assert ev1 == ev500
    for a, b in zip(caps[1].evaluations, caps[500].evaluations):
        assert [m.value for m in a.margins] == [m.value for m in b.margins]


def test_saved_series_keep_every_kth_sample(tmp_path):
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.1, "sim.log_every": 10})
    res = sc.run()
    save_result(res, tmp_path / "r", plots=True, timeseries="csv")
    with open(tmp_path / "r" / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))[1:]
    n = res.time.size
    assert len(rows) == math.ceil(n / 10)
    np.testing.assert_array_equal([float(r[0]) for r in rows], res.time[::10])
    saved = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert saved["samples"] == n and saved["max_error_m"] == res.metrics["max_error_m"]
    assert res.to_pandas().shape[0] == n


def test_long_series_are_thinned_for_figures(tmp_path, monkeypatch):
    from cooplift.sim import plots

    seen = []
    monkeypatch.setattr(
        plots, "plot_result", lambda r, d, prefix="", **kw: seen.append(r.time.size) or []
    )
    monkeypatch.setattr(plots, "MAX_PLOT_POINTS", 30)
    res = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.1}).run()
    plots.plot_run(res, tmp_path)
    assert seen and seen[0] <= 30 and res.time.size == 101
