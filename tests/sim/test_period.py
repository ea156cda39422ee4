"""A faulty component ends the run with a recorded status, never a traceback or a pass.

Every role (controller, plant, disturbance, trajectory, and the Reference the
trajectory returns) fails in each way real code fails: it raises, it calls
``sys.exit``, it returns NaN or inf, an array of the wrong shape, a string or
``None``, or it wraps a built-in component (delegating through ``__getattr__``)
and replaces its law.  The fault starts after ``T_FAIL``; each case checks the
status, the one-line message (component, role, time), the failure record, and
that the samples before the fault are kept and equal, bit for bit, to those of
a healthy run.  The command line is checked on real plugin files: exit 3 for a
run that ended early, 4 with ``--check``, 2 for a plugin that fails before the
run, 130 for Ctrl-C, and the user's own frames in one short block.
"""

from __future__ import annotations

import json
import sys
import textwrap

import numpy as np
import pytest

from cooplift.cli import main
from cooplift.protocols import NoDisturbance, Reference
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus, simulate
from cooplift.sim.compiled.compose import kernel_plan
from cooplift.sim.output import save_result

T_FINAL = 0.1
#: The fault starts after this time: the controller and trajectory at step 51
#: (t = 0.051 s), the plant and disturbance inside the period from t = 0.050 s.
T_FAIL = 0.0502
ROWS_KEPT = 51  # samples 0 .. 50 [ms] are logged before any fault

ROLES = ("controller", "plant", "disturbance", "trajectory", "reference")
FAULTS = ("raise", "exit", "nan", "inf", "shape", "str", "none", "wrap")


def _prep():
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": T_FINAL})
    return sc._prepared()


class _Delegate:
    """Wraps a built-in component, delegating every other attribute (its kernel too)."""

    def __init__(self, inner, fault):
        self._inner, self._fault = inner, fault

    def __getattr__(self, name):
        return getattr(self._inner, name)


def _bad(fault: str, good: np.ndarray):
    """The faulty return value standing in for ``good``."""
    return {
        "nan": np.full_like(good, np.nan),
        "inf": np.full_like(good, np.inf),
        "shape": np.zeros(good.size + 4),
        "str": "oops",
        "none": None,
        "wrap": np.full_like(good, np.nan),
    }[fault]


def _act(fault: str, good):
    if fault == "raise":
        raise RuntimeError("boom in user code")
    if fault == "exit":
        raise SystemExit(0)
    return _bad(fault, np.asarray(good, dtype=float))


class FaultyController(_Delegate):
    def update(self, t, state, reference):
        u = self._inner.update(t, state, reference)
        return _act(self._fault, u) if t > T_FAIL else u


class FaultyPlant(_Delegate):
    def derivative(self, t, x, u, d):
        xd = self._inner.derivative(t, x, u, d)
        return _act(self._fault, xd) if t > T_FAIL else xd


class FaultyDisturbance(_Delegate):
    def force(self, t, x):
        f = self._inner.force(t, x)
        return _act(self._fault, f) if t > T_FAIL else f


class FaultyTrajectory(_Delegate):
    def __call__(self, t):
        ref = self._inner(t)
        if t <= T_FAIL:
            return ref
        if self._fault in ("raise", "exit"):
            _act(self._fault, ref.position)
        if self._fault in ("str", "none"):
            return _bad(self._fault, ref.position)
        return Reference(_bad(self._fault, ref.position), ref.velocity, ref.acceleration, ref.task)


class FaultyReference(_Delegate):
    """A trajectory whose Reference carries the fault in its velocity (or is not one)."""

    def __call__(self, t):
        ref = self._inner(t)
        if t <= T_FAIL:
            return ref
        if self._fault in ("raise", "exit"):
            _act(self._fault, ref.velocity)
        if self._fault in ("str", "none"):
            return Reference(ref.position, _bad(self._fault, ref.velocity), ref.acceleration)
        return Reference(ref.position, _bad(self._fault, ref.velocity), ref.acceleration, ref.task)


WRAPPERS = {
    "controller": FaultyController,
    "plant": FaultyPlant,
    "disturbance": FaultyDisturbance,
    "trajectory": FaultyTrajectory,
    "reference": FaultyReference,
}


def _run(role: str | None, fault: str | None):
    prep = _prep()
    dist = prep.disturbance or NoDisturbance(prep.plant.n_disturbance)
    comps = {
        "controller": prep.controller,
        "plant": prep.plant,
        "trajectory": prep.trajectory,
        "disturbance": dist,
    }
    if role is not None:
        slot = "trajectory" if role == "reference" else role
        comps[slot] = WRAPPERS[role](comps[slot], fault)
        prep.controller, prep.plant = comps["controller"], comps["plant"]
        prep.trajectory, prep.disturbance = comps["trajectory"], comps["disturbance"]
    res = simulate(
        prep.plant,
        prep.controller,
        prep.trajectory,
        prep.x0,
        prep.settings,
        disturbance=comps["disturbance"],
        metadata={"scenario": "faulty"},
    )
    return prep, res


@pytest.fixture(scope="module")
def healthy():
    _, res = _run(None, None)
    assert res.status is ExitStatus.COMPLETED
    return res


def _expected(role: str, fault: str) -> tuple[ExitStatus, str, str]:
    """Status, the failure record's role and a part of the message."""
    slot = "trajectory" if role == "reference" else role
    if fault in ("raise", "exit"):
        text = "RuntimeError: boom in user code" if fault == "raise" else "SystemExit(0)"
        return ExitStatus.COMPONENT_ERROR, slot, f"raised {text}"
    if fault in ("shape", "str", "none"):
        return ExitStatus.COMPONENT_ERROR, slot, "returned"
    # a non-finite number: named after the component that returned it
    what = {
        "controller": "returned a non-finite command",
        "plant": "returned a non-finite derivative",
        "disturbance": "returned a non-finite force",
        "trajectory": "returned a non-finite reference",
        "reference": "returned a non-finite reference",
    }[role]
    return ExitStatus.NON_FINITE, slot, what


@pytest.mark.parametrize("fault", FAULTS)
@pytest.mark.parametrize("role", ROLES)
def test_a_faulty_component_ends_the_run_with_a_recorded_status(role, fault, healthy, tmp_path):
    prep, res = _run(role, fault)
    status, who, part = _expected(role, fault)
    if fault == "wrap":  # the wrapper's own law runs, not the built-in's kernel
        plan, why = kernel_plan(prep)
        assert plan is None and "__getattr__" in why, why
    assert res.status is status, res.message
    assert res.partial and res.metrics["partial"] is True
    # one line naming the component, its role and the time
    msg = res.message
    assert "\n" not in msg
    name = WRAPPERS[role].__name__
    assert f"{who} {name} (" in msg and part in msg and "at t = 0.05" in msg, msg
    rec = res.metadata["failure"]
    assert rec["role"] == who and rec["component"].startswith(name)
    assert 0.05 <= rec["time_s"] <= 0.051 + 1e-12
    assert 0.05 - 1e-12 <= res.status_time <= 0.051 + 1e-12
    # the samples before the fault are kept, bit for bit those of a healthy run
    assert res.time.size == ROWS_KEPT
    for key in ("states", "input_commanded", "input_applied", "task", "reference_position"):
        np.testing.assert_array_equal(getattr(res, key), getattr(healthy, key)[:ROWS_KEPT])
    # the saved result says what failed and keeps those samples
    save_result(res, tmp_path / "r", plots=False)
    saved = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert saved["status"] == status.value and saved["message"] == msg
    assert saved["metadata"]["failure"] == rec
    with np.load(tmp_path / "r" / "timeseries.npz") as z:
        assert z["t [s]"].size == ROWS_KEPT


@pytest.mark.parametrize("role", ["controller", "plant", "disturbance", "trajectory"])
def test_a_wrapper_of_a_builtin_does_not_run_the_builtins_kernel(role):
    """Delegating ``compiled`` through ``__getattr__`` is not the wrapper's own kernel."""
    prep = _prep()
    if prep.disturbance is None:
        prep.disturbance = NoDisturbance(prep.plant.n_disturbance)
    plan, why = kernel_plan(prep)
    assert plan is not None  # the built-in components compile
    setattr(prep, role, WRAPPERS[role](getattr(prep, role), "wrap"))
    plan, why = kernel_plan(prep)
    assert plan is None
    assert role in why and "__getattr__" in why and "runs as Python" in why


def test_a_subclass_overriding_the_law_does_not_inherit_the_kernel():
    prep = _prep()
    base = type(prep.plant)

    class Softer(base):
        def derivative(self, t, x, u, d):
            return super().derivative(t, x, u, d)

    prep.plant.__class__ = Softer
    plan, why = kernel_plan(prep)
    assert plan is None and "overrides derivative()" in why and base.__qualname__ in why


def test_keyboard_interrupt_keeps_meaning_interrupted(healthy):
    class CtrlC(_Delegate):
        def update(self, t, state, reference):
            if t > T_FAIL:
                raise KeyboardInterrupt
            return self._inner.update(t, state, reference)

    prep = _prep()
    res = simulate(
        prep.plant,
        CtrlC(prep.controller, None),
        prep.trajectory,
        prep.x0,
        prep.settings,
        disturbance=prep.disturbance,
    )
    assert res.status is ExitStatus.INTERRUPTED and res.time.size == ROWS_KEPT
    np.testing.assert_array_equal(res.states, healthy.states[:ROWS_KEPT])


def test_the_loop_timing_is_recorded_once(healthy):
    md = healthy.metadata
    assert md["loop_seconds"] > 0
    steps = round(T_FINAL / 1e-3)
    assert md["loop_steps_per_second"] * md["loop_seconds"] == pytest.approx(steps)
    assert md["real_time_factor"] * md["loop_seconds"] == pytest.approx(T_FINAL)


# ------------------------------------------------------------------ command line
PLUGIN = '''
import sys
import numpy as np
from cooplift.protocols import NoDisturbance

{top}

class User:
    """PD plus gravity (examples/plugins/pd_gravity.py), with a fault after t_fail."""

    def __init__(self, arm):
        self.arm = arm

    def update(self, t, state, reference):
        q, qd = state[:3], state[3:]
        u = (self.arm.gravity(q) + 900.0 * (reference.position - q)
             + 90.0 * (reference.velocity - qd))
        if t > {t_fail}:
            {fault}
        return u


def controller(context, params):
    {factory}
    return User(context.model)


class Seven:
    def force(self, t, x):
        return np.zeros(7)


def seven_forces(context, params):
    return Seven()


class Wrapped:
    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def derivative(self, t, x, u, d):
        xd = self._inner.derivative(t, x, u, d)
        return xd * np.nan if t > 0.05 else xd


def wrapped_plant(context, params):
    return Wrapped(context.plant)
'''


def _scenario(
    tmp_path, monkeypatch, *, fault="pass", top="", factory="pass", section=None, extra=""
):
    mod = f"user_plugin_{abs(hash((fault, top, factory, str(section), extra))) % 10**8}"
    (tmp_path / f"{mod}.py").write_text(
        PLUGIN.format(top=top, fault=fault, factory=factory, t_fail=T_FAIL)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    section = section or f'[controller]\ntype = "{mod}:controller"\n'
    toml = tmp_path / f"{mod}.toml"
    toml.write_text(
        textwrap.dedent(f"""\
        kind = "single_arm"
        name = "faulty"
        [sim]
        t_final = {T_FINAL}
        {extra}
        """)
        + section.replace("MOD", mod)
    )
    return toml


def _cli(args, capsys):
    code = main([*args, "--no-plots"])
    out = capsys.readouterr()
    return code, out.out + out.err


def test_cli_a_raising_controller_saves_the_partial_run_and_exits_3(tmp_path, monkeypatch, capsys):
    toml = _scenario(tmp_path, monkeypatch, fault='raise ValueError("bad gain")')
    out = tmp_path / "out"
    code, text = _cli(["run", str(toml), "--out", str(out)], capsys)
    assert code == 3, text
    assert "Traceback" not in text
    assert "component_error" in text and "controller User (" in text and "at t = 0.051 s" in text
    # the user's frames in one short block, none of cooplift's
    block = text[text.index("in your code:") :]
    assert "user_plugin_" in block and "raise ValueError" in block and "cooplift/" not in block
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "component_error" and metrics["partial"] is True
    assert metrics["metadata"]["failure"]["role"] == "controller"
    assert metrics["verdict"] == "fail"
    with np.load(out / "timeseries.npz") as z:
        assert z["t [s]"].size == ROWS_KEPT
    code, text = _cli(["run", str(toml), "--out", str(tmp_path / "o2"), "--check"], capsys)
    assert code == 4, text


@pytest.mark.parametrize(
    "fault", ["raise SystemExit(0)", "sys.exit(0)", "return 'abc'", "return None"]
)
def test_cli_sys_exit_or_a_bad_return_mid_run_is_not_success(tmp_path, monkeypatch, capsys, fault):
    toml = _scenario(tmp_path, monkeypatch, fault=fault)
    code, text = _cli(["run", str(toml), "--out", str(tmp_path / "o"), "-q"], capsys)
    assert code == 3, text
    assert text.strip().startswith("component_error, verdict fail")


@pytest.mark.parametrize("where", ["top", "factory"])
def test_cli_sys_exit_before_the_run_is_one_line_exit_2(tmp_path, monkeypatch, capsys, where):
    kw = {"top": "sys.exit(0)"} if where == "top" else {"factory": "raise SystemExit(0)"}
    toml = _scenario(tmp_path, monkeypatch, **kw)
    out = tmp_path / "o"
    code, text = _cli(["run", str(toml), "--out", str(out)], capsys)
    assert code == 2, text
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1 and "SystemExit(0)" in lines[0] and "controller.type" in lines[0]
    assert not out.exists()


def test_cli_ctrl_c_in_a_component_is_interrupted_with_the_partial_result(
    tmp_path, monkeypatch, capsys
):
    toml = _scenario(tmp_path, monkeypatch, fault="raise KeyboardInterrupt")
    out = tmp_path / "o"
    code, text = _cli(["run", str(toml), "--out", str(out), "-q"], capsys)
    assert code == 130, text
    assert json.loads((out / "metrics.json").read_text())["status"] == "interrupted"


def test_cli_a_disturbance_of_the_wrong_length_does_not_pass(tmp_path, monkeypatch, capsys):
    section = '[disturbance]\ntype = "MOD:seven_forces"\n'
    toml = _scenario(tmp_path, monkeypatch, section=section)
    code, text = _cli(["run", str(toml), "--out", str(tmp_path / "o"), "-q"], capsys)
    assert code == 3, text
    out = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert out["status"] == "component_error" and out["verdict"] == "fail"
    assert "disturbance Seven (" in out["message"] and "(7,)" in out["message"]


def test_cli_a_plant_wrapping_the_builtin_runs_its_own_derivative(tmp_path, monkeypatch, capsys):
    section = '[plant]\ntype = "MOD:wrapped_plant"\n'
    toml = _scenario(tmp_path, monkeypatch, section=section)
    code, text = _cli(["run", str(toml), "--out", str(tmp_path / "o"), "-q"], capsys)
    assert code == 3, text
    out = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert out["status"] == "non_finite" and out["metadata"]["engine"] == "python"
    assert "__getattr__" in out["metadata"]["engine_reason"]
    assert "plant Wrapped (" in out["message"]


def test_cli_requirements_that_check_nothing_are_refused(tmp_path, monkeypatch, capsys):
    for extra in (f"[requirements]\nerror_after = {T_FINAL}", "[requirements]\nground_z = 0.0"):
        toml = _scenario(tmp_path, monkeypatch, extra=extra, section="\n")
        code, text = _cli(["run", str(toml), "--out", str(tmp_path / "o")], capsys)
        assert code == 2, text
        assert len(text.strip().splitlines()) == 1 and "requirements." in text
        assert not (tmp_path / "o").exists()


def test_sys_modules_is_left_without_a_half_imported_plugin(tmp_path, monkeypatch, capsys):
    toml = _scenario(tmp_path, monkeypatch, top="sys.exit(3)")
    assert _cli(["run", str(toml), "--out", str(tmp_path / "o")], capsys)[0] == 2
    assert not any(
        name.startswith("user_plugin_") and sys.modules[name] is None for name in list(sys.modules)
    )


def test_the_gym_step_records_the_failure_simulate_records(tmp_path, monkeypatch):
    from cooplift.envs.scenario import ScenarioEnv

    toml = _scenario(tmp_path, monkeypatch, fault='raise ValueError("bad gain")')
    env = ScenarioEnv(str(toml), residual=True, randomize=False, requirements=False)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape)
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(action)
        steps += 1
    assert terminated and steps == ROWS_KEPT + 1  # the step from t = 0.051 s failed
    assert info["status"] == "component_error" and info["failure"]["role"] == "controller"
    assert reward < 0
    res = load_scenario(toml).run()
    assert info["verdict"] == res.message and res.status.value == "component_error"
