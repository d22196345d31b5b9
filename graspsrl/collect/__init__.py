"""The grasping world: a UR5 with a parallel gripper over a cluttered bin (pybullet, DIRECT).

Public face::

    from graspsrl.collect import ClutterGraspEnv, ScriptedPolicy, WorldConfig, world_config
    env = ClutterGraspEnv(config=world_config("tiny"))
    obs, info = env.reset(seed=0)
    policy = ScriptedPolicy(seed=0)
    obs, reward, terminated, truncated, info = env.step(policy.act(obs, info))

``rollout(config, episodes=N)`` plays a policy and returns success rate (Wilson 95 %),
mean episode length and steps/s. ``make_policy("expert", env, seed)`` gives the privileged
:class:`ExpertPolicy` (the world's ceiling; ``"scripted"`` and ``"scripted-clean"`` the
paper's script with and without its noise).
"""

from __future__ import annotations

from graspsrl.collect.quiet import import_pybullet_quietly

import_pybullet_quietly()  # before anything imports pybullet: no banner on the terminal

from graspsrl.collect.config import WorldConfig, world_config  # noqa: E402
from graspsrl.collect.env import ClutterGraspEnv  # noqa: E402
from graspsrl.collect.expert import ExpertPolicy  # noqa: E402
from graspsrl.collect.policies import POLICIES, make_policy  # noqa: E402
from graspsrl.collect.rollout import RolloutStats, rollout, wilson_interval  # noqa: E402
from graspsrl.collect.scripted import ScriptedPolicy  # noqa: E402

__all__ = [
    "POLICIES",
    "ClutterGraspEnv",
    "ExpertPolicy",
    "RolloutStats",
    "ScriptedPolicy",
    "WorldConfig",
    "make_policy",
    "rollout",
    "wilson_interval",
    "world_config",
]
