"""The command line, end to end (in-process and as a real subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cooplift.cli import main
from cooplift.scenarios import builtin_names, builtin_text, load_scenario, parse_scenario

ENV = {**os.environ, "MPLBACKEND": "Agg"}


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cooplift", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=ENV,
        timeout=600,
    )


def test_run_builtin_writes_metrics_csv_and_plots(tmp_path):
    out = tmp_path / "demo"
    p = cli("run", "single-arm-line", "--out", str(out), "--set", "sim.t_final=1.0")
    assert p.returncode == 0, p.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed"
    assert metrics["groups"]["arm"]["max_error_m"] < 1e-3
    assert {"states.png", "inputs.png", "path.png", "errors.png"} <= {
        f.name for f in out.glob("*.png")
    }
    assert "max error" in p.stdout
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".")]


def test_scenarios_list_and_show_round_trip(tmp_path, capsys):
    assert main(["scenarios"]) == 0
    listed = capsys.readouterr().out
    for name in builtin_names():
        assert name in listed
    assert main(["scenarios", "show", "single-arm-line"]) == 0
    text = capsys.readouterr().out
    assert load_scenario("single-arm-line").to_toml() != text  # the commented file itself
    assert main(["scenarios", "show", "single-arm-line", "--resolved"]) == 0
    text = capsys.readouterr().out  # every key written out, to copy and edit
    path = tmp_path / "copy.toml"
    assert text.count("mass = 3.1") == 1
    path.write_text(text.replace("mass = 3.1", "mass = 2.0"))
    sc = load_scenario(path)
    assert sc.payload_kg == 2.0


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scenario_validates_and_survives_toml_round_trip(name):
    sc = load_scenario(name)
    assert sc.name == name
    again = parse_scenario(__import__("tomllib").loads(sc.to_toml()))
    assert again == sc
    assert builtin_text(name).startswith("#")  # documented


def test_validate_and_schema(capsys):
    assert main(["validate", "single-arm-line"]) == 0
    assert "ok" in capsys.readouterr().out
    assert main(["schema", "single_arm"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "payload" in schema["properties"]


@pytest.mark.parametrize(
    ("sets", "field"),
    [
        (["payload.mass=-1"], "payload.mass"),
        (["arm.lengths=[0.5, 0.5]"], "arm.lengths"),
        (["arm.masses=[4.0, 0.0, 1.0]"], "arm.masses[1]"),
        (["path.end=[0.0, 3.0]"], "path"),
        (["controller.weights.r=[1e-3, 0.0, 1e-2]"], "controller.weights.r[1]"),
        (["payload.mass=80"], "payload.mass"),
        (["colour=1"], "colour"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, sets, field):
    out = tmp_path / "never"
    args = ["run", "single-arm-line", "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    p = cli(*args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert field in lines[0]
    assert "Traceback" not in p.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_missing_file_and_unknown_builtin(tmp_path):
    p = cli("run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "existing file" in p.stderr
    p = cli("scenarios", "show", "no-such-scenario")
    assert p.returncode == 2 and "built-in scenario" in p.stderr


def test_help_is_quick_to_reach():
    p = cli("--help")
    assert p.returncode == 0
    assert "run" in p.stdout and "scenarios" in p.stdout


def test_a_run_that_ends_early_exits_3_and_saves_a_marked_partial_result(tmp_path):
    out = tmp_path / "partial"
    p = cli(
        "run", "single-arm-line", "--out", str(out), "--no-plots", "--set", "sim.state_bound=1.5"
    )
    assert p.returncode == 3, p.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["partial"] is True
    assert metrics["status"] == "diverged"
    assert metrics["status_time_s"] > 0
    assert "ended early" in p.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run"], "Missing argument"),
        (["run", "single-arm-line", "--bogus"], "No such option: --bogus"),
        (["dlcc"], "Missing argument"),
        (["scenarios", "show"], "Missing argument"),
        (["no-such-command"], "No such command"),
        (["run", "single-arm-line", "--timeseries", "xlsx"], "--timeseries"),
    ],
)
def test_usage_errors_are_one_line_exit_2(args, needle, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert needle in err and "Traceback" not in err


def test_builtin_name_wins_over_a_directory_of_that_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "single-arm-line").mkdir()  # e.g. an earlier --out single-arm-line
    assert load_scenario("single-arm-line").name == "single-arm-line"


def test_bad_out_paths_are_refused_before_running(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    for out in (afile, afile / "sub"):
        assert main(["run", "single-arm-line", "--out", str(out), "--set", "sim.t_final=0.01"]) == 2
        assert "--out" in capsys.readouterr().err
    assert afile.read_text() == "keep me"
    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    assert main(["run", "single-arm-line", "--out", str(other), "--set", "sim.t_final=0.01"]) == 2
    assert (other / "thesis.tex").exists()
    # an earlier result is replaced
    res_dir = tmp_path / "res"
    args = ["run", "single-arm-line", "--out", str(res_dir), "--no-plots", "-q"]
    assert main([*args, "--set", "sim.t_final=0.01"]) == 0
    assert main([*args, "--set", "sim.t_final=0.02"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "notes", "res"]


def test_t_final_must_be_a_whole_number_of_control_periods(capsys):
    assert main(["validate", "single-arm-line", "--set", "sim.t_final=0.0015"]) == 2
    assert "sim.t_final" in capsys.readouterr().err


def test_scenario_text_with_control_characters_round_trips():
    import tomllib

    sc = with_overrides_cli("single-arm-line", {"description": "line one\r\nline\ttwo \x07"})
    assert parse_scenario(tomllib.loads(sc.to_toml())) == sc


def with_overrides_cli(name, overrides):
    from cooplift.scenarios import with_overrides

    return with_overrides(load_scenario(name), overrides)


def test_default_timeseries_is_npz_and_reloads_to_the_same_arrays(tmp_path):
    import numpy as np

    sc = load_scenario("single-arm-line").model_copy(deep=True)
    args = ["run", "single-arm-line", "--no-plots", "--quiet", "--set", "sim.t_final=0.2"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    names = {p.name for p in (tmp_path / "a").iterdir()}
    assert {"metrics.json", "timeseries.npz"} <= names
    assert not names & {"timeseries.csv", "timeseries.parquet"}
    assert main([*args, "--timeseries", "csv", "--out", str(tmp_path / "b")]) == 0
    z = np.load(tmp_path / "a" / "timeseries.npz")
    csv = np.genfromtxt(tmp_path / "b" / "timeseries.csv", delimiter=",", names=True)
    assert len(z.files) == len(csv.dtype.names)
    for j, name in enumerate(z.files):  # the same numbers, bit for bit, in the same order
        np.testing.assert_array_equal(z[name], csv[csv.dtype.names[j]])
    assert sc.sim.t_final == 5.0  # the builtin is untouched


def test_parquet_timeseries_reloads_to_the_same_arrays(tmp_path):
    import numpy as np

    pq = pytest.importorskip("pyarrow.parquet")
    args = ["run", "single-arm-line", "--no-plots", "--quiet", "--set", "sim.t_final=0.2"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--timeseries", "parquet", "--out", str(tmp_path / "p")]) == 0
    z = np.load(tmp_path / "a" / "timeseries.npz")
    table = pq.read_table(tmp_path / "p" / "timeseries.parquet")
    assert table.column_names == z.files
    for name in z.files:
        np.testing.assert_array_equal(table.column(name).to_numpy(), z[name])


def test_log_every_thins_the_time_series_and_keeps_metrics_exact(tmp_path):
    import numpy as np

    args = ["run", "single-arm-line", "--no-plots", "--quiet", "--set", "sim.t_final=0.5"]
    assert main([*args, "--out", str(tmp_path / "all")]) == 0
    assert main([*args, "--log-every", "7", "--out", str(tmp_path / "thin")]) == 0
    full = json.loads((tmp_path / "all" / "metrics.json").read_text())
    thin = json.loads((tmp_path / "thin" / "metrics.json").read_text())
    assert thin.pop("log_every") == 7
    z_all = np.load(tmp_path / "all" / "timeseries.npz")
    z_thin = np.load(tmp_path / "thin" / "timeseries.npz")
    assert thin.pop("logged_samples") == z_thin["t [s]"].size == (z_all["t [s]"].size + 6) // 7
    timing = {"loop_seconds", "loop_steps_per_second", "real_time_factor"}  # wall times differ
    meta_thin, meta_full = thin.pop("metadata"), full.pop("metadata")
    assert {k: v for k, v in meta_thin.items() if k not in timing} == {
        k: v for k, v in meta_full.items() if k not in timing
    }
    assert thin == full  # every metric from every control sample, bit for bit
    for name in z_all.files:
        np.testing.assert_array_equal(z_thin[name], z_all[name][::7])
    # a thin pass-through to sim.log_every: the same as --set, and validated the same way
    sets = [*args, "--set", "sim.log_every=7", "--out", str(tmp_path / "set")]
    assert main(sets) == 0
    assert (
        json.loads((tmp_path / "set" / "metrics.json").read_text())["max_error_m"]
        == (full["max_error_m"])
    )
    assert main([*args, "--log-every", "0", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("extra", [[], ["--check", "--check"]], ids=["plain", "through typer"])
def test_ctrl_c_before_the_run_says_interrupted_exits_130_and_writes_nothing(
    tmp_path, monkeypatch, capsys, extra
):
    # typer turns a KeyboardInterrupt inside a command into a silent Exit(130): the
    # command line must still say what happened, in one line (a repeated flag is a
    # line the plain path leaves to typer)
    import cooplift.cli._run as run_module

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_module, "load_with_sets", interrupted)
    out = tmp_path / "out"
    assert main(["run", "single-arm-line", "--no-plots", "--out", str(out), *extra]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "cooplift: error: interrupted"
    assert not out.exists()
