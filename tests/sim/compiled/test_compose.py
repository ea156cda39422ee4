"""Every compiled closed loop reproduces the reference Python loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import make_importable
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus

PAPER_GAMMA = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]


def both(name: str, overrides: dict):
    sc = with_overrides(load_scenario(name), overrides)
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata.get("engine") == "compiled"
    assert ref.metadata.get("engine") == "python"
    return fast, ref


def assert_same(fast, ref, *, atol=1e-9):
    assert fast.status is ref.status
    assert fast.time.shape == ref.time.shape
    np.testing.assert_allclose(fast.time, ref.time, atol=0)
    for name in (
        "states",
        "reference_position",
        "reference_velocity",
        "task",
        "task_reference",
        "input_commanded",
        "input_applied",
        "input_lower",
        "input_upper",
    ):
        a, b = getattr(fast, name), getattr(ref, name)
        scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
        np.testing.assert_allclose(a, b, rtol=0, atol=atol * scale, err_msg=name)
    np.testing.assert_array_equal(fast.saturated, ref.saturated)
    for key, value in fast.metrics.items():
        if isinstance(value, float):
            assert value == pytest.approx(ref.metrics[key], rel=1e-7, abs=1e-12), key


@pytest.mark.parametrize(
    "overrides",
    [
        {"sim.t_final": 2.0},
        {"sim.t_final": 2.0, "uncertainty.gamma0": PAPER_GAMMA, "seed": 4},
        {
            "sim.t_final": 1.5,
            "controller.feedforward": True,
            "controller.compensate_friction": False,
        },
        {"sim.t_final": 1.0, "sim.dt_control": 0.002, "sim.dt_sim": 0.0005},
        {"sim.t_final": 2.0, "path.profile": "paper-literal"},
        # a large initial error: the torque-speed envelope is active
        {"sim.t_final": 1.0, "initial_offset": [0.05, -0.05, 0.05]},
    ],
    ids=["nominal", "uncertain", "feedforward", "substeps", "literal-profile", "saturating"],
)
def test_compiled_single_arm_equals_python(overrides):
    """Both engines run the same kernels in the same order: equal to the last bit."""
    fast, ref = both("single-arm-line", overrides)
    assert_same(fast, ref, atol=0.0)
    names = (
        "states",
        "input_commanded",
        "input_applied",
        "task",
        "task_reference",
        "reference_position",
        "reference_velocity",
        "input_lower",
        "input_upper",
    )
    for name in names:
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    assert fast.extras.keys() == ref.extras.keys()
    for key in fast.extras:
        np.testing.assert_array_equal(fast.extras[key], ref.extras[key], err_msg=key)


def test_saturating_case_really_saturates():
    fast, _ = both(
        "single-arm-line",
        {"sim.t_final": 1.0, "initial_offset": [0.05, -0.05, 0.05]},
    )
    assert fast.metrics["saturated_fraction"] > 0.0


def test_compiled_divergence_status_matches_python():
    fast, ref = both("single-arm-line", {"sim.t_final": 1.0, "sim.state_bound": 1.5})
    assert fast.status is ExitStatus.DIVERGED
    assert fast.status_time == ref.status_time
    assert_same(fast, ref)


def test_engine_compiled_is_refused_where_there_is_no_compiled_loop(monkeypatch):
    # a plugin controller written in Python only has no compiled loop
    plugins = Path(__file__).resolve().parents[3] / "examples" / "plugins"
    make_importable(monkeypatch, plugins)
    sc = load_scenario(plugins / "pd_python.toml")
    with pytest.raises(ConfigError, match="sim.engine"):
        with_overrides(sc, {"sim.engine": "compiled"}).run()
    # auto falls back to the Python loop
    assert with_overrides(sc, {"sim.t_final": 0.05}).run().status.ok
    # a decimated log is thinned outside the loops: the compiled loop still runs
    arm = with_overrides(load_scenario("single-arm-line"), {"sim.log_every": 10})
    res = with_overrides(arm, {"sim.engine": "compiled", "sim.t_final": 0.1}).run()
    # the result keeps every sample (metrics need them); only the saved series is thinned
    assert res.status.ok and res.time.size == 101 and res.log_every == 10
    assert res.columns()["t [s]"].size == 11
