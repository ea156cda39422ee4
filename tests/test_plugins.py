"""A user's own controller is first-class: plugins, engine choice, workers, sweeps.

The example plugin (examples/plugins/pd_gravity.py) is a PD-plus-gravity arm
controller in two forms: a plain Python class and a kernel.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from cooplift.capacity import scenario_capacity
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, plugin_modules, with_overrides
from cooplift.scenarios.single_arm import Scenario as SingleArm

ROOT = Path(__file__).resolve().parent.parent
PLUGINS = ROOT / "examples" / "plugins"
PY_TOML = PLUGINS / "pd_python.toml"
KERNEL_TOML = PLUGINS / "pd_kernel.toml"


@pytest.fixture
def plugin_path(monkeypatch):
    """The example folder importable here and in every worker process."""
    monkeypatch.syspath_prepend(str(PLUGINS))
    old = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", str(PLUGINS) + (os.pathsep + old if old else ""))
    return PLUGINS


def cli(*args: str, env_extra: dict | None = None, timeout: float = 600):
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(PLUGINS), **(env_extra or {})}
    return subprocess.run(
        [sys.executable, "-m", "cooplift", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        cwd=ROOT,
    )


# ------------------------------------------------- a scenario subclass (Python API)
class PDScenario(SingleArm):
    """A user's scenario class: the built-in single arm with a PD-plus-gravity controller."""

    def prepare(self):
        from pd_gravity import PDGravity

        prep = super().prepare()
        prep.controller = PDGravity(prep.trajectory.arm, [900.0, 600.0, 150.0], [90.0, 60.0, 15.0])
        prep.metadata["controller"] = "pd-gravity (subclass)"
        return prep


def test_workers_rebuild_the_users_scenario_class_not_the_builtin(plugin_path):
    base = load_scenario("single-arm-line")
    sc = PDScenario.model_validate(base.model_dump(mode="json"))
    sc = with_overrides(sc, {"sim.t_final": 2.0})
    assert type(sc) is PDScenario  # with_overrides keeps the user's class
    kw = dict(start=0.0, step=4.0, tol=0.25, max_mass=40.0)
    one = scenario_capacity(sc, workers=1, **kw)
    two = scenario_capacity(sc, workers=2, **kw)
    builtin = scenario_capacity(with_overrides(base, {"sim.t_final": 2.0}), workers=1, **kw)
    assert two.capacity_kg == one.capacity_kg
    assert one.capacity_kg != builtin.capacity_kg  # the PD law really is another controller


# ------------------------------------------------------------ the plugin files
def test_validate_lists_plugin_modules_without_importing_them():
    doc = {"kind": "single_arm", "controller": {"type": "pd_gravity:python_controller"}}
    assert plugin_modules(doc) == [
        ("controller.type", "pd_gravity:python_controller", "pd_gravity")
    ]
    # no PYTHONPATH: an import would fail, yet validate succeeds and names the module
    r = cli("validate", str(PY_TOML), env_extra={"PYTHONPATH": ""})
    assert r.returncode == 0, r.stderr
    assert "imports: pd_gravity (from controller.type = 'pd_gravity:python_controller')" in r.stdout
    assert "not imported" in r.stdout
    r = cli("validate", str(PY_TOML), "--import-plugins")
    assert r.returncode == 0, r.stderr
    r = cli("validate", str(PY_TOML), "--import-plugins", env_extra={"PYTHONPATH": ""})
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "controller.type" in r.stderr
    assert "PYTHONPATH" in r.stderr


def test_python_plugin_runs_on_auto_and_compiled_is_refused_in_one_line(tmp_path):
    r = cli("run", str(PY_TOML), "--out", str(tmp_path / "auto"))
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "auto" / "metrics.json").read_text())["metadata"]
    assert meta["engine"] == "python"
    assert "PDGravity" in meta["engine_reason"] and "no compiled kernel" in meta["engine_reason"]
    assert meta["controller"] == "pd_gravity:python_controller"
    r = cli("run", str(PY_TOML), "--set", 'sim.engine="compiled"', "--out", str(tmp_path / "c"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cooplift: error: sim.engine:")
    assert "controller PDGravity (pd_gravity)" in lines[0]
    assert not (tmp_path / "c").exists()


def test_kernel_plugin_runs_compiled_and_equals_its_python_loop(plugin_path):
    sc = with_overrides(load_scenario(KERNEL_TOML), {"sim.t_final": 1.0})
    fast = sc.run()
    assert fast.metadata["engine"] == "compiled", fast.metadata
    slow = with_overrides(sc, {"sim.engine": "python"}).run()
    assert slow.metadata["engine"] == "python"
    for name in ("states", "input_commanded", "input_applied", "task", "reference_position"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    # and it is the same law as the plain Python form
    py = with_overrides(load_scenario(PY_TOML), {"sim.t_final": 1.0}).run()
    np.testing.assert_allclose(py.states, fast.states, rtol=0, atol=1e-9)


def test_kernel_plugin_loop_is_loaded_from_the_disk_cache_in_a_new_process(tmp_path):
    code = (
        "import sys\n"
        "from cooplift.scenarios import load_scenario, with_overrides\n"
        f"sc = with_overrides(load_scenario({str(KERNEL_TOML)!r}), {{'sim.t_final': 0.01}})\n"
        "res = sc.run()\n"
        "assert res.metadata['engine'] == 'compiled'\n"
        "mod = next(m for n, m in sys.modules.items() if n.startswith('cooplift_loop_'))\n"
        "st = mod.loop.stats\n"
        "print(sum(st.cache_hits.values()), sum(st.cache_misses.values()))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(PLUGINS), "COOPLIFT_CACHE_DIR": str(tmp_path)}
    runs = [
        subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            env=env,
            timeout=600,
            check=True,
        ).stdout.split()
        for _ in range(2)
    ]
    assert runs[0] == ["0", "1"]  # compiled once into the cache folder ...
    assert runs[1] == ["1", "0"]  # ... and loaded from it by the next process
    assert list((tmp_path / "loops").glob("cooplift_loop_*.py"))


def test_plugin_parameters_are_validated_by_the_factory_model(plugin_path):
    sc = with_overrides(load_scenario(PY_TOML), {"controller.params.kp": [1.0, 2.0]})
    with pytest.raises(
        ConfigError, match=r"^controller\.params\.kp: expected a list of at least 3"
    ):
        sc.run()
    sc = with_overrides(load_scenario(PY_TOML), {"controller.params.gain": 3.0})
    with pytest.raises(ConfigError, match=r"^controller\.params\.gain:"):
        sc.run()
    with pytest.raises(ConfigError, match=r"^controller\.type: expected 'sdre' or"):
        with_overrides(load_scenario(PY_TOML), {"controller.type": "pd gravity"})
    with pytest.raises(ConfigError, match=r"^controller\.type: expected a name defined in"):
        with_overrides(load_scenario(PY_TOML), {"controller.type": "pd_gravity:nothing"}).run()
    with pytest.raises(ConfigError, match=r"^controller(\.params)?:"):
        with_overrides(load_scenario("single-arm-line"), {"controller.params.kp": [1.0]})


def test_a_short_name_from_an_entry_point_group(plugin_path, tmp_path, monkeypatch):
    dist = tmp_path / "pd_gravity_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: pd-gravity-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[cooplift.controllers]\npd-gravity = pd_gravity:python_controller\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    sc = with_overrides(
        load_scenario(PY_TOML), {"controller.type": "pd-gravity", "sim.t_final": 0.2}
    )
    assert plugin_modules(sc.model_dump(mode="json")) == [
        ("controller.type", "pd-gravity", "pd_gravity")
    ]
    res = sc.run()
    assert res.status.ok and res.metadata["controller"] == "pd-gravity"
    assert type(sc.prepare().controller).__name__ == "PDGravity"


def test_dlcc_of_the_plugin_scenario_is_the_same_with_one_and_two_workers(tmp_path):
    found = {}
    for w in ("1", "2"):
        r = cli(
            "dlcc",
            str(KERNEL_TOML),
            "--workers",
            w,
            "--step",
            "4",
            "--tol",
            "0.25",
            "--set",
            "sim.t_final=2.0",
            "--no-plots",
            "--quiet",
            "--out",
            str(tmp_path / w),
        )
        assert r.returncode == 0, r.stderr
        doc = json.loads((tmp_path / w / "dlcc.json").read_text())
        (cap,) = [v for k, v in _walk(doc) if k == "capacity_kg"]
        (ctrl,) = doc.keys()
        found[w] = cap, ctrl
    # a batch of two evaluates other masses than one at a time: the same capacity to
    # within the bisection tolerance (here, identical); the built-in SDRE gives ~11 kg
    (c1, n1), (c2, n2) = found["1"], found["2"]
    assert n1 == n2 == "pd_gravity:kernel_controller"
    assert c1 > 0 and abs(c1 - c2) <= 0.25


def _walk(doc):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield k, v
            yield from _walk(v)
    elif isinstance(doc, list):
        for v in doc:
            yield from _walk(v)


def test_a_sweep_over_the_plugin_scenario_stores_its_controller(
    plugin_path, plugin_sweep, tmp_path
):
    from cooplift.sweeps import ProcessExecutor

    rows = plugin_sweep(
        PY_TOML,
        ProcessExecutor(2),
        tmp_path,
        "pd-sweep",
        t_final=0.5,
        masses=[1.0, 4.0],
        columns="controller, status",
    )
    assert rows == [("pd_gravity:python_controller", "completed")] * 2


def test_the_example_controller_passes_the_conformance_check_and_holds_a_pose(plugin_path):
    from pd_gravity import PDGravity, pd_gravity_update

    from cooplift.plugins import KernelController
    from cooplift.protocols import Reference
    from cooplift.sim import check_components

    prep = load_scenario(PY_TOML).prepare()
    arm, plant = prep.trajectory.arm, prep.plant
    q = prep.x0[:3]
    x = np.concatenate([q, np.zeros(3)])
    rest = Reference(q.copy(), np.zeros(3), np.zeros(3))
    gains = {"arm": arm.kernel_params, "kp": np.full(3, 9.0), "kd": np.ones(3)}
    kernel = KernelController(pd_gravity_update, 3, params=gains, state={"g": np.zeros(3)})
    for ctrl in (PDGravity(arm, [9.0] * 3, [1.0] * 3), kernel):
        check_components(plant, ctrl, prep.trajectory, x)
        u = ctrl.update(0.0, x, rest)
        np.testing.assert_allclose(u, arm.gravity(q), rtol=1e-14)  # on the pose: u = G(q)
        xdot = plant.derivative(0.0, x, u, np.zeros(3))
        np.testing.assert_allclose(xdot, 0.0, atol=1e-12)  # so the arm stays at rest


class _BrokenKernel:
    """A controller whose kernel cannot be compiled with its records (a user's bug)."""

    def update(self, t, state, reference):
        return np.zeros(3)

    def compiled(self):
        from cooplift.protocols import KernelSpec

        return KernelSpec(
            "controller", {"update": f"{__name__}:_bad_update"}, params=(np.zeros(3),)
        )


def _bad_update(t, x, q_r, qd_r, qdd_r, u, diag, p):  # not jitted: numba cannot call it
    return 0


class _RaisingCompiled(_BrokenKernel):
    def compiled(self):
        raise RuntimeError("forgot to build the record")


@pytest.mark.parametrize(
    ("ctrl", "match"),
    [
        (_BrokenKernel(), r"^sim\.engine: expected kernels that compile together \(.*_bad_update"),
        (_RaisingCompiled(), r"^sim\.engine: expected a controller whose compiled\(\) works"),
    ],
    ids=["kernel-does-not-compile", "compiled-raises"],
)
def test_a_broken_user_kernel_is_one_line_naming_it(ctrl, match):
    from cooplift.sim.compiled.compose import kernel_plan, run_composed

    prep = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.01}).prepare()
    prep.controller = ctrl
    with pytest.raises(ConfigError, match=match):
        plan, _ = kernel_plan(prep)
        run_composed(prep, plan)


def test_dask_worker_processes_run_the_plugin_controller(plugin_path, plugin_sweep, tmp_path):
    """A real LocalCluster of worker processes imports the plugin by name and runs it."""
    from cooplift.sweeps import DaskExecutor

    dask = DaskExecutor(None, workers=2, processes=True)
    rows = plugin_sweep(
        KERNEL_TOML,
        dask,
        tmp_path,
        "pd-dask",
        t_final=0.2,
        masses=[1.0, 2.0],
        columns="controller, status, metrics",
    )
    assert [r[:2] for r in rows] == [("pd_gravity:kernel_controller", "completed")] * 2


# --------------------------------------------------------------- the registry of built-ins
def test_builtin_controllers_are_registered_like_their_sections_name_them():
    from cooplift.plugins import registered_builtins
    from cooplift.scenarios.dual_arm import DualArmController
    from cooplift.scenarios.single_arm import SingleArmController

    assert registered_builtins("single_arm", "controller") == tuple(
        sorted(SingleArmController.builtins)
    )
    assert registered_builtins("dual_arm", "controller") == tuple(
        sorted(DualArmController.builtins)
    )


def test_build_takes_the_registered_builtin_before_a_plugin_and_refuses_a_second_one():
    from cooplift.plugins import BuildContext, build, builtin_factory, register_builtin

    ctx = BuildContext("test_kind", None, None, None, 0.01, 0)
    built = []

    @register_builtin("test_kind", "controller", "mine")
    def factory(context, section):
        built.append((context, section))
        return "built"

    assert builtin_factory("test_kind", "controller", "mine") is factory
    assert build("mine", "controller", "controller.type", ctx, {}, "section") == "built"
    assert built == [(ctx, "section")]
    with pytest.raises(ValueError, match="registered twice"):
        register_builtin("test_kind", "controller", "mine")(factory)
    with pytest.raises(ConfigError, match="controller.type"):  # not a built-in: a plugin name
        build("not-registered", "controller", "controller.type", ctx, {}, None)


@njit(cache=True)
def _half_update(t, x, q_r, qd_r, qdd_r, u, diag, kp):
    u[0] = kp[0] * (q_r[0] - x[0])  # u[1], u[2] never written: a user's bug
    return 0


@njit(cache=True)
def _asking_update(t, x, q_r, qd_r, qdd_r, u, diag, kp):
    return 1  # asks on every call, whatever on_request does


def test_a_kernel_controller_cannot_pass_unwritten_memory_or_ask_for_ever():
    from cooplift.errors import CoopliftError
    from cooplift.plugins import KernelController
    from cooplift.protocols import MAX_REQUESTS_PER_STEP, Reference

    x, ref = np.zeros(6), Reference(np.full(3, 0.5), np.zeros(3), np.zeros(3))
    u = KernelController(_half_update, 3, params={"kp": np.ones(1)}).update(0.0, x, ref)
    assert u[0] == 0.5 and np.isnan(u[1:]).all()  # NaN, which the loops record as non-finite
    served = []
    asking = KernelController(
        _asking_update, 3, params={"kp": np.ones(1)}, on_request=lambda c, t: served.append(c)
    )
    with pytest.raises(
        CoopliftError, match=f"still returned request 1 after {MAX_REQUESTS_PER_STEP}"
    ):
        asking.update(0.0, x, ref)
    assert served == [1] * MAX_REQUESTS_PER_STEP


def test_an_unwritten_command_entry_is_the_same_failure_on_both_engines():
    from cooplift.plugins import KernelController
    from cooplift.sim.compiled.compose import kernel_plan, run_composed

    def prep():
        sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.05})
        p = sc._prepared()
        p.controller = KernelController(_half_update, 3, params={"kp": np.ones(1)})
        return p

    fast_prep = prep()
    plan, why = kernel_plan(fast_prep)
    assert plan is not None, why
    fast, slow = run_composed(fast_prep, plan), prep().run()
    for res in (fast, slow):  # not "completed" with a 0 (compiled) or stale (Python) torque
        assert res.status.value != "completed", res.status
        assert res.status_time == 0.0 and "non-finite" in res.message, res.message
    assert fast.status == slow.status and fast.message == slow.message
