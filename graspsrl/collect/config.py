"""The world's typed config and its presets (``tiny``, ``cpu``, ``paper``).

The scene geometry (bin, robot placement, workspace) is fixed in :mod:`graspsrl.collect.world`
so that every preset describes the same task; a preset only changes what costs time (render
size and renderer). ``cpu`` and ``paper`` are the paper's world: 360×360 images, 20 objects,
T = 15; ``tiny`` is the same world (20 objects, the same substeps and motion) seen at 128².

The *legacy* world (``world_config(preset, legacy=True)``, or the file
``bench/world_legacy.yaml`` given to ``--config``) restores the simulation settings used before
the world was made faster: pybullet's default 50 solver iterations and TinyRenderer. The
substep (1/240 s), the motion, the geometry and the bin-contact check (every substep) are the
same in both; ``bench/env_step.py`` times the two side by side.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from graspsrl.config import check_preset, require

RENDERERS = ("tiny", "egl")
SPLITS = ("train", "test")

LEGACY: dict[str, Any] = {"solver_iterations": 50, "renderer": "tiny"}
"""The simulation settings of the world before it was made faster (pybullet's defaults)."""


@dataclass(frozen=True)
class WorldConfig:
    """One grasping world: scene, MDP and simulation settings."""

    split: str = "train"
    """Which object set fills the bin: ``train`` (200 objects) or ``test`` (100)."""
    num_objects: int = 20
    """Objects dropped into the bin when it is (re)filled."""
    max_steps: int = 15
    """T: an episode is truncated after this many actions."""
    width: int = 360
    """Rendered image width in pixels."""
    height: int = 360
    """Rendered image height in pixels."""
    renderer: str = "egl"
    """``egl`` (the eglRenderer plugin; on Mesa's llvmpipe it renders in the calling thread,
    ~30–38 ms of one core at 360² against TinyRenderer's ~52 ms) or ``tiny`` (TinyRenderer:
    needs nothing but pybullet). Same camera, same mask; the images differ a little in
    shading."""
    any_object_success: bool = False
    """Level-0 variant: holding *any* object above the lift height counts as success."""
    lift_height: float = 0.15
    """Success needs the gripper's tool point this high above the bin floor [m]."""
    step_penalty: float = 0.05
    """Subtracted from the reward at every step."""
    success_reward: float = 1.0
    """Added to the reward of the episode's last step when it ends in success."""
    move_substeps: int = 48
    """Physics substeps (1/240 s each) to move the arm to an action's target."""
    grip_substeps: int = 24
    """Physics substeps after the move that let the fingers close (or settle)."""
    waypoints: int = 4
    """IK waypoints on the straight line from the last target to the new one."""
    reset_substeps: int = 48
    """Substeps at ``reset`` that let a released object fall back before the first frame."""
    solver_iterations: int = 10
    """Iterations of Bullet's constraint solver per substep (pybullet's default, 50, is the
    legacy world's). A substep costs ~0.6× as much with 10; the scripted success stays in the
    paper's range (22.0 % on train and on test objects against 16.3 % with 50, 300 episodes
    each: see ``world``'s calibration)."""
    gripper_force: float = 8.0
    """Force of each finger's position motor [N] (a weak gripper: see ``world``'s calibration)."""
    finger_friction: float = 0.4
    """Lateral friction of the (hard) finger pads; pybullet multiplies it by the object's 1.0."""
    object_scale: float = 1.0
    """Uniform scale of every object (pybullet's ``globalScaling``; 1.0 = the ``random_urdfs``
    as shipped, whose tumbled boxes span ~12–16 cm against the pads' 8.5 cm stroke). Masses
    stay as the URDFs give them. Not one of the paper's settings: a world variant for
    studying which grasps a policy can choose (``docs/results.md``, round 6)."""
    split_seed: int = 0
    """Seed of the permutation of the 1000 ``random_urdfs`` that makes the object split."""
    num_train_objects: int = 200
    """Size of the training object set (the first names of the permutation)."""
    num_test_objects: int = 100
    """Size of the test object set (the names after the training set)."""

    def __post_init__(self) -> None:
        require(
            self.split in SPLITS, f"split must be one of {', '.join(SPLITS)}, got {self.split!r}"
        )
        require(
            self.renderer in RENDERERS,
            f"renderer must be one of {', '.join(RENDERERS)}, got {self.renderer!r}",
        )
        require(
            1 <= self.num_objects <= 60, f"num_objects must be in 1..60, got {self.num_objects}"
        )
        require(self.max_steps >= 1, f"max_steps must be >= 1, got {self.max_steps}")
        require(16 <= self.width <= 2048, f"width must be in 16..2048, got {self.width}")
        require(16 <= self.height <= 2048, f"height must be in 16..2048, got {self.height}")
        require(
            0.02 <= self.lift_height <= 0.3,
            f"lift_height must be in 0.02..0.3 m, got {self.lift_height}",
        )
        require(self.step_penalty >= 0, f"step_penalty must be >= 0, got {self.step_penalty}")
        require(self.move_substeps >= 1, f"move_substeps must be >= 1, got {self.move_substeps}")
        require(self.grip_substeps >= 0, f"grip_substeps must be >= 0, got {self.grip_substeps}")
        require(
            1 <= self.waypoints <= self.move_substeps,
            f"waypoints must be in 1..move_substeps, got {self.waypoints}",
        )
        require(self.reset_substeps >= 0, f"reset_substeps must be >= 0, got {self.reset_substeps}")
        require(
            1 <= self.solver_iterations <= 1000,
            f"solver_iterations must be in 1..1000, got {self.solver_iterations}",
        )
        require(self.gripper_force > 0, f"gripper_force must be > 0 N, got {self.gripper_force}")
        require(
            self.finger_friction > 0, f"finger_friction must be > 0, got {self.finger_friction}"
        )
        require(
            0.3 <= self.object_scale <= 2.0,
            f"object_scale must be in 0.3..2.0, got {self.object_scale}",
        )
        require(
            self.num_train_objects >= 1 and self.num_test_objects >= 1,
            "num_train_objects and num_test_objects must be >= 1",
        )
        pool = self.num_train_objects if self.split == "train" else self.num_test_objects
        require(
            self.num_objects <= pool,
            f"num_objects ({self.num_objects}) exceeds the {self.split} set ({pool} objects)",
        )
        require(
            self.num_train_objects + self.num_test_objects <= 1000,
            "num_train_objects + num_test_objects must be <= 1000 (pybullet ships 1000 objects)",
        )


def world_config(preset: str = "paper", legacy: bool = False) -> WorldConfig:
    """The world of a preset: ``cpu``/``paper`` (360², EGL), ``tiny`` (the same world at 128²).

    ``tiny`` renders with TinyRenderer (at 128² it is cheaper than EGL). ``legacy=True``
    gives the preset with the old simulation settings (:data:`LEGACY`).
    """
    check_preset(preset)
    cfg = WorldConfig()
    if preset == "tiny":
        cfg = WorldConfig(width=128, height=128, renderer="tiny")
    return legacy_world(cfg) if legacy else cfg


def legacy_world(cfg: WorldConfig) -> WorldConfig:
    """``cfg`` with the legacy simulation settings (:data:`LEGACY`): the old, slower world."""
    return replace(cfg, **LEGACY)


def world_from_file(preset: str, path: str | Path) -> WorldConfig:
    """The world of ``preset`` overridden by a YAML/JSON file (e.g. ``rl train --world``).

    The file holds :class:`WorldConfig` fields, or a ``world:`` section beside other keys (the
    shape ``graspsrl collect --config`` takes), so the file a dataset was collected with gives
    the same world to a run that prefills from it. Unknown fields are a ConfigError.
    """
    from graspsrl.config import load_file
    from graspsrl.config import replace as replace_config

    data = load_file(path)
    section = data.get("world")
    if isinstance(section, dict):
        data = section
    return replace_config(world_config(preset), data)
