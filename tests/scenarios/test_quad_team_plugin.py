"""A quad_team plugin controller of one kernel (examples/plugins/quad_geometric.py).

Theory first (the hover wrench through the team's own wrench map, the attitude error of a
known rotation), then the closed loop: compiled on the one engine, and the same run with
the kernel hidden from the engine runs the same loop body as Python, sample for sample.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import make_importable
from cooplift.plants.quad_team import quaternion_from_euler, team_state
from cooplift.protocols import Reference
from cooplift.scenarios import load_scenario, with_overrides

ROOT = Path(__file__).resolve().parents[2]
PLUGINS = ROOT / "examples" / "plugins"
EXAMPLE = PLUGINS / "quad_geometric.toml"

#: The example's controller with its ``compiled()`` hidden: the engine must run it as Python.
WITHOUT_KERNEL = '''
from quad_geometric import GeometricGains, quad_geometric


class PythonOnly:
    """The example's law, offered to the loop without its kernel."""

    def __init__(self, inner):
        self.inner = inner
        self.n_inputs = inner.n_inputs

    def update(self, t, state, reference):
        return self.inner.update(t, state, reference)

    @property
    def diagnostics(self):
        return self.inner.diagnostics


def quad_python(context, params: GeometricGains):
    return PythonOnly(quad_geometric(context, params))
'''


@pytest.fixture
def plugins(monkeypatch, tmp_path):
    (tmp_path / "quad_python.py").write_text(textwrap.dedent(WITHOUT_KERNEL))
    make_importable(monkeypatch, PLUGINS, tmp_path)


def _controller(sc):
    return sc.prepare().controller


def _hold(pose):
    z = np.zeros(4)
    return Reference(np.asarray(pose, float), z, z.copy())


def test_at_rest_on_its_reference_the_team_gets_its_weight_and_no_torque(plugins):
    ctrl = _controller(load_scenario(EXAMPLE))
    team = load_scenario(EXAMPLE).team_params()
    x = team_state([0.3, -0.2, 1.5], (0.0, 0.0, 0.4))
    u = ctrl.update(0.0, x, _hold([0.3, -0.2, 1.5, 0.4]))
    wrench = team.wrench_map @ (np.sign(u) * u**2)  # what the rotors deliver
    weight = team.mass * team.gravity
    np.testing.assert_allclose(wrench, [weight, 0.0, 0.0, 0.0], atol=1e-9 * weight)
    np.testing.assert_allclose(ctrl.diagnostics["attitude_error"], 0.0, atol=1e-15)
    assert np.all(u > 0)


@pytest.mark.parametrize("angle", [0.05, -0.3])
def test_a_rolled_team_sees_the_sine_of_its_roll_and_is_torqued_back(plugins, angle):
    sc = load_scenario(EXAMPLE)
    ctrl = _controller(sc)
    x = team_state([0.0, 0.0, 1.0])
    x[6:10] = quaternion_from_euler(angle, 0.0, 0.0)
    ctrl.update(0.0, x, _hold([0.0, 0.0, 1.0, 0.0]))
    # R = Rx(a), Rd = I: vee(Rd' R - R' Rd) / 2 = (sin a, 0, 0) (Lee et al. 2010, eq. 10)
    np.testing.assert_allclose(
        ctrl.diagnostics["attitude_error"], [math.sin(angle), 0.0, 0.0], atol=1e-12
    )
    ix = sc.team_params().inertia[0, 0]
    kr = sc.controller.params["kr"][0]
    tau = ctrl.diagnostics["wrench_cmd"][1]
    np.testing.assert_allclose(tau, -ix * kr * math.sin(angle), rtol=1e-12)


def test_the_example_runs_compiled_and_carries_the_payload_within_its_bound(plugins):
    res = load_scenario(EXAMPLE).run()
    assert res.metadata["engine"] == "compiled", res.metadata["engine_reason"]
    assert res.metadata["policy"] == "plugin"
    m = res.metrics
    assert m["status"] == "completed" and m["verdict"] == "pass", m["verdict_reasons"]
    assert m["max_position_error_after_5s_m"] < 0.1  # models.md §8's E_max
    assert res.extras["wrench_cmd"].shape == (res.time.size, 4)


def test_without_its_kernel_the_same_run_is_python_and_agrees_sample_for_sample(plugins):
    over = {"sim.t_final": 1.0, "requirements.error_after": 0.0}
    fast = with_overrides(load_scenario(EXAMPLE), over).run()
    slow = with_overrides(
        load_scenario(EXAMPLE), {**over, "controller.type": "quad_python:quad_python"}
    ).run()
    assert fast.metadata["engine"] == "compiled"
    assert slow.metadata["engine"] == "python"
    assert (
        "controller PythonOnly (quad_python) offers no compiled kernel"
        in (slow.metadata["engine_reason"])
    )
    assert fast.status is slow.status
    for name in ("time", "states", "task", "input_commanded", "input_applied", "saturated"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    assert fast.extras.keys() == slow.extras.keys()
    for key in fast.extras:
        np.testing.assert_array_equal(fast.extras[key], slow.extras[key], err_msg=key)
