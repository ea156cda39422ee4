"""Gymnasium environments: check_env per kind, seeded rollouts, the loop's semantics."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import cooplift.envs  # noqa: E402,F401  (registers the ids)
from cooplift.envs.scenario import ScenarioEnv  # noqa: E402
from cooplift.errors import ConfigError  # noqa: E402
from cooplift.scenarios import load_scenario, with_overrides  # noqa: E402

SHORT = {"sim.t_final": 0.1}

# check_env's advice (normalised Box actions, finite observation bounds) is not a failure:
# physical units are the default, normalize_actions=True gives [-1, 1], and the reference part
# of the observation has no bound.
pytestmark = pytest.mark.filterwarnings(
    "ignore:.*(symmetric and normalized|Box observation space).*:UserWarning"
)
KINDS = {
    "single_arm": "single-arm-line",
    "dual_arm (sharing)": "paper-b-cooperative",
    "dual_arm (independent)": "paper-b-independent",
    "quad_team (grasp)": "paper-a-grasp",
    "quad_team (swarm)": "paper-a-point-to-point",
}


@pytest.mark.parametrize("residual", [False, True], ids=["input", "residual"])
@pytest.mark.parametrize("name", sorted(KINDS.values()))
def test_check_env_passes_for_every_kind(name, residual):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("cooplift/Scenario-v0", scenario=name, residual=residual, overrides=SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert info["status"] == "completed"


def test_normalized_actions_map_onto_the_envelope():
    from gymnasium.utils.env_checker import check_env

    env = ScenarioEnv("single-arm-line", normalize_actions=True, overrides=SHORT)
    check_env(env, skip_render_check=True)
    raw = ScenarioEnv("single-arm-line", overrides=SHORT)
    env.reset(seed=3)
    raw.reset(seed=3)
    a = np.array([0.5, -0.25, 1.0])
    lo, hi = raw.action_space.low, raw.action_space.high
    o1 = env.step(a)[0]
    o2 = raw.step(lo + (a + 1.0) / 2.0 * (hi - lo))[0]
    np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-12)


def test_registered_ids_make_their_kind():
    for env_id, kind in (
        ("cooplift/SingleArm-v0", "single_arm"),
        ("cooplift/DualArm-v0", "dual_arm"),
        ("cooplift/QuadTeam-v0", "quad_team"),
        ("cooplift/CableTeam-v0", "cable_team"),
    ):
        env = gymnasium.make(env_id, overrides=SHORT)
        assert env.unwrapped.scenario.kind == kind
    env = gymnasium.make("cooplift/Scenario-v0", scenario="paper-b-cooperative")
    assert env.unwrapped.scenario.name == "paper-b-cooperative"


def rollout(env, seed, policy):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        out.append(obs)
        rewards.append(r)
        done = term or trunc
    return np.array(out), np.array(rewards), info


@pytest.mark.parametrize("name", ["paper-b-cooperative", "paper-a-grasp"])
def test_seeded_rollout_is_reproducible_and_seeds_draw_the_uncertainty(name):
    env = ScenarioEnv(name, residual=True, overrides=SHORT)
    actions = [env.action_space.sample() * 0.1 for _ in range(200)]
    it = iter(actions)

    def policy(obs):
        return next(it)

    a = rollout(env, 42, policy)
    it = iter(actions)
    b = rollout(env, 42, policy)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
    seed_a = env.scenario.seed
    it = iter(actions)
    c = rollout(env, 43, policy)
    assert env.scenario.seed != seed_a
    assert not np.array_equal(a[0], c[0])  # another draw of the plant's parameters


@pytest.mark.parametrize("name", ["single-arm-line", "paper-b-cooperative", "paper-a-grasp"])
def test_zero_residual_reproduces_scenario_run(name):
    """residual=True with a zero action is the scenario's own closed loop, sample for sample."""
    over = {"sim.t_final": 0.2}
    env = ScenarioEnv(name, residual=True, randomize=False, overrides=over)
    n = env.plant.n_states
    obs, rewards, info = rollout(env, 0, lambda o: np.zeros(env.action_space.shape))
    res = with_overrides(load_scenario(name), {**over, "sim.engine": "python"}).run()
    np.testing.assert_array_equal(obs[:, :n], res.states)
    np.testing.assert_array_equal(
        obs[:, n : n + res.reference_position.shape[1]], res.reference_position
    )
    assert info["verdict"] == "reached t_final" and info["status"] == "completed"
    # the documented reward: -(|e|^2 / error_scale^2 + w |u / u_scale|^2) dt
    e = res.error_norm()[1:]
    u = res.input_applied[:-1] / env._u_scale
    expect = -(e**2 / env.error_scale**2 + env.effort_weight * np.sum(u**2, axis=1)) * env.dt
    np.testing.assert_allclose(rewards, expect, rtol=1e-12, atol=1e-15)


def test_divergence_terminates_with_the_run_status():
    env = ScenarioEnv(
        "single-arm-line",
        overrides={"sim.t_final": 1.0, "sim.state_bound": 3.0},
        requirements=False,
    )
    env.reset(seed=0)
    hi = env.action_space.high
    done = False
    steps = 0
    while not done:
        _, r, term, trunc, info = env.step(hi)  # full torque on every joint: the arm spins up
        steps += 1
        done = term or trunc
    assert term and not trunc
    assert info["status"] == "diverged" and "exceeded" in info["verdict"]
    assert r < 0 and steps < 1000
    with pytest.raises(ConfigError, match="reset"):
        env.step(hi)


def test_error_limit_is_a_verdict():
    env = ScenarioEnv(
        "single-arm-line", overrides={"sim.t_final": 1.0}, error_limit=0.01, requirements=False
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(3))  # no torque: the arm falls off the path
        done = term or trunc
    assert term and "error_limit" in info["verdict"] and info["task_error_m"] > 0.01


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(ConfigError, match="error_scale"):
        ScenarioEnv("single-arm-line", error_scale=0.0)
    with pytest.raises(ConfigError, match="SCENARIO"):
        ScenarioEnv("no-such-scenario")
    with pytest.raises(ConfigError, match="render_mode"):
        ScenarioEnv("single-arm-line", render_mode="human")


def test_docs_snippet_runs():
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "gym.md").read_text()
    for code in re.findall(r"```python\n(.*?)```", doc, re.S):
        exec(compile(code, "docs/gym.md", "exec"), {})


@pytest.mark.parametrize("name", ["single-arm-line", "paper-b-cooperative", "paper-a-grasp"])
def test_cached_reference_is_the_reference_of_every_seed(name):
    """cache_reference=True gives the same episodes: the built-in references ignore the seed."""
    py = {**SHORT, "sim.engine": "python"}  # the Python period evaluates the reference
    plain = ScenarioEnv(name, residual=True, overrides=py)
    cached = ScenarioEnv(name, residual=True, overrides=py, cache_reference=True)
    zero = np.zeros(plain.action_space.shape)
    for seed in (1, 2, 3):
        a = rollout(plain, seed, lambda o: zero)
        b = rollout(cached, seed, lambda o: zero)
        assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
    assert len(cached._refs) == cached._N + 1
    # on the compiled period the kernel evaluates the reference: the option changes nothing
    compiled = ScenarioEnv(name, residual=True, overrides=SHORT, cache_reference=True)
    assert compiled.engine == "compiled" and compiled._refs is None
    b = rollout(compiled, 1, lambda o: zero)
    a = rollout(plain, 1, lambda o: zero)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()


def test_requirements_end_the_episode_as_the_verdict_would():
    # the scenario's own loop passes its requirements: no early end
    env = ScenarioEnv(
        "single-arm-line", residual=True, randomize=False, overrides={"sim.t_final": 0.3}
    )
    assert env._req is not None
    _, _, info = rollout(env, 0, lambda o: np.zeros(3))
    res = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.3}).run()
    assert res.verdict.passed and info["verdict"] == "reached t_final"
    # no torque: the arm falls off the path, the error bound fails
    env = ScenarioEnv("single-arm-line", overrides={"sim.t_final": 1.0})
    _, _, info = rollout(env, 0, lambda o: np.zeros(3))
    assert info["verdict"].startswith("verdict fail: task error of arm")
    assert info["status"] == "completed"
    # rotors off: the team falls to the ground
    env = ScenarioEnv("paper-a-point-to-point", overrides={"sim.t_final": 3.0})
    _, _, info = rollout(env, 0, lambda o: np.zeros(env.action_space.shape))
    assert info["status"] == "ground_contact" and "below the ground" in info["verdict"]


def test_a_mission_is_refused_in_one_line_not_cut_to_its_approach():
    import gymnasium

    from cooplift.errors import ConfigError

    for make in (
        lambda: gymnasium.make("cooplift/Scenario-v0", scenario="paper-a-mission"),
        lambda: gymnasium.make_vec("cooplift/Scenario-v0", num_envs=2, scenario="paper-a-mission"),
    ):
        with pytest.raises(ConfigError, match=r"^scenario: expected a scenario of one closed loop"):
            make()
