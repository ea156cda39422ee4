"""Plugins beyond controllers: a single-arm plant, trajectory and disturbance from a file.

The example plant (examples/plugins/spring_arm.py) wraps the built-in arm and
adds a preloaded torsional spring through the arm's joint-torque disturbance
input.  Independent checks: with no spring it is the built-in arm bit for bit;
a constant-torque disturbance plugin equals a spring of preload only; every
worker process (capacity search, sweeps, Dask) gives the in-process numbers.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import make_importable
from cooplift.capacity import scenario_capacity
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, plugin_modules, with_overrides

ROOT = Path(__file__).resolve().parent.parent
PLUGINS = ROOT / "examples" / "plugins"
SPRING_TOML = PLUGINS / "spring_arm.toml"
SIGNALS = ("states", "input_commanded", "input_applied", "task", "reference_position")

PARTS = '''
import numpy as np
from pydantic import BaseModel


class Torque(BaseModel):
    torque: list[float]


class ConstantTorque:
    def __init__(self, torque):
        self.torque = np.asarray(torque, float)

    def force(self, t, state):
        return self.torque


def constant_torque(context, params: Torque):
    assert context.disturbance is None  # the built-in "none" it replaces
    return ConstantTorque(params.torque)


class Frozen:
    """The built-in reference held at its value at time ``at`` (rates zero)."""

    def __init__(self, ref, at):
        r = ref(at)
        self._r = type(r)(r.position.copy(), 0 * r.velocity, 0 * r.acceleration)
        self.arm = ref.arm

    def __call__(self, t):
        return self._r


def frozen(context, params):
    return Frozen(context.trajectory, float(params.get("at", 0.0)))


def not_a_plant(context, params):
    return object()
'''


@pytest.fixture
def plugin_path(monkeypatch, tmp_path):
    """The example folder and a module of test parts, importable here and in workers."""
    parts = tmp_path / "parts"
    parts.mkdir()
    (parts / "arm_parts.py").write_text(textwrap.dedent(PARTS))
    make_importable(monkeypatch, PLUGINS, parts)
    return parts


def spring(**over):
    return with_overrides(load_scenario(SPRING_TOML), {"sim.t_final": 1.0, **over})


def run(sc, engine="python"):
    return with_overrides(sc, {"sim.engine": engine}).run()


def test_a_spring_of_zero_is_the_builtin_arm_bit_for_bit(plugin_path):
    zero = {"plant.params": {"preload": [0.0] * 3, "stiffness": [0.0] * 3}}
    plug = run(spring(**zero))
    builtin = run(with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 1.0}))
    for name in SIGNALS:
        np.testing.assert_array_equal(getattr(plug, name), getattr(builtin, name), err_msg=name)
    assert plug.metadata["plant"] == "spring_arm:spring_balanced"
    assert "plant" not in builtin.metadata
    # and the spring really acts: another run, a smaller shoulder torque
    sprung = run(spring())
    assert not np.array_equal(sprung.states, builtin.states)
    assert sprung.input_applied[:, 0].mean() < builtin.input_applied[:, 0].mean() - 15


def test_a_disturbance_plugin_equals_the_same_torque_from_the_plant(plugin_path):
    torque = [25.0, 0.0, 5.0]
    by_plant = run(spring(**{"plant.params.stiffness": [0.0] * 3}))
    by_dist = with_overrides(
        load_scenario("single-arm-line"),
        {
            "sim.t_final": 1.0,
            "disturbance.type": "arm_parts:constant_torque",
            "disturbance.params.torque": torque,
        },
    )
    res = run(by_dist)
    assert res.metadata["disturbance"] == "arm_parts:constant_torque"
    for name in SIGNALS:
        np.testing.assert_array_equal(getattr(res, name), getattr(by_plant, name), err_msg=name)


def test_a_trajectory_plugin_gets_the_builtin_reference_and_replaces_it(plugin_path):
    sc = with_overrides(
        load_scenario("single-arm-line"),
        {"sim.t_final": 0.5, "trajectory.type": "arm_parts:frozen", "trajectory.params.at": 0.0},
    )
    prep = sc.prepare()
    assert type(prep.trajectory).__name__ == "Frozen"
    res = run(sc)
    ref = res.reference_position
    np.testing.assert_array_equal(ref, np.broadcast_to(ref[0], ref.shape))  # held
    assert res.metadata["trajectory"] == "arm_parts:frozen"


def test_the_compiled_engine_refuses_a_plant_without_kernels_in_one_line(plugin_path):
    res = spring().run()  # auto
    assert res.metadata["engine"] == "python"
    assert (
        "plant SpringBalancedArm (spring_arm) offers no compiled kernel"
        in (res.metadata["engine_reason"])
    )
    with pytest.raises(ConfigError, match=r"^sim\.engine: .*plant SpringBalancedArm") as err:
        run(spring(), "compiled")
    assert "\n" not in str(err.value)


def test_bad_plugin_sections_are_one_line_naming_the_field(plugin_path):
    base = load_scenario("single-arm-line")
    cases = [
        ({"plant.type": "spring arm"}, r"^plant\.type: expected 'arm' or 'package\.module"),
        ({"trajectory.type": "x"}, r"^trajectory\.type: expected 'path' or .*cooplift\.traj"),
        ({"plant.params.preload": [1.0]}, r"^plant: expected no \[plant\.params\] for the"),
        ({"disturbance.typo": 1}, r"^disturbance\.typo: expected a known key"),
    ]
    for over, match in cases:
        with pytest.raises(ConfigError, match=match):
            with_overrides(base, over)
    with pytest.raises(ConfigError, match=r"^plant\.params\.stiffness\[1\]: expected a number >="):
        spring(**{"plant.params.stiffness": [1.0, -1.0, 0.0]}).prepare()
    with pytest.raises(ConfigError, match=r"^plant\.type: expected a factory that returns a plant"):
        with_overrides(base, {"plant.type": "arm_parts:not_a_plant"}).prepare()


def test_validate_lists_the_plant_module_without_importing_it():
    doc = load_scenario(SPRING_TOML).model_dump(mode="json")
    assert plugin_modules(doc) == [("plant.type", "spring_arm:spring_balanced", "spring_arm")]
    builtin = load_scenario("single-arm-line").model_dump(mode="json")
    assert plugin_modules(builtin) == []  # built-in names are not plugins
    env = {**os.environ, "PYTHONPATH": ""}  # the module cannot be imported here
    r = subprocess.run(
        [sys.executable, "-m", "cooplift", "validate", str(SPRING_TOML)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    assert "imports: spring_arm (from plant.type = 'spring_arm:spring_balanced')" in r.stdout


def test_dlcc_workers_rebuild_the_plugin_plant(plugin_path):
    sc = spring(**{"sim.t_final": 2.0})
    kw = dict(start=0.0, step=4.0, tol=0.25, max_mass=40.0)
    one = scenario_capacity(sc, workers=1, **kw)
    two = scenario_capacity(sc, workers=2, **kw)
    builtin = scenario_capacity(
        with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 2.0}), workers=1, **kw
    )
    assert two.capacity_kg == one.capacity_kg
    assert one.capacity_kg != builtin.capacity_kg  # the spring carries part of the load


def _expected_rows():
    out = []
    for mass in (1.0, 4.0):
        res = spring(**{"sim.t_final": 0.3, "payload.mass": mass}).run()
        out.append((mass, res.status.value, res.metrics["max_error_m"]))
    return out


def test_sweep_processes_and_dask_workers_run_the_plugin_plant(plugin_path, plugin_sweep, tmp_path):
    from cooplift.sweeps import DaskExecutor, ProcessExecutor

    expected = _expected_rows()
    builtin = load_scenario("single-arm-line")
    other = with_overrides(builtin, {"sim.t_final": 0.3, "payload.mass": 4.0}).run()
    assert other.metrics["max_error_m"] != expected[1][2]  # the rows can tell them apart
    cols = dict(t_final=0.3, masses=[1.0, 4.0], columns="payload_kg, status, max_error_m")
    assert plugin_sweep(SPRING_TOML, ProcessExecutor(2), tmp_path, "proc", **cols) == expected
    dask = DaskExecutor(None, workers=2, processes=True)
    assert plugin_sweep(SPRING_TOML, dask, tmp_path, "dask", **cols) == expected


# ------------------------------------------------------------ dual_arm controllers
DUAL_PARTS = '''
import numpy as np


class DualPD:
    """PD plus each arm's own gravity, state [qL, qR, qdL, qdR] (a user's dual-arm law)."""

    def __init__(self, arms, kp, kd):
        self.arms, self.kp, self.kd = arms, kp, kd
        self.calls = 0

    def update(self, t, state, reference):
        self.calls += 1
        q, qd = state[:6], state[6:]
        g = np.concatenate([self.arms[0].gravity(q[:3]), self.arms[1].gravity(q[3:])])
        return g + self.kp * (reference.position - q) + self.kd * (reference.velocity - qd)


def dual_pd(context, params):
    assert context.kind == "dual_arm"
    return DualPD(context.model.arms, float(params.get("kp", 900.0)), float(params.get("kd", 60.0)))
'''


@pytest.fixture
def dual_parts(monkeypatch, tmp_path):
    parts = tmp_path / "dual_parts"
    parts.mkdir()
    (parts / "python_dual_pd.py").write_text(textwrap.dedent(DUAL_PARTS))
    make_importable(monkeypatch, parts)


def dual(**over):
    return with_overrides(
        load_scenario("paper-b-cooperative"),
        {"sim.t_final": 0.3, "controller.type": "python_dual_pd:dual_pd", **over},
    )


def test_a_dual_arm_plugin_controller_runs_on_the_python_loop(dual_parts):
    sc = dual()
    prep = sc.prepare()
    assert type(prep.controller).__name__ == "DualPD"
    res = sc.run()
    assert (
        res.metadata["engine"] == "python"
        and res.metadata["controller"] == "python_dual_pd:dual_pd"
    )
    assert (
        "controller DualPD (python_dual_pd) offers no compiled kernel"
        in res.metadata["engine_reason"]
    )
    builtin = with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.3}).run()
    assert not np.array_equal(res.input_commanded, builtin.input_commanded)
    with pytest.raises(ConfigError, match=r"^sim\.engine: .*controller DualPD") as err:
        with_overrides(sc, {"sim.engine": "compiled"}).run()
    assert "\n" not in str(err.value)
    assert plugin_modules(sc.model_dump(mode="json")) == [
        ("controller.type", "python_dual_pd:dual_pd", "python_dual_pd")
    ]
    with pytest.raises(ConfigError, match=r"^controller\.type: expected 'robust_sdre' or 'sdre'"):
        dual(**{"controller.type": "pd"})
    with pytest.raises(ConfigError, match=r"^controller: expected no \[controller\.params\]"):
        with_overrides(load_scenario("paper-b-cooperative"), {"controller.params.kp": 1.0})


def test_dlcc_workers_rebuild_the_dual_arm_plugin_controller(dual_parts):
    sc = dual(**{"controller.params.kp": 400.0})
    kw = dict(start=0.0, step=8.0, tol=1.0, max_mass=40.0)
    one = scenario_capacity(sc, workers=1, **kw)
    two = scenario_capacity(sc, workers=2, **kw)
    # a batch of two tries other masses than one at a time: the same capacity within tol
    assert abs(two.capacity_kg - one.capacity_kg) <= kw["tol"]
    # every payload both searches tried has the same margins: the same law ran
    seen = {e.mass_kg: [m.value for m in e.margins] for e in one.evaluations}
    common = [e for e in two.evaluations if e.mass_kg in seen]
    assert common
    for e in common:
        assert [m.value for m in e.margins] == seen[e.mass_kg], e.mass_kg


# ------------------------------------------------------------ quad_team controllers
QUAD_PARTS = '''
import math

import numpy as np


class HoverThrust:
    """Open loop: every rotor at the speed that carries the team and payload (a user's law)."""

    def __init__(self, team):
        mass = sum(q.mass for q in team.quadrotors) + team.payload.mass
        k_t = team.quadrotors[0].thrust_coefficient
        g = team.quadrotors[0].gravity
        w = math.sqrt(mass * g / (4 * len(team.quadrotors) * k_t))
        self.u = np.full(4 * len(team.quadrotors), w)

    def update(self, t, state, reference):
        return self.u.copy()


def hover(context, params):
    assert context.kind == "quad_team" and context.disturbance is not None  # the wind
    return HoverThrust(context.model)
'''


def test_a_quad_team_plugin_controller_runs_in_carry_mode_only(monkeypatch, tmp_path):
    (tmp_path / "quad_parts.py").write_text(textwrap.dedent(QUAD_PARTS))
    monkeypatch.syspath_prepend(str(tmp_path))
    over = {
        "sim.t_final": 0.5,
        "requirements.error_after": 0.0,
        "controller.type": "quad_parts:hover",
    }
    sc = with_overrides(load_scenario("paper-a-spiral"), over)
    res = sc.run()
    assert res.metadata["engine"] == "python" and res.metadata["controller"] == "quad_parts:hover"
    assert res.metadata["policy"] == "plugin"
    assert (
        "controller HoverThrust (quad_parts) offers no compiled kernel"
        in res.metadata["engine_reason"]
    )
    u = res.input_commanded
    np.testing.assert_array_equal(u, np.broadcast_to(u[0], u.shape))  # the plugin's command
    assert u[0, 0] == pytest.approx(sc.prepare().controller.u[0])
    with pytest.raises(ConfigError, match=r"^sim\.engine: .*controller HoverThrust"):
        with_overrides(sc, {"sim.engine": "compiled"}).run()
    with pytest.raises(ConfigError, match=r"^controller: expected a built-in controller in mode"):
        with_overrides(load_scenario("paper-a-grasp"), {"controller.type": "quad_parts:hover"})
    with pytest.raises(ConfigError, match=r"^controller\.type: expected 'rosmc' or 'sdre' or"):
        with_overrides(load_scenario("paper-a-spiral"), {"controller.type": "hover"})
