"""Mode P with ``share_inertia`` (Paper B's lagged reading) on the compiled engine.

The lag is the plant's memory between control periods: the actuate slot stores the
accelerations at the start of each period, and the derivative loads the arms with the
minimum-effort shares of those accelerations.  Both engines run the same kernels on the
same memory, so they agree to the last bit, for every policy and law of the schema.
"""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.plants.dual_arm import LAG_SIZE, DualArmPlant
from cooplift.scenarios import load_scenario, with_overrides

SHORT = {"plant.share_inertia": True, "sim.t_final": 0.3, "requirements.error_after": 0.0}


def _scenario(policy: str, law: str, **over):
    base = load_scenario("paper-b-cooperative")
    return with_overrides(
        base, {**SHORT, "controller.policy": policy, "controller.type": law, **over}
    )


@pytest.mark.parametrize("policy", ["independent", "overall"])
@pytest.mark.parametrize("law", ["robust_sdre", "sdre", "miss"])
def test_compiled_equals_python_bit_for_bit(policy, law):
    fast = _scenario(policy, law).run()
    ref = _scenario(policy, law, **{"sim.engine": "python"}).run()
    assert fast.metadata["engine"] == "compiled", fast.metadata["engine_reason"]
    assert ref.metadata["engine"] == "python"
    assert fast.status is ref.status and fast.message == ref.message
    for name in (
        "time",
        "states",
        "reference_position",
        "task",
        "input_commanded",
        "input_applied",
        "saturated",
        "input_lower",
        "input_upper",
    ):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    assert fast.extras.keys() == ref.extras.keys()
    for key in fast.extras:
        np.testing.assert_array_equal(fast.extras[key], ref.extras[key], err_msg=key)
    assert fast.metrics == ref.metrics


def _plant_and_state():
    prep = _scenario("independent", "robust_sdre").prepare()
    plant = prep.plant
    assert isinstance(plant, DualArmPlant)
    rng = np.random.default_rng(7)
    x = np.asarray(prep.x0, dtype=float) + np.concatenate(
        [0.01 * rng.standard_normal(6), 0.2 * rng.standard_normal(6)]
    )
    return plant, x, rng


def test_actuate_stores_the_accelerations_the_derivative_gives_at_the_period_start():
    """The lag after ``actuate(x, u)`` holds the joint accelerations of
    ``derivative(x, u_applied, 0)`` taken with the previous lag (plant order -> arm order)."""
    plant, x, rng = _plant_and_state()
    lag = plant.compiled().state[-1]
    assert lag.shape == (LAG_SIZE,) and not lag.any()  # a fresh plant remembers nothing
    previous = rng.standard_normal(LAG_SIZE)  # some earlier period's accelerations
    lag[:] = previous
    u = 30.0 * rng.standard_normal(6)
    lo, hi = plant.input_limits(x)
    applied = np.clip(u, lo, hi)
    assert np.any(applied != u)  # the envelope is active: the lag sees the applied input
    xdot = plant.derivative(0.0, x, applied, np.zeros(6))
    out, sat = plant.actuate(x, u)
    np.testing.assert_array_equal(out, applied)
    np.testing.assert_array_equal(sat, applied != u)
    np.testing.assert_array_equal(lag[0:6], xdot[6:12])
    assert not np.array_equal(lag[6:9], previous[6:9])  # the object's part moved too


def test_input_limits_and_the_derivative_leave_the_memory_alone():
    plant, x, rng = _plant_and_state()
    lag = plant.compiled().state[-1]
    lag[:] = rng.standard_normal(LAG_SIZE)
    kept = lag.copy()
    plant.input_limits(x)
    plant.derivative(0.0, x, np.zeros(6), np.zeros(6))
    plant.task_output(x)
    np.testing.assert_array_equal(lag, kept)
    plant.actuate(x, np.zeros(6))
    assert not np.array_equal(lag, kept)  # only actuate (once a period) moves it
    plant.reset()
    assert not lag.any()


def test_the_lag_changes_the_motion():
    """The literal reading differs from the default implicit split (else the option
    would be a no-op), and the derivative depends on the remembered accelerations."""
    plant, x, rng = _plant_and_state()
    u = 0.3 * rng.standard_normal(6)
    f0 = plant.derivative(0.0, x, u, np.zeros(6))
    plant.compiled().state[-1][:] = rng.standard_normal(LAG_SIZE)
    f1 = plant.derivative(0.0, x, u, np.zeros(6))
    assert np.all(f0[:6] == f1[:6]) and np.max(np.abs(f0[6:] - f1[6:])) > 1e-6
    implicit = DualArmPlant(plant.model, "sharing", share_inertia=False)
    f2 = implicit.derivative(0.0, x, u, np.zeros(6))
    assert np.max(np.abs(f2[6:] - f0[6:])) > 1e-6
