"""The native vector environment: N worlds in one compiled call equal N single environments.

World ``w`` of ``make_vec(..., num_envs=N)`` reset with seed ``s`` must step exactly
(every observation, reward and flag, to the last bit) as a ``ScenarioEnv`` reset
with ``s + w``, through Gymnasium 1.x next-step autoresets and per-world redraws
of the scenario's randomness; a fixed seed gives the same bytes.
"""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import cooplift.envs  # noqa: E402,F401  (registers the ids)
from conftest import full_only  # noqa: E402
from cooplift.envs.scenario import ScenarioEnv  # noqa: E402
from cooplift.envs.vector import ScenarioVectorEnv  # noqa: E402
from cooplift.errors import ConfigError  # noqa: E402

SHORT = {"sim.t_final": 0.05, "requirements.error_after": 0.0}
KINDS = ("single-arm-line", "paper-b-cooperative", "paper-a-point-to-point")
W = 3


def _actions(space, k: int, scale: float) -> np.ndarray:
    rng = np.random.default_rng(k)
    lo, hi = space.low.astype(float), space.high.astype(float)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return mid + scale * half * rng.uniform(-1.0, 1.0, size=(W, lo.size))


def _lockstep(name: str, residual: bool, steps: int, scale: float, **kw) -> int:
    """Step the vector env and W single envs side by side; the number of episodes ended."""
    opts = dict(scenario=name, residual=residual, overrides=SHORT, **kw)
    venv = gymnasium.make_vec("cooplift/Scenario-v0", num_envs=W, **opts)
    assert isinstance(venv, ScenarioVectorEnv)
    # the single envs on the Python period: an implementation the batch does not share
    py = {**opts, "overrides": {**SHORT, "sim.engine": "python"}}
    singles = [ScenarioEnv(**py) for _ in range(W)]
    obs, _ = venv.reset(seed=11)
    np.testing.assert_array_equal(obs, [e.reset(seed=11 + w)[0] for w, e in enumerate(singles)])
    done = np.zeros(W, dtype=bool)
    ended = 0
    for k in range(steps):
        a = _actions(venv.single_action_space, k, scale)
        o, r, te, tr, info = venv.step(a)
        for w, env in enumerate(singles):
            if done[w]:  # next-step autoreset: the action is ignored
                ow, rw, tew, trw = env.reset()[0], 0.0, False, False
            else:
                ow, rw, tew, trw, iw = env.step(a[w])
            np.testing.assert_array_equal(o[w], ow, err_msg=f"step {k} world {w}")
            assert (r[w], bool(te[w]), bool(tr[w])) == (rw, tew, trw), (k, w)
            if tew or trw:
                assert (info["status"][w], info["verdict"][w]) == (iw["status"], iw["verdict"])
                ended += 1
        done = te | tr
    return ended


@pytest.mark.parametrize("name", full_only(*KINDS, keep=frozenset({"single-arm-line"})))
def test_vector_env_equals_single_envs_through_autoresets(name):
    assert _lockstep(name, residual=False, steps=110, scale=0.2) >= W


@pytest.mark.parametrize("name", full_only(*KINDS, keep=frozenset({"single-arm-line"})))
def test_residual_vector_env_equals_single_envs(name):
    assert _lockstep(name, residual=True, steps=60, scale=0.5) >= W


def test_a_plant_plugin_of_named_records_steps_as_single_envs(monkeypatch):
    """F13: ``make_vec`` of a kernel plant with named records (the spring-balanced arm).

    The native vector env (the batch's post-period ``task`` call with the records
    the plant's kernel names) equals single environments on the Python period.
    """
    from pathlib import Path

    from conftest import make_importable

    plugins = Path(__file__).resolve().parents[2] / "examples" / "plugins"
    make_importable(monkeypatch, plugins)
    toml = str(plugins / "spring_kernel.toml")
    venv = gymnasium.make_vec("cooplift/Scenario-v0", num_envs=W, scenario=toml, overrides=SHORT)
    assert venv.metadata["cooplift_vector"] == "native (compiled batch)"
    venv.close()
    assert _lockstep(toml, residual=False, steps=60, scale=0.2) >= W
    assert _lockstep(toml, residual=True, steps=60, scale=0.5) >= W


def test_a_fixed_seed_gives_the_same_bytes():
    def run() -> bytes:
        venv = gymnasium.make_vec(
            "cooplift/Scenario-v0", num_envs=W, scenario="single-arm-line", overrides=SHORT
        )
        out = [venv.reset(seed=3)[0].tobytes()]
        for k in range(70):
            o, r, te, tr, _ = venv.step(_actions(venv.single_action_space, k, 0.3))
            out += [o.tobytes(), r.tobytes(), te.tobytes(), tr.tobytes()]
        return b"".join(out)

    assert run() == run()


def test_autoreset_is_next_step_and_redraws_the_world():
    venv = ScenarioVectorEnv(2, "single-arm-line", overrides=SHORT)
    assert venv.metadata["autoreset_mode"] is gymnasium.vector.AutoresetMode.NEXT_STEP
    venv.reset(seed=0)
    seeds0 = list(venv.worlds.seeds)
    rest = np.tile(0.5 * (venv.worlds.lo + venv.worlds.hi), (2, 1))
    for _ in range(venv.worlds.N - 1):
        _, _, te, tr, _ = venv.step(rest)
        assert not (te.any() or tr.any())
    _, _, te, tr, info = venv.step(rest)
    assert tr.all() and not te.any() and list(info["verdict"]) == ["reached t_final"] * 2
    _, r, te, tr, _ = venv.step(np.full_like(rest, np.nan))  # ignored: the worlds reset
    assert not (te.any() or tr.any()) and np.all(r == 0.0)
    assert np.all(venv.worlds.i == 0) and venv.worlds.seeds != seeds0


def test_float32_spaces_and_observations():
    venv = ScenarioVectorEnv(2, "single-arm-line", overrides=SHORT, dtype="float32")
    assert venv.single_action_space.dtype == np.float32
    assert venv.observation_space.shape == (2, venv.single_observation_space.shape[0])
    obs, _ = venv.reset(seed=1)
    assert obs.dtype == np.float32
    obs, *_ = venv.step(venv.action_space.sample())
    assert obs.dtype == np.float32 and venv.observation_space.contains(obs)


def test_reset_without_randomize_restores_the_first_episode():
    venv = ScenarioVectorEnv(2, "single-arm-line", overrides=SHORT, randomize=False, residual=True)
    first = venv.reset(seed=0)[0]
    a = np.zeros((2, venv.single_action_space.shape[0]))
    run1 = [venv.step(a)[0] for _ in range(10)]
    again = venv.reset()[0]
    run2 = [venv.step(a)[0] for _ in range(10)]
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(run1, run2)


#: The child of the hostile-value test: 2 GiB of address space, ``prepare`` a tripwire.
HOSTILE = r"""
import json, resource, sys
resource.setrlimit(resource.RLIMIT_AS, (2 * 2**30, 2 * 2**30))
import gymnasium
import cooplift.envs  # noqa: F401 (registers the ids)
from cooplift.envs.vector import ScenarioVectorEnv
from cooplift.errors import ConfigError
from cooplift.scenarios.base import ScenarioBase

class Started(BaseException):
    pass

def tripwire(self, *args, **kwargs):
    raise Started

ScenarioBase.prepare = tripwire
out = []
for value in (1e12, 1e-12, 0, -1):
    for make in (lambda v: gymnasium.make_vec("cooplift/Scenario-v0", num_envs=v),
                 lambda v: ScenarioVectorEnv(v)):
        try:
            make(value)
            out.append("accepted")
        except ConfigError as err:
            out.append(str(err))
        except Started:
            out.append("prepared")
print(json.dumps(out))
"""


def test_a_hostile_num_envs_is_refused_in_one_line_before_anything_is_prepared():
    """F16: ``num_envs`` of 1e12, 1e-12, 0 and -1 (the budget rows' hostile values)."""
    import json
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", HOSTILE], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(got) == 8
    for line in got:
        assert line.startswith("num_envs: ") and "\n" not in line, got
    assert "would step 1e12 worlds in one batch; at most 100,000" in got[0], got
    assert got[0] == got[1]


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"dtype": "int8"}, "dtype"),
        ({"error_scale": -1.0}, "error_scale"),
    ],
)
def test_bad_options_are_refused_in_one_line(kw, field):
    opts = {"num_envs": 2, "scenario": "single-arm-line", "overrides": SHORT, **kw}
    with pytest.raises(ConfigError, match=rf"^{field}: ") as err:
        ScenarioVectorEnv(**opts)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("serial", [True, False], ids=["calling-thread", "thread-team"])
@pytest.mark.parametrize(
    ("name", "residual"), [("single-arm-line", True), ("paper-a-point-to-point", False)]
)
def test_autoreset_worlds_equal_fresh_resets(monkeypatch, name, residual, serial):
    """A world autoreset (a snapshot restored, or rebuilt after a request) is the world
    of a fresh reset: observation, task error and every state array, byte for byte;
    worlds ending at different steps, reset in the calling thread or on the team."""
    import cooplift.envs.worlds as worlds

    if not serial:
        monkeypatch.setattr(worlds, "SERIAL_RESETS", 0)
    opts = dict(overrides=SHORT, randomize=False, residual=residual)
    venv = ScenarioVectorEnv(W, name, **opts)
    fresh_obs, fresh_info = ScenarioVectorEnv(W, name, **opts).reset(seed=0)
    fresh = ScenarioVectorEnv(W, name, **opts)
    fresh.reset(seed=0)
    all_ = np.ones(W, dtype=bool)
    want = fresh.worlds.batch.save(all_)
    venv.reset(seed=0)
    rest = np.zeros((W, venv.single_action_space.shape[0]))
    if not residual:
        rest[:] = 0.5 * (venv.worlds.lo + venv.worlds.hi)
    resets = 0
    done = np.zeros(W, dtype=bool)
    for k in range(2 * venv.worlds.N + 3):
        a = rest.copy()
        a[k % W] = np.nan if k in (3, 7, 8) else a[k % W]  # worlds end at different steps
        o, _, te, tr, info = venv.step(a)
        got = venv.worlds.batch.save(done)
        for w in np.flatnonzero(done):
            resets += 1
            assert o[w].tobytes() == fresh_obs[w].tobytes(), (k, w)
            assert info["task_error_m"][w] == fresh_info["task_error_m"][w], (k, w)
            x, arrays = got[w]
            x0, arrays0 = want[w]
            assert x.tobytes() == x0.tobytes(), (k, w)
            assert [b.tobytes() for b in arrays] == [b.tobytes() for b in arrays0], (k, w)
        assert not (done & (te | tr)).any()
        done = te | tr
    assert resets >= 2 * W
