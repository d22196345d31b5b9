"""Seeded resets are byte-identical in every preset and renderer, and gymnasium's
``check_env`` passes on the registered default env (EGL at 360²)."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest

import graspsrl  # noqa: F401  (registers graspsrl/ClutterGrasp-v0)
from graspsrl.collect import ClutterGraspEnv, world_config


@pytest.mark.parametrize(
    "preset,renderer", [("tiny", "tiny"), ("tiny", "egl"), ("cpu", "egl"), ("paper", "tiny")]
)
def test_six_seeded_resets_are_byte_identical(preset, renderer):
    cfg = dataclasses.replace(world_config(preset), renderer=renderer, num_objects=8)
    env = ClutterGraspEnv(config=cfg)
    try:
        first, info0 = env.reset(seed=123)
        for _ in range(5):
            obs, info = env.reset(seed=123)
            for key in ("rgb", "mask", "state"):
                assert obs[key].tobytes() == first[key].tobytes(), key
            assert info["target_id"] == info0["target_id"]
            assert np.array_equal(info["target_pose"], info0["target_pose"])
    finally:
        env.close()


def test_check_env_passes_on_the_default_env():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("graspsrl/ClutterGrasp-v0")
    try:
        assert env.unwrapped.config == world_config("paper")
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()
