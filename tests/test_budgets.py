"""Every input that sizes work is refused before the work starts (issue 25 item 1, 27 item 4).

Each input of the limits table (:data:`cooplift.budgets.LIMITS`, docs/limits.md)
is driven with 1e12, 1e-12, 0 and a negative value in a child process limited to
2 GiB of address space, with a 10 s alarm per value.  A hostile value ends in
exit 2 with one line naming the input, before any simulation starts (the child
replaces the simulation entry point by a tripwire) and with the folder exactly
as it was (no journal, no output folder, no store).  The few of those values
that are in range (``dlcc --start 0``) must pass the checks and reach the
first simulation, which shows that the checks do not refuse too much.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cooplift import budgets

VALUES = ("1e12", "1e-12", "0", "-1")

#: The child: 2 GiB of address space, simulations replaced by a tripwire, one
#: result per command line (exit code, stderr, whether a run started, folder change).
DRIVER = r"""
import contextlib, io, json, os, resource, signal, sys, time
resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))
import cooplift.cli, cooplift.cli._commands, cooplift.cli._dlcc, cooplift.cli._sweep  # noqa
import cooplift.scenarios.single_arm  # noqa: the imports are not the work being bounded
from cooplift.scenarios.base import ScenarioBase

class Started(BaseException):
    pass

def tripwire(self, *args, **kwargs):
    raise Started

ScenarioBase._run_engine = tripwire

def tree():
    return sorted(os.path.relpath(os.path.join(d, f))
                  for d, dirs, files in os.walk(".") for f in [*dirs, *files])

out = []
for argv in json.loads(sys.argv[1]):
    before = tree()
    err = io.StringIO()
    started = False
    signal.alarm(120)  # a hang guard only: the limit is on CPU time, below
    cpu = time.process_time()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = cooplift.cli.main(argv)
    except Started:
        code, started = None, True
    signal.alarm(0)
    out.append({"argv": argv, "code": code, "err": err.getvalue(), "started": started,
                "changed": tree() != before, "tree": tree(),
                "cpu_s": time.process_time() - cpu})
print(json.dumps(out))
"""


def _spec(tmp: Path, value: str, kind: str) -> str:
    """A sweep file whose ``kind`` entry (count, seeds, samples) is ``value``."""
    f = tmp / f"sweep-{kind}-{value}.toml"
    axis = {
        "count": f"low = 1.0\nhigh = 2.0\ncount = {value}",
        "seeds": f"seeds = {value}",
        "samples": "low = 1.0\nhigh = 2.0",
    }[kind]
    head = f'sampling = "random"\nsamples = {value}\n' if kind == "samples" else ""
    path = "payload.mass" if kind != "seeds" else "uncertainty.seed"
    f.write_text(f'scenario = "single-arm-line"\n{head}[[axes]]\npath = "{path}"\n{axis}\n')
    return f.name


def _dlcc(option: str):
    return lambda v, tmp: ["dlcc", "single-arm-line", "--no-plots", "-q", option, v]


def _sweep(kind: str):
    def argv(v: str, tmp: Path) -> list[str]:
        return ["sweep", _spec(tmp, v, kind), "--db", "s.sqlite", "--workers", "1", "-q"]

    return argv


def _run_set(key: str):
    return lambda v, tmp: ["run", "single-arm-line", "--no-plots", "-q", "--set", f"{key}={v}"]


#: Every command-line input of the table: how to drive it, the name its error line
#: gives, and the values of VALUES that are in range (they must pass the checks).
CLI_INPUTS = {
    "dlcc --start": (_dlcc("--start"), "--start", ("1e-12", "0")),
    "dlcc --step": (_dlcc("--step"), "--step", ()),
    "dlcc --max-mass": (_dlcc("--max-mass"), "--max-mass", ()),
    "dlcc --tol": (_dlcc("--tol"), "--tol", ()),
    "dlcc --uncertain": (_dlcc("--uncertain"), "--uncertain", ()),
    "dlcc --workers": (_dlcc("--workers"), "--workers", ()),
    "sweep --workers": (
        lambda v, tmp: ["sweep", _spec(tmp, "2", "count"), "--db", "s.sqlite", "--workers", v],
        "--workers",
        (),
    ),
    "sweep samples": (_sweep("samples"), "samples", ()),
    "sweep axes[].count": (_sweep("count"), "axes[0].count", ()),
    "sweep axes[].seeds": (_sweep("seeds"), "axes[0].seeds", ()),
    "sim.t_final": (_run_set("sim.t_final"), "sim.t_final", ()),
    "sim.dt_control": (_run_set("sim.dt_control"), "sim.dt_control", ()),
    "sim.dt_sim": (_run_set("sim.dt_sim"), "sim.dt_sim", ()),
    "sim.log_every": (_run_set("sim.log_every"), "sim.log_every", ()),
    "run --log-every": (
        lambda v, tmp: ["run", "single-arm-line", "--no-plots", "-q", "--log-every", v],
        "--log-every",
        (),
    ),
}

#: Inputs of Python functions, and ``sweep axes[].values``, driven by their own tests below
#: (``num_envs`` by tests/envs/test_vector.py).
OTHER_INPUTS = {
    "make_vec(num_envs=)",
    "ScenarioVectorEnv(num_envs=)",
    "sweep axes[].values",
    "animate(frames=)",
    "scene(frames=)",
    "write_report(frames=)",
    "animate(fps=)",
    "animate(dpi=)",
}


def test_every_input_of_the_limits_table_is_driven():
    assert set(budgets.inputs()) == set(CLI_INPUTS) | OTHER_INPUTS


def test_the_docs_table_is_the_budgets_table():
    root = Path(__file__).resolve().parents[1]
    page = (root / "docs" / "limits.md").read_text()
    assert budgets.markdown_table() in page
    assert "docs/limits.md" in (root / "README.md").read_text()


def _drive(tmp: Path, argvs: list[list[str]]) -> list[dict]:
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER, json.dumps(argvs)],
        cwd=tmp,
        capture_output=True,
        text=True,
        timeout=60 + 10 * len(argvs),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", list(CLI_INPUTS))
def test_a_hostile_value_is_one_line_exit_2_and_leaves_nothing(tmp_path, name):
    argv_of, needle, in_range = CLI_INPUTS[name]
    argvs = [argv_of(v, tmp_path) for v in VALUES]
    for value, got in zip(VALUES, _drive(tmp_path, argvs), strict=True):
        what = f"{name} = {value}: {got}"
        if value in in_range:  # in range: the checks pass, the first run starts
            assert got["started"], what
            continue
        assert got["code"] == 2 and not got["started"], what
        assert got["cpu_s"] <= 10.0, what  # the refusal costs no work (CPU time: load-proof)
        lines = got["err"].strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("cooplift: error: "), what
        assert needle in lines[0], what
        assert not got["changed"], what  # no journal, no out/, no store, no -wal/-shm


def test_a_grid_too_fine_says_what_it_would_evaluate(tmp_path):
    (got,) = _drive(tmp_path, [["dlcc", "single-arm-line", "--step", "1e-9"]])
    assert got["code"] == 2 and not got["changed"]
    assert "--step: would evaluate 3.1e9 masses on the coarse grid" in got["err"]
    assert f"at most {budgets.count(budgets.DLCC_MAX_GRID)}" in got["err"]


def test_an_option_refused_after_a_valid_start_leaves_no_journal(tmp_path):
    """A --start the kind refuses, a --max-mass below it: refused before the journal."""
    cases = [
        ["dlcc", "single-arm-line", "--start", "2e4"],  # above the kind's 1e4 kg
        ["dlcc", "single-arm-line", "--start", "2", "--max-mass", "1"],
        ["dlcc", "single-arm-line", "--compare", "--step", "1e-12"],
        ["dlcc", "single-arm-line", "--error-bound", "0"],
        ["dlcc", "single-arm-line", "--max-mass", "1e5", "--step", "0.1"],
    ]
    for got in _drive(tmp_path, cases):
        assert got["code"] == 2 and not got["started"] and not got["changed"], got
        assert len(got["err"].strip().splitlines()) == 1, got


def test_a_values_list_longer_than_the_case_budget_is_refused(tmp_path, capsys):
    from cooplift.cli import main

    n = budgets.MAX_CASES + 1
    f = tmp_path / "v.toml"
    values = ", ".join(f"{1 + i * 1e-6:.6f}" for i in range(n))
    f.write_text(
        f'scenario = "single-arm-line"\n[[axes]]\npath = "payload.mass"\nvalues = [{values}]\n'
    )
    before = sorted(tmp_path.iterdir())
    assert main(["sweep", str(f), "--db", str(tmp_path / "s.sqlite")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "axes[0].values" in err, err
    assert sorted(tmp_path.iterdir()) == before


# ------------------------------------------------------------------ Python API
@pytest.fixture(scope="module")
def short_run():
    from cooplift.scenarios import load_scenario, with_overrides

    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.02})
    return sc.run(), sc


@pytest.mark.parametrize("value", [1e12, 1e-12, 0, -1])
@pytest.mark.parametrize("arg", ["frames", "fps", "dpi"])
def test_animation_sizes_are_refused_before_drawing(tmp_path, short_run, arg, value):
    from cooplift.errors import ConfigError
    from cooplift.report.animate import animate

    res, sc = short_run
    with pytest.raises(ConfigError, match=rf"^{arg}: "):
        animate(res, sc, tmp_path / "a.gif", **{arg: value})
    assert list(tmp_path.iterdir()) == []


def test_animation_pixels_are_bounded_together(tmp_path, short_run):
    from cooplift.budgets import BudgetError
    from cooplift.report.animate import animate

    res, sc = short_run
    with pytest.raises(BudgetError, match=r"^frames, dpi: would hold .* pixels"):
        animate(res, sc, tmp_path / "a.gif", frames=2000, dpi=300)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", [1e12, 1e-12, 0, -1])
def test_replay_frames_are_refused(tmp_path, short_run, value):
    from cooplift.errors import ConfigError
    from cooplift.report.animate import scene
    from cooplift.report.html import write_report

    res, sc = short_run
    with pytest.raises(ConfigError, match=r"^frames: "):
        scene(res, sc, frames=value)
    with pytest.raises(ConfigError, match=r"^frames: "):
        write_report(tmp_path, frames=value)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------- public functions' arguments
def _api_cases():
    import numpy as np

    import cooplift
    from cooplift.capacity import compare_capacity, scenario_capacity, search_capacity, select
    from cooplift.scenarios import load_scenario, with_overrides
    from cooplift.sweeps.spec import load_spec, plan_sweep

    sc = load_scenario("single-arm-line")
    plant = sc.prepare().plant
    x, u = np.zeros(plant.n_states), np.zeros(plant.n_inputs)
    ok = lambda m: True  # noqa: E731
    return [
        # (call, exception type, the argument its message starts with)
        (lambda: with_overrides(sc, None), TypeError, "overrides"),
        (lambda: with_overrides(None, {}), TypeError, "scenario"),
        (lambda: with_overrides(sc, {3: 1.0}), TypeError, "overrides"),
        (lambda: load_scenario(None), TypeError, "source"),
        (lambda: cooplift.load_result(None), TypeError, "directory"),
        (lambda: cooplift.linearize(None, x, u), TypeError, "plant"),
        (lambda: cooplift.linearize(plant, x, u, t="0"), TypeError, "t"),
        (lambda: cooplift.linearize(plant, x, u, step=0.0), ValueError, "step"),
        (lambda: cooplift.linearize(plant, x, u, outputs=None), TypeError, "outputs"),
        (lambda: cooplift.sdc_statespace("arm", x), TypeError, "plant"),
        (lambda: cooplift.closed_loop_statespace("a-name"), TypeError, "scenario"),
        (lambda: cooplift.closed_loop_statespace(sc, -1.0), ValueError, "t"),
        (lambda: cooplift.closed_loop_statespace(sc, float("nan")), ValueError, "t"),
        (lambda: search_capacity(None), TypeError, "feasible"),
        (lambda: search_capacity(ok, step="1"), TypeError, "step"),
        (lambda: search_capacity(ok, start=3.0, step=1e-9), ValueError, "step, start"),
        (lambda: search_capacity(ok, step=1.0, max_mass=1e300), ValueError, "max_mass"),
        (lambda: search_capacity(ok, tol=1e-12), ValueError, "tol"),
        (lambda: search_capacity(ok, batch=0), ValueError, "batch"),
        (lambda: search_capacity(ok, known=[1.0]), TypeError, "known"),
        (lambda: scenario_capacity("a-name"), TypeError, "scenario"),
        (lambda: scenario_capacity(sc, step=1e-12), ValueError, "step"),
        (lambda: scenario_capacity(sc, workers=10**12), ValueError, "workers"),
        (lambda: compare_capacity(sc, step=0.0), ValueError, "step"),
        (lambda: compare_capacity(sc, stepp=1.0), TypeError, "compare_capacity"),
        (lambda: compare_capacity(sc, controllers=["nope"]), ValueError, "controllers"),
        (lambda: select(sc, 3), TypeError, "controller"),
        (lambda: load_spec(None), TypeError, "path"),
        (lambda: plan_sweep({"scenario": "x"}), TypeError, "spec"),
    ]


def test_public_functions_name_a_wrong_argument():
    cases = _api_cases()
    for i, (call, exc, name) in enumerate(cases):
        with pytest.raises(exc) as info:
            call()
        assert str(info.value).startswith(name), (i, name, info.value)


def test_search_capacity_with_a_tiny_step_evaluates_nothing():
    from cooplift.capacity import search_capacity

    calls = []
    with pytest.raises(budgets.BudgetError, match="would evaluate 3e9 masses"):
        search_capacity(lambda m: calls.append(m) or True, start=3.0, step=1e-9)
    assert calls == []


# ------------------------------------------------------------ Ctrl-C in reproduce
def test_ctrl_c_during_reproduce_is_interrupted_130_and_leaves_nothing(tmp_path):
    """SIGINT to the whole process group (as a terminal sends it), a few seconds in."""
    import os
    import signal
    import time

    out = tmp_path / "r"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cooplift", "reproduce", "paper-b", "--quick", "--out", str(out)],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300  # a loaded machine imports slowly
    while not any(tmp_path.iterdir()) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)  # until the study has begun writing its staging folder
    time.sleep(0.5)
    assert proc.poll() is None, "the quick reproduction ended before the interrupt"
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert err.strip().splitlines() == ["cooplift: error: interrupted"], err[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == []
