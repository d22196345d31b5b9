"""Observation wrappers (levels, frozen-encoder latents, truth) and vector envs."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import graspsrl  # noqa: F401 - registers the ids
from graspsrl.datasets import disentangle
from graspsrl.errors import ConfigError
from graspsrl.rl.agent.encoders import TRUTH_DIM, truth_state


def test_level_wrapper_passes_check_env_and_matches_disentangle() -> None:
    env = gymnasium.make("graspsrl/ClutterGraspLevel-v0", level="L2", preset="tiny")
    check_env(env.unwrapped, skip_render_check=True)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs["level"].shape == (6, 128, 128) and obs["level"].dtype == np.uint8
    raw = env.unwrapped._last_rgb  # the frame behind this observation
    assert raw is not None
    wrapper = env
    while not hasattr(wrapper, "level_tensor"):
        wrapper = wrapper.env
    inner_obs, inner_info = env.unwrapped.reset(seed=3)
    expected = disentangle(
        inner_obs["rgb"], inner_obs["mask"], robot_ids=inner_info["robot_ids"],
        target_id=inner_info["target_id"], level="L2",
    )  # fmt: skip
    np.testing.assert_array_equal(obs["level"], expected)
    assert env.observation_space.contains(obs)
    env.close()


def test_l3_id_and_bad_level() -> None:
    env = gymnasium.make("graspsrl/ClutterGraspL3-v0", preset="tiny")
    obs, _ = env.reset(seed=0)
    assert obs["level"].shape == (12, 128, 128)
    env.close()
    with pytest.raises(ConfigError, match="unknown level"):
        gymnasium.make("graspsrl/ClutterGraspLevel-v0", level="L7", preset="tiny")


def test_truth_wrapper_passes_check_env_and_reads_info() -> None:
    env = gymnasium.make("graspsrl/ClutterGraspTruth-v0", preset="tiny")
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert obs["truth"].shape == (TRUTH_DIM,)
    held = float(info["held_id"] >= 0)
    expected = truth_state(info["gripper_pose"], info["target_pose"], obs["state"][0], held)
    np.testing.assert_array_equal(obs["truth"], expected)
    obs, *_, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(
        obs["truth"],
        truth_state(
            info["gripper_pose"], info["target_pose"], obs["state"][0], float(info["held_id"] >= 0)
        ),
    )
    env.close()


def test_latent_wrapper_passes_check_env(encoder_run: Path) -> None:
    env = gymnasium.make("graspsrl/ClutterGraspLatent-v0", run=str(encoder_run), preset="tiny")
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs["latent"].shape == (256,) and obs["latent"].dtype == np.float32
    assert np.isfinite(obs["latent"]).all()
    env.close()


def test_async_vector_env_seeds_each_sub_env_and_closes() -> None:
    envs = gymnasium.make_vec(
        "graspsrl/ClutterGraspTruth-v0", num_envs=2, vectorization_mode="async", preset="tiny"
    )
    try:
        obs, info = envs.reset(seed=5)
        assert obs["truth"].shape == (2, TRUTH_DIM)
        assert not np.array_equal(obs["truth"][0], obs["truth"][1])  # seeds 5 and 6
        again, _ = envs.reset(seed=5)
        np.testing.assert_array_equal(obs["truth"], again["truth"])
        for _ in range(3):
            obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert reward.shape == (2,) and np.isfinite(reward).all()
    finally:
        envs.close()


def test_truth_scene_wrapper_passes_check_env_and_adds_the_experts_inputs() -> None:
    from graspsrl.rl.agent.encoders import TRUTH_SCENE_DIM, truth_scene_state

    env = gymnasium.make("graspsrl/ClutterGraspTruth-v0", preset="tiny", scene=True)
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    assert obs["truth"].shape == (TRUTH_SCENE_DIM,) and obs["truth"].dtype == np.float32
    held = float(info["held_id"] >= 0)
    base = truth_state(info["gripper_pose"], info["target_pose"], obs["state"][0], held)
    np.testing.assert_array_equal(obs["truth"], truth_scene_state(base, info["scene_truth"]))
    assert env.observation_space["truth"].contains(obs["truth"])
    assert not env.unwrapped.config.render_images  # the truth env renders no camera ...
    env.close()
    planned = gymnasium.make("graspsrl/ClutterGraspTruth-v0", preset="tiny", plan=True)
    check_env(planned, skip_render_check=True)
    obs, info = planned.reset(seed=1)
    assert obs["truth"].shape == (68,) and planned.observation_space["truth"].contains(obs["truth"])
    np.testing.assert_array_equal(obs["truth"][60:], info["scene_plan"])
    planned.close()
    framed = gymnasium.make("graspsrl/ClutterGraspTruth-v0", preset="tiny", render_mode="rgb_array")
    framed.reset(seed=1)
    assert framed.unwrapped.config.render_images and framed.render().any()  # ... unless asked
    framed.close()
