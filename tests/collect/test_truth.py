"""The scene truth (the expert's inputs as a vector), on hand-built box scenes and in the env."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from graspsrl.collect import ClutterGraspEnv, world, world_config
from graspsrl.collect.truth import (
    CELL,
    GRID,
    LENGTH_SCALE,
    PLAN_DIM,
    SCENE_DIM,
    cell_centres,
    grasp_plan,
    scaled,
    scene_truth,
)


def _box(client: int, size: tuple[float, float, float], xy: tuple[float, float], yaw: float) -> int:
    """A static box (a convex mesh, so getMeshData gives its 8 corners) lying on the floor."""
    hx, hy, hz = (s / 2 for s in size)
    corners = [[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    shape = p.createCollisionShape(p.GEOM_MESH, vertices=corners, physicsClientId=client)
    orn = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    pos = [xy[0], xy[1], world.FLOOR_Z + hz]
    return p.createMultiBody(0.0, shape, -1, pos, orn, physicsClientId=client)


@pytest.fixture()
def client():
    c = p.connect(p.DIRECT)
    yield c
    p.disconnect(c)


def test_scene_truth_of_a_box_beside_a_neighbour_by_hand(client: int) -> None:
    cx, cy = world.BIN_CENTER
    theta = math.pi / 6  # the target's long side along (cos θ, sin θ), its narrow side across
    centre = np.array([cx + 0.05, cy - 0.02])
    target = _box(client, (0.10, 0.04, 0.03), tuple(centre), theta)
    u = np.array([-math.sin(theta), math.cos(theta)])  # the closing direction across it
    near = _box(client, (0.04, 0.04, 0.06), tuple(centre + 0.06 * u), theta)
    far = _box(client, (0.04, 0.04, 0.08), (cx - 0.15, cy + 0.15), 0.0)  # beyond the map
    tool = np.array([cx, cy, 0.30, 0.0])

    s = scene_truth(client, target, [target, near, far], tool)
    assert s.shape == (SCENE_DIM,) == (48,) and s.dtype == np.float32
    np.testing.assert_allclose(s[0:2], centre - tool[:2], atol=2e-3)  # the top view's centre
    top = world.FLOOR_Z + 0.03
    np.testing.assert_allclose(s[2:4], [top - tool[2], 0.03], atol=1e-4)
    # the wrist yaw that closes across the narrow side is θ itself: 2Δ = 60°
    np.testing.assert_allclose(s[4:6], [math.sin(2 * theta), math.cos(2 * theta)], atol=1e-5)
    np.testing.assert_allclose(s[6], 0.04, atol=1e-4)  # narrow width
    assert math.hypot(0.10, 0.04) * math.cos(math.radians(7.5)) - 1e-3 <= s[7] <= 0.1078
    half = world.BIN_INNER / 2
    walls = [centre[0] - (cx - half), cx + half - centre[0], centre[1] - (cy - half)]
    walls.append(cy + half - centre[1])
    np.testing.assert_allclose(s[8:12], walls, atol=2e-3)
    # the neighbour, 6 cm along the closing direction, covers the 4 cells at u = 4.5 and 7.5
    # cm, v = ±1.5 cm, at its top (6 cm); the target itself and the far box are not in the map
    cells = s[12:].reshape(GRID, GRID)
    expect = np.zeros((GRID, GRID))
    expect[4:6, 2:4] = 0.06
    np.testing.assert_allclose(cells, expect, atol=1e-5)
    np.testing.assert_allclose(scaled(s)[[2, 4, 6]], [s[2] / LENGTH_SCALE, s[4], s[6] / 0.1])


@pytest.mark.parametrize("theta", [math.pi / 6, -math.pi / 3, 0.49 * math.pi])
def test_the_grasp_plan_is_the_target_in_the_actions_units(client: int, theta: float) -> None:
    """``grasp_plan`` restates the scene truth in action values: the action that puts the tool
    over the top view's centre, at the target's top, across its narrow side; and the tool's own."""
    cx, cy = world.BIN_CENTER
    centre = np.array([cx - 0.04, cy + 0.07])
    target = _box(client, (0.10, 0.04, 0.03), tuple(centre), theta)
    ws = world.workspace(0.01)
    tool = np.array([cx + 0.02, cy - 0.03, 0.25, -0.7])
    s = scene_truth(client, target, [target], tool)
    plan = grasp_plan(s, tool, ws)
    assert plan.shape == (PLAN_DIM,) == (8,) and plan.dtype == np.float32
    # the plan's action, mapped back to the world, is the centre at the top, across the box
    pos, yaw = ws.to_world(plan[:4])
    np.testing.assert_allclose(pos[:2], centre, atol=2e-3)
    assert pos[2] == pytest.approx(world.FLOOR_Z + 0.03, abs=1e-4)
    off = (yaw - theta + math.pi / 2) % math.pi - math.pi / 2  # the same grasp a half turn on
    assert abs(off) <= math.pi / 48 + 1e-6  # within half a step of the 24 yaws tried
    assert -1.0 <= plan[3] <= 1.0
    np.testing.assert_allclose(plan[4:], ws.to_action(tool[:3], tool[3]), atol=1e-6)
    # a 1 cm step of the target is 1 cm / half_extent in action units: no metre-scale sums
    moved = _box(client, (0.10, 0.04, 0.03), (centre[0] + 0.01, centre[1]), theta)
    shifted = grasp_plan(scene_truth(client, moved, [moved], tool), tool, ws)
    assert shifted[0] - plan[0] == pytest.approx(0.01 / ws.half_extent, abs=0.02)


def test_cells_beyond_the_walls_read_the_walls_height(client: int) -> None:
    cx, cy = world.BIN_CENTER
    half = world.BIN_INNER / 2
    xy = (cx + half - 0.04, cy)  # 4 cm from the +x wall, lying along y
    target = _box(client, (0.04, 0.08, 0.02), xy, 0.0)
    s = scene_truth(client, target, [target], np.array([cx, cy, 0.3, 0.0]))
    cells = s[12:].reshape(GRID, GRID)
    # the narrow side is along x: the wrist yaw that closes across it is ±90°
    assert abs(s[4]) < 1e-5 and s[5] == pytest.approx(-1.0, abs=1e-5)
    # yaw -90° (the first of the narrow yaws): rows along u = +x, columns along v = -y
    centres = cell_centres(np.asarray(xy), np.array([1.0, 0.0]), np.array([0.0, -1.0]))
    outside = np.abs(centres[..., 0] - cx) > half
    assert outside.sum() == 12  # the two rows 5.5 and 8.5 cm along +x
    np.testing.assert_allclose(cells[outside], world.BIN_WALL_HEIGHT)
    np.testing.assert_allclose(cells[~outside], 0.0)
    assert pytest.approx(0.18) == CELL * GRID


def test_the_env_gives_scene_truth_only_when_asked() -> None:
    cfg = world_config("tiny")
    env = ClutterGraspEnv(config=cfg)
    try:
        _, info = env.reset(seed=5)
        assert "scene_truth" not in info
    finally:
        env.close()
    import dataclasses

    env = ClutterGraspEnv(config=dataclasses.replace(cfg, scene_truth=True))
    try:
        _, info = env.reset(seed=5)
        first = info["scene_truth"]
        assert first.shape == (SCENE_DIM,) and np.isfinite(first).all()
        plan = info["scene_plan"]
        assert plan.shape == (PLAN_DIM,) and np.isfinite(plan).all()
        g = info["gripper_pose"].astype(np.float64)
        np.testing.assert_allclose(plan, grasp_plan(first, g, env.workspace), atol=1e-6)
        _, _, _, _, info = env.step(np.array([0.0, 0.0, 0.0, 0.0, 1.0, -1.0], np.float32))
        moved = info["scene_truth"]
        # the tool moved, so the target relative to it did; its widths did not change
        assert not np.allclose(first[:3], moved[:3])
        np.testing.assert_allclose(first[6:8], moved[6:8], atol=5e-3)
    finally:
        env.close()
