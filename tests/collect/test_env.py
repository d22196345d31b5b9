"""ClutterGraspEnv: interface, determinism, check_env and every branch of the grasping MDP."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env

import graspsrl
from graspsrl.collect import ClutterGraspEnv, WorldConfig, world, world_config
from graspsrl.errors import ConfigError

TINY = world_config("tiny")
HOVER = np.array([0.0, 0.0, 1.0, 0.0, 1.0, -1.0], np.float32)  # stay at the start pose, open
INFO_KEYS = {
    "success",
    "target_id",
    "robot_ids",
    "gripper_pose",
    "target_pose",
    "grasped",
    "held_id",
    "object_ids",
    "object_indices",
    "step",
    "respawned",
    "collision",
    "bin_id",
}


@pytest.fixture(scope="module")
def env():
    e = ClutterGraspEnv(config=TINY)
    yield e
    e.close()


def test_observation_info_camera_and_split(env):
    obs, info = env.reset(seed=0)
    h, w = TINY.height, TINY.width
    assert obs["rgb"].shape == (h, w, 3) and obs["rgb"].dtype == np.uint8
    assert obs["mask"].shape == (h, w) and obs["mask"].dtype == np.int16
    assert obs["state"].shape == (2,) and obs["state"].dtype == np.float32
    assert obs["state"][0] == 1.0  # open at the start
    assert obs["state"][1] == pytest.approx(world.WORKSPACE.z_high, abs=0.01)
    assert set(info) == INFO_KEYS
    assert info["gripper_pose"].shape == (4,) and info["gripper_pose"].dtype == np.float32
    assert info["target_pose"].shape == (7,) and info["target_pose"].dtype == np.float32
    # (a drop of 55 may bounce one or two over a wall: they are removed)
    assert TINY.num_objects - 3 <= len(info["object_ids"]) <= TINY.num_objects
    assert info["target_id"] in info["object_ids"]
    assert info["respawned"] and info["step"] == 0 and not info["success"]
    # The mask holds body ids from the same render: table plane, bin, robot, objects (target too).
    ids = set(np.unique(obs["mask"]).tolist())
    assert info["robot_ids"][0] in ids and info["target_id"] in ids and info["bin_id"] in ids
    assert ids <= {-1, 0, info["bin_id"], *info["robot_ids"], *info["object_ids"]}
    assert set(env.camera) >= {"width", "height", "fov_deg", "near", "far", "view_matrix"}
    assert len(env.camera["view_matrix"]) == 16 and len(env.camera["projection_matrix"]) == 16
    assert len(env.split["train"]) == 200 and len(env.split["test"]) == 100
    assert not set(env.split["train"]) & set(env.split["test"])
    assert env.split == world.object_split(0)
    assert obs in env.observation_space


def test_gymnasium_make_and_check_env():
    made = gymnasium.make(graspsrl.ENV_ID, preset="tiny")
    assert isinstance(made.unwrapped, ClutterGraspEnv)
    check_env(made.unwrapped, skip_render_check=True)
    made.close()


def test_reset_seed_is_byte_identical_and_episodes_repeat(env):
    actions = [np.array([0.3, -0.2, -0.4, 0.5, 1.0, -1.0], np.float32), HOVER]
    runs = []
    for e in (env, env, ClutterGraspEnv(config=TINY)):
        obs, info = e.reset(seed=11)
        frames = [obs["rgb"].tobytes() + obs["mask"].tobytes() + obs["state"].tobytes()]
        for a in actions:
            obs, r, *_, info = e.step(a)
            frames.append(obs["rgb"].tobytes() + obs["mask"].tobytes() + obs["state"].tobytes())
        runs.append((frames, info["target_id"], info["gripper_pose"].tobytes()))
    assert runs[0] == runs[1] == runs[2]
    other, _ = env.reset(seed=12)
    assert other["rgb"].tobytes() != runs[0][0][0][: other["rgb"].nbytes]


def test_early_terminate(env):
    env.reset(seed=1)
    _, reward, terminated, truncated, info = env.step(np.array([0, 0, 1, 0, 1, 1], np.float32))
    assert terminated and not truncated
    assert reward == pytest.approx(-0.05) and not info["success"] and info["step"] == 1
    with pytest.raises(RuntimeError):
        env.step(HOVER)


def test_timeout_at_T(env):
    env.reset(seed=2)
    for t in range(1, TINY.max_steps + 1):
        _, reward, terminated, truncated, info = env.step(HOVER)
        assert reward == pytest.approx(-0.05)
        assert not terminated
        assert truncated == (t == TINY.max_steps)
    assert info["step"] == 15 and not info["success"]


def test_invalid_config_is_one_line_config_error():
    with pytest.raises(ConfigError, match="num_objects"):
        WorldConfig(num_objects=0)
    with pytest.raises(ConfigError, match="split"):
        WorldConfig(split="val")
    with pytest.raises(ConfigError, match="exceeds the test set"):
        WorldConfig(split="test", num_test_objects=10)
    with pytest.raises(ConfigError, match="renderer"):
        WorldConfig(renderer="vulkan")
    with pytest.raises(ConfigError, match="preset"):
        world_config("huge")
    with pytest.raises(ConfigError) as err:
        dataclasses.replace(TINY, width=4)
    assert "\n" not in str(err.value)


def test_rgb_array_render_is_the_last_observation():
    e = ClutterGraspEnv(config=TINY, render_mode="rgb_array")
    obs, _ = e.reset(seed=0)
    frame = e.render()
    assert frame is not None and np.array_equal(frame, obs["rgb"])
    e.close()
    with pytest.raises(ConfigError, match="render_mode"):
        ClutterGraspEnv(config=TINY, render_mode="human")


def test_egl_renderer_sees_the_same_scene(env):
    try:
        egl = ClutterGraspEnv(config=dataclasses.replace(TINY, renderer="egl"))
    except ConfigError as exc:
        pytest.skip(str(exc))
    obs, _ = egl.reset(seed=0)
    egl.close()
    ref, _ = env.reset(seed=0)
    assert obs["rgb"].shape == ref["rgb"].shape and obs["mask"].dtype == np.int16
    assert np.mean(obs["mask"] == ref["mask"]) > 0.95  # same bodies, rasterised a bit differently


def test_object_indices_name_the_random_urdfs_in_the_bin():
    env = ClutterGraspEnv(config=world_config("tiny"))
    try:
        _, info = env.reset(seed=0)
        idx = info["object_indices"]
        assert len(idx) == len(info["object_ids"]) and all(0 <= i < 1000 for i in idx)
        train = {int(n.split("/")[-2]) for n in env.split["train"]}
        assert set(idx) <= train  # objects come from the training split
    finally:
        env.close()


def test_registered_env_defaults_to_the_paper_world():
    try:
        made = gymnasium.make(graspsrl.ENV_ID)
    except ConfigError as exc:  # no EGL on this machine: the paper world renders with it
        pytest.skip(str(exc))
    try:
        assert made.unwrapped.config == world_config("paper")
    finally:
        made.close()
    plain = ClutterGraspEnv(preset="tiny")
    assert plain.config == TINY
    plain.close()


def test_tiny_is_the_paper_task_at_a_smaller_image():
    paper = dataclasses.asdict(world_config("paper"))
    tiny = dataclasses.asdict(TINY)
    differ = {k for k in paper if paper[k] != tiny[k]}
    assert differ == {"width", "height", "renderer"}
    assert TINY.width == TINY.height == 128 and TINY.num_objects == 55


def test_legacy_world_restores_the_old_simulation_settings():
    from pathlib import Path

    from graspsrl.collect.config import LEGACY, legacy_world
    from graspsrl.config import resolve

    old = world_config("paper", legacy=True)
    assert old.solver_iterations == 50 and old.renderer == "tiny"
    v1 = world_config("paper", version="v1")
    assert old.world_version == "legacy" and old.gripper_force == v1.gripper_force
    assert (
        old
        == legacy_world(world_config("paper"))
        == dataclasses.replace(v1, world_version="legacy", **LEGACY)
    )
    yaml_file = Path(__file__).parents[2] / "bench" / "world_legacy.yaml"
    assert resolve(world_config, "paper", yaml_file, {}) == old
    with pytest.raises(ConfigError, match="solver_iterations"):
        WorldConfig(solver_iterations=0)


def test_solver_iterations_reach_the_engine(env):
    env.reset(seed=0)
    params = p.getPhysicsEngineParameters(physicsClientId=env.client)
    assert params["numSolverIterations"] == TINY.solver_iterations == 10
    old = ClutterGraspEnv(config=world_config("tiny", legacy=True))
    try:
        old.reset(seed=0)
        params = p.getPhysicsEngineParameters(physicsClientId=old.client)
        assert params["numSolverIterations"] == 50
    finally:
        old.close()


def _mean_object_extent(e: ClutterGraspEnv) -> float:
    """Mean largest side of the objects' axis-aligned boxes in the bin [m]."""
    sides = []
    for body in e._objects:
        lo, hi = p.getAABB(body, physicsClientId=e.client)
        sides.append(max(h - lo_ for h, lo_ in zip(hi, lo, strict=True)))
    return float(np.mean(sides))


def test_object_scale_shrinks_every_object_and_is_validated(env):
    assert TINY.object_scale == 0.9  # v3's scale, in every preset (v2: 0.8, v1: as shipped)
    assert world_config("cpu", version="v1").object_scale == 1.0
    env.reset(seed=3)
    full = _mean_object_extent(env)
    small = ClutterGraspEnv(config=dataclasses.replace(TINY, object_scale=0.4))
    try:
        small.reset(seed=3)
        half = _mean_object_extent(small)
    finally:
        small.close()
    # globalScaling halves every mesh; the AABB margin (a few mm) keeps the ratio a bit above
    assert 0.4 < half / full < 0.65
    with pytest.raises(ConfigError, match="object_scale"):
        dataclasses.replace(TINY, object_scale=0.1)


def test_a_world_without_images_plays_the_same_episode_with_black_frames():
    """``render_images=False`` renders no camera: black frames and an empty mask of the
    observation's shapes, and the same physics, target and outcome step by step."""
    from graspsrl.collect.policies import make_policy
    from tests.worlds import light_world

    runs = []
    for render in (True, False):
        env = ClutterGraspEnv(config=dataclasses.replace(light_world(), render_images=render))
        try:
            obs, info = env.reset(seed=12)  # a whole grasp and lift (7 steps) in v4
            agent, rows = make_policy("scripted-clean", env, 0), []
            done = False
            while not done:
                obs, reward, terminated, truncated, info = env.step(agent.act(obs, info))
                done = terminated or truncated
                assert env.observation_space.contains(obs)
                rows.append((reward, info["target_id"], tuple(info["gripper_pose"]),
                             tuple(info["target_pose"]), info["held_id"]))  # fmt: skip
            runs.append((rows, obs))
        finally:
            env.close()
    (seen, seen_obs), (blind, blind_obs) = runs
    assert blind == seen and len(seen) >= 3 and seen[-1][0] > 0.9  # the target held at the end
    assert seen_obs["rgb"].any() and not blind_obs["rgb"].any() and not blind_obs["mask"].any()
    np.testing.assert_array_equal(blind_obs["state"], seen_obs["state"])
