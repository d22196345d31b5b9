"""``graspsrl view DATA --episode K --rerun``: one episode in the rerun viewer, lossless.

Entities (one recording, application id ``graspsrl``, recording id ``<dataset id>/ep<K>``),
every one on the ``step`` sequence timeline (``t = 0 .. L``: the episode's ``L + 1``
frames; frame ``t`` carries the action, reward and flags of the step taken from it)::

    scene/rgb                       Image (H,W,3) uint8, the raw camera frame
    scene/mask                      SegmentationImage (H,W) uint16: class = body id + 1
                                    (0 the background); the annotation context names the
                                    robot, the target and every other body ("object 7";
                                    bodies below the robot's id: "bin / floor")
    levels/<Lk>/<view>              Image (128,128,3) per materialized level's view
                                    (L3: robot_position, robot_appearance, …)
    action/<x|y|z|yaw|gripper|terminate>   Scalars, in [-1, 1]
    reward, done, terminated        Scalars (flags 0/1)
    state/<gripper_open|gripper_height>    Scalars ([0/1], [m])
    truth/gripper_pose/<x|y|z|yaw>, truth/target_pose/<x|y|z|qx|qy|qz|qw>   Scalars ([m], [rad])
    truth/grasped, truth/held_id    Scalars
    world/gripper, world/target     Points3D [m] (the truth positions, for the 3-D view)

Where it goes: ``save`` writes an ``.rrd`` file; else, with a display (``DISPLAY`` or
``WAYLAND_DISPLAY`` set) the viewer is spawned; else ``episode_K.rrd`` is written in the
working directory and the command that opens it (``rerun episode_K.rrd``) is returned.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspsrl.config import require
from graspsrl.datasets.disentangle import LEVEL_VIEW_NAMES, LEVELS, level_views
from graspsrl.datasets.reader import GraspDataset
from graspsrl.errors import ConfigError, DatasetError

TIMELINE = "step"
ACTION_NAMES = ("x", "y", "z", "yaw", "gripper", "terminate")
STATE_NAMES = ("gripper_open", "gripper_height")
POSE_NAMES = {
    "truth/gripper_pose": ("x", "y", "z", "yaw"),
    "truth/target_pose": ("x", "y", "z", "qx", "qy", "qz", "qw"),
}
ROBOT_COLOUR = (60, 120, 255)
TARGET_COLOUR = (255, 220, 0)
STATIC_COLOUR = (110, 110, 110)


@dataclass(frozen=True)
class RerunViewConfig:
    """What ``graspsrl view --rerun`` logs and where it goes."""

    episode: int = 0
    levels: tuple[str, ...] | None = None
    """Levels whose views are logged; ``None``: every materialized level."""
    save: str | None = None
    """An ``.rrd`` file to write; ``None``: the viewer with a display, else episode_K.rrd."""

    def __post_init__(self) -> None:
        require(self.episode >= 0, f"episode must be >= 0, got {self.episode}")
        for lv in self.levels or ():
            require(lv in LEVELS, f"unknown level {lv!r}; known: {', '.join(LEVELS)}")
        require(
            self.save is None or str(self.save).endswith(".rrd"),
            f"--save expects a .rrd path, got {self.save!r}",
        )


@dataclass(frozen=True)
class RerunViewResult:
    """What was logged, and where to."""

    episode: int
    frames: int
    entities: tuple[str, ...]
    out: Path | None
    """The ``.rrd`` written (None when a viewer was spawned)."""
    open_command: str | None
    """The shell command that opens ``out`` (when no viewer was spawned)."""


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def mask_classes(ds: GraspDataset, target: int, bodies: np.ndarray) -> list[Any]:
    """rerun ``AnnotationInfo`` of each body id in ``bodies`` (class = body id + 1)."""
    import rerun as rr

    robots = set(ds.robot_ids)
    first_robot = min(robots) if robots else 0
    infos = [rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0))]
    colour: tuple[int, ...]
    for body in sorted(int(b) for b in bodies if b >= 0):
        if body in robots:
            label, colour = "robot", ROBOT_COLOUR
        elif body == target:
            label, colour = "target", TARGET_COLOUR
        elif body < first_robot:
            label, colour = "bin / floor", STATIC_COLOUR
        else:
            rng = np.random.default_rng(body)
            label, colour = f"object {body}", tuple(int(c) for c in rng.integers(40, 230, 3))
        infos.append(rr.AnnotationInfo(id=body + 1, label=label, color=colour))
    return infos


def _scalars(rec: Any, path: str, value: Any) -> None:
    import rerun as rr

    rec.log(path, rr.Scalars(float(value)))


def log_episode(rec: Any, ds: GraspDataset, k: int, levels: tuple[str, ...]) -> list[str]:
    """Log episode ``k`` of ``ds`` to the recording stream ``rec``; returns the entities."""
    import rerun as rr

    if not 0 <= k < len(ds.episodes):
        raise DatasetError(f"episode {k} out of range ({ds.url} has {len(ds.episodes)} episodes)")
    ep = ds.episodes[k]
    small = ["state", "action", "reward", "done", *POSE_NAMES, "truth/grasped"]
    small += [n for n in ("truth/held_id",) if n in ds.frame_arrays]
    names = ["rgb", "mask", *small, *(f"levels/{lv}" for lv in levels)]
    a = ds.episode_arrays(k, names)
    terminated, _ = ds.terminated(k)
    term = np.concatenate([terminated, terminated[-1:] if ep.length else [True]])
    mask = np.asarray(a["mask"])
    rec.log(
        "scene/mask",
        rr.AnnotationContext(mask_classes(ds, ep.target, np.unique(mask))),
        static=True,
    )
    entities: set[str] = set()

    def scalar(path: str, value: Any) -> None:
        _scalars(rec, path, value)
        entities.add(path)

    for t in range(ep.length + 1):
        rec.set_time(TIMELINE, sequence=t)
        rec.log("scene/rgb", rr.Image(a["rgb"][t]))
        rec.log(
            "scene/mask", rr.SegmentationImage((mask[t].astype(np.int32) + 1).astype(np.uint16))
        )
        for lv in levels:
            for view, image in level_views(a[f"levels/{lv}"][t], lv):
                rec.log(f"levels/{lv}/{view}", rr.Image(image))
                entities.add(f"levels/{lv}/{view}")
        for name, value in zip(ACTION_NAMES, a["action"][t], strict=True):
            scalar(f"action/{name}", value)
        for name, value in zip(STATE_NAMES, a["state"][t], strict=True):
            scalar(f"state/{name}", value)
        scalar("reward", a["reward"][t])
        scalar("done", a["done"][t])
        scalar("terminated", term[t])
        for arr, fields in POSE_NAMES.items():
            for name, value in zip(fields, a[arr][t], strict=True):
                scalar(f"{arr}/{name}", value)
        scalar("truth/grasped", a["truth/grasped"][t])
        if "truth/held_id" in a:
            scalar("truth/held_id", a["truth/held_id"][t])
        rec.log(
            "world/gripper", rr.Points3D([a["truth/gripper_pose"][t][:3]], colors=[ROBOT_COLOUR])
        )
        rec.log(
            "world/target", rr.Points3D([a["truth/target_pose"][t][:3]], colors=[TARGET_COLOUR])
        )
    return sorted(entities | {"scene/rgb", "scene/mask", "world/gripper", "world/target"})


def view_rerun(cfg: RerunViewConfig, src: str | Path) -> RerunViewResult:
    """Log episode ``cfg.episode`` of ``src`` (a dataset or an RL run) to rerun (see the
    module docstring for where it goes)."""
    import rerun as rr

    from graspsrl.datasets.export_lerobot import open_source, require_levels

    ds = open_source(src)
    if cfg.episode >= len(ds.episodes):
        raise DatasetError(
            f"episode {cfg.episode} out of range ({ds.url} has {len(ds.episodes)} episodes)"
        )
    levels = tuple(ds.levels) if cfg.levels is None else cfg.levels
    require_levels(ds, levels)
    for lv in levels:
        require(lv in LEVEL_VIEW_NAMES, f"unknown level {lv!r}")
    out: Path | None
    if cfg.save is not None:
        out = Path(cfg.save)
    elif has_display():
        out = None
    else:
        out = Path(f"episode_{cfg.episode}.rrd")
    if out is not None and not out.resolve().parent.is_dir():
        raise ConfigError(f"directory does not exist: {out.parent}")
    rec = rr.RecordingStream("graspsrl", recording_id=f"{ds.id}/ep{cfg.episode}")
    if out is None:
        rec.spawn()
    else:
        rec.save(out)
    try:
        entities = log_episode(rec, ds, cfg.episode, levels)
    finally:
        rec.flush()
        if out is not None:
            rec.disconnect()
    n = ds.episodes[cfg.episode].length + 1
    command = None if out is None else f"rerun {out}"
    return RerunViewResult(cfg.episode, n, tuple(entities), out, command)
