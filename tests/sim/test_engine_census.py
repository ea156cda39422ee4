"""Engine census, in one file: which engine every built-in scenario, every accepted
combination and every plugin example runs on (part 1), and that both engines agree
sample for sample where a scenario compiles (part 2).

Engine census: which engine every built-in scenario and every accepted combination of
``plant.mode`` x ``controller.policy`` x ``controller.type`` runs on under
``sim.engine = "auto"``.

The combinations are read off the schema (the ``Literal`` choices of each kind's
sections and its ``controller_types``), so a new mode, policy or law joins the census by
itself; a combination the schema refuses (a one-line ``ConfigError``) is not accepted
and not counted.  Each accepted one runs a few control periods and reports
``metadata["engine"]`` and ``metadata["engine_reason"]``.  Any that runs on the Python
loop fails the census unless it is listed in :data:`EXPECTED_FALLBACK` with its reason
(the goal is an empty list); an entry that has become compiled fails too, so the list
cannot go stale.  ``cd tests && python -m sim.test_engine_census`` prints the table.

Engine census: every built-in scenario and plugin example, on every engine it runs on.

Where a scenario compiles, the compiled loop and the Python loop run the one
control period (:mod:`cooplift.sim.period`) and must agree sample for sample,
to the last bit, in every array, extra, status, message and metric.  Where it
does not, ``auto`` runs it on Python, says why, and ``sim.engine = "compiled"``
is refused in one line naming the component.  The census lists every built-in:
a new built-in, or one that changes engine, fails here until it is listed.
"""

from __future__ import annotations

import typing
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from conftest import make_importable
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.scenarios.base import builtin_names, scenario_class
from cooplift.sim.period import TIMING_KEYS
from cooplift.sim.result import ARRAYS
from scenarios.test_quad_mission import SHORT as MISSION_SHORT

#: ``(kind, plant mode, policy, type) -> reason`` of the accepted combinations that still
#: run on the Python loop; the reason is a part of their ``engine_reason``.
EXPECTED_FALLBACK: dict[tuple[str, str, str, str], str] = {}

#: The built-in scenarios that still run on the Python loop, with a part of the reason.
EXPECTED_BUILTIN_FALLBACK: dict[str, str] = {}

#: The scenario each kind's combinations start from (run for a few control periods).
BASE = {
    "single_arm": "single-arm-line",
    "dual_arm": "paper-b-cooperative",
    "quad_team": "paper-a-spiral",
    "cable_team": "cable-lift-4",
    "arm_team": "two-panda-box",
}


def _choices(model: type, *path: str) -> tuple[str, ...]:
    """The ``Literal`` choices of the field at ``path`` of a pydantic model (``()``: none)."""
    for name in path[:-1]:
        if name not in model.model_fields:
            return ()
        model = model.model_fields[name].annotation
    field = model.model_fields.get(path[-1])
    if field is None:
        return ()
    return tuple(typing.get_args(field.annotation))


def combinations() -> list[tuple[str, str, str, str, dict]]:
    """Every ``(kind, plant mode, policy, type, overrides)`` the schema may accept."""
    out = []
    for kind in BASE:
        cls = scenario_class(kind)
        modes = _choices(cls, "plant", "mode") or _choices(cls, "mode") or ("-",)
        policies = _choices(cls, "controller", "policy") or ("-",)
        for mode in modes:
            over_mode: dict = {}
            if mode != "-":
                over_mode = (
                    {"plant.mode": mode} if _choices(cls, "plant", "mode") else {"mode": mode}
                )
            variants = [(mode, over_mode)]
            if kind == "dual_arm" and mode == "sharing":
                variants.append(
                    ("sharing+share_inertia", {**over_mode, "plant.share_inertia": True})
                )
            for label, over in variants:
                for policy in policies:
                    for typ in cls.controller_types:
                        o = dict(over, **{"controller.type": typ})
                        if policy != "-":
                            o["controller.policy"] = policy
                        out.append((kind, label, policy, typ, o))
    return out


def _scenario(kind: str, mode: str, overrides: dict):
    name = BASE[kind]
    if kind == "quad_team" and mode in ("grasp", "mission"):
        name = f"paper-a-{mode}"
    sc = load_scenario(name)
    short = (
        MISSION_SHORT
        if mode == "mission"
        else {"sim.t_final": 5 * sc.sim.dt_control, "requirements.error_after": 0.0}
    )
    return with_overrides(sc, {**short, **overrides})


@cache
def census_of(kind: str, mode: str, policy: str, typ: str) -> tuple[str, str]:
    """``(engine, engine_reason)`` of one combination, or ``("refused", message)``."""
    over = next(o for k, m, p, t, o in combinations() if (k, m, p, t) == (kind, mode, policy, typ))
    try:
        res = _scenario(kind, mode, over).run()
    except ConfigError as err:
        return "refused", str(err)
    return res.metadata["engine"], res.metadata["engine_reason"]


def _builtin_short(name: str):
    sc = load_scenario(name)
    if getattr(sc, "mode", None) == "mission":
        return with_overrides(sc, MISSION_SHORT)  # every phase of the timeline, shortened
    return with_overrides(
        sc, {"sim.t_final": 5 * sc.sim.dt_control, "requirements.error_after": 0.0}
    )


@cache
def builtin_engine(name: str) -> tuple[str, str]:
    res = _builtin_short(name).run()
    return res.metadata["engine"], res.metadata["engine_reason"]


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_scenario_runs_compiled(name):
    engine, reason = builtin_engine(name)
    if name in EXPECTED_BUILTIN_FALLBACK:
        assert engine == "python", f"{name} now runs compiled: remove it from the list"
        assert EXPECTED_BUILTIN_FALLBACK[name] in reason, reason
        return
    assert engine == "compiled", f"{name} runs on the Python loop: {reason}"


COMBOS = [c[:4] for c in combinations()]


@pytest.mark.parametrize("combo", COMBOS, ids=["/".join(c) for c in COMBOS])
def test_every_accepted_combination_runs_compiled(combo):
    engine, reason = census_of(*combo)
    if engine == "refused":
        pytest.skip(f"not accepted by the schema: {reason}")
    if combo in EXPECTED_FALLBACK:
        assert engine == "python", f"{combo} now runs compiled: remove it from EXPECTED_FALLBACK"
        assert EXPECTED_FALLBACK[combo] in reason, reason
        return
    assert engine == "compiled", f"{combo} runs on the Python loop: {reason}"


def test_the_census_covers_what_the_schema_accepts():
    # the kinds of the built-in scenarios all have a base; each has modes and laws
    kinds = {load_scenario(n).kind for n in builtin_names()}
    assert kinds == set(BASE)
    assert {c[0] for c in COMBOS} == kinds
    assert ("quad_team", "mission", "-", "rosmc") in COMBOS
    assert ("dual_arm", "closed", "object", "sdre") in COMBOS
    assert set(EXPECTED_FALLBACK) <= set(COMBOS)
    assert set(EXPECTED_BUILTIN_FALLBACK) <= set(builtin_names())


def test_no_combination_is_expected_to_fall_back():
    # the census' goal, met: every built-in and every accepted combination compiles
    assert not EXPECTED_FALLBACK and not EXPECTED_BUILTIN_FALLBACK


def table() -> str:
    """The census as a text table (``cd tests && python -m sim.test_engine_census``)."""
    lines = []
    for name in builtin_names():
        engine, reason = builtin_engine(name)
        lines.append(f"{name:32s} {engine:9s} {reason}")
    for combo in COMBOS:
        engine, reason = census_of(*combo)
        lines.append(f"{'/'.join(combo):32s} {engine:9s} {reason.splitlines()[0][:90]}")
    return "\n".join(lines)


# -- part 2: both engines agree, sample for sample ----------------------------------

ROOT = Path(__file__).resolve().parents[2]
PLUGINS = ROOT / "examples" / "plugins"

#: The engine ``sim.engine = "auto"`` picks for each built-in scenario.
CENSUS = {
    "cable-lift-4": "compiled",  # the cable plant's advance kernel locates its events
    "cable-point-3": "compiled",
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
    "spring_kernel.toml": "compiled",  # its Python methods derived from its kernels
    "dual_pd.toml": "compiled",  # a dual_arm plugin controller of one kernel
    "quad_geometric.toml": "compiled",  # a quad_team plugin controller of one kernel
}
#: A short run of each: long enough for every law to act, short enough for the suite.
SHORT = {"sim.t_final": 0.4, "requirements.error_after": 0.0}


def _same(fast, ref) -> None:
    """Bit-for-bit agreement of two results (the loop timing is the only difference)."""
    assert fast.status is ref.status
    assert fast.message == ref.message
    assert (fast.status_time == ref.status_time) or (fast.status_time != fast.status_time)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    assert fast.extras.keys() == ref.extras.keys()
    for key in fast.extras:
        np.testing.assert_array_equal(fast.extras[key], ref.extras[key], err_msg=key)
    drop = {*TIMING_KEYS, "engine", "engine_reason", "loop_module"}
    assert {k: v for k, v in fast.metadata.items() if k not in drop} == {
        k: v for k, v in ref.metadata.items() if k not in drop
    }
    assert fast.metrics == ref.metrics
    for res in (fast, ref):  # every run records its loop's timing
        assert all(res.metadata[k] > 0 for k in TIMING_KEYS if k != "compile_seconds")
        assert res.metadata["compile_seconds"] >= 0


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


if __name__ == "__main__":
    print(table())
