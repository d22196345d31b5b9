"""The scene truth: what the privileged expert reads, as a fixed-size vector.

The ``truth`` baseline of RL reads 12 numbers (the target's pose relative to the tool, the tool
and the gripper's flags). The expert (:mod:`graspsrl.collect.expert`) plans from more: the
target's top-view extent and axis, its top, its neighbours and the walls. :func:`scene_truth`
gives those as :data:`SCENE_DIM` float32 numbers, so that a truth-state learner can be given
the expert's inputs (``rl train --encoder truth-scene``: the upper-bound input) and not only
the target's pose. It reads ground truth only (meshes and poses), never the pixels.

Layout (all lengths in metres; heights above the bin's floor unless said):

- ``[0:2]`` the centre of the target's top view (its box's centre across its narrow axis)
  relative to the tool point (x, y);
- ``[2]`` the target's top relative to the tool point (z); ``[3]`` its vertical extent;
- ``[4:6]`` ``sin 2Δ, cos 2Δ`` with Δ the wrist yaw that closes across the target's narrow
  width less the wrist's yaw (a parallel gripper is symmetric under a half turn);
- ``[6:8]`` the target's narrow and wide top-view widths (over :data:`YAWS` yaws);
- ``[8:12]`` the distances from that centre to the bin's four inner walls (−x, +x, −y, +y);
- ``[12:48]`` a :data:`GRID` × :data:`GRID` height map of the neighbours around the target, in
  the frame of the narrow-axis grasp (rows along the closing direction, columns along the
  pads), :data:`CELL` cells centred on the target: each cell is the highest top of a neighbour
  whose top view covers the cell's centre (0 where none), or the wall's height where the cell
  lies outside the bin.

:func:`grasp_plan` restates the head of that vector in the frame the action is written in
(``info["scene_plan"]``, ``rl train --encoder truth-plan``): where the target's top-view centre,
its top and its narrow-axis yaw lie, and where the tool is, as the action values
(:meth:`graspsrl.collect.world.Workspace.to_action`) that would put the tool there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from graspsrl.collect import world
from graspsrl.collect.expert import _hull, _world_points

GRID = 6
"""Cells a side of the neighbours' height map."""
CELL = 0.03
"""Size of a height-map cell [m] (the map spans 18 cm: a pad column and more either side)."""
YAWS = 24
"""Yaws over [-π/2, π/2) at which the target's top-view width is measured."""
SCENE_DIM = 12 + GRID * GRID
"""Length of :func:`scene_truth`'s vector (48)."""
LENGTH_SCALE = 0.1
"""What :func:`scaled` divides the vector's lengths and heights by [m], so that a network reads
numbers of order one (the sines and cosines are left as they are)."""
PLAN_DIM = 8
"""Length of :func:`grasp_plan`'s vector."""
NEAR = 0.2
"""Neighbours whose top-view centre lies farther than this from the target's [m] are not
looked at (the map's corners are 13 cm from its centre)."""


def scene_truth(
    client: int, target: int, objects: Sequence[int], gripper_pose: np.ndarray
) -> np.ndarray:
    """The scene truth of ``target`` among ``objects`` (body ids) for a tool at
    ``gripper_pose`` (4,) = (x, y, z [m, world], yaw [rad]): ``(SCENE_DIM,)`` float32 (layout in
    the module doc)."""
    g = np.asarray(gripper_pose, dtype=np.float64)
    points = _world_points(client, target)
    hull = _hull(points[:, :2])
    top, bottom = float(points[:, 2].max()), float(points[:, 2].min())
    yaws = -math.pi / 2 + math.pi * np.arange(YAWS) / YAWS
    u = np.stack([-np.sin(yaws), np.cos(yaws)], axis=1)  # (Y, 2) the closing directions
    proj = hull @ u.T  # (K, Y)
    widths = proj.max(axis=0) - proj.min(axis=0)
    k = int(np.argmin(widths))
    yaw, uk = float(yaws[k]), u[k]
    vk = np.array([math.cos(yaw), math.sin(yaw)])
    pu, pv = hull @ uk, hull @ vk
    centre = 0.5 * (pu.max() + pu.min()) * uk + 0.5 * (pv.max() + pv.min()) * vk
    cx, cy = world.BIN_CENTER
    half = world.BIN_INNER / 2
    walls = [centre[0] - (cx - half), cx + half - centre[0], centre[1] - (cy - half)]
    walls.append(cy + half - centre[1])
    delta = 2.0 * (yaw - float(g[3]))
    head = [
        centre[0] - g[0],
        centre[1] - g[1],
        top - g[2],
        top - bottom,
        math.sin(delta),
        math.cos(delta),
        float(widths.min()),
        float(widths.max()),
        *walls,
    ]
    cells = height_map(client, target, objects, centre, uk, vk)
    return np.concatenate([np.asarray(head), cells.ravel()]).astype(np.float32)


def cell_centres(centre: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World (x, y) [m] of the height map's cell centres, ``(GRID, GRID, 2)``: row ``i`` along
    ``u`` (the closing direction), column ``j`` along ``v`` (the pads), centred on ``centre``."""
    offsets = (np.arange(GRID) - (GRID - 1) / 2) * CELL
    return centre + offsets[:, None, None] * u + offsets[None, :, None] * v


def height_map(
    client: int,
    target: int,
    objects: Sequence[int],
    centre: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
) -> np.ndarray:
    """``(GRID, GRID)`` heights above the floor [m] around ``centre``: each cell the highest
    top of a neighbour (every object but ``target``) whose top-view hull covers the cell's
    centre, 0 where none does, and the bin wall's height outside the bin."""
    xy = cell_centres(centre, u, v).reshape(-1, 2)
    out: np.ndarray = np.zeros(len(xy))
    for body in objects:
        if body == target:
            continue
        pts = _world_points(client, body)
        if np.linalg.norm(pts[:, :2].mean(axis=0) - centre) > NEAR:
            continue
        inside = _inside_convex(_hull(pts[:, :2]), xy)
        top = float(pts[:, 2].max()) - world.FLOOR_Z
        out = np.where(inside, np.maximum(out, top), out)
    cx, cy = world.BIN_CENTER
    half = world.BIN_INNER / 2
    outside = (np.abs(xy[:, 0] - cx) > half) | (np.abs(xy[:, 1] - cy) > half)
    out[outside] = world.BIN_WALL_HEIGHT
    return out.reshape(GRID, GRID)


def _inside_convex(hull: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Whether each point of ``xy`` (M,2) lies inside the convex polygon ``hull`` (K,2), its
    vertices in order (either orientation), boundary included: ``(M,)`` bool."""
    if len(hull) < 3:
        return np.zeros(len(xy), dtype=bool)
    a = hull
    b = np.roll(hull, -1, axis=0)
    edge = b - a  # (K, 2)
    rel = xy[:, None, :] - a[None, :, :]  # (M, K, 2)
    cross = edge[None, :, 0] * rel[..., 1] - edge[None, :, 1] * rel[..., 0]  # (M, K)
    return (cross >= -1e-9).all(axis=1) | (cross <= 1e-9).all(axis=1)


def scaled(scene: np.ndarray) -> np.ndarray:
    """``scene`` (..., SCENE_DIM) with its lengths and heights divided by
    :data:`LENGTH_SCALE` (every entry but the sine and cosine at ``[4:6]``): float32, the same
    fixed scale for every run, so no dataset statistics are needed."""
    x = np.asarray(scene, np.float64)
    scale = np.full(SCENE_DIM, LENGTH_SCALE)
    scale[4:6] = 1.0
    return (x / scale).astype(np.float32)


def grasp_plan(
    scene: np.ndarray, gripper_pose: np.ndarray, workspace: world.Workspace
) -> np.ndarray:
    """The target's grasp geometry and the tool in the action's own units: ``(PLAN_DIM,)``
    float32.

    ``scene`` is :func:`scene_truth`'s ``(SCENE_DIM,)`` vector (unscaled, metres) for a tool at
    ``gripper_pose`` (4,) = (x, y, z [m, world], yaw [rad]); ``workspace`` is the world's
    (:func:`graspsrl.collect.world.workspace`). Layout:

    - ``[0:4]`` the action (x, y, z, yaw) that would put the tool point at the centre of the
      target's top view, at the height of its top, with the wrist across its narrow width
      (that yaw taken in [-π/2, π/2): a parallel gripper is symmetric under a half turn);
    - ``[4:8]`` the action (x, y, z, yaw) of where the tool is now.

    Not clipped to [-1, 1] (a target can lie outside the workspace's box). It holds nothing
    the scene truth does not: the same numbers, added up and written in the units the actor
    answers in, so that placing the tool over the target is an identity for the actor rather
    than a sum of metre-scale inputs.
    """
    s = np.asarray(scene, np.float64)
    g = np.asarray(gripper_pose, np.float64)
    centre = np.array([g[0] + s[0], g[1] + s[1], g[2] + s[2]])
    yaw = float(g[3]) + 0.5 * math.atan2(float(s[4]), float(s[5]))
    yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2
    plan = workspace.to_action(centre, yaw)
    tool = workspace.to_action(g[:3], float(g[3]))
    return np.concatenate([plan, tool]).astype(np.float32)
