"""Real grasps: the scripted policy lifts its target by friction; the L0 variant counts any object.

The seeds were found by running the tiny world. The world is deterministic on one machine,
but pybullet's contacts can differ in the last bits between CPUs, and a grasp on the edge can
then go the other way: each test tries its known seed first and, where that episode does
not show what the test needs, takes the first seed from 0 that does.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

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


SEARCH = 100
"""Seeds tried, from 0, after the known one."""


def _first_seed(known: int, shows: Callable[[int], bool]) -> int:
    """``known``, or the first seed in ``0..SEARCH-1`` for which ``shows(seed)`` is true."""
    for seed in (known, *(s for s in range(SEARCH) if s != known)):
        if shows(seed):
            return seed
    pytest.fail(f"no tiny-world seed in 0..{SEARCH - 1} shows what this test needs")


def _lifts_target(seed: int) -> bool:
    env = ClutterGraspEnv(config=TINY)
    obs, info = env.reset(seed=seed)
    policy = ScriptedPolicy(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs, info))
        done = terminated or truncated
    env.close()
    return bool(info["success"])


def test_scripted_policy_lifts_the_target_which_is_then_removed():
    seed = _first_seed(SUCCESS_SEED, _lifts_target)
    env = ClutterGraspEnv(config=TINY)
    obs, info = env.reset(seed=seed)
    policy = ScriptedPolicy(seed=seed)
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


def _grasp_decoy(config, seed: int = DECOY_SEED) -> tuple[dict, float, int, int]:
    """Scripted episode aimed at an object other than the target; returns last info, reward."""
    env = ClutterGraspEnv(config=config)
    obs, info = env.reset(seed=seed)
    policy = ScriptedPolicy(seed=seed)
    decoy = next(i for i in info["object_ids"] if i != info["target_id"])
    done, reward = False, 0.0
    while not done:
        aimed = dict(info, target_pose=_pose(env, decoy))
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, aimed))
        done = terminated or truncated
    env.close()
    return info, reward, decoy, info["target_id"]


def _holds_decoy(seed: int) -> bool:
    info, _, decoy, _ = _grasp_decoy(TINY, seed)
    return bool(info["held_id"] == decoy)


def test_level0_counts_any_held_object_and_level3_only_the_target():
    seed = _first_seed(DECOY_SEED, _holds_decoy)
    info3, reward3, decoy, target = _grasp_decoy(TINY, seed)
    assert info3["held_id"] == decoy != target
    assert not info3["success"] and not info3["grasped"] and reward3 == pytest.approx(-0.05)
    any_object = dataclasses.replace(TINY, any_object_success=True)
    info0, reward0, _, _ = _grasp_decoy(any_object, seed)
    assert info0["held_id"] == decoy
    assert info0["success"] and reward0 == pytest.approx(0.95)
