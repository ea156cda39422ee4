"""Plants: the robots and their payloads, as dynamics plus a state-dependent factorisation.

- :mod:`cooplift.plants.arm`: one 3-link planar arm (Paper B): ``ArmParams``,
  ``PlanarArm``, ``ArmPlant``.
- :mod:`cooplift.plants.dual_arm`: two arms holding one object (load-sharing and
  closed-chain modes).
- :mod:`cooplift.plants.quadrotor` / :mod:`cooplift.plants.quad_team`: quadrotors rigidly
  grasping a payload (Paper A).

Modules are imported on use; ``from cooplift.plants.arm import PlanarArm``.
"""
