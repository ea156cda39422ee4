"""Bounded work, every case checked before a sweep runs (issue 15, items 3 and 5)."""

from __future__ import annotations

import time

import pytest

from cooplift.cli import main
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sweeps.spec import MAX_CASES, SweepSpec, plan_sweep


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("cooplift: error: ") and "\n" not in err, err
    for n in needles:
        assert n in err, (n, err)
    return err


def test_a_1e11_case_grid_is_refused_at_once(tmp_path, capsys):
    spec = SweepSpec.model_validate(
        {
            "scenario": "single-arm-line",
            "axes": [
                {"path": "payload.mass", "low": 0.1, "high": 5.0, "count": 100_000},
                {"path": "uncertainty.seed", "seeds": 1_000_000},
            ],
        }
    )
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="100,000,000,000"):
        plan_sweep(spec)
    assert time.perf_counter() - t0 < 1.0
    f = tmp_path / "big.toml"
    f.write_text(
        'scenario = "single-arm-line"\n[[axes]]\npath = "payload.mass"\nlow = 0.1\nhigh = 5.0\n'
        'count = 100000\n[[axes]]\npath = "uncertainty.seed"\nseeds = 1000000\n'
    )
    assert main(["sweep", str(f), "--db", str(tmp_path / "b.sqlite")]) == 2
    _one_line_error(capsys, "100,000,000,000", f"{MAX_CASES:,}")
    assert not (tmp_path / "b.sqlite").exists()


def test_too_many_random_samples_are_refused(tmp_path, capsys):
    f = tmp_path / "r.toml"
    f.write_text(
        'scenario = "single-arm-line"\nsampling = "random"\nsamples = 10000000\n'
        '[[axes]]\npath = "payload.mass"\nlow = 0.1\nhigh = 5.0\n'
    )
    assert main(["sweep", str(f), "--db", str(tmp_path / "r.sqlite")]) == 2
    _one_line_error(capsys, "samples")


def test_validate_estimates_and_refuses_what_cannot_fit(capsys, monkeypatch):
    assert main(["validate", "single-arm-line"]) == 0
    out = capsys.readouterr().out
    assert "5,001 control samples" in out and "MiB" in out and "s to run" in out
    # 3.6e7 samples fit the run budget (cooplift.budgets) but not 1 GiB of memory
    monkeypatch.setattr("cooplift.scenarios.base.available_memory", lambda: 2**30)
    huge = ["--set", "sim.dt_control=1e-4", "--set", "sim.t_final=3600"]
    for cmd in ("validate", "run"):
        assert main([cmd, "single-arm-line", *huge]) == 2
        _one_line_error(capsys, "sim.t_final", "36,000,001 control samples", "GiB")
    # 3.6e9 control periods exceed the run budget whatever the memory
    huge = ["--set", "sim.dt_control=1e-6", "--set", "sim.t_final=3600"]
    for cmd in ("validate", "run"):
        assert main([cmd, "single-arm-line", *huge]) == 2
        _one_line_error(capsys, "sim.dt_control", "3.6e9 control periods", "at most 1e8")


@pytest.mark.parametrize(
    "setting, field",
    [
        ("uncertainty.gamma0=[1e300, 0, 0, 0, 0, 0]", "uncertainty.gamma0[0]"),
        ("uncertainty.gamma0=[11.0, 0, 0, 0, 0, 0]", "uncertainty.gamma0[0]"),
        ("controller.weights.q=1e300", "controller.weights.q"),
        ("controller.weights.q=2e15", "controller.weights.q"),
        ("payload.mass=1e16", "payload.mass"),
        ("seed=99999999999999999999999", "seed"),
        ("sim.state_bound=1e300", "sim.state_bound"),
    ],
)
def test_numbers_have_physical_ranges(capsys, setting, field):
    assert main(["validate", "single-arm-line", "--set", setting]) == 2
    _one_line_error(capsys, field)


def _spec(tmp_path, overrides: str, values: str = "[0.5, 1.0]") -> str:
    f = tmp_path / "s.toml"
    f.write_text(
        f'scenario = "single-arm-line"\n[overrides]\n{overrides}\n'
        f'[[axes]]\npath = "payload.mass"\nvalues = {values}\n'
    )
    return str(f)


@pytest.mark.parametrize(
    "overrides, needle",
    [
        ("sim.t_final = 0.0015", "whole number of control periods"),
        ("sim.t_final = 0.01\npath.end = [0.0, 5.0]", "path"),
    ],
    ids=["t_final", "unreachable"],
)
def test_a_sweep_with_cases_that_cannot_run_is_refused_before_its_store(
    tmp_path, capsys, overrides, needle
):
    db = tmp_path / "s.sqlite"
    assert main(["sweep", _spec(tmp_path, overrides), "--db", str(db), "--workers", "1"]) == 2
    _one_line_error(capsys, needle)
    assert not db.exists()


def test_a_payload_too_heavy_to_hold_stays_a_result_of_the_sweep(tmp_path, capsys):
    db = tmp_path / "s.sqlite"
    spec = _spec(tmp_path, "sim.t_final = 0.01", "[0.5, 500.0]")
    assert main(["sweep", spec, "--db", str(db), "--workers", "1", "-q", "--no-report"]) == 0
    assert main(["sweep", "status", str(db)]) == 0
    assert "rejected 1" in capsys.readouterr().out


def test_validate_and_run_share_the_case_check():
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.01})
    b = sc.check_budget()
    assert b.steps == 11 and b.bytes == 2 * 8 * b.steps * b.signals
