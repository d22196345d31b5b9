"""The privileged expert: it grasps lone objects of several test shapes with valid actions, its
planner keeps its pads clear of neighbours, and the pads' hold prefers the target."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from graspsrl.collect import ClutterGraspEnv, world_config
from graspsrl.collect import expert as E
from graspsrl.collect import world as W
from graspsrl.collect.arm import PEDESTAL_HEIGHT, Robot
from graspsrl.collect.policies import POLICIES, bin_seed, make_policy
from graspsrl.collect.rollout import classify, play_bins
from graspsrl.config import replace
from graspsrl.errors import ConfigError

LONE = replace(world_config("tiny"), {"split": "test", "num_objects": 1})


def test_expert_grasps_lone_objects_of_several_shapes_with_valid_actions():
    env = ClutterGraspEnv(config=LONE)
    shapes, wins = set(), 0
    try:
        for k in range(5):
            obs, info = env.reset(seed=bin_seed(3, k))
            shapes.add(info["object_indices"][0])
            agent = make_policy("expert", env, k)
            done = False
            while not done:
                action = agent.act(obs, info)
                assert action.dtype == np.float32 and action.shape == (6,)
                assert env.action_space.contains(action)
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            wins += int(info["success"])
            assert agent.attempts[-1] == "held" or not info["success"]
    finally:
        env.close()
    assert len(shapes) == 5  # five different random_urdfs shapes
    assert wins == 5


@pytest.fixture(scope="module")
def bin_gt():
    """The ground truth of the first paired test bin (v2, tiny preset)."""
    env = ClutterGraspEnv(config=replace(world_config("tiny", version="v2"), {"split": "test"}))
    try:
        env.reset(seed=bin_seed(7, 0))
        yield env.ground_truth()
    finally:
        env.close()


def test_expert_plan_fits_the_target_and_clears_its_neighbours(bin_gt):
    plan = E.plan_grasp(bin_gt)
    assert plan.reachable and plan.margin >= E.MARGINS[-1]
    assert plan.clearance >= E.TARGET_MARGIN
    # The chosen height is between the deepest grasp and MIN_DEPTH below the target's top.
    pts = E._world_points(bin_gt["client"], bin_gt["target"])
    top = pts[:, 2].max()
    assert E.grasp_height(pts, plan.position[2] - 1) <= plan.position[2] + 1e-9
    assert plan.position[2] <= top - E.MIN_DEPTH + 1e-9
    # Re-test the chosen pads against every neighbour at the chosen margin, by hand.
    u = np.array([-math.sin(plan.yaw), math.cos(plan.yaw)])
    v = np.array([math.cos(plan.yaw), math.sin(plan.yaw)])
    axes = np.stack([u, v])
    others = [
        E._world_points(bin_gt["client"], b) for b in bin_gt["objects"] if b != bin_gt["target"]
    ]
    parts = E.Parts([E._part_above(q, plan.position[2]) for q in others])
    half = np.array([0.006 + plan.margin, bin_gt["robot"].pad_width / 2 + plan.margin])
    for side in (1.0, -1.0):
        centre = plan.position[:2] + side * (bin_gt["robot"].max_opening + 0.006) * u
        assert not parts.any_overlap(centre, axes, half)


def test_a_target_beside_a_wall_beyond_the_actions_reach_is_grasped_along_the_wall():
    """Bin 40 of the 55-object screen row: the target's centre lies beyond the workspace (the
    action reaches 3 cm inside the walls). The planner moves the tool point along the pads, into
    reach, with the pads along the wall; before, it went straight down at yaw 0 and hit it."""
    cfg = replace(world_config("tiny", version="v2"), {"split": "test", "num_objects": 55})
    env = ClutterGraspEnv(config=cfg)
    try:
        obs, info = env.reset(seed=bin_seed(7, 40))
        gt = env.ground_truth()
        ws = gt["workspace"]
        pts = E._world_points(gt["client"], gt["target"])[:, :2]
        centre = (pts.min(axis=0) + pts.max(axis=0)) / 2  # its top view's box
        assert np.abs(centre - np.asarray(ws.center)).max() > ws.half_extent  # out of reach
        plan = E.plan_grasp(gt)
        assert np.abs(plan.position[:2] - np.asarray(ws.center)).max() <= ws.half_extent + 1e-9
        u = np.array([-math.sin(plan.yaw), math.cos(plan.yaw)])
        wall = int(np.argmax(np.abs(centre - np.asarray(ws.center))))  # 0: an x wall, 1: a y wall
        assert abs(u[wall]) < 0.3  # the fingers close along the wall, not towards it
        grip = E._Gripper(gt["robot"].max_opening, 0.012, gt["robot"].pad_width, np.zeros(2))
        assert E._clear_of_walls(plan.position[:2], 1.0, np.stack([u, u[::-1] * [1, -1]]), grip, 0)
        agent = make_policy("expert", env, 0)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            done = terminated or truncated
        assert not info["collision"] and info["success"]
    finally:
        env.close()


def test_the_expert_clears_the_one_neighbour_that_blocks_a_buried_target():
    """Bin 28 of the 55-object screen row: no clear top-down grasp of the target, one neighbour
    blocks the best one. The expert lifts that neighbour, lets it go over the far corner, then
    grasps the target."""
    cfg = replace(world_config("tiny", version="v2"), {"split": "test", "num_objects": 55})
    env = ClutterGraspEnv(config=cfg)
    try:
        obs, info = env.reset(seed=bin_seed(7, 28))
        gt = env.ground_truth()
        assert not E.plan_grasp(gt).reachable
        blocker = E.find_blocker(gt)
        assert blocker is not None and blocker != gt["target"] and blocker in gt["objects"]
        target_xy = E._world_points(env.client, gt["target"])[:, :2].mean(axis=0)
        agent = make_policy("expert", env, 0)
        done, steps = False, 0
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            done, steps = terminated or truncated, steps + 1
        assert agent.clearings == ["held"] and agent.first_plan is not None
        assert not agent.first_plan.reachable
        assert info["success"] and not info["collision"] and steps <= cfg.max_steps
        ws = gt["workspace"]
        pos = np.asarray(p.getBasePositionAndOrientation(blocker, physicsClientId=env.client)[0])
        corner = E.drop_point(target_xy, ws)
        assert np.linalg.norm(pos[:2] - corner) < np.linalg.norm(pos[:2] - target_xy)
    finally:
        env.close()


def test_drop_point_is_the_corner_farthest_from_the_target():
    space = W.workspace(world_config("tiny").table_level)
    cx, cy = space.center
    h = space.half_extent - E.DROP_INSET
    assert np.allclose(E.drop_point(np.array([cx + 0.1, cy + 0.05]), space), [cx - h, cy - h])
    assert np.allclose(E.drop_point(np.array([cx - 0.1, cy + 0.05]), space), [cx + h, cy - h])


def test_with_no_grasp_off_the_walls_the_pads_still_come_down_inside_them():
    """A target in a corner of the bin, its centre beyond the action's reach, with the 10 cm
    stroke: no yaw keeps the open pads off the walls over its centre. The straight-down plan
    moves the tool point inwards until one does (yaw 0 over the centre put a finger on the
    wall's top, ending the episode)."""
    space = W.workspace(0.015)
    from types import SimpleNamespace

    grip = E._gripper(SimpleNamespace(stroke=0.10, max_opening=0.05, pad_width=0.022))
    cx, cy = W.BIN_CENTER
    corner = np.array([cx + 0.205, cy + 0.205])
    target = np.array(
        [[*(corner + d), z] for d in ((0, 0), (0.01, 0), (0, 0.01)) for z in (0.03, 0.06)]
    )
    z = 0.05
    old = E._straight_down(target, z, space)  # without the gripper: yaw 0 over the centre
    assert old.yaw == 0.0 and E._past_walls(old.position[:2], z, E._axes(0.0), grip) > 0
    plan = E._straight_down(target, z, space, grip)
    assert E._past_walls(plan.position[:2], z, E._axes(plan.yaw), grip) <= 0.0
    reach = np.asarray(space.center) + space.half_extent
    assert np.all(plan.position[:2] <= reach + 1e-9)  # within the action's reach
    moved = np.linalg.norm(plan.position[:2] - old.position[:2])
    assert 0 < moved <= E.MAX_INWARD + 1e-9 and not plan.reachable


def test_a_retry_plans_a_different_grasp_and_depth_ranks_before_margin(bin_gt):
    first = E.plan_grasp(bin_gt)
    again = E.plan_grasp(bin_gt, avoid=(first,))
    # The retry does not repeat the failed grasp: another point, height or yaw (≥ 20°).
    assert not E._tried(again.position, again.yaw, (first,))
    assert E._tried(first.position, first.yaw + math.pi, (first,))  # a half turn: the same
    assert again.reachable
    # Pads 2 cm deep at the smallest margin outrank 1 cm deep at the largest; past
    # GOOD_DEPTH the margin decides, then the depth.
    assert E._key(E.MARGINS[-1], 0.02, 0.01) > E._key(E.MARGINS[0], 0.01, 0.01)
    assert E._key(E.MARGINS[0], 0.02, 0.01) > E._key(E.MARGINS[-1], 0.03, 0.01)
    assert E._key(E.MARGINS[0], 0.03, 0.01) > E._key(E.MARGINS[0], 0.025, 0.02)
    # a centred tool point outranks one moved along the pads, whatever their margins
    assert E._key(E.MARGINS[-1], 0.02, 0.01) > E._key(E.MARGINS[0], 0.02, 0.01, centred=False)


def test_overlap_test_on_known_rectangles():
    axes = np.eye(2)
    square = E.Parts([np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)])
    assert square.any_overlap(np.array([1.4, 0.5]), axes, np.array([0.5, 0.5]))
    assert not square.any_overlap(np.array([1.6, 0.5]), axes, np.array([0.5, 0.5]))
    # A diamond whose corner points at the rectangle's corner: separated only diagonally.
    diamond = E.Parts([np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], float)])
    assert not diamond.any_overlap(np.array([1.2, 1.2]), axes, np.array([0.5, 0.5]))
    assert not E.Parts([]).any_overlap(np.zeros(2), axes, np.ones(2))


def test_part_above_a_box_is_its_cross_section():
    box = np.array([[x, y, z] for x in (-1, 1) for y in (-2, 2) for z in (0, 1)], float)
    part = E._part_above(box, 0.5)
    assert part[:, 0].min() == pytest.approx(-1) and part[:, 1].max() == pytest.approx(2)
    assert len(E._part_above(box, 2.0)) == 0


def test_noise_tier_and_unknown_policy():
    env = ClutterGraspEnv(config=LONE)
    try:
        obs, info = env.reset(seed=1)
        clean = make_policy("expert", env, 0).act(obs, info)
        noisy = make_policy("expert", env, 0, noise_std=0.1).act(obs, info)
        assert not np.allclose(clean, noisy) and np.all(np.abs(noisy) <= 1)
    finally:
        env.close()
    assert POLICIES == ("scripted", "scripted-clean", "expert")
    with pytest.raises(ConfigError, match="unknown policy 'exprt'"):
        make_policy("exprt", None, 0)


def test_held_object_prefers_the_target_over_a_lower_id_neighbour():
    """Two boxes stacked between the pads: both pads touch both. The lower id is the neighbour;
    the target (the upper box) is held: the gripper contains it."""
    client = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, 0, physicsClientId=client)
        robot = Robot(client, (0.0, 0.0, PEDESTAL_HEIGHT))
        robot.reset_arm(robot.ik(np.array([0.45, 0.0, 0.3]), 0.0), robot.max_opening)
        tcp, _ = robot.tcp_pose()
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.01, 0.02, 0.008],
                                       physicsClientId=client)  # fmt: skip
        low = p.createMultiBody(0.05, shape, basePosition=tcp + [0, 0, 0.012],
                                physicsClientId=client)  # fmt: skip
        high = p.createMultiBody(0.05, shape, basePosition=tcp + [0, 0, 0.03],
                                 physicsClientId=client)  # fmt: skip
        assert low < high
        robot.drive_fingers(0.0, 40.0)
        for _ in range(120):
            p.stepSimulation(physicsClientId=client)
        assert robot.held_object((low, high)) == low  # no target named: the lowest id
        assert robot.held_object((low, high), target=high) == high
        assert robot.held_object((low,), target=high) == low  # the target not a candidate
    finally:
        p.disconnect(client)


def test_classify_outcomes():
    def info(**kw):
        base = {"success": False, "collision": False, "target_id": 5, "held_id": -1}
        return {**base, **kw}

    assert classify([info(), info(success=True, held_id=5)]) == "success"
    assert classify([info(), info(collision=True)]) == "collision"
    assert classify([info(held_id=5), info()]) == "lost"
    assert classify([info(held_id=3), info(held_id=3)]) == "other"
    assert classify([info(), info()]) == "empty"
    assert classify([info()], attempts=["empty", "held"]) == "lost"
    assert classify([info()], attempts=["other"]) == "other"


def test_play_bins_pairs_policies_on_the_same_bins():
    a = play_bins(LONE, "scripted-clean", bins=2, seed=5)
    b = play_bins(LONE, "expert", bins=2, seed=5)
    assert [r["target"] for r in a] == [r["target"] for r in b]
    assert all(r["reachable"] is None for r in a) and all(r["clearance"] is not None for r in b)
