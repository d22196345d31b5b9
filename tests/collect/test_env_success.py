"""Real grasps: the scripted policy lifts its target by friction; the L0 variant counts any object.

The seeds were found by running the tiny world (the world is deterministic, so they hold as
long as the world does; if the world is retuned, search again with the loop in each test).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
import pytest

from graspsrl.collect import ClutterGraspEnv, ScriptedPolicy, world_config

TINY = world_config("tiny")
SUCCESS_SEED = 8
"""A tiny-world seed whose scripted episode lifts the target."""
DECOY_SEED = 22
"""A tiny-world seed where the script, aimed at another object than the target, lifts it."""


def _z(env: ClutterGraspEnv, body: int) -> float:
    return float(p.getBasePositionAndOrientation(body, physicsClientId=env.client)[0][2])


def _pose(env: ClutterGraspEnv, body: int) -> np.ndarray:
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=env.client)
    return np.array([*pos, *orn], np.float32)


def test_scripted_policy_lifts_the_target_which_is_then_removed():
    env = ClutterGraspEnv(config=TINY)
    obs, info = env.reset(seed=SUCCESS_SEED)
    policy = ScriptedPolicy(seed=SUCCESS_SEED)
    target = info["target_id"]
    z0 = _z(env, target)
    rewards, done, terminated = [], False, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, info))
        rewards.append(reward)
        done = terminated or truncated
    assert terminated and info["success"] and info["grasped"] and info["held_id"] == target
    assert _z(env, target) - z0 > 0.1  # really lifted, by the fingers' friction
    assert obs["state"][0] == 0.0 and obs["state"][1] >= TINY.lift_height
    assert rewards[:-1] == pytest.approx([-0.05] * (len(rewards) - 1))
    assert rewards[-1] == pytest.approx(0.95)
    _, info = env.reset()
    assert target not in info["object_ids"] and not info["respawned"]
    with pytest.raises(p.error):
        p.getBasePositionAndOrientation(target, physicsClientId=env.client)
    env.close()


def _grasp_decoy(config) -> tuple[dict, float, int, int]:
    """Scripted episode aimed at an object other than the target; returns last info, reward."""
    env = ClutterGraspEnv(config=config)
    obs, info = env.reset(seed=DECOY_SEED)
    policy = ScriptedPolicy(seed=DECOY_SEED)
    decoy = next(i for i in info["object_ids"] if i != info["target_id"])
    done, reward = False, 0.0
    while not done:
        aimed = dict(info, target_pose=_pose(env, decoy))
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, aimed))
        done = terminated or truncated
    env.close()
    return info, reward, decoy, info["target_id"]


def test_level0_counts_any_held_object_and_level3_only_the_target():
    info3, reward3, decoy, target = _grasp_decoy(TINY)
    assert info3["held_id"] == decoy != target
    assert not info3["success"] and not info3["grasped"] and reward3 == pytest.approx(-0.05)
    info0, reward0, _, _ = _grasp_decoy(dataclasses.replace(TINY, any_object_success=True))
    assert info0["held_id"] == decoy
    assert info0["success"] and reward0 == pytest.approx(0.95)
