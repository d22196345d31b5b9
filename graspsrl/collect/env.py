"""``ClutterGraspEnv``: the paper's grasping MDP on a UR5 over a cluttered bin (gymnasium).

Action ``a ∈ [-1, 1]⁶ = (x, y, z, r, g, e)`` (clipped): ``(x, y, z, r)`` map onto the world's
workspace (:func:`graspsrl.collect.world.workspace`: its lowest height is the config's
``table_level``) as the desired tool-point position and wrist yaw;
the gripper is commanded *open* when ``g > 0.5`` and *closed* otherwise; ``e > 0.5`` ends the
episode after this step. One step runs, in order:

1. an *open* command starts opening the fingers at once;
2. the arm follows IK targets on the straight line from the previous target to the new one
   (``waypoints`` of them over ``move_substeps`` physics substeps);
3. a *closed* command closes the fingers (position motors with ``gripper_force``; objects are
   held by friction only), then ``grip_substeps`` substeps run whatever the command;
4. one render gives the observation.

Termination and reward (exactly):

- ``terminated`` when ``e > 0.5`` or when any robot link touches the bin (a *collision*);
  ``truncated`` when neither happened and this was step ``max_steps`` (T = 15).
- *success* is judged on the last step only: the episode ended without collision, both finger
  pads touch the target (the gripper contains it, whatever else it holds beside it; with
  ``any_object_success``: any object) and the tool point is at least ``lift_height`` above the
  bin floor.
- reward = ``-step_penalty`` every step, plus ``success_reward`` on a successful last step
  (so ``-0.05`` per step and ``0.95`` on the last step of a success).

Between episodes (``reset()`` without a seed) the world persists: a grasped object is removed;
the fingers open and the arm returns to its start pose (``reset_substeps`` let a released object
fall back); objects that left the bin are removed; after a collision, or when the bin is empty,
the scene is rebuilt with ``num_objects`` new objects (``info["respawned"]``). Then a new target
is drawn uniformly from the objects the camera sees: those with at least ``target_min_pixels``
pixels in a 64×64 ray-cast segmentation of the fixed camera (:data:`VISIBILITY_SIZE`, the same
in every preset and renderer; 0 = all objects, as in v1; the most visible object when none has
that many).

``reset(seed=s)`` always rebuilds the scene from ``s``: the same seed gives byte-identical
observations and, with the same actions, identical episodes. All randomness flows from the
env's ``np_random``; each env owns one pybullet client (``p.DIRECT``). With the ``egl``
renderer a seeded reset starts a fresh client: the EGL plugin keeps state across
``resetSimulation`` (a third seeded reset in one client rendered 33,362 pixels differently
from the first two, the mask identical), and a fresh client renders byte-identically
(``tests/collect/test_determinism.py``; the cost is in ``bench/world_speed.py``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p
from gymnasium import spaces

from graspsrl.collect import world
from graspsrl.collect.arm import HOME_JOINTS, PEDESTAL_HEIGHT, Robot
from graspsrl.collect.config import WorldConfig, world_config

TIME_STEP = 1.0 / 240.0
"""Physics substep [s]."""
GRAVITY = -9.81
VISIBILITY_SIZE = 64
"""Side [px] of the ray-cast segmentation that decides which objects the target is drawn among."""


def _camera_rays(size: int) -> tuple[np.ndarray, np.ndarray]:
    """From and to points (size², 3) [m, world] of one ray per pixel centre of the fixed camera
    (its eye, field of view and far plane), row-major from the image's top-left pixel."""
    eye, look = np.asarray(world.CAMERA_EYE), np.asarray(world.CAMERA_TARGET)
    forward = (look - eye) / np.linalg.norm(look - eye)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = np.tan(np.radians(world.CAMERA_FOV_DEG) / 2)
    centres = (np.arange(size) + 0.5) / size * 2 - 1  # (size,) in (-1, 1)
    y, x = np.meshgrid(-centres, centres, indexing="ij")  # image rows go down
    dirs = forward + half * (x[..., None] * right + y[..., None] * up)  # (size, size, 3)
    dirs = dirs.reshape(-1, 3) / np.linalg.norm(dirs.reshape(-1, 3), axis=1, keepdims=True)
    start = np.broadcast_to(eye, dirs.shape) + world.CAMERA_NEAR * dirs
    return np.ascontiguousarray(start), eye + world.CAMERA_FAR * dirs


_RAYS = _camera_rays(VISIBILITY_SIZE)

Obs = dict[str, Any]
"""Observation: ``{"rgb": (H,W,3) uint8, "mask": (H,W) int16, "state": (2,) float32}``."""


class ClutterGraspEnv(gym.Env[Obs, np.ndarray]):
    """A UR5 + parallel gripper grasping a chosen target among objects in a bin.

    ``ClutterGraspEnv()`` (and ``gymnasium.make("graspsrl/ClutterGrasp-v0")``) is the paper's
    world; ``preset="tiny"`` is the same world at 128² (for tests), ``config=`` any world.

    Observation: ``rgb`` (H,W,3) uint8, ``mask`` (H,W) int16 (pybullet body id per pixel,
    -1 background), ``state`` (2,) float32 = (gripper open flag 0/1, tool-point height above
    the bin floor [m]). See the module docstring for the action, step order and reward.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        config: WorldConfig | dict[str, Any] | None = None,
        preset: str = "paper",
        render_mode: str | None = None,
    ) -> None:
        if isinstance(config, dict):  # a JSON world (an EnvSpec's kwargs: Minari, gym.make)
            from graspsrl.config import replace

            config = replace(world_config(preset), config)
        self.config = config if config is not None else world_config(preset)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            from graspsrl.errors import ConfigError

            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        cfg = self.config
        self.client = p.connect(p.DIRECT)
        if cfg.renderer == "egl":
            world.load_egl(self.client)
        self.camera = world.camera_spec(cfg.width, cfg.height)
        self.workspace = world.workspace(cfg.table_level)
        self.split = world.object_split(
            cfg.split_seed,
            cfg.num_train_objects,
            cfg.num_test_objects,
            selection=cfg.object_selection,
            scale=cfg.object_scale,
            stroke=cfg.stroke,
        )
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (cfg.height, cfg.width, 3), np.uint8),
                "mask": spaces.Box(-1, np.iinfo(np.int16).max, (cfg.height, cfg.width), np.int16),
                "state": spaces.Box(
                    np.array([0.0, -1.0], np.float32),
                    np.array([1.0, 2.0], np.float32),
                    (2,),
                    np.float32,
                ),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self._robot: Robot | None = None
        self._bin = -1
        self._objects: list[int] = []
        self._target = -1
        self._home_joints: list[float] = list(HOME_JOINTS)
        self._home_pose = (np.zeros(3), 0.0)
        self._last_target = (np.zeros(3), 0.0)
        self._open = True
        self._step_count = 0
        self._active = False
        self._needs_respawn = True
        self._remove_on_reset = -1
        self._held_at_end = -1
        self._last_rgb: np.ndarray | None = None

    # --- gymnasium API --------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        super().reset(seed=seed)
        respawned = False
        if seed is not None or self._robot is None:
            self._build(fresh_client=seed is not None)
            respawned = True
        else:
            self._end_episode_housekeeping()
            if self._needs_respawn or not self._objects:
                self._build()
                respawned = True
        self._needs_respawn = False
        self._remove_on_reset = -1
        self._held_at_end = -1
        candidates = self._visible_objects()
        self._target = int(candidates[int(self.np_random.integers(len(candidates)))])
        self._step_count = 0
        self._active = True
        self._open = True
        obs = self._observe()
        return obs, self._info(success=False, held=-1, collision=False, respawned=respawned)

    def step(self, action: np.ndarray) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        if not self._active:
            raise RuntimeError("step() called before reset() or after the episode ended")
        cfg = self.config
        robot = self._robot_ready()
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(6), -1.0, 1.0)
        goal = self.workspace.to_world(a)
        want_open = bool(a[4] > 0.5)
        end = bool(a[5] > 0.5)

        if want_open:
            robot.drive_fingers(robot.max_opening, cfg.gripper_force)
        collision = self._move(goal)
        if not want_open:
            robot.drive_fingers(0.0, cfg.gripper_force)
        collision = self._substeps(cfg.grip_substeps) or collision
        self._open = want_open
        self._step_count += 1

        held = robot.held_object(tuple(self._objects), self._target)
        terminated = end or collision
        truncated = not terminated and self._step_count >= cfg.max_steps
        done = terminated or truncated
        success = done and not collision and self._lifted(held)
        reward = -cfg.step_penalty + (cfg.success_reward if success else 0.0)
        if done:
            self._active = False
            self._needs_respawn = collision
            self._remove_on_reset = held if success else -1
            self._held_at_end = held
        obs = self._observe()
        info = self._info(success=success, held=held, collision=collision, respawned=False)
        return obs, float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The last observation's rgb (H,W,3) uint8 in ``rgb_array`` mode (no extra render)."""
        if self.render_mode != "rgb_array" or self._last_rgb is None:
            return None
        return self._last_rgb.copy()

    def close(self) -> None:
        if self.client >= 0 and p.isConnected(self.client):
            if self.config.renderer == "egl":
                with world.quiet_c_output():  # the EGL plugin says goodbye on stdout
                    p.disconnect(self.client)
            else:
                p.disconnect(self.client)
        self.client = -1
        super().close()

    # --- world building -------------------------------------------------------------------

    def _build(self, fresh_client: bool = False) -> None:
        """Empty the simulation and build plane, bin, robot and a fresh pile of objects.

        ``fresh_client`` (a seeded reset with the ``egl`` renderer) reconnects first, so the
        EGL plugin's state is new and the render a function of the seed alone.
        """
        if fresh_client and self.config.renderer == "egl" and self._robot is not None:
            with world.quiet_c_output():
                p.disconnect(self.client)
            self.client = p.connect(p.DIRECT)
            world.load_egl(self.client)
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, GRAVITY, physicsClientId=c)
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        p.setPhysicsEngineParameter(
            deterministicOverlappingPairs=1,
            numSolverIterations=self.config.solver_iterations,
            physicsClientId=c,
        )
        p.loadURDF(world.object_urdf("plane.urdf"), physicsClientId=c)
        self._bin = p.loadURDF(
            str(world.ASSETS / world.BIN_URDF), useFixedBase=True, physicsClientId=c
        )
        cfg = self.config
        robot = Robot(c, (0.0, 0.0, PEDESTAL_HEIGHT), stroke=cfg.stroke, pad_width=cfg.pad_width)
        robot.set_finger_friction(cfg.finger_friction, cfg.pad_spinning_friction)
        self._robot = robot
        home = self._home_pose_target()
        self._home_joints = self._solve_home(robot, home)
        self._home_pose = home
        # Park the arm beside the bin while the objects fall.
        parked = list(self._home_joints)
        parked[0] += 1.4
        robot.reset_arm(parked, robot.max_opening)
        robot.drive_fingers(robot.max_opening, self.config.gripper_force)
        names = self.split[self.config.split]
        self._objects = []
        while not self._objects:  # (all of a drop bouncing out of the bin is rare but possible)
            chosen = self.np_random.choice(len(names), size=self.config.num_objects, replace=False)
            self._objects = world.spawn_objects(
                c,
                [names[int(i)] for i in chosen],
                self.np_random,
                self.config.object_scale,
                self.config.drop_mode,
                self.config.drop_margin,
                self.config.object_collision,
            )
        self._go_home()

    def _home_pose_target(self) -> tuple[np.ndarray, float]:
        return self.workspace.to_world(np.array([0.0, 0.0, 1.0, 0.0]))

    @staticmethod
    def _solve_home(robot: Robot, home: tuple[np.ndarray, float]) -> list[float]:
        robot.reset_arm(list(HOME_JOINTS), robot.max_opening)
        q = list(HOME_JOINTS)
        for _ in range(3):
            q = robot.ik(home[0], home[1])
            robot.reset_arm(q, robot.max_opening)
        return q

    def _go_home(self) -> None:
        robot = self._robot_ready()
        robot.reset_arm(self._home_joints, robot.max_opening)
        robot.drive_fingers(robot.max_opening, self.config.gripper_force)
        self._last_target = self._home_pose

    def _end_episode_housekeeping(self) -> None:
        """Between episodes: remove a grasped object, open, go home, drop objects that left."""
        c = self.client
        if self._remove_on_reset >= 0:
            p.removeBody(self._remove_on_reset, physicsClientId=c)
            self._objects.remove(self._remove_on_reset)
        released = self._held_at_end >= 0 and self._held_at_end != self._remove_on_reset
        self._go_home()
        if released:
            self._substeps(self.config.reset_substeps)
        self._objects = world.discard_outside(c, self._objects)

    # --- stepping -------------------------------------------------------------------------

    def _move(self, goal: tuple[np.ndarray, float]) -> bool:
        """Drive the arm along IK waypoints from the last target to ``goal`` (position, yaw).

        Returns whether the robot touched the bin during the move.
        """
        robot = self._robot_ready()
        start_pos, start_yaw = self._last_target
        goal_pos, goal_yaw = goal
        n = self.config.waypoints
        total = self.config.move_substeps
        done_substeps = 0
        collision = False
        for k in range(1, n + 1):
            f = k / n
            q = robot.ik(
                start_pos + f * (goal_pos - start_pos), start_yaw + f * (goal_yaw - start_yaw)
            )
            robot.drive_arm(q)
            upto = (total * k) // n
            collision = self._substeps(upto - done_substeps) or collision
            done_substeps = upto
        self._last_target = (goal_pos, goal_yaw)
        return collision

    def _substeps(self, n: int) -> bool:
        """Run ``n`` physics substeps; returns whether the robot touched the bin in any of them."""
        c, robot, bin_id = self.client, self._robot_ready().body, self._bin
        touched = False
        for _ in range(n):
            p.stepSimulation(physicsClientId=c)
            touched = touched or bool(
                p.getContactPoints(bodyA=robot, bodyB=bin_id, physicsClientId=c)
            )
        return touched

    def _lifted(self, held: int) -> bool:
        if held < 0 or (held != self._target and not self.config.any_object_success):
            return False
        return self._tool_height() >= self.config.lift_height

    def _tool_height(self) -> float:
        pos, _ = self._robot_ready().tcp_pose()
        return float(pos[2] - world.FLOOR_Z)

    def _visible_objects(self) -> list[int]:
        """The objects the target may be drawn among (see the module doc), in bin order."""
        need = self.config.target_min_pixels
        if need <= 0:
            return list(self._objects)
        counts = self.visible_pixels()
        seen = [o for o in self._objects if counts.get(o, 0) >= need]
        if seen:
            return seen
        return [max(self._objects, key=lambda o: (counts.get(o, 0), -o))]

    def visible_pixels(self) -> dict[int, int]:
        """Pixels of each body in a :data:`VISIBILITY_SIZE`² ray-cast segmentation of the fixed
        camera: one ray through each pixel centre (``rayTestBatch``), so the count is the same
        at every preset's render size and with every renderer: ``{body id: pixels}``."""
        hits = p.rayTestBatch(
            _RAYS[0].tolist(), _RAYS[1].tolist(), numThreads=1, physicsClientId=self.client
        )
        ids = np.fromiter((h[0] for h in hits), dtype=np.int64, count=len(hits))
        found, counts = np.unique(ids[ids >= 0], return_counts=True)
        return {int(i): int(n) for i, n in zip(found, counts, strict=True)}

    def ground_truth(self) -> dict[str, Any]:
        """What a privileged policy may read (never an observation): the pybullet ``client``,
        ``robot`` (:class:`Robot`: stroke, pads), ``target`` and ``objects`` (body ids), ``bin``
        (its body id), the ``workspace`` and the ``config``."""
        return {
            "client": self.client,
            "robot": self._robot_ready(),
            "target": self._target,
            "objects": tuple(self._objects),
            "bin": self._bin,
            "workspace": self.workspace,
            "config": self.config,
        }

    # --- observation and info -------------------------------------------------------------

    def _render(self) -> tuple[np.ndarray, np.ndarray]:
        """rgb (H,W,3) uint8 and mask (H,W) int16 from one render of the fixed camera."""
        return world.render(self.client, self.camera, self.config.renderer)

    def _observe(self) -> Obs:
        if self.config.render_images:
            rgb, mask = self._render()
        else:  # nothing reads the camera: black frames of the observation's shapes
            cfg = self.config
            rgb = np.zeros((cfg.height, cfg.width, 3), np.uint8)
            mask = np.zeros((cfg.height, cfg.width), np.int16)
        self._last_rgb = rgb
        state = np.array([1.0 if self._open else 0.0, self._tool_height()], dtype=np.float32)
        return {"rgb": rgb, "mask": mask, "state": state}

    def _info(
        self, *, success: bool, held: int, collision: bool, respawned: bool
    ) -> dict[str, Any]:
        robot = self._robot_ready()
        pos, yaw = robot.tcp_pose()
        tpos, torn = p.getBasePositionAndOrientation(self._target, physicsClientId=self.client)
        grasped = held == self._target and self._tool_height() >= self.config.lift_height
        info: dict[str, Any] = {
            "success": bool(success),
            "target_id": int(self._target),
            "robot_ids": (int(robot.body),),
            "gripper_pose": np.array([*pos, yaw], dtype=np.float32),
            "target_pose": np.array([*tpos, *torn], dtype=np.float32),
            "grasped": bool(grasped),
            "held_id": int(held),
            "object_ids": tuple(int(i) for i in self._objects),
            "object_indices": tuple(self._urdf_index(int(i)) for i in self._objects),
            "step": int(self._step_count),
            "respawned": bool(respawned),
            "collision": bool(collision),
            "bin_id": int(self._bin),
        }
        if self.config.scene_truth:
            from graspsrl.collect.truth import grasp_plan

            scene = self._scene_truth(pos, yaw)
            info["scene_truth"] = scene
            info["scene_plan"] = grasp_plan(scene, np.array([*pos, yaw]), self.workspace)
        return info

    def _scene_truth(self, pos: Any, yaw: float) -> np.ndarray:
        """The expert's inputs for the tool at ``pos`` (3,) [m], ``yaw`` [rad]: (48,) float32."""
        from graspsrl.collect.truth import scene_truth

        return scene_truth(self.client, self._target, self._objects, np.array([*pos, yaw]))

    def _urdf_index(self, body: int) -> int:
        """``random_urdfs`` number (0..999) of an object body, from its URDF base name."""
        name = p.getBodyInfo(body, physicsClientId=self.client)[0].decode()
        digits = name.rsplit("_", 1)[-1]
        return int(digits) if digits.isdigit() else -1

    def _robot_ready(self) -> Robot:
        if self._robot is None:
            raise RuntimeError("call reset() first")
        return self._robot


class TimedEnv(ClutterGraspEnv):
    """The env with stopwatches around its substep loop and its render (``physics_s``,
    ``render_s``: seconds, accumulated; set them to 0 to restart), for the benchmarks that split
    a step's cost. It plays exactly as :class:`ClutterGraspEnv`."""

    physics_s = 0.0
    render_s = 0.0

    def _substeps(self, n: int) -> bool:
        import time

        t = time.perf_counter()
        touched = super()._substeps(n)  # the collision flag: the episode depends on it
        self.physics_s += time.perf_counter() - t
        return touched

    def _render(self) -> tuple[np.ndarray, np.ndarray]:
        import time

        t = time.perf_counter()
        out = super()._render()
        self.render_s += time.perf_counter() - t
        return out
