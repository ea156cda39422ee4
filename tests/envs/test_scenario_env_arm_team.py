"""The Gymnasium environment on the ``arm_team`` kind: reset, step, reward, termination."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("pinocchio")

import cooplift.envs  # noqa: E402,F401  (registers the ids)
from cooplift.envs.scenario import ScenarioEnv  # noqa: E402
from cooplift.scenarios import load_scenario, with_overrides  # noqa: E402

pytestmark = pytest.mark.filterwarnings(
    "ignore:.*(symmetric and normalized|Box observation space).*:UserWarning"
)
NAME = "two-panda-box"
SHORT = {"sim.t_final": 0.05}


def _rollout(env, seed, policy):
    obs, _ = env.reset(seed=seed)
    out, rewards, done = [obs], [], False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        out.append(obs)
        rewards.append(r)
        done = term or trunc
    return np.array(out), np.array(rewards), term, trunc, info


@pytest.mark.parametrize("residual", [False, True], ids=["input", "residual"])
def test_check_env_passes(residual):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("cooplift/Scenario-v0", scenario=NAME, residual=residual, overrides=SHORT)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert info["status"] == "completed"
    n = env.unwrapped.plant.n_states
    team = env.unwrapped.plant.team
    # the observation is [x, r.position, r.velocity]: the plant state, then the joint reference
    assert obs.shape == (n + 2 * team.n,)
    assert np.abs(team.grasp_errors(obs[:n])).max() < 1e-10  # reset starts on the grasps


def test_zero_residual_reproduces_scenario_run():
    """residual=True with a zero action is the scenario's own closed loop, sample for sample,
    truncated (not terminated) at t_final, with the documented reward."""
    env = ScenarioEnv(NAME, residual=True, randomize=False, overrides=SHORT)
    n = env.plant.n_states
    obs, rewards, term, trunc, info = _rollout(env, 0, lambda o: np.zeros(env.action_space.shape))
    res = with_overrides(load_scenario(NAME), {**SHORT, "sim.engine": "python"}).run()
    assert trunc and not term
    assert info["verdict"] == "reached t_final" and info["status"] == "completed"
    np.testing.assert_array_equal(obs[:, :n], res.states)
    np.testing.assert_array_equal(
        obs[:, n : n + res.reference_position.shape[1]], res.reference_position
    )
    e = res.error_norm()[1:]
    u = res.input_applied[:-1] / env._u_scale
    expect = -(e**2 / env.error_scale**2 + env.effort_weight * np.sum(u**2, axis=1)) * env.dt
    np.testing.assert_allclose(rewards, expect, rtol=1e-12, atol=1e-15)


def test_seeds_draw_the_plants_uncertainty():
    """Same seed, same bytes; another seed, another draw of the arms' masses."""
    over = {**SHORT, "uncertainty.mass": 0.3, "uncertainty.friction": 0.3}
    env = ScenarioEnv(NAME, residual=True, overrides=over)
    zero = np.zeros(env.action_space.shape)
    a = _rollout(env, 42, lambda o: zero)[0]
    body_a = env.plant.team.body.copy()
    b = _rollout(env, 42, lambda o: zero)[0]
    assert a.tobytes() == b.tobytes()
    c = _rollout(env, 43, lambda o: zero)[0]
    assert not np.array_equal(body_a, env.plant.team.body)
    assert not np.array_equal(a, c)
    # the controller's model stays nominal whatever the draw
    nominal = load_scenario(NAME).team()
    assert np.array_equal(env.controller.model.team.body, nominal.body)


def test_no_torque_terminates_on_the_error_limit():
    """Zero torques: the arms drop the box; the task error crosses error_limit and ends the
    episode (terminated, with the verdict naming the limit)."""
    env = ScenarioEnv(NAME, overrides={"sim.t_final": 0.5}, error_limit=0.01, requirements=False)
    _, rewards, term, trunc, info = _rollout(env, 0, lambda o: np.zeros(env.action_space.shape))
    assert term and not trunc
    assert "error_limit" in info["verdict"] and info["task_error_m"] > 0.01
    # falling 1 cm from rest under about g takes about sqrt(2 * 0.01 / 9.81) = 45 ms
    assert 0.02 < len(rewards) * env.dt < 0.2
    assert rewards[-1] < rewards[0] <= 0.0
