"""A new user's walk through the docs: what failed for them, now tested.

Each test reproduces one thing a user met while following README.md and docs/ with
components of their own (written from docs/extending.md) and with runs that fail; it
failed before its fix.
"""

from __future__ import annotations

import json
import re
import sqlite3
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import make_importable
from cooplift.capacity import compare_capacity
from cooplift.capacity.scenario import controller_names, select
from cooplift.cli import main
from cooplift.errors import ConfigError
from cooplift.report.animate import scene
from cooplift.scenarios import load_scenario, with_overrides

# a user's dual-arm and team controllers, with a [controller.params] table of their own
USER_PARTS = '''
import math

import numpy as np


class DualPD:
    """Joint PD plus each arm's gravity (the user's own dual-arm law)."""

    def __init__(self, arms, kp):
        self.arms, self.kp = arms, kp

    def update(self, t, state, reference):
        q, qd = state[:6], state[6:]
        g = np.concatenate([self.arms[0].gravity(q[:3]), self.arms[1].gravity(q[3:])])
        return g + self.kp * (reference.position - q) + 0.1 * self.kp * (reference.velocity - qd)


def dual_pd(context, params):
    return DualPD(context.model.arms, float(params.get("kp", 900.0)))


class Hover:
    def __init__(self, team, scale):
        mass = sum(q.mass for q in team.quadrotors) + team.payload.mass
        k_t = team.quadrotors[0].thrust_coefficient
        w = math.sqrt(mass * team.quadrotors[0].gravity / (4 * len(team.quadrotors) * k_t))
        self.u = np.full(4 * len(team.quadrotors), scale * w)

    def update(self, t, state, reference):
        return self.u.copy()


def hover(context, params):
    return Hover(context.model, float(params.get("scale", 1.0)))
'''


@pytest.fixture
def user_parts(monkeypatch, tmp_path):
    parts = tmp_path / "user_parts"
    parts.mkdir()
    (parts / "mylab.py").write_text(textwrap.dedent(USER_PARTS))
    make_importable(monkeypatch, parts)  # here and in worker processes


@pytest.mark.parametrize(
    "builtin, plugin, params",
    [
        ("paper-b-cooperative", "mylab:dual_pd", {"kp": 400.0}),
        ("paper-a-point-to-point", "mylab:hover", {"scale": 1.0}),
    ],
)
def test_the_capacity_search_takes_a_plugin_controller_of_every_kind(
    user_parts, builtin, plugin, params
):
    """`dlcc --controller OWN` and `--compare` on a dual-arm or team scenario with a plugin.

    Before: `with_controller` knew only the built-ins, so selecting the scenario's own
    controller failed with 'controller.type: expected robust_sdre or sdre or miss', and
    switching to a built-in kept the plugin's [controller.params] and was refused.
    """
    sc = with_overrides(
        load_scenario(builtin), {"controller.type": plugin, "controller.params": params}
    )
    names = controller_names(sc)
    assert names[0] == plugin
    assert select(sc, plugin, None) is sc  # its own controller, unchanged
    for name in names[1:]:
        other = select(sc, name, None)
        assert other.controller.type == name and other.controller.params == {}
        other.prepare()  # the built-in builds without the plugin's table


def test_dlcc_compare_runs_the_dual_arm_plugin_beside_the_builtins(user_parts):
    sc = with_overrides(
        load_scenario("paper-b-cooperative"),
        {"sim.t_final": 0.1, "controller.type": "mylab:dual_pd", "controller.params.kp": 400.0},
    )
    got = compare_capacity(
        sc,
        controllers=["mylab:dual_pd", "sdre"],
        policies=["cooperative"],
        workers=1,
        start=0.0,
        step=10.0,
        tol=5.0,
        max_mass=20.0,
    )
    assert set(got) == {"mylab:dual_pd", "sdre"}
    own = got["mylab:dual_pd"]["cooperative"]
    builtin = got["sdre"]["cooperative"]
    # two different laws ran: their margins at the same payload differ
    m_own = {e.mass_kg: [m.value for m in e.margins] for e in own.evaluations}
    m_sdre = {e.mass_kg: [m.value for m in e.margins] for e in builtin.evaluations}
    common = set(m_own) & set(m_sdre)
    assert common and any(m_own[m] != m_sdre[m] for m in common)


def test_the_report_headline_shows_a_failed_verdict_of_a_completed_run(tmp_path):
    """An error far past its bound: the run completes, and report.html must say it failed.

    Before: the headline read 'Run status: completed' in green; the verdict was only a
    row deep in the metadata table.
    """
    out = tmp_path / "far"
    args = [
        "run",
        "single-arm-line",
        "--set",
        "sim.t_final=0.2",
        "--no-plots",
        "-q",
        "--set",
        "requirements.error_bound=1e-9",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    assert main([*args[:-1], str(tmp_path / "far-check"), "--check"]) == 4
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["verdict"] == "fail"
    assert main(["report", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert 'Verdict: <span class="status-bad">fail</span>' in page
    assert "error_bound[arm]" in page.split("<h2>")[0]  # the reason, in the headline
    ok = tmp_path / "ok"
    assert main([*args[:6], "--no-plots", "-q", "--out", str(ok)]) == 0
    assert main(["report", str(ok)]) == 0
    assert 'Verdict: <span class="status-ok">pass</span>' in (ok / "report.html").read_text()


def test_a_capacity_search_with_nothing_feasible_exits_4(tmp_path, capsys):
    """The first probe and every lighter payload fail: the answer is a failure (exit 4)."""
    args = [
        "dlcc",
        "single-arm-line",
        "--set",
        "sim.t_final=0.2",
        "--workers",
        "1",
        "--no-plots",
        "-q",
        "--tol",
        "1.0",
    ]
    fails = tmp_path / "none"
    assert main([*args, "--error-bound", "1e-9", "--out", str(fails)]) == 4
    (per,) = json.loads((fails / "dlcc.json").read_text()).values()
    assert per["single"]["capacity_kg"] is None
    assert "none feasible" in capsys.readouterr().out
    # the same search with a reachable bound answers, exit 0
    assert main([*args, "--max-mass", "4", "--out", str(tmp_path / "some")]) == 0


def test_a_sweep_whose_cases_all_fail_exits_4(tmp_path, capsys):
    """Every case rejected (the motors cannot hold the payload): stored, and exit 4."""
    spec = tmp_path / "heavy.toml"
    spec.write_text(
        'name = "heavy"\nscenario = "single-arm-line"\n[overrides]\nsim.t_final = 0.2\n'
        '[[axes]]\npath = "payload.mass"\nvalues = [200.0, 300.0]\n'
    )
    db = tmp_path / "heavy.sqlite"
    assert main(["sweep", str(spec), "--db", str(db), "--workers", "1", "-q"]) == 4
    err = capsys.readouterr().err
    assert "no case of 2 met its requirements" in err and "Traceback" not in err
    with sqlite3.connect(db) as con:
        assert con.execute("select status, feasible from cases").fetchall() == [
            ("rejected", 0),
            ("rejected", 0),
        ]
    assert (tmp_path / "heavy-report" / "summary.json").is_file()  # the report is written


PLUGINS = Path(__file__).resolve().parents[2] / "examples" / "plugins"

BARE_PLANT = '''
import numpy as np


class Capped:
    """The built-in arm plant behind a torque cap, kept as `inner` (no `arm` attribute)."""

    def __init__(self, inner, cap):
        self.inner, self.cap = inner, cap
        for name in ("n_states", "n_inputs", "n_disturbance", "state_names", "input_names",
                     "task_names", "input_groups", "task_groups"):
            setattr(self, name, getattr(inner, name))

    def derivative(self, t, x, u, d):
        return self.inner.derivative(t, x, u, d)

    def input_limits(self, x):
        lo, hi = self.inner.input_limits(x)
        return np.maximum(lo, -self.cap), np.minimum(hi, self.cap)

    def actuate(self, x, u_cmd):
        lo, hi = self.input_limits(x)
        u = np.clip(u_cmd, lo, hi)
        return u, u != u_cmd

    def task_output(self, x):
        return self.inner.task_output(x)


def capped(context, params):
    return Capped(context.plant, float(params.get("cap", 200.0)))
'''


def test_the_example_plugin_plant_is_drawn_and_a_bare_one_refused(monkeypatch, tmp_path):
    """`run --animate` and `report` of examples/plugins/spring_arm.toml, and of a user plant.

    Before: the spring-balanced example (whose `arm` is the built-in ArmPlant it wraps)
    crashed both with "AttributeError: 'ArmPlant' object has no attribute 'joint_positions'"
    (exit 1); a plant with no arm was refused naming `scenario` and 'a built-in kind'.
    """
    (tmp_path / "bare_plant.py").write_text(textwrap.dedent(BARE_PLANT))
    for p in (PLUGINS, tmp_path):
        monkeypatch.syspath_prepend(str(p))
    spring = tmp_path / "spring"
    args = ["run", str(PLUGINS / "spring_arm.toml"), "--set", "sim.t_final=0.2", "-q"]
    assert main([*args, "--no-plots", "--animate", "--out", str(spring)]) == 0
    assert (spring / "animation.gif").stat().st_size > 0
    assert main(["report", str(spring)]) == 0
    assert 'id="replay-data"' in (spring / "report.html").read_text()

    over = {"sim.t_final": 0.2, "plant.type": "bare_plant:capped"}
    sc = with_overrides(load_scenario("single-arm-line"), over)
    res = sc.run()
    with pytest.raises(ConfigError, match=r"^plant: expected a plant with a drawing") as err:
        scene(res, sc)
    assert "Capped (bare_plant)" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "option, expected",
    [
        (["--tol", "-1"], "--tol: expected a positive number (kg), got -1.0"),
        (["--step", "0"], "--step: expected a positive number (kg), got 0.0"),
        (["--start", "-1"], "--start: expected a finite number >= 0 (kg), got -1.0"),
        (["--max-mass", "1"], "--max-mass: expected a mass >= the first payload (3.1 kg), got 1.0"),
    ],
)
def test_dlcc_bad_options_name_the_option_typed(tmp_path, capsys, option, expected):
    """Before: 'tol: ...', 'max_mass: ... (3.1 kg)' named the library's argument."""
    out = tmp_path / "x"
    assert main(["dlcc", "single-arm-line", *option, "-q", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"cooplift: error: {expected}\n"
    assert not out.exists()


def test_a_huge_run_is_refused_in_one_short_line(capsys):
    """A mistyped period: before, the line printed a 300-digit sample count and GiB figure."""
    assert main(["validate", "single-arm-line", "--set", "sim.dt_control=1e-300"]) == 2
    err = capsys.readouterr().err
    # refused by the run budget (cooplift.budgets) as the file is read, before any memory estimate
    assert err.startswith("cooplift: error: sim.dt_control: would run 5e300 control periods")
    assert "at most 1e8" in err
    assert err.count("\n") == 1 and len(err) < 300


def _outside_markers(text: str) -> str:
    from cooplift_studies import docs_numbers as dn

    text = dn._BLOCK.sub("", text)
    return dn._INLINE.sub("", text)


def _section(text: str, start: str, end: str) -> str:
    i = text.index(start)
    return text[i : text.index(end, i)]


#: measured quantities: a number then one of these units (inputs such as "5 s" or "5 ms" are
#: parameters of the study, not results)
MEASURED = re.compile(r"(?<![\w.])\d[\d.,]*\s*(?:mm/s|mm|µJ|N\b|%|m\b)")


@pytest.mark.parametrize(
    "doc, start, end",
    [
        ("README.md", "With ±", "## Load-carrying capacity"),
        ("README.md", "- **Paper B.** The orderings", "Each finding has a condition"),
        ("docs/paper_a.md", "`reproduce paper-a` therefore also draws", "## What reproduces"),
        ("docs/paper_a.md", "- Start distances", "## Input and wind figures"),
    ],
)
def test_quoted_paper_numbers_are_rendered_not_typed(doc, start, end):
    """Before: the parameter-error medians (38 / 40 mm against 153 / 157 mm), its table, the
    mission's distances, speeds, offsets and phase errors, and the Paper B ordering's
    4.9 / 22.5 / 34.0 mm were typed by hand into README.md and docs/paper_a.md."""
    from cooplift_studies import docs_numbers as dn

    text = _section((dn.ROOT / doc).read_text(), start, end)
    assert MEASURED.findall(_outside_markers(text)) == []
    assert "<!--n:" in text
    # the cascade's damping ratio (rosmc.cascade_modes) is rendered too
    assert "damping 0.0" not in _outside_markers((dn.ROOT / doc).read_text())


def test_the_sweeps_page_walkthrough_runs_as_written(monkeypatch, tmp_path, capsys):
    """docs/sweeps.md: its first three commands, literally, then its pandas snippet.

    Before: no test ran the page's commands or its Python block (the example's plan and two
    of its cases were tested, not the walkthrough).
    """
    from cooplift_studies import docs_numbers as dn

    doc = (dn.ROOT / "docs" / "sweeps.md").read_text()
    console = re.findall(r"```console\n(.*?)```", doc, flags=re.S)[0]
    commands = [line[2:].split("#")[0].split() for line in console.splitlines()]
    (tmp_path / "examples").symlink_to(dn.ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    for argv in commands:
        assert argv[0] == "cooplift"
        assert main(argv[1:]) == 0, argv  # as written (the sweep on all cores)
    capsys.readouterr()
    (snippet,) = re.findall(r"```python\n(.*?)```", doc, flags=re.S)
    names: dict = {}
    exec(compile(snippet, "docs/sweeps.md", "exec"), names)
    df = names["df"]
    assert len(df) == 40 and set(df["payload.mass"]) == {2.0, 5.0, 8.0, 10.0, 11.5}
    assert (tmp_path / "out" / "arm-report" / "summary.json").is_file()


LOOSE_PARTS = """
import numpy as np
from pydantic import BaseModel


class Gains(BaseModel):  # pydantic's default: unknown keys are dropped
    kp: float = 900.0


class Hold:
    def __init__(self, n, kp):
        self.n, self.kp = n, kp

    def update(self, t, state, reference):
        return self.kp * (reference.position - state[:3])[: self.n]


def hold(context, params: Gains):
    return Hold(3, params.kp)


def short(context, params: Gains):
    return Hold(2, params.kp)  # two torques for a three-joint arm
"""


def test_a_plugin_parameter_typo_and_a_wrong_sized_command_are_one_line(
    monkeypatch, tmp_path, capsys
):
    """Before: `controller.params.kpp = 1` ran with kp's default (pydantic dropped the key);
    an update() returning 2 torques for 3 joints ended in numpy's broadcast traceback (exit 1).
    Now the typo is one line (exit 2) and the wrong-sized command ends the run with status
    component_error, the message naming the controller (exit 3, the partial result saved)."""
    (tmp_path / "loose.py").write_text(textwrap.dedent(LOOSE_PARTS))
    monkeypatch.syspath_prepend(str(tmp_path))
    base = ["run", "single-arm-line", "--set", "sim.t_final=0.05", "--no-plots", "-q"]
    typo = [*base, "--set", 'controller.type="loose:hold"', "--set", "controller.params.kpp=1"]
    assert main([*typo, "--out", str(tmp_path / "a")]) == 2
    assert capsys.readouterr().err == (
        "cooplift: error: controller.params.kpp: expected a key of Gains (kp), got 1\n"
    )
    short = [*base, "--set", 'controller.type="loose:short"']
    assert main([*short, "--out", str(tmp_path / "b")]) == 3
    assert capsys.readouterr().out.startswith("component_error, verdict fail: ")
    saved = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert saved["message"] == (
        "controller Hold (loose) returned shape (2,) from update(), expected (3,) at t = 0 s"
    )
    assert not (tmp_path / "a").exists()
    good = [*base, "--set", 'controller.type="loose:hold"', "--set", "controller.params.kp=50.0"]
    assert main([*good, "--out", str(tmp_path / "c")]) == 0


def test_the_report_screenshot_example_runs(tmp_path):
    """examples/report_screenshot.py (README's screenshot): no test ran it before."""
    import shutil
    import subprocess
    import sys

    pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    if shutil.which("chromium") is None and shutil.which("chromium-browser") is None:
        pytest.skip("no chromium on this machine (.ci/run installs it with apt where it can)")
    from PIL import Image

    from cooplift_studies import docs_numbers as dn

    png = tmp_path / "report.png"
    script = dn.ROOT / "examples" / "report_screenshot.py"
    proc = subprocess.run(
        [sys.executable, str(script), "--out", str(png)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    with Image.open(png) as im:
        assert im.size == (1000, 900)
        gray = np.asarray(im.convert("L"))
    assert len(np.unique(gray)) > 10  # a drawn page, not a blank one


def test_the_paper_b_report_states_its_own_weight_sweep_and_norms(tmp_path):
    """report.md's calibration note: before, its p = 4..1 errors and the input norms were
    typed into the text (0.15/0.16 ... 4.88/4.94 mm, 'about 45 N m'); now this run's."""
    from cooplift_studies import paper_b

    m = paper_b.reproduce(tmp_path, quick=True, t_final=0.05, seeds=[], figures=False)
    note = (tmp_path / "report.md").read_text().split("## Calibrations")[1]
    sweep = m["weight_sweep_m"]
    assert list(sweep) == ["4", "3", "2", "1"]
    for p in sweep:
        assert f"{1e3 * sweep[p]['left']:.2f}/{1e3 * sweep[p]['right']:.2f}" in note
    coop = m["cooperative"]
    norms = "/".join(f"{coop[a]['max_input_norm']:.0f}" for a in ("left", "right"))
    assert f"({norms} N m against the paper's 79/79)" in note
    # p = 1 is the calibrated weight itself: the same run as the Case 2 case
    assert sweep["1"]["left"] == coop["left"]["max_error_m"]


def test_the_weight_sweep_of_docs_numbers_is_the_reports():
    """docs/numbers/paper_b.json's p sweep and report.md's come from one function."""
    from cooplift_studies import docs_numbers as dn
    from cooplift_studies.paper_b import weight_sweep

    sweep = weight_sweep(load_scenario("paper-b-cooperative"))
    doc = dn.load_numbers()["paper_b"]["p_sweep_mm"]
    assert set(sweep) == set(doc)
    for p, arms in sweep.items():  # the file keeps 10 digits
        assert {a: 1e3 * v for a, v in arms.items()} == pytest.approx(doc[p], rel=1e-8)


RAISING_PARTS = """
class Boom:
    def update(self, t, state, reference):
        raise RuntimeError("gain table not loaded")


def boom(context, params):
    return Boom()
"""


def test_an_exception_in_a_users_controller_names_the_users_code(monkeypatch, tmp_path, capsys):
    """Before: the traceback alone, with the exit code documented as cooplift's own bug.
    Now the run ends with status component_error (exit 3): one line naming the controller,
    the samples before it saved, and the user's own frames (none of cooplift's)."""
    (tmp_path / "raising.py").write_text(textwrap.dedent(RAISING_PARTS))
    monkeypatch.syspath_prepend(str(tmp_path))
    run = ["run", "single-arm-line", "--set", "sim.t_final=0.05", "--no-plots"]
    code = main([*run, "--set", 'controller.type="raising:boom"', "--out", str(tmp_path / "o")])
    assert code == 3
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err
    where = f"{tmp_path / 'raising.py'}:4"
    saved = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert saved["status"] == "component_error"
    assert "raised RuntimeError: gain table not loaded at t = 0 s" in saved["message"]
    frames = saved["metadata"]["failure"]["frames"]
    assert frames[-1].startswith(where) and not any("cooplift" in f for f in frames)
    assert f"    {where}" in out.out  # the block of the user's frames


def test_an_exception_inside_cooplift_reads_as_a_bug_to_report():
    from cooplift import cli

    with pytest.raises(TypeError) as caught:
        cli._exc(123)  # getattr with a non-string name: a TypeError in cooplift's own frame
    assert cli._origin(caught.value) is None
    with pytest.raises(ValueError) as caught:
        exec(compile("int('x')", "/tmp/user_script.py", "exec"))
    assert cli._origin(caught.value) == "/tmp/user_script.py:1"


def test_an_installed_plugin_package_is_the_users_code(monkeypatch, tmp_path):
    """A user's plugin installed in site-packages is theirs, not a library to pass over;
    NumPy's frames under a user's call are charged to the call."""
    from cooplift import cli

    site = tmp_path / "site-packages"
    site.mkdir()
    (site / "mylab_installed.py").write_text(
        "import numpy as np\n\n\ndef bad():\n    return np.linalg.inv(np.zeros((2, 3)))\n"
    )
    monkeypatch.syspath_prepend(str(site))
    import mylab_installed

    with pytest.raises(np.linalg.LinAlgError) as caught:
        mylab_installed.bad()
    assert cli._origin(caught.value) == f"{site / 'mylab_installed.py'}:5"
