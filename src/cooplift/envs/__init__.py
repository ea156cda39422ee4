"""Gymnasium environments (``pip install 'cooplift[gym]'``).

Importing this module registers::

    cooplift/Scenario-v0    any scenario: gymnasium.make(..., scenario="paper-b-cooperative")
    cooplift/SingleArm-v0   single-arm-line        (kind single_arm)
    cooplift/DualArm-v0     paper-b-cooperative    (kind dual_arm)
    cooplift/QuadTeam-v0    paper-a-grasp          (kind quad_team)
    cooplift/CableTeam-v0   cable-lift-4           (kind cable_team)

``gymnasium.make_vec(id, num_envs=N, ...)`` returns the native vector environment
:class:`cooplift.envs.vector.ScenarioVectorEnv` (N worlds in one compiled call).
Gymnasium 1.x finds environments only once the module that registers them is
imported: ``import cooplift.envs`` first, or name the module in the id,
``gymnasium.make("cooplift.envs:cooplift/Scenario-v0", ...)``.  See
:class:`cooplift.envs.scenario.ScenarioEnv` for observation, action, reward
and termination.
"""

from __future__ import annotations

__all__ = ["ENV_IDS", "ScenarioEnv", "register_envs"]

#: Registered ids and their default scenario.
ENV_IDS = {
    "cooplift/Scenario-v0": "single-arm-line",
    "cooplift/SingleArm-v0": "single-arm-line",
    "cooplift/DualArm-v0": "paper-b-cooperative",
    "cooplift/QuadTeam-v0": "paper-a-grasp",
    "cooplift/CableTeam-v0": "cable-lift-4",
}


def register_envs() -> None:
    """Register the cooplift environments with Gymnasium (idempotent)."""
    import gymnasium

    for env_id, scenario in ENV_IDS.items():
        if env_id not in gymnasium.envs.registry:
            gymnasium.register(
                id=env_id,
                entry_point="cooplift.envs.scenario:ScenarioEnv",
                vector_entry_point="cooplift.envs.vector:make_vector",
                kwargs={"scenario": scenario},
            )


def __getattr__(name: str):
    if name == "ScenarioEnv":
        from cooplift.envs.scenario import ScenarioEnv

        return ScenarioEnv
    raise AttributeError(f"module 'cooplift.envs' has no attribute {name!r}")


register_envs()
