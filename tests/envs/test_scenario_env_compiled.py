"""ScenarioEnv on the compiled period equals ScenarioEnv on the Python period, step for step.

The single environment steps the one world of ``EnvWorlds`` (the composed loop the
vector environment runs) whenever the scenario's components offer kernels;
``sim.engine = "python"`` keeps the Python period of :mod:`cooplift.sim.period`.
Both must give the same observations, rewards, flags and info to the last bit,
through terminations (divergence, verdicts, ground contact) and resets.
"""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import cooplift.envs  # noqa: E402,F401  (registers the ids)
from cooplift.envs.scenario import ScenarioEnv  # noqa: E402
from cooplift.envs.worlds import RequestLoopError  # noqa: E402
from cooplift.errors import ConfigError  # noqa: E402
from cooplift.protocols import MAX_REQUESTS_PER_STEP  # noqa: E402

pytestmark = pytest.mark.filterwarnings(
    "ignore:.*(symmetric and normalized|Box observation space).*:UserWarning"
)
SHORT = {"sim.t_final": 0.08, "requirements.error_after": 0.0}
KEYS = ("t", "status", "verdict", "task_error_m", "scenario_seed")


def _pair(name: str, **kw):
    over = {**SHORT, **kw.pop("overrides", {})}
    fast = ScenarioEnv(name, overrides=over, **kw)
    slow = ScenarioEnv(name, overrides={**over, "sim.engine": "python"}, **kw)
    assert fast.engine == "compiled", fast.engine_reason
    assert slow.engine == "python"
    return fast, slow


def _same_info(a: dict, b: dict, where: str) -> None:
    for key in KEYS:
        assert a[key] == b[key], (where, key, a[key], b[key])
    np.testing.assert_array_equal(a["input_applied"], b["input_applied"], err_msg=where)
    assert ("failure" in a) == ("failure" in b), where


def _lockstep(fast, slow, steps: int, scale: float, seed: int) -> list[str]:
    """Step both with the same random actions; the statuses of the episodes that ended."""
    rng = np.random.default_rng(seed)
    lo, hi = fast.action_space.low.astype(float), fast.action_space.high.astype(float)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    o1, i1 = fast.reset(seed=seed)
    o2, i2 = slow.reset(seed=seed)
    assert o1.tobytes() == o2.tobytes()
    _same_info(i1, i2, "reset")
    ended = []
    for k in range(steps):
        a = mid + scale * half * rng.uniform(-1.0, 1.0, size=lo.size)
        r1 = fast.step(a)
        r2 = slow.step(a)
        where = f"step {k}"
        assert r1[0].tobytes() == r2[0].tobytes(), where
        assert r1[1:4] == r2[1:4], (where, r1[1:4], r2[1:4])
        _same_info(r1[4], r2[4], where)
        if r1[2] or r1[3]:
            ended.append(r1[4]["status"] + ": " + r1[4]["verdict"])
            o1, i1 = fast.reset()
            o2, i2 = slow.reset()
            assert o1.tobytes() == o2.tobytes(), where
            _same_info(i1, i2, where)
    return ended


@pytest.mark.parametrize("residual", [False, True], ids=["input", "residual"])
@pytest.mark.parametrize(
    "name", ["single-arm-line", "paper-b-cooperative", "paper-a-point-to-point"]
)
def test_the_compiled_period_is_the_python_period_step_for_step(name, residual):
    fast, slow = _pair(name, residual=residual)
    ended = _lockstep(fast, slow, 200, 0.6 if residual else 0.3, seed=5)
    assert len(ended) >= 2  # episodes ended (truncation or failure) and reset, redrawn


def test_terminations_agree_divergence_and_verdicts():
    # full torque: the arm spins up and leaves the state bound (status diverged)
    fast, slow = _pair(
        "single-arm-line",
        requirements=False,
        overrides={"sim.t_final": 1.0, "sim.state_bound": 3.0},
    )
    ended = _lockstep(fast, slow, 400, 1.0, seed=1)
    assert any(e.startswith("diverged") for e in ended), ended
    # no rotors: the team falls to the ground; the error bound fails on the way
    fast, slow = _pair("paper-a-point-to-point", overrides={"sim.t_final": 3.0})
    ended = _lockstep(fast, slow, 300, 1.0, seed=2)
    assert ended, ended


def test_reset_without_randomize_restores_the_first_episode():
    fast, slow = _pair("paper-b-cooperative", residual=True, randomize=False)
    _lockstep(fast, slow, 40, 0.5, seed=3)
    first = fast.reset()[0]
    again = fast.reset()[0]
    assert first.tobytes() == again.tobytes()
    assert fast.scenario.seed == slow.scenario.seed


def test_a_non_finite_action_ends_the_episode_as_on_the_python_period():
    fast, slow = _pair("single-arm-line")
    fast.reset(seed=0)
    slow.reset(seed=0)
    bad = np.full(3, np.nan)
    r1, r2 = fast.step(bad), slow.step(bad)
    assert r1[0].tobytes() == r2[0].tobytes() and r1[1:4] == r2[1:4]
    _same_info(r1[4], r2[4], "nan")
    with pytest.raises(ConfigError, match="reset"):
        fast.step(bad)


def test_sim_engine_compiled_refuses_a_scenario_without_kernels():
    with pytest.raises(ConfigError, match=r"^sim.engine: "):
        ScenarioEnv("cable-point-3", overrides={"sim.t_final": 0.05, "sim.engine": "compiled"})
    env = ScenarioEnv("cable-point-3", overrides={"sim.t_final": 0.05})
    assert env.engine == "python" and env.engine_reason


def test_a_kernel_raise_ends_that_world_only(monkeypatch):
    """A world whose kernel raised gets component_error; the others step on unchanged."""
    from cooplift.envs.vector import ScenarioVectorEnv

    venv = ScenarioVectorEnv(3, "single-arm-line", overrides=SHORT, randomize=False)
    ref = ScenarioVectorEnv(3, "single-arm-line", overrides=SHORT, randomize=False)
    venv.reset(seed=0)
    ref.reset(seed=0)
    a = np.tile(0.5 * (venv.worlds.lo + venv.worlds.hi), (3, 1))
    venv.step(a)
    ref.step(a)
    b = venv.worlds.batch
    real = b.call

    def raising(active, i0, i1, r0, post):  # world 1's kernel raises; 0 and 2 finish
        keep = active.copy()
        keep[1] = False
        real(keep, i0, i1, r0, post)
        b.X[1] += 1.0  # a half-done period: the world must be left at its state before
        raise ValueError("a kernel's raise")

    monkeypatch.setattr(b, "call", raising)
    monkeypatch.setattr(b, "call_bound", lambda: raising(*b.bound_args))  # the step's own call
    x1 = b.X[1].copy()
    obs, r, te, _, info = venv.step(a)
    o2, r2, *_ = ref.step(a)
    assert list(te) == [False, True, False]
    assert info["status"][1] == "component_error" and "raised ValueError" in info["verdict"][1]
    np.testing.assert_array_equal(b.X[1], x1)
    for w in (0, 2):
        assert obs[w].tobytes() == o2[w].tobytes() and r[w] == r2[w]


def test_endless_requests_end_the_world_with_a_typed_failure(monkeypatch):
    """A controller that asks for a request every time is stopped after MAX_REQUESTS_PER_STEP."""
    from cooplift.sim.compiled.codes import RUN_NEED_SOLVE

    env = ScenarioEnv("single-arm-line", residual=True, overrides=SHORT, randomize=False)
    env.reset(seed=0)
    b = env._wd.batch
    calls = []

    def asks(active, i0, i1, r0, post):
        calls.append(1)
        b.codes[:] = RUN_NEED_SOLVE
        b.reqs[:] = 1

    monkeypatch.setattr(b, "call", asks)
    monkeypatch.setattr(b, "call_bound", lambda: asks(*b.bound_args))
    # the step's first call: the bound entry point of the single world's step
    monkeypatch.setattr(env._wd, "_run_one", (lambda *_: asks(*b.bound_args), ()))
    monkeypatch.setattr(b, "serve", lambda w, t: None)
    _, reward, term, trunc, info = env.step(np.zeros(3))
    assert term and not trunc and reward < 0
    assert len(calls) == MAX_REQUESTS_PER_STEP + 1
    assert info["status"] == "controller_error" and info["failure"]["role"] == "controller"
    assert info["failure"]["error"].startswith(RequestLoopError.__name__)


def test_the_checks_kernel_equals_numpy_task_errors_and_rewards_bit_for_bit():
    """``Checks`` (the one definition both periods use) against the NumPy formulas.

    The task error and the reward are NumPy's pairwise sums, so they must be
    bit-equal to :func:`task_errors` and :func:`rewards`; the flags follow the
    order error_limit, envelope, ground, group, each checked by hand here.
    """
    from types import SimpleNamespace

    from cooplift.envs import _post_kernels as post
    from cooplift.envs.worlds import Checks, rewards, task_errors
    from cooplift.sim.compiled.codes import RUN_CHUNK

    rng = np.random.default_rng(3)
    W, ny, m = 7, 9, 12  # ny > 8 and m > 8: NumPy's blocked pairwise sums
    plant = SimpleNamespace(
        input_names=[f"u{j}" for j in range(m)],
        task_names=[f"y{j}" if j != 2 else "z [m]" for j in range(ny)],
        task_groups={"a": slice(0, 4), "b": slice(4, 9)},
    )
    req = SimpleNamespace(
        ground_z=0.0,
        ground_tolerance=0.01,
        actuator_envelope=True,
        error_after=0.0,
        error_bound=0.5,
    )
    y, task = rng.normal(size=(W, ny)) * 0.1, rng.normal(size=(W, ny)) * 0.1
    y[:, 2] = 1.0
    ua, uc = rng.normal(size=(W, m)), rng.normal(size=(W, m))
    lo, hi = np.full((W, m), -10.0), np.full((W, m), 10.0)
    u_scale = rng.uniform(0.5, 2.0, size=m)
    y[1, 0] += 5.0  # over error_limit (and group a)
    uc[2, 3] = 11.0  # outside the envelope
    y[3, 2] = -0.5  # below the ground
    y[4, 5] += 0.9  # group b above E_max
    task[:, 2] = y[:, 2]  # the ground is the only check z fails
    c = Checks(
        plant,
        req,
        dt=0.002,
        u_scale=u_scale,
        error_scale=0.01,
        effort_weight=1e-3,
        error_limit=2.0,
        task_nan=False,
        y=y,
        task=task,
        ua=ua,
        uc=uc,
        lo=lo,
        hi=hi,
    )
    i = np.zeros(W, dtype=np.int64)
    todo = np.ones(W, dtype=np.bool_)
    todo[6] = False
    bad = c.run(todo, np.full(W, RUN_CHUNK, dtype=np.int64), i)
    err = task_errors(y, task)
    assert c.err.tobytes() == err.tobytes()
    assert c.reward.tobytes() == rewards(err, ua, u_scale, 0.01, 1e-3, 0.002).tobytes()
    want = [post.OK, post.OVER_LIMIT, post.ENVELOPE, post.GROUND, post.GROUP, post.OK]
    for w in range(len(want)):
        group = max(
            float(np.sqrt(np.sum((y[w, s] - task[w, s]) ** 2))) for s in (slice(0, 4), slice(4, 9))
        )
        assert (err[w] > 2.0) == (w == 1) and (group > 0.5) == (w in (1, 4)), w
    assert list(c.flag[:6]) == want and c.flag[6] == post.STOPPED and bad == 5
    assert list(i) == [1, 1, 1, 1, 1, 1, 0]
    assert c.verdict(1, 1)[1] == f"task error {err[1]:.4g} m above error_limit"
    assert c.verdict(2, 1)[1].startswith("verdict fail: commanded u3 outside")
    stop, _ = c.verdict(3, 1)
    assert stop is not None and stop.status.value == "ground_contact"
    assert c.verdict(4, 1)[1].startswith("verdict fail: task error of b ")


def test_returned_arrays_are_the_callers_own():
    """The observation and ``info["input_applied"]`` of a step are fresh arrays: later
    steps (which overwrite the compiled world's buffers) leave them unchanged."""
    env = ScenarioEnv("single-arm-line", overrides=SHORT, randomize=False)
    assert env.engine == "compiled"
    wd = env._wd
    rng = np.random.default_rng(0)
    lo, hi = env.action_space.low.astype(float), env.action_space.high.astype(float)
    obs, info = env.reset(seed=0)
    kept = [(obs, obs.copy(), info["input_applied"], info["input_applied"].copy())]
    for _ in range(5):
        obs, _, term, trunc, info = env.step(rng.uniform(lo, hi))
        assert not (term or trunc)
        kept.append((obs, obs.copy(), info["input_applied"], info["input_applied"].copy()))
    inner = (wd.obs_one, wd.applied_one, wd.X, wd.act, wd.batch.scratch["qr"])
    for obs, obs0, u, u0 in kept:
        assert obs.tobytes() == obs0.tobytes() and u.tobytes() == u0.tobytes()
        for buf in inner:
            assert not np.shares_memory(obs, buf) and not np.shares_memory(u, buf)
    assert kept[-1][0].tobytes() != kept[-2][0].tobytes()  # the steps moved the state
    assert env.x.tobytes() == wd.X[0].tobytes() and not np.shares_memory(env.x, wd.X)


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("normalize", [False, True], ids=["torque", "normalized"])
def test_actions_of_any_form_step_as_their_float64_array(engine, normalize):
    """A list, a float32 or integer array and shape ``(1, m)`` step as the float64 action."""
    over = {**SHORT, "sim.engine": engine} if engine == "python" else SHORT
    v = np.array([1.0, -1.0, 0.0]) if normalize else np.array([1.0, -2.0, 0.0])
    forms = [list(v), v.astype(np.float32), v.astype(np.int64), v[None, :], np.repeat(v, 2)[::2]]

    def make():
        env = ScenarioEnv(
            "single-arm-line", overrides=over, randomize=False, normalize_actions=normalize
        )
        assert env.engine == engine
        env.reset(seed=0)
        return env

    ref = make()
    want = ref.step(v)
    for form in forms:
        got = make().step(form)
        assert got[0].tobytes() == want[0].tobytes() and got[1:4] == want[1:4], form
        assert got[4]["input_applied"].tobytes() == want[4]["input_applied"].tobytes()
    with pytest.raises(ValueError):
        make().step(np.zeros(4))
