"""The world's typed config, its presets (``tiny``, ``cpu``, ``paper``) and its versions.

Every constant of the physical world is a :class:`WorldConfig` field (table level, stroke, pad
width and friction, grip force, object scale, selection and drop mode, bin density). A preset
only changes what costs time and never the physics: the render size and renderer. ``cpu`` and
``paper`` render at 360×360, ``tiny`` at 128²; the same seed and actions give the same episode
outcome in all three (``tests/collect/test_presets_same_task.py``).

**World versions** (:data:`WORLD_VERSIONS`), stored as ``world_version`` in every world config
(and so in every dataset, card and run config):

- ``v4`` (the default): the world calibrated so that grasping skill pays — a privileged expert
  far above the paper's blind script (``docs/world.md``): v3 with an 11.5 cm stroke, the
  calibration's row that holds the issue's fallback at its edge (over 600 test bins the expert
  at 80.5 %, the script at 35.0 %, the noise-free script at 37.8 %);
- ``v3``: v2 with pads at μ 1.5, an 11 cm stroke, objects at 0.9 of their size, 55 of them,
  colliding as their convex hulls (the script 0.7 points over the fallback's 35 %);
- ``v2``: the first calibrated world (35 objects, an 8.5 cm stroke, objects at 0.8, pads at
  μ 1.0, shipped collision meshes), where the script was at 49 %;
- ``v1``: the world before (8 N grip, pads at friction 0.4, fingertips down to 3.5 cm, objects as
  shipped, 20 per bin, targets drawn among all objects). A stored config without
  ``world_version`` is a ``v1`` config: missing fields read as v1's values, never today's;
- ``legacy``: v1 with pybullet's default 50 solver iterations and TinyRenderer (below).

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

DROP_MODES = ("tumbled", "settled")
SELECTIONS = ("all", "fits", "elongated")
COLLISIONS = ("mesh", "hull")
"""``object_collision`` values (:data:`graspsrl.collect.world.COLLISIONS` documents them)."""

LEGACY: dict[str, Any] = {"solver_iterations": 50, "renderer": "tiny"}
"""The simulation settings of the world before it was made faster (pybullet's defaults)."""

V1: dict[str, Any] = {
    "gripper_force": 8.0,
    "finger_friction": 0.4,
    "pad_spinning_friction": 0.002,
    "table_level": 0.035,
    "stroke": 0.085,
    "pad_width": 0.022,
    "object_scale": 1.0,
    "object_selection": "all",
    "drop_mode": "tumbled",
    "drop_margin": 0.06,
    "num_objects": 20,
    "target_min_pixels": 0,
    "object_collision": "mesh",
}
"""The v1 world's physical settings (the defaults before the world was calibrated for skill)."""

V2: dict[str, Any] = {
    "gripper_force": 40.0,
    "finger_friction": 1.0,
    "pad_spinning_friction": 0.02,
    "table_level": 0.015,
    "stroke": 0.085,
    "pad_width": 0.022,
    "object_scale": 0.8,
    "object_selection": "all",
    "drop_mode": "tumbled",
    "drop_margin": 0.06,
    "num_objects": 35,
    "target_min_pixels": 10,
    "object_collision": "mesh",
}
"""The v2 world's physical settings: the second calibration's row (``docs/world.md``)."""

V3: dict[str, Any] = {
    **V2,
    "finger_friction": 1.5,
    "stroke": 0.11,
    "object_scale": 0.9,
    "num_objects": 55,
    "object_collision": "hull",
}
"""The v3 world's physical settings: v2 with pads at μ 1.5, an 11 cm stroke, objects at 0.9,
55 of them, colliding as their hulls (the calibration's row
``mu1.5-stroke11-scale0.9-n55-hull``, ``docs/world.md``)."""

V4: dict[str, Any] = {**V3, "stroke": 0.115}
"""The v4 world's physical settings: v3 with an 11.5 cm stroke (the calibration's row
``mu1.5-stroke11.5-scale0.9-n55-hull``, ``docs/world.md``)."""

DEFAULT_WORLD_VERSION = "v4"
WORLD_VERSIONS: dict[str, dict[str, Any]] = {
    "v4": V4,
    "v3": V3,
    "v2": V2,
    "v1": V1,
    "legacy": {**V1, **LEGACY},
}
"""Each named world version's settings (applied on top of a preset's render settings)."""
STORED_DEFAULT_VERSION = "v1"
"""The version a stored world config without ``world_version`` is read as."""


@dataclass(frozen=True)
class WorldConfig:
    """One grasping world: scene, MDP and simulation settings."""

    split: str = "train"
    """Which object set fills the bin: ``train`` (200 objects) or ``test`` (100)."""
    num_objects: int = V4["num_objects"]
    """Objects dropped into the bin when it is (re)filled [count]: the bin's density."""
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
    scene_truth: bool = False
    """Whether ``info`` carries ``scene_truth``, the expert's inputs as a (48,) vector
    (:func:`graspsrl.collect.truth.scene_truth`: the target's top-view extent and axis, its top,
    the walls and a height map of its neighbours), and ``scene_plan``, the same geometry in the
    action's units as an (8,) vector (:func:`graspsrl.collect.truth.grasp_plan`). It costs ~8 ms
    of a step's ~150 ms; runs of ``rl train --encoder truth-scene|truth-plan`` turn it on. Not
    physics: the task is the same either way."""
    render_images: bool = True
    """Whether each step renders the fixed camera. False: observations carry a black ``rgb``
    and an all-zero ``mask`` of the same shapes, and a step costs no render (at 360² with EGL,
    ~1/5 of a step); runs of ``rl train --encoder truth|truth-scene`` turn it off, since they
    read ``info`` only. Not physics: the target's choice (a ray cast) and every outcome are
    the same either way."""
    world_version: str = DEFAULT_WORLD_VERSION
    """The named world version these settings started from (:data:`WORLD_VERSIONS`). Stored in
    every artifact; a stored config without it is read as ``v1``."""
    lift_height: float = 0.15
    """Success needs the gripper's tool point this high above the bin floor [m] on the
    episode's last step (the paper's "contains the target above a height")."""
    step_penalty: float = 0.05
    """Subtracted from the reward at every step [reward units]."""
    success_reward: float = 1.0
    """Added to the reward of the episode's last step when it ends in success."""
    move_substeps: int = 48
    """Physics substeps (1/240 s each, so 48 = 0.2 s of simulated time) to move the arm to an
    action's target."""
    grip_substeps: int = 24
    """Physics substeps (1/240 s each: 0.1 s) after the move that let the fingers close (or
    settle)."""
    waypoints: int = 4
    """IK waypoints on the straight line from the last target to the new one."""
    reset_substeps: int = 48
    """Physics substeps (1/240 s each: 0.2 s) at ``reset`` that let a released object fall back
    before the first frame."""
    solver_iterations: int = 10
    """Iterations of Bullet's constraint solver per substep (pybullet's default, 50, is the
    legacy world's). A substep costs ~0.6× as much with 10; the scripted success stays in the
    paper's range (22.0 % on train and on test objects against 16.3 % with 50, 300 episodes
    each: see ``world``'s calibration)."""
    gripper_force: float = V4["gripper_force"]
    """Force of each finger's position motor [N] (a Robotiq 2F-85 closes with 20–235 N)."""
    finger_friction: float = V4["finger_friction"]
    """Lateral friction coefficient of the finger pads (dimensionless, ≤ 1.5 for a rubber pad);
    pybullet combines it with the object's 1.0 by multiplication."""
    pad_spinning_friction: float = V4["pad_spinning_friction"]
    """Torsional (spinning) friction of the finger pads [m]: resists an object turning about
    the closing axis between the pads (v1: 0.002)."""
    table_level: float = V4["table_level"]
    """Lowest tool-point (fingertip) height above the bin floor that an action reaches [m]
    (the workspace's ``z_low``: action ``z = -1``)."""
    stroke: float = V4["stroke"]
    """Full opening of the parallel gripper between the pads [m] (each finger travels half)."""
    pad_width: float = V4["pad_width"]
    """Width of each finger pad across the closing direction [m] (its contact face is
    ``pad_width`` × 6.5 cm)."""
    object_scale: float = V4["object_scale"]
    """Uniform scale of every object (pybullet's ``globalScaling``; 1.0 = the ``random_urdfs``
    as shipped, whose tumbled boxes span ~12–16 cm against an 8.5 cm stroke). Masses stay as
    the URDFs give them (0.1 kg)."""
    object_selection: str = V4["object_selection"]
    """Which ``random_urdfs`` shapes may enter the split (before the seeded 200/100 cut):
    ``all``; ``fits`` (a shape whose narrowest horizontal width, lying on its thinnest axis
    at ``object_scale``, leaves ≥ 1 cm a side inside ``stroke``); or ``elongated`` (one that
    fits so across its narrow axis, and whose widest horizontal width is wider than
    ``stroke``: it can be grasped at some yaws only)."""
    drop_mode: str = V4["drop_mode"]
    """How objects are dropped into the bin: ``tumbled`` (a uniformly random orientation) or
    ``settled`` (lying on the thinnest principal axis at a random yaw)."""
    drop_margin: float = V4["drop_margin"]
    """Distance from each wall's inner face inside which no object is dropped [m]: drops are
    uniform over the bin's 44 cm inside less this margin a side (0.06: over the middle 32 cm;
    smaller margins leave more of the pile against the walls)."""
    target_min_pixels: int = V4["target_min_pixels"]
    """The target is drawn among the objects with at least this many pixels [px] in a 64×64
    ray-cast segmentation of the fixed camera (the same at every preset and renderer; 10 px
    ≈ 0.24 % of the view, ~1.3 cm² of a top face; 0 = among all objects, as in v1). If no
    object has that many, the most visible one is the target."""
    object_collision: str = V4["object_collision"]
    """How objects collide: ``mesh`` (pybullet's convex shape of every vertex of the shipped
    ``.obj``, ~200, most inside it) or ``hull`` (the same convex shape from its ~65 hull
    vertices: the same geometry, a cheaper contact query; ``bench/world_speed.py --collision``
    times the two side by side). The visual mesh is the shipped one either way."""
    split_seed: int = 0
    """Seed of the permutation of the 1000 ``random_urdfs`` that makes the object split."""
    num_train_objects: int = 200
    """Size of the training object set (the first names of the permutation)."""
    num_test_objects: int = 100
    """Size of the test object set (the names after the training set)."""

    def __post_init__(self) -> None:
        require(
            self.world_version in WORLD_VERSIONS,
            f"world_version must be one of {', '.join(WORLD_VERSIONS)}, got {self.world_version!r}",
        )
        require(
            self.drop_mode in DROP_MODES,
            f"drop_mode must be one of {', '.join(DROP_MODES)}, got {self.drop_mode!r}",
        )
        require(
            self.object_selection in SELECTIONS,
            f"object_selection must be one of {', '.join(SELECTIONS)}, "
            f"got {self.object_selection!r}",
        )
        require(
            0.0 <= self.drop_margin <= 0.15,
            f"drop_margin must be in 0..0.15 m, got {self.drop_margin}",
        )
        require(
            0.0 <= self.table_level <= 0.10,
            f"table_level must be in 0..0.10 m, got {self.table_level}",
        )
        require(0.02 <= self.stroke <= 0.20, f"stroke must be in 0.02..0.20 m, got {self.stroke}")
        require(
            0.005 <= self.pad_width <= 0.06,
            f"pad_width must be in 0.005..0.06 m, got {self.pad_width}",
        )
        require(
            0.0 <= self.pad_spinning_friction <= 1.0,
            f"pad_spinning_friction must be in 0..1 m, got {self.pad_spinning_friction}",
        )
        require(
            self.target_min_pixels >= 0,
            f"target_min_pixels must be >= 0, got {self.target_min_pixels}",
        )
        require(
            self.split in SPLITS, f"split must be one of {', '.join(SPLITS)}, got {self.split!r}"
        )
        require(
            self.object_collision in COLLISIONS,
            f"object_collision must be one of {', '.join(COLLISIONS)}, "
            f"got {self.object_collision!r}",
        )
        require(
            self.renderer in RENDERERS,
            f"renderer must be one of {', '.join(RENDERERS)}, got {self.renderer!r}",
        )
        require(
            1 <= self.num_objects <= 80, f"num_objects must be in 1..80, got {self.num_objects}"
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
            0 < self.finger_friction <= 1.5,
            f"finger_friction must be in (0, 1.5], got {self.finger_friction}",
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

    def rebase(self, values: dict[str, Any]) -> WorldConfig:
        """Before overrides are applied (:func:`graspsrl.config.replace`): a ``world_version``
        among ``values`` selects that version's settings, keeping this config's render size,
        renderer and split, so ``world_version: v1`` in a file gives the v1 world."""
        version = values.get("world_version")
        if not isinstance(version, str) or version == self.world_version:
            return self
        if version not in WORLD_VERSIONS:
            from graspsrl.errors import ConfigError

            raise ConfigError(
                f"unknown world_version {version!r}; known: {', '.join(WORLD_VERSIONS)}"
            )
        return replace(self, world_version=version, **WORLD_VERSIONS[version])

    @classmethod
    def stored_base(cls, data: dict[str, Any]) -> WorldConfig:
        """The config a stored world dict's missing fields come from: its ``world_version``'s
        settings (``v1`` when the dict has none; never the current defaults)."""
        version = data.get("world_version", STORED_DEFAULT_VERSION)
        if version not in WORLD_VERSIONS:
            version = STORED_DEFAULT_VERSION  # (__post_init__ names the bad value)
        return cls(world_version=version, **WORLD_VERSIONS[version])


def world_config(
    preset: str = "paper", legacy: bool = False, version: str = DEFAULT_WORLD_VERSION
) -> WorldConfig:
    """The world of a preset: ``cpu``/``paper`` (360², EGL), ``tiny`` (the same world at 128²).

    ``tiny`` renders with TinyRenderer (at 128² it is cheaper than EGL). ``version`` names the
    world (:data:`WORLD_VERSIONS`: ``v4`` default, ``v3``, ``v2``, ``v1``, ``legacy``);
    ``legacy=True`` is ``version="legacy"``: v1 with the old simulation settings
    (:data:`LEGACY`).
    """
    check_preset(preset)
    if legacy:
        version = "legacy"
    if version not in WORLD_VERSIONS:
        from graspsrl.errors import ConfigError

        raise ConfigError(f"unknown world version {version!r}; known: {', '.join(WORLD_VERSIONS)}")
    settings = dict(WORLD_VERSIONS[version])
    if preset == "tiny":
        settings.update(width=128, height=128, renderer="tiny")
    return WorldConfig(world_version=version, **settings)


def legacy_world(cfg: WorldConfig) -> WorldConfig:
    """``cfg`` in the legacy world: v1's physics, the old simulation settings (:data:`LEGACY`)."""
    return replace(cfg, world_version="legacy", **WORLD_VERSIONS["legacy"])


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
