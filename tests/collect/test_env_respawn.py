"""The world between episodes: it persists, and is refilled after a collision or when empty."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from graspsrl.collect import ClutterGraspEnv, world_config
from graspsrl.collect.world import BIN_CENTER, BIN_INNER

TINY = world_config("tiny")
END = np.array([0.0, 0.0, 1.0, 0.0, 1.0, 1.0], np.float32)  # stay at the start pose, terminate


@pytest.fixture(scope="module")
def env():
    e = ClutterGraspEnv(config=TINY)
    yield e
    e.close()


def _positions(env: ClutterGraspEnv, ids: tuple[int, ...]) -> np.ndarray:
    return np.array(
        [p.getBasePositionAndOrientation(i, physicsClientId=env.client)[0] for i in ids]
    )


def test_plain_reset_keeps_the_pile(env):
    _, info = env.reset(seed=3)
    before = info["object_ids"]
    env.step(END)
    _, info = env.reset()
    assert not info["respawned"]
    assert info["object_ids"] == before
    assert info["target_id"] in before and info["step"] == 0


def test_collision_with_the_bin_ends_the_episode_and_refills(env):
    _, info = env.reset(seed=4)
    old_positions = _positions(env, info["object_ids"])
    # Into the far corner with the fingers across it, descending: a finger meets the walls.
    ended_at = 0
    for step, z in enumerate((1.0, 0.0, -0.5, -1.0), start=1):
        action = np.array([1.0, 1.0, z, -0.5, 1.0, -1.0], np.float32)
        _, reward, terminated, truncated, info = env.step(action)
        assert terminated == info["collision"]
        if terminated:
            ended_at = step
            break
    assert info["collision"] and terminated and not truncated and ended_at >= 2
    assert not info["success"] and reward == pytest.approx(-TINY.step_penalty)
    _, info = env.reset()
    assert info["respawned"]
    # a fresh pile: 55 objects dropped, the few that bounce out of the bin removed (up to 7)
    assert TINY.num_objects - 10 <= len(info["object_ids"]) <= TINY.num_objects
    new_positions = _positions(env, info["object_ids"])
    assert new_positions.shape != old_positions.shape or not np.allclose(
        new_positions, old_positions
    )


def test_empty_bin_refills(env):
    _, info = env.reset(seed=5)
    env.step(END)
    for k, body in enumerate(info["object_ids"]):  # everything leaves the bin
        p.resetBasePositionAndOrientation(
            body, (3.0 + 0.3 * k, 2.0, 0.1), (0, 0, 0, 1), physicsClientId=env.client
        )
    _, info = env.reset()
    assert info["respawned"]
    # a fresh pile: 55 objects dropped, the few that bounce out of the bin removed (up to 7)
    assert TINY.num_objects - 10 <= len(info["object_ids"]) <= TINY.num_objects
    xy = _positions(env, info["object_ids"])[:, :2]
    assert np.all(np.abs(xy - BIN_CENTER) < BIN_INNER / 2)
