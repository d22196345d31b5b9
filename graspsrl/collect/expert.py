"""``ExpertPolicy``: a privileged top-down grasp planner, the world's measured ceiling.

It reads ground truth only (:meth:`ClutterGraspEnv.ground_truth`: the collision meshes and
poses of the target, its neighbours and the bin), never the pixels, and plays the paper's action
space like any policy.

**Planning** (:func:`plan_grasp`). The fingertips close at ``z_g``: the target's top less a
depth of 60 % of its vertical extent, clipped to 1.2–4 cm, never below table level. For each of
:data:`YAWS` wrist yaws, the tool point goes to the centre of the target's part above ``z_g``
(its extent along the closing axis ``u`` and along the pads ``v``); where that centre lies
beyond the action's reach, to points moved along the pads by :data:`SHIFTS` and into reach
(:func:`_candidates`). The grasp is kept when

- the target's part above ``z_g`` fits between the open pads with ≥ :data:`TARGET_MARGIN` a side;
- no neighbour's part above ``z_g`` overlaps either open pad's column (the pad's box grown by the
  margin, from ``z_g`` up: the straight descent), nor the palm's column from the pads' top up;
- the pads and palm stay inside the bin's walls by the margin.

Overlap is a separating-axis test of each body's part above the cut (its mesh vertices above the
plane and the plane's crossings of every vertex pair, projected on the table) against the pad
and palm rectangles, over :data:`AXES` directions. The margins tried are :data:`MARGINS`, largest
first. Feasible grasps rank on their depth below the target's top up to :data:`GOOD_DEPTH`, then
on a centred tool point, then on the margin, then on the depth, then on the target's clearance
(:func:`_key`).
A target with no feasible grasp is *unreachable* from above (``plan.reachable`` is False); the
expert then tries the grasp that fits the target with the fewest neighbours in its pad and palm
columns (``plan.blockers``), then the best ranked; when none fits the target, the one that fits
it best, neighbours ignored.

**Acting.** Approach above the grasp at the start height (a retry: 15 cm above ``z_g``), open;
descend straight to ``z_g``; close there; lift 6 cm; lift to the start height; terminate once
the pads hold the target above the lift height. When a close or a lift comes up without the
target (``info["held_id"]``), it opens, re-plans on the scene as it is now, avoiding the grasps
that failed (:func:`_tried`), and tries again while the episode lasts (T = 15). Actions are
noise-free; ``noise_std`` σ adds zero-mean Gaussian noise in action units for noisier tiers
(``--noise``). Each attempt's outcome is kept in
``attempts`` (``empty``, ``other``, ``lost``, ``held``), so a study can class the last one.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p

from graspsrl.collect import world
from graspsrl.collect.arm import FINGER_SIZE, PALM_SIZE

YAWS = 24
"""Wrist yaws tried over [-π/2, π/2) (a parallel gripper is symmetric under a half turn)."""
MARGINS = (0.015, 0.01, 0.006, 0.003)
"""Clearances [m] to neighbours and walls tried, largest first."""
SHIFTS = (0.0, 0.007, -0.007, 0.014, -0.014)
"""Moves [m] of the tool point along the pads, from the centre of the target's part, tried at
a yaw whose centre lies beyond the action's reach (a target beside a wall). Moving the tool
point where the centre is within reach was tried and not kept: on v2's first 90 bins the moved
grasps, ranked on their margin, lost 8 targets that the centred ones held."""
PAD_COVER = 0.012
"""Least extent [m] of the target's part along the pads that they must still cover (all of it
when the part is narrower)."""
TARGET_MARGIN = 0.003
"""Least clearance [m] a side between the target's part above the cut and an open pad."""
AXES = 18
"""Directions of the separating-axis test (every 10°), besides the rectangles' own axes."""
LIFT_STEP = 0.06
"""First lift above the grasp height [m], after which the hold is checked."""
RETRY_CLEARANCE = 0.15
"""Height above the grasp [m] from which a retry approaches."""
CLEAR_STEPS = 12
"""Steps a clearing takes through the target's first hold: approach the blocker, descend,
close, lift, carry, let go, then the target's approach, descend, close, check, raise and end.
A clearing starts only while that many steps are left."""
DROP_INSET = 0.03
"""How far inside the workspace's corner a cleared neighbour is let go [m]."""
WALL_MARGIN = 0.008
"""Least clearance [m] between the open pads (or a low palm) and the bin's walls, whatever the
neighbours' margin: the arm tracks its targets to a few mm, and a touch of the wall ends the
episode (a collision)."""


@dataclass(frozen=True)
class GraspPlan:
    """A top-down grasp: tool point ``position`` (3,) [m, world], wrist ``yaw`` [rad]."""

    position: np.ndarray
    yaw: float
    reachable: bool
    """A grasp clear of neighbours and walls exists (at the smallest margin)."""
    margin: float
    """Clearance to neighbours and walls the chosen grasp keeps [m] (0 when unreachable)."""
    clearance: float
    """Clearance a side between the target's part above the cut and the open pads [m]."""
    blockers: tuple[int, ...] = ()
    """For a grasp that is not clear: the neighbours (body ids) in its pad or palm columns."""


def _world_points(client: int, body: int) -> np.ndarray:
    """Collision-mesh vertices (N,3) of ``body`` in the world [m]."""
    local = world.body_vertices(client, body)
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
    rot = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return local @ rot.T + np.asarray(pos)


def _part_above(points: np.ndarray, z: float) -> np.ndarray:
    """The table-plane (x, y) points (M,2) spanning a convex body's part above height ``z``: its
    vertices above, and the plane's crossings of every (above, below) vertex pair."""
    above = points[points[:, 2] >= z]
    below = points[points[:, 2] < z]
    if len(above) == 0:
        return np.zeros((0, 2))
    if len(below) == 0:
        return _hull(above[:, :2])
    # The plane's crossings of the pairs of vertices extreme in the table plane (the hull of
    # every pair's crossing is the exact cut; these pairs span it to within a few mm).
    above, below = above[_hull_index(above[:, :2])], below[_hull_index(below[:, :2])]
    a = above[:, None, :]
    b = below[None, :, :]
    t = (z - b[..., 2]) / (a[..., 2] - b[..., 2])  # (A, B) in (0, 1]
    cross = b[..., :2] + t[..., None] * (a[..., :2] - b[..., :2])
    return _hull(np.concatenate([above[:, :2], cross.reshape(-1, 2)]))


def _hull_index(points: np.ndarray) -> np.ndarray:
    """Indices of the 2-D convex hull's vertices among points (M,2)."""
    import cv2

    if len(points) < 3:
        return np.arange(len(points))
    return cv2.convexHull(points.astype(np.float32), returnPoints=False).reshape(-1)


def _hull(points: np.ndarray) -> np.ndarray:
    """The 2-D convex hull's vertices (K,2) of points (M,2) [m] (OpenCV's, in float32)."""
    import cv2

    if len(points) < 3:
        return points
    hull = cv2.convexHull(points.astype(np.float32))
    return hull.reshape(-1, 2).astype(np.float64)


_CORNERS = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.float64)


class Parts:
    """Several convex bodies' parts above one height, stacked for a vectorized overlap test:
    ``points`` (K,2) [m] and ``starts`` (B,) where each body's hull begins."""

    def __init__(self, parts: list[np.ndarray]) -> None:
        parts = [q for q in parts if len(q)]
        self.empty = not parts
        self.points = np.concatenate(parts) if parts else np.zeros((0, 2))
        self.starts = np.cumsum([0] + [len(q) for q in parts[:-1]]) if parts else np.zeros(0, int)

    def any_overlap(self, centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> bool:
        """Separating-axis test: does any body's hull overlap the rectangle (``centre`` (2,),
        unit ``axes`` (2,2) rows u, v, half sizes ``half`` (2,))? Tested on the rectangle's axes
        and :data:`AXES` more directions (conservative: shapes separated only along an untested
        direction count as overlapping)."""
        return bool(self.overlapping(centre, axes, half).any())

    def overlapping(self, centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> np.ndarray:
        """Per body (B,) bool: does its hull overlap the rectangle (as :meth:`any_overlap`)?"""
        if self.empty:
            return np.zeros(0, dtype=bool)
        dirs = np.concatenate([axes, _DIRS])  # (D, 2)
        proj = (self.points - centre) @ dirs.T  # (K, D)
        lo = np.minimum.reduceat(proj, self.starts, axis=0)  # (B, D)
        hi = np.maximum.reduceat(proj, self.starts, axis=0)
        rproj = (_CORNERS * half) @ axes @ dirs.T  # (4, D)
        separated = (lo > rproj.max(axis=0)) | (hi < rproj.min(axis=0))  # (B, D)
        return ~separated.any(axis=1)


_DIRS = np.stack(
    [np.cos(np.linspace(0, math.pi, AXES, endpoint=False)),
     np.sin(np.linspace(0, math.pi, AXES, endpoint=False))], axis=1
)  # fmt: skip


MIN_DEPTH = 0.01
"""Least depth [m] of the pads below the target's top."""
LEVEL_STEP = 0.005
"""Step [m] between the grasp heights tried, from the deepest up to the shallowest."""
GOOD_DEPTH = 0.02
"""Pad depth below the target's top [m] that a grasp is ranked on before its margin: a shallower
close pinches the top edge, which is rounded or slanted on most shapes, and slips in the lift."""


def grasp_height(target: np.ndarray, table_z: float) -> float:
    """The deepest fingertip height ``z_g`` [m, world] for a target's vertices (N,3): its top
    less 60 % of its vertical extent (clipped to 1.2–4 cm), never below table level."""
    top, bottom = float(target[:, 2].max()), float(target[:, 2].min())
    depth = float(np.clip(0.6 * (top - bottom), 0.012, 0.04))
    return max(table_z, top - depth)


def _key(margin: float, depth: float, clearance: float, centred: bool = True) -> tuple[float, ...]:
    """A feasible grasp's rank (larger is better): depth up to :data:`GOOD_DEPTH`, then a tool
    point at the centre of the target's part (not moved along the pads or into reach), then the
    neighbours' margin, then the depth, then the target's clearance. A grasp moved off the
    centre (a target beyond the action's reach) ranks below a centred one of the same depth."""
    return (round(min(depth, GOOD_DEPTH), 4), float(centred), margin, round(depth, 4), clearance)


def _tried(position: np.ndarray, yaw: float, avoid: tuple[GraspPlan, ...]) -> bool:
    """Whether a grasp repeats a failed one: within 1 cm, 3 mm in height and 20° of yaw."""
    for old in avoid:
        dyaw = abs((yaw - old.yaw + math.pi / 2) % math.pi - math.pi / 2)
        if (
            np.linalg.norm(position[:2] - old.position[:2]) < 0.01
            and abs(position[2] - old.position[2]) < 0.003
            and dyaw < math.radians(20)
        ):
            return True
    return False


def plan_grasp(
    gt: dict[str, Any], avoid: tuple[GraspPlan, ...] = (), exclude: tuple[int, ...] = ()
) -> GraspPlan:
    """The best top-down grasp of ``gt["target"]`` (see the module doc); ``gt`` is
    :meth:`ClutterGraspEnv.ground_truth`.

    Heights are tried from the deepest (:func:`grasp_height`) up to :data:`MIN_DEPTH` below the
    target's top in :data:`LEVEL_STEP` steps: a pad column blocked by a neighbour lower than the
    target may still close higher up. Grasps that repeat one in ``avoid`` (the attempts that
    failed this episode) are taken only when nothing else is feasible. Bodies in ``exclude``
    (one the gripper carries away) are not neighbours.
    """
    client, robot, ws = gt["client"], gt["robot"], gt["workspace"]
    target = int(gt["target"])
    table_z = world.FLOOR_Z + ws.z_low
    tpoints = _world_points(client, target)
    top = float(tpoints[:, 2].max())
    levels = grasp_levels(tpoints, table_z)
    ids = [int(b) for b in gt["objects"] if int(b) != target and int(b) not in exclude]
    others = [_world_points(client, b) for b in ids]
    finger = FINGER_SIZE[2]
    grip = _gripper(robot)
    picks = _Picks()
    for z_g in levels:
        t_part = _part_above(tpoints, z_g)
        if len(t_part) == 0:  # a target lower than table level: close over its outline
            t_part = _hull(tpoints[:, :2])
        pads = _parts_above(ids, others, z_g)
        palm = _parts_above(ids, others, z_g + finger)
        depth = min(top - z_g, 0.03)
        for yaw, axes, centre, clearance, centred in _candidates(t_part, grip, ws):
            if not _clear_of_walls(centre, z_g, axes, grip, 0.0):
                continue
            position = np.array([centre[0], centre[1], z_g])
            picks.offer_fallback(GraspPlan(position, yaw, False, 0.0, clearance))
            if clearance < TARGET_MARGIN:
                continue
            again = _tried(position, yaw, avoid)
            floor = picks.repeat if again else picks.best
            for margin in MARGINS:
                key = _key(margin, depth, clearance, centred)
                if floor is not None and key <= floor[0]:
                    break
                if _clear(centre, z_g, axes, grip, margin, pads[1], palm[1]):
                    picks.offer_clear(key, GraspPlan(position, yaw, True, margin, clearance), again)
                    break
            if picks.best is None and picks.repeat is None:  # nothing clear yet: what blocks?
                hit = _blocking(centre, axes, grip, pads, palm)
                rank = (-float(len(hit)), *_key(MARGINS[-1], depth, clearance, centred))
                picks.offer_blocked(rank, GraspPlan(position, yaw, False, 0.0, clearance, hit))
    return picks.result() or _straight_down(tpoints, levels[0], ws, grip)


@dataclass
class _Picks:
    """:func:`plan_grasp`'s picks so far, each ``(rank, plan)``: the best clear grasp, the best
    clear one that repeats a failed attempt, the blocked one with the fewest neighbours in its
    columns, and the one that fits the target best, neighbours ignored."""

    best: tuple[tuple[float, ...], GraspPlan] | None = None
    repeat: tuple[tuple[float, ...], GraspPlan] | None = None
    fewest: tuple[tuple[float, ...], GraspPlan] | None = None
    fallback: tuple[float, GraspPlan] | None = None

    def offer_clear(self, key: tuple[float, ...], plan: GraspPlan, again: bool) -> None:
        if again:
            self.repeat = (key, plan)
        else:
            self.best = (key, plan)

    def offer_blocked(self, rank: tuple[float, ...], plan: GraspPlan) -> None:
        if self.fewest is None or rank > self.fewest[0]:
            self.fewest = (rank, plan)

    def offer_fallback(self, plan: GraspPlan) -> None:
        if self.fallback is None or plan.clearance > self.fallback[0]:
            self.fallback = (plan.clearance, plan)

    def result(self) -> GraspPlan | None:
        for pick in (self.best, self.repeat, self.fewest, self.fallback):
            if pick is not None:
                return pick[1]
        return None


def _blocking(
    centre: np.ndarray,
    axes: np.ndarray,
    grip: _Gripper,
    pads: tuple[np.ndarray, Parts],
    palm: tuple[np.ndarray, Parts],
) -> tuple[int, ...]:
    """The neighbours (sorted ids) whose parts overlap a pad's or the palm's column at the
    smallest margin (:data:`MARGINS`), for a tool point ``centre`` (2,) and ``axes`` (2,2)."""
    margin = MARGINS[-1]
    (pad_ids, pad_parts), (palm_ids, palm_parts) = pads, palm
    rects, half = grip.pads(centre, axes[0], margin)
    hit = set(pad_ids[pad_parts.overlapping(rects[0], axes, half)].tolist())
    hit |= set(pad_ids[pad_parts.overlapping(rects[1], axes, half)].tolist())
    hit |= set(palm_ids[palm_parts.overlapping(centre, axes, grip.palm_half + margin)].tolist())
    return tuple(sorted(hit))


def _gripper(robot: Any) -> _Gripper:
    thick = FINGER_SIZE[1]
    palm_half = np.array([max(PALM_SIZE[1], robot.stroke + 2 * thick + 0.016), PALM_SIZE[0]]) / 2
    return _Gripper(robot.max_opening, thick, robot.pad_width, palm_half)


def find_blocker(gt: dict[str, Any]) -> int | None:
    """The one neighbour (a body id) whose removal would free a top-down grasp of the target,
    or None: when the target has no clear grasp, and the unclear grasp with the fewest
    neighbours in its pad or palm columns at the smallest margin (:func:`plan_grasp`'s pick) has
    exactly one, that one."""
    plan = plan_grasp(gt)
    return plan.blockers[0] if not plan.reachable and len(plan.blockers) == 1 else None


def _parts_above(ids: list[int], points: list[np.ndarray], z: float) -> tuple[np.ndarray, Parts]:
    """The bodies (ids (B,)) with a part above height ``z`` [m], and those parts."""
    kept = [(b, _part_above(q, z)) for b, q in zip(ids, points, strict=True) if q[:, 2].max() >= z]
    kept = [(b, q) for b, q in kept if len(q)]
    return np.array([b for b, _ in kept], dtype=int), Parts([q for _, q in kept])


def drop_point(target_xy: np.ndarray, ws: world.Workspace) -> np.ndarray:
    """Where a cleared neighbour is let go (x, y) [m]: the workspace corner farthest from the
    target, :data:`DROP_INSET` inside it."""
    half = ws.half_extent - DROP_INSET
    corners = np.asarray(ws.center) + half * _CORNERS
    return corners[int(np.argmax(np.linalg.norm(corners - target_xy, axis=1)))]


def grasp_levels(target: np.ndarray, table_z: float) -> list[float]:
    """The fingertip heights [m, world] tried for a target's vertices (N,3): from the deepest
    (:func:`grasp_height`) up to :data:`MIN_DEPTH` below its top, :data:`LEVEL_STEP` apart."""
    top = float(target[:, 2].max())
    levels = [grasp_height(target, table_z)]
    while levels[-1] + LEVEL_STEP <= top - MIN_DEPTH:
        levels.append(levels[-1] + LEVEL_STEP)
    return levels


def _straight_down(
    target: np.ndarray, z: float, ws: world.Workspace, grip: _Gripper | None = None
) -> GraspPlan:
    """When no grasp keeps the pads off the walls: straight down near the target's centre.

    Without ``grip``, over the centre (within reach) at yaw 0. With it, the yaw and the
    smallest move of the tool point towards the bin's centre (in :data:`INWARD_STEP` steps) that
    keep the open pads and palm off the walls, the pads along the nearest wall: such a close
    may pinch the target's edge or come up empty, but it does not end the episode. Yaw 0 over
    the centre put a finger on the wall's top beside most such targets (12 of the expert's 20
    collisions in 245 bins of the 55-object, 10 cm-stroke row)."""
    centre = target[:, :2].mean(axis=0)
    centre = np.asarray(ws.center) + np.clip(centre - ws.center, -ws.half_extent, ws.half_extent)
    if grip is None:
        return GraspPlan(np.array([centre[0], centre[1], z]), 0.0, False, 0.0, 0.0)
    inward = np.asarray(ws.center) - centre
    inward = inward / max(float(np.linalg.norm(inward)), 1e-9)
    yaws = np.linspace(-math.pi / 2, math.pi / 2, YAWS, endpoint=False)
    best: tuple[float, float, np.ndarray] | None = None
    for step in range(int(MAX_INWARD / INWARD_STEP) + 1):
        point = centre + step * INWARD_STEP * inward
        for yaw in yaws:
            past = _past_walls(point, z, _axes(float(yaw)), grip)
            if best is None or past < best[0]:
                best = (past, float(yaw), point)
        if best is not None and best[0] <= 0.0:
            break
    assert best is not None
    _, yaw, point = best
    return GraspPlan(np.array([point[0], point[1], z]), yaw, False, 0.0, 0.0)


INWARD_STEP = 0.005
"""Step [m] of :func:`_straight_down`'s move of the tool point away from the walls."""
MAX_INWARD = 0.06
"""Farthest [m] :func:`_straight_down` moves the tool point away from the walls."""


def _axes(yaw: float) -> np.ndarray:
    """The grasp axes (2,2) of a wrist ``yaw``: rows u (the closing direction), v (the pads)."""
    return np.array([[-math.sin(yaw), math.cos(yaw)], [math.cos(yaw), math.sin(yaw)]])


def _past_walls(
    centre: np.ndarray, z_g: float, axes: np.ndarray, grip: _Gripper, margin: float = WALL_MARGIN
) -> float:
    """How far [m] the open pads (and the palm, where it is below the walls' top), grown by
    ``margin``, reach past the bin's inner walls at a tool point ``centre`` (2,); 0 or less
    when they stay inside."""
    pads, pad_half = grip.pads(centre, axes[0], margin)
    rects = [(c, pad_half) for c in pads]
    if z_g + FINGER_SIZE[2] < world.FLOOR_Z + world.BIN_WALL_HEIGHT + margin:
        rects.append((centre, grip.palm_half + margin))  # the palm is below the walls' top
    inner = np.asarray(world.BIN_CENTER)
    return max(
        float((np.abs(_CORNERS * half @ axes + c - inner) - world.BIN_INNER / 2).max())
        for c, half in rects
    )


def _centred(part: np.ndarray, yaw: float, opening: float) -> tuple[np.ndarray, np.ndarray, float]:
    """For a wrist ``yaw``: the grasp axes (2,2) (rows u: the fingers' closing direction, the
    tool's y axis, and v: along the pads), the centre (2,) [m] of the target's part (K,2)
    between the pads, and the clearance a side [m] it leaves inside the open pads."""
    u = np.array([-math.sin(yaw), math.cos(yaw)])
    v = np.array([math.cos(yaw), math.sin(yaw)])
    pu, pv = part @ u, part @ v
    centre = 0.5 * (pu.max() + pu.min()) * u + 0.5 * (pv.max() + pv.min()) * v
    return np.stack([u, v]), centre, opening - 0.5 * float(pu.max() - pu.min())


def _candidates(
    part: np.ndarray, grip: _Gripper, ws: world.Workspace
) -> Iterator[tuple[float, np.ndarray, np.ndarray, float, bool]]:
    """The tool points tried for the target's part above the cut (K,2): for each of
    :data:`YAWS` yaws, its centre between the pads when that lies within the action's reach (the
    workspace, 3 cm inside the walls). Otherwise that centre moved along the pads by
    :data:`SHIFTS` and brought into reach, each kept while the pads still cover
    :data:`PAD_COVER` of the part's extent along them: a target beside a wall is then grasped
    with the pads along it. Yields ``(yaw [rad], axes (2,2), centre (2,) [m], clearance a side
    [m], centred)``; the clearance is the room left between the part and the nearer open pad,
    and ``centred`` says the point was not moved."""
    lo = np.asarray(ws.center) - ws.half_extent
    hi = np.asarray(ws.center) + ws.half_extent
    for yaw in np.linspace(-math.pi / 2, math.pi / 2, YAWS, endpoint=False):
        axes, centre, clearance = _centred(part, float(yaw), grip.opening)
        if np.all((lo <= centre) & (centre <= hi)):  # within reach: the centre only
            yield float(yaw), axes, centre, clearance, True
            continue
        pu, pv = part @ axes[0], part @ axes[1]
        cover = min(PAD_COVER, float(pv.max() - pv.min()))
        seen: list[np.ndarray] = []
        for shift in SHIFTS:
            c = np.clip(centre + shift * axes[1], lo, hi)
            if any(float(np.abs(c - q).max()) < 1e-4 for q in seen):
                continue
            seen.append(c)
            cu, cv = float(c @ axes[0]), float(c @ axes[1])
            overlap = min(pv.max(), cv + grip.pad_w / 2) - max(pv.min(), cv - grip.pad_w / 2)
            if overlap < cover - 1e-9:
                continue
            clearance = grip.opening - float(np.abs(pu - cu).max())
            yield float(yaw), axes, c, clearance, False


@dataclass(frozen=True)
class _Gripper:
    """The open gripper seen from above [m]: each pad's inner face at ``opening`` from the
    centre line, ``thick`` deep along the closing axis and ``pad_w`` wide; the palm's half
    sizes (2,) along (closing axis, pads)."""

    opening: float
    thick: float
    pad_w: float
    palm_half: np.ndarray

    def pads(self, centre: np.ndarray, u: np.ndarray, margin: float) -> tuple[list, np.ndarray]:
        """Both pads' rectangle centres (2,) and their half sizes (2,), grown by ``margin``."""
        half = np.array([self.thick / 2 + margin, self.pad_w / 2 + margin])
        return [centre + s * (self.opening + self.thick / 2) * u for s in (1.0, -1.0)], half


def _clear_of_walls(
    centre: np.ndarray, z_g: float, axes: np.ndarray, grip: _Gripper, margin: float
) -> bool:
    """Whether the open pads (and the palm, where it is below the walls' top) keep ``margin``
    [m], and at least :data:`WALL_MARGIN`, inside the bin's walls."""
    return _past_walls(centre, z_g, axes, grip, max(margin, WALL_MARGIN)) <= 0.0


def _clear(
    centre: np.ndarray,
    z_g: float,
    axes: np.ndarray,
    grip: _Gripper,
    margin: float,
    parts_pad: Parts,
    parts_palm: Parts,
) -> bool:
    """Whether both pad columns and the palm column are clear of neighbours and walls."""
    if not _clear_of_walls(centre, z_g, axes, grip, margin):
        return False
    pads, pad_half = grip.pads(centre, axes[0], margin)
    if any(parts_pad.any_overlap(c, axes, pad_half) for c in pads):
        return False
    return not parts_palm.any_overlap(centre, axes, grip.palm_half + margin)


class ExpertPolicy:
    """The privileged expert: ``act(obs, info) -> (6,) float32`` in [-1, 1].

    ``env`` is the :class:`~graspsrl.collect.env.ClutterGraspEnv` it acts in (read through
    ``ground_truth()``); ``noise_std`` σ in action units (0 = the noise-free expert).

    **Clearing.** When the target has no clear top-down grasp (``reachable`` False) but a single
    neighbour blocks one (:func:`find_blocker`), and that neighbour has a clear grasp itself,
    the expert first picks the neighbour, lifts it to the start height, carries it to the
    workspace corner farthest from the target (:func:`drop_point`) and opens there without
    moving, then grasps the target as usual: once per episode, while :data:`CLEAR_STEPS` steps
    are left.
    """

    def __init__(self, env: Any, seed: int | None = 0, *, noise_std: float = 0.0) -> None:
        self.env = env
        self.rng = np.random.default_rng(seed)
        self.noise_std = float(noise_std)
        self.plan: GraspPlan | None = None
        self.first_plan: GraspPlan | None = None
        """The target's plan at the episode's first step (the study's reachable share)."""
        self.plans: list[GraspPlan] = []
        """The plans of this episode's attempts on the target, in order."""
        self.attempts: list[str] = []
        """Each finished attempt's outcome: ``empty``, ``other``, ``lost`` or ``held``."""
        self.clearings: list[str] = []
        """Each clearing's outcome: ``held`` (the neighbour was lifted), ``empty`` or ``other``."""
        self._blocker = -1
        self._drop = np.zeros(2)
        self._phase = "approach"

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        step = int(info["step"])
        if step == 0:
            self._phase, self.plan, self.plans, self.attempts = "approach", None, [], []
            self.first_plan, self.clearings, self._blocker = None, [], -1
        gt = self.env.ground_truth()
        held = int(info["held_id"])
        target = int(gt["target"])
        ws = gt["workspace"]
        high = world.FLOOR_Z + ws.z_high
        max_steps = int(gt["config"].max_steps)
        last = step >= max_steps - 1
        phase = self._phase
        if phase.startswith("clear_"):
            out = self._clear_act(phase, gt, held, high)
            if isinstance(out, np.ndarray):
                return out
            phase = out
        if phase == "check" and held != target:
            self.attempts.append("empty" if held < 0 else "other")
            phase = "retry"
        elif phase in ("raise", "end") and held != target:
            self.attempts.append("lost")
            phase = "retry"
        if phase in ("approach", "retry"):
            return self._start(gt, phase, max_steps - step, high)
        plan = self.plan
        assert plan is not None
        z_g = float(plan.position[2])
        if phase == "descend":
            self._phase = "close"
            return self._action(plan, z_g, closed=False)
        if phase == "close":
            self._phase = "check"
            return self._action(plan, z_g, closed=True)
        if phase == "check":  # the target is between the pads: lift a little, then check again
            self._phase = "raise"
            return self._action(plan, z_g + LIFT_STEP, closed=True)
        if phase == "raise":
            self._phase = "end"
            return self._action(plan, high, closed=True, end=last)
        # "end": the pads hold the target at the start height
        self.attempts.append("held")
        return self._action(plan, high, closed=True, end=True)

    def _start(self, gt: dict[str, Any], phase: str, steps_left: int, high: float) -> np.ndarray:
        """An attempt's first step: plan (the target, or a neighbour to clear) and go above it."""
        plan = plan_grasp(gt, avoid=tuple(self.plans))
        if self.first_plan is None:
            self.first_plan = plan
        clearing = self._clearing(gt, plan, steps_left)
        if clearing is not None:
            self._blocker, plan = clearing
            self._phase = "clear_descend"
        else:
            self.plans.append(plan)
            self._phase = "descend"
        self.plan = plan
        z_g = float(plan.position[2])
        z = high if phase == "approach" else min(high, z_g + RETRY_CLEARANCE)
        return self._action(plan, z, closed=False)

    def _clear_act(
        self, phase: str, gt: dict[str, Any], held: int, high: float
    ) -> np.ndarray | str:
        """A clearing's step: its action, or the phase the target's grasp goes on from."""
        plan, target, ws = self.plan, int(gt["target"]), gt["workspace"]
        assert plan is not None
        z_g = float(plan.position[2])
        if phase == "clear_descend":
            self._phase = "clear_close"
            return self._action(plan, z_g, closed=False)
        if phase == "clear_close":
            self._phase = "clear_check"
            return self._action(plan, z_g, closed=True)
        if phase == "clear_check":
            if held == target:  # the clearing's close took the target: hold on to it
                return "check"
            if held == self._blocker:  # lift it straight up
                self._phase = "clear_carry"
                return self._action(plan, high, closed=True)
            self.clearings.append("empty" if held < 0 else "other")
            return "retry"
        if phase == "clear_carry":  # carry it over the corner farthest from the target
            if held != self._blocker:
                self.clearings.append("lost")
                return "retry"
            self._phase = "clear_drop"
            target_xy = _world_points(gt["client"], target)[:, :2].mean(axis=0)
            self._drop = drop_point(target_xy, ws)
            return self._action_at(self._drop, high, plan.yaw, closed=True)
        if phase == "clear_drop":  # let go there, without moving (a moving hand flings it)
            self.clearings.append("held")
            self._phase = "clear_away"
            return self._action_at(self._drop, high, plan.yaw, closed=False)
        # "clear_away": the neighbour is gone; approach the target
        plan = plan_grasp(gt, avoid=tuple(self.plans), exclude=(self._blocker,))
        self.plan = plan
        self.plans.append(plan)
        self._phase = "descend"
        return self._action(plan, high, closed=False)

    def _clearing(
        self, gt: dict[str, Any], plan: GraspPlan, steps_left: int
    ) -> tuple[int, GraspPlan] | None:
        """The neighbour to clear first and its grasp, or None (see the class doc)."""
        if plan.reachable or self.clearings or self._blocker >= 0 or steps_left < CLEAR_STEPS:
            return None
        if len(plan.blockers) != 1:
            return None
        blocker = plan.blockers[0]
        grasp = plan_grasp({**gt, "target": blocker})
        return (blocker, grasp) if grasp.reachable else None

    def _action(self, plan: GraspPlan, z: float, *, closed: bool, end: bool = False) -> np.ndarray:
        return self._action_at(plan.position[:2], z, plan.yaw, closed=closed, end=end)

    def _action_at(
        self, xy: np.ndarray, z: float, yaw: float, *, closed: bool, end: bool = False
    ) -> np.ndarray:
        ws = self.env.workspace
        xyzr = ws.to_action(np.array([xy[0], xy[1], z]), yaw)
        a = np.array([*xyzr, -1.0 if closed else 1.0, 1.0 if end else -1.0])
        if self.noise_std > 0:
            a = a + self.rng.normal(0.0, self.noise_std, size=6)
        return np.clip(a, -1.0, 1.0).astype(np.float32)
