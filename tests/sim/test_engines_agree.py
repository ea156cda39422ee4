"""Engine census: every built-in scenario and plugin example, on every engine it runs on.

Where a scenario compiles, the compiled loop and the Python loop run the one
control period (:mod:`cooplift.sim.period`) and must agree sample for sample,
to the last bit, in every array, extra, status, message and metric.  Where it
does not, ``auto`` runs it on Python, says why, and ``sim.engine = "compiled"``
is refused in one line naming the component.  The census lists every built-in:
a new built-in, or one that changes engine, fails here until it is listed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import make_importable
from cooplift.errors import ConfigError
from cooplift.scenarios import builtin_names, load_scenario, with_overrides
from cooplift.sim.period import TIMING_KEYS

ROOT = Path(__file__).resolve().parents[2]
PLUGINS = ROOT / "examples" / "plugins"

#: The engine ``sim.engine = "auto"`` picks for each built-in scenario.
CENSUS = {
    "cable-lift-4": "python",  # the cable team's plant locates its events in the step
    "cable-point-3": "python",
    "paper-a-grasp": "compiled",  # the approach swarm's kernel
    "paper-a-mission": "compiled",  # its three loops, joined by the grasp and release maps
    "paper-a-point-to-point": "compiled",
    "paper-a-spiral": "compiled",
    "paper-b-cooperative": "compiled",
    "paper-b-cooperative-miss": "compiled",
    "paper-b-independent": "compiled",
    "single-arm-line": "compiled",
    "three-ur5-plate": "compiled",  # the URDF arm team's kernels
    "two-panda-box": "compiled",
}
#: ... and for each plugin example (examples/plugins).
PLUGIN_CENSUS = {
    "pd_kernel.toml": "compiled",
    "pd_python.toml": "python",
    "spring_arm.toml": "python",
}
#: A short run of each: long enough for every law to act, short enough for the suite.
SHORT = {"sim.t_final": 0.4, "requirements.error_after": 0.0}


def _same(fast, ref) -> None:
    """Bit-for-bit agreement of two results (the loop timing is the only difference)."""
    assert fast.status is ref.status
    assert fast.message == ref.message
    assert (fast.status_time == ref.status_time) or (fast.status_time != fast.status_time)
    for name in ("time", "states", "reference_position", "reference_velocity", "task",
                 "task_reference", "input_commanded", "input_applied", "saturated",
                 "input_lower", "input_upper"):  # fmt: skip
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    assert fast.extras.keys() == ref.extras.keys()
    for key in fast.extras:
        np.testing.assert_array_equal(fast.extras[key], ref.extras[key], err_msg=key)
    drop = {*TIMING_KEYS, "engine", "engine_reason", "loop_module"}  # the compiled run only
    assert {k: v for k, v in fast.metadata.items() if k not in drop} == {
        k: v for k, v in ref.metadata.items() if k not in drop
    }
    assert fast.metrics == ref.metrics
    for res in (fast, ref):  # every run records its loop's timing
        assert all(res.metadata[k] > 0 for k in TIMING_KEYS)


def _check(sc, expected: str) -> None:
    auto = sc.run()
    assert auto.metadata["engine"] == expected, auto.metadata["engine_reason"]
    if expected == "compiled":
        ref = with_overrides(sc, {"sim.engine": "python"}).run()
        assert ref.metadata["engine"] == "python"
        _same(auto, ref)
    else:
        reason = auto.metadata["engine_reason"]
        with pytest.raises(ConfigError, match=r"^sim\.engine: ") as err:
            with_overrides(sc, {"sim.engine": "compiled"}).run()
        assert "\n" not in str(err.value) and reason.split(" (")[0] in str(err.value)


def test_the_census_lists_every_builtin_scenario():
    assert sorted(CENSUS) == builtin_names()
    assert sorted(PLUGIN_CENSUS) == sorted(p.name for p in PLUGINS.glob("*.toml"))


@pytest.mark.parametrize("name", sorted(CENSUS))
def test_every_builtin_scenario_agrees_on_both_engines(name):
    sc = load_scenario(name)
    if getattr(sc, "mode", None) == "mission":
        # three loops joined by the grasp and release maps; each loop's engines are compared
        # bit for bit in tests/sim/compiled/test_compose_mission.py, here the engine the run reports
        from scenarios.test_quad_mission import SHORT as MISSION_SHORT

        res = with_overrides(sc, MISSION_SHORT).run()
        assert res.metadata["engine"] == CENSUS[name], res.metadata["engine_reason"]
        return
    try:
        sc.prepare()
    except ConfigError as err:  # a robot model from an extra that is not installed
        if "extra installed" in str(err):
            pytest.skip(str(err))
        raise
    _check(with_overrides(sc, SHORT), CENSUS[name])


@pytest.mark.parametrize("name", sorted(PLUGIN_CENSUS))
def test_every_plugin_example_agrees_on_both_engines(name, monkeypatch):
    make_importable(monkeypatch, PLUGINS)
    sc = with_overrides(load_scenario(PLUGINS / name), SHORT)
    _check(sc, PLUGIN_CENSUS[name])


def _unreachable_prep():
    """single-arm-line whose line leaves the arm's reach within 1 s (no check)."""
    import dataclasses

    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 1.0})
    prep = sc._prepared()
    ref = prep.trajectory
    ref.path = dataclasses.replace(ref.path, end=(0.0, 60.0))
    return prep


def test_a_reference_leaving_the_workspace_is_the_same_status_on_both_engines():
    """The Python loop let UnreachablePoseError escape; the compiled loop recorded it."""
    from cooplift.sim.compiled.compose import kernel_plan, run_composed

    prep = _unreachable_prep()
    plan, why = kernel_plan(prep)
    assert plan is not None, why
    fast = run_composed(prep, plan)
    ref = _unreachable_prep().run()
    assert ref.status.value == "controller_error"
    assert "the reference left the workspace at t = " in ref.message
    assert ref.metadata["failure"]["role"] == "trajectory"
    assert 0.1 < ref.status_time < 1.0
    for res in (fast, ref):
        res.metadata.pop("engine", None)
    _same(fast, ref)
