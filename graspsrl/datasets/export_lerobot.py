"""``export_lerobot(config, src, out)``: a graspsrl dataset as a LeRobot v3.0 dataset.

The export is written by lerobot itself (``LeRobotDataset.create`` → ``add_frame`` →
``save_episode`` → ``finalize``, lerobot 0.4.x), so it opens wherever LeRobot datasets open:
``LeRobotDataset(repo_id, root=out)``, ``lerobot-dataset-viz``, training scripts.

Sources: a dataset path or fsspec URL, or an RL run directory (a folder with ``config.json``
and the evaluation episodes the RL stage records as a graspsrl dataset in ``RUN/episodes``).

Frame mapping. A source episode of ``L`` steps has ``L + 1`` frames (see
:mod:`graspsrl.datasets.schema`). LeRobot frame ``t`` of episode ``k`` is *step* ``t`` of
source episode ``k``, ``t = 0 .. L-1``::

    observation.*   x_t (the observation the action was chosen from)
    action          a_t
    next.reward     r_t
    next.done       done_t          (True on the episode's last step only)
    next.success    success and done_t

so an exported episode has exactly ``L`` frames (steps, LeRobot's convention: the viewer and
LeRobot's offline-RL loaders read ``next.*`` as the outcome of the frame's action). The
terminal observation ``x_T`` is not a step; with ``terminal_frame=True`` it is appended as
frame ``L`` exactly as the source stores it (action zeros, reward 0, done True, success =
the episode's), and the episode then has ``L + 1`` frames, one per source frame. Episode
indices are the source's (contiguous ``0 .. E-1`` in commit order); tasks: one, ``TASK``.

Features (``H × W`` the source's render size; images channel-last uint8)::

    observation.images.scene            image|video (H, W, 3)   the raw RGB frame
    observation.images.<Lk>_<view>      image|video (128, 128, 3) per level view (optional):
                                        L0_raw, L1_attention, L2_robot, L2_world,
                                        L3_robot_position, L3_robot_appearance,
                                        L3_world_position, L3_world_appearance
    observation.images.mask             image (H, W, 3) uint8, always PNG (never video):
                                        the body-id mask, lossless (see encode_mask)
    observation.state                   float32 (2,)  gripper_open [0/1], gripper_height [m]
    observation.target_id               int32 (1,)    the target's body id (in the mask)
    action                              float32 (6,)  x, y, z, yaw, gripper, terminate in [-1, 1]
    next.reward, next.done, next.success  float32 / bool / bool (1,)
    next.terminated                     bool (1,)     done by a stop, success or collision
                                        (a done step without it timed out)
    truth.gripper_pose                  float32 (4,)  x, y, z [m], yaw [rad]  (evaluation only)
    truth.target_pose                   float32 (7,)  x, y, z [m], quaternion xyzw
    truth.grasped                       bool (1,)     target held above the lift height
    truth.held_id                       int32 (1,)    body the pads hold, -1 none (format 1.1+)

The truth features are named outside ``observation.``: LeRobot policies read observations,
and the truth is never a model input. So the export loses nothing the source stores: rgb,
mask, state, action, reward, the flags, the target and the truth arrays.

Images (``video=False``) are PNG inside the parquet files: lossless, pixel-equal on reload.
Videos (``video=True``) are encoded by lerobot (``vcodec``, yuv420p, crf 30, GOP 2): lossy.
Stated and tested: scene PSNR >= 26.5 dB mean, >= 25 dB every frame with libsvtav1, and
>= 26 / >= 25 dB with h264. Measured on the tiny preset (128²) of the v3 world (55 objects at
× 0.9, the busiest picture yet): libsvtav1 27.1 dB mean, 25.7 dB worst frame; h264 26.4 /
25.4 dB (the v2 world's 35 objects: libsvtav1 28.3 / 27.1 dB, h264 27.7 / 26.9 dB; the v1
world's 20: h264 28.5 / 26.8 dB, and on its cpu preset, 360²: 33.3 dB libsvtav1, 32.7 dB
h264).
Decoding videos needs lerobot's pyav backend here (``video_backend="pyav"``): its default,
torchcodec, loads only against system FFmpeg libraries.

The output appears atomically: lerobot writes into a hidden sibling of ``out`` that is
renamed to ``out`` after ``finalize``; a failed export leaves nothing at ``out``.
``out/meta/graspsrl_export.json`` records the source, its metadata, the export config, the
per-episode table (success, target, seed, objects) and package versions.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspsrl.config import require, to_dict
from graspsrl.core.lock import writer_locked
from graspsrl.datasets.disentangle import LEVEL_VIEW_NAMES, LEVELS, level_views
from graspsrl.datasets.reader import GraspDataset, open_dataset
from graspsrl.errors import ArtifactError, ConfigError, DatasetError
from graspsrl.versions import package_versions

TASK = "grasp the target object"
"""The task text of every exported frame."""

ROBOT_TYPE = "ur5_parallel_gripper"
"""``robot_type`` in the export's ``meta/info.json``."""

SCENE_KEY = "observation.images.scene"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
REWARD_KEY = "next.reward"
DONE_KEY = "next.done"
SUCCESS_KEY = "next.success"
TERMINATED_KEY = "next.terminated"
MASK_KEY = "observation.images.mask"
TARGET_KEY = "observation.target_id"
TRUTH_KEYS = {
    "truth/gripper_pose": "truth.gripper_pose",
    "truth/target_pose": "truth.target_pose",
    "truth/grasped": "truth.grasped",
    "truth/held_id": "truth.held_id",
}
"""Source truth array -> LeRobot feature."""

STATE_NAMES = ("gripper_open", "gripper_height")
ACTION_NAMES = ("x", "y", "z", "yaw", "gripper", "terminate")
VCODECS = ("libsvtav1", "h264")
"""Video codecs whose exports decode frame-exactly (hevc's B-frames break lerobot's timestamps)."""
EXPORT_META = "meta/graspsrl_export.json"
DEFAULT_FPS = 5
"""Frame rate when the source records no control rate (every preset records one: 3 steps/s,
240 / (48 + 24) substeps)."""

_REPO_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*/[A-Za-z0-9][A-Za-z0-9._-]*$")

OnEpisode = Callable[[int, int], None]


@dataclass(frozen=True)
class LeRobotExportConfig:
    """What ``graspsrl export lerobot`` writes."""

    video: bool = False
    """Encode images as videos (lossy, small) instead of PNG images (lossless)."""
    levels: tuple[str, ...] = ()
    """Materialized levels to add as 3-channel views (any of L0, L1, L2, L3)."""
    fps: int | None = None
    """Frames per second; ``None``: the source's control rate, 240 / (move + grip substeps)."""
    repo_id: str | None = None
    """LeRobot repo id ``owner/name``; ``None``: ``graspsrl/<name of out>``."""
    vcodec: str = "libsvtav1"
    """Video codec for ``video=True``: libsvtav1 (AV1, lerobot's default) or h264."""
    terminal_frame: bool = False
    """Also emit each episode's terminal observation x_T as its last frame (L+1 frames)."""
    task: str = TASK
    """The task text of every frame."""

    def __post_init__(self) -> None:
        for lv in self.levels:
            require(lv in LEVELS, f"unknown level {lv!r}; known: {', '.join(LEVELS)}")
        require(len(set(self.levels)) == len(self.levels), "levels must not repeat")
        fps = self.fps
        require(
            fps is None
            or (isinstance(fps, int) and not isinstance(fps, bool) and 1 <= fps <= 1000),
            f"fps must be an integer in 1..1000, got {fps!r}",
        )
        repo = self.repo_id
        require(
            repo is None or bool(_REPO_ID.match(repo)),
            f"repo id must look like owner/name, got {repo!r}",
        )
        require(
            self.vcodec in VCODECS, f"unknown vcodec {self.vcodec!r}; known: {', '.join(VCODECS)}"
        )
        require(bool(self.task.strip()), "task text must not be empty")


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote."""

    out: Path
    repo_id: str
    episodes: int
    frames: int
    fps: int
    seconds: float
    features: tuple[str, ...]


def encode_mask(mask: np.ndarray) -> np.ndarray:
    """Body-id mask ``(H,W) int16`` (-1 background) -> ``(H,W,3) uint8``, losslessly.

    ``v = mask + 1`` (0 the background): red = ``v & 255``, green = ``v >> 8``; blue =
    ``(37·v) & 255`` only tints the bodies apart for a viewer (:func:`decode_mask` ignores it).
    """
    v = np.asarray(mask).astype(np.int32) + 1
    if v.size and (v.min() < 0 or v.max() > 0xFFFF):
        raise DatasetError("mask ids must lie in -1..65534")
    return np.stack([v & 0xFF, v >> 8, (37 * v) & 0xFF], axis=-1).astype(np.uint8)


def decode_mask(image: np.ndarray) -> np.ndarray:
    """:func:`encode_mask`'s ``(H,W,3) uint8`` image -> the ``(H,W) int16`` body-id mask."""
    rgb = np.asarray(image).astype(np.int32)
    return (rgb[..., 0] + 256 * rgb[..., 1] - 1).astype(np.int16)


def level_key(level: str, view: str) -> str:
    """LeRobot key of one level view, e.g. ``observation.images.L3_robot_position``."""
    return f"observation.images.{level}_{view}"


# -- sources and outputs (shared with export_hdf5 and view) ---------------------------------
def open_source(src: str | Path) -> GraspDataset:
    """Open ``src``: a dataset path or fsspec URL, or an RL run (``RUN/episodes``).

    Raises :class:`DatasetError` for a missing or foreign source and :class:`ArtifactError`
    for an RL run that recorded no episodes.
    """
    text = str(src)
    if "://" in text:
        return open_dataset(text)
    path = Path(text)
    if not path.exists():
        raise DatasetError(f"source not found: {path} (expected a dataset or an RL run directory)")
    if (path / "config.json").is_file() and not (path / "zarr.json").is_file():
        episodes = path / "episodes"
        if not (episodes / "zarr.json").is_file():
            raise ArtifactError(f"RL run {path} has no recorded episodes ({episodes} is missing)")
        return open_dataset(episodes)
    return open_dataset(path)


def check_new_path(out: Path, what: str) -> None:
    """Refuse an ``out`` that exists (exports never overwrite)."""
    if out.exists() or out.is_symlink():
        raise ConfigError(f"{what} already exists: {out} (choose a new path or remove it)")


def require_levels(ds: GraspDataset, levels: tuple[str, ...]) -> None:
    """Raise :class:`DatasetError` unless every level in ``levels`` is materialized in ``ds``."""
    for lv in levels:
        if lv not in ds.levels:
            have = ", ".join(ds.levels) or "none"
            raise DatasetError(
                f"level {lv} is not materialized in {ds.url} (have: {have}); "
                f"run `graspsrl preprocess {ds.url} --levels {lv}`"
            )


def require_episodes(ds: GraspDataset) -> None:
    if not ds.episodes:
        raise DatasetError(f"{ds.url} has no committed episodes to export")


def control_fps(ds: GraspDataset) -> int:
    """Steps per second of the source's simulation: ``round(240 / (move + grip substeps))``."""
    world = ds.config.get("world", {})
    try:
        substeps = int(world["move_substeps"]) + int(world["grip_substeps"])
    except (KeyError, TypeError, ValueError):
        return DEFAULT_FPS
    return max(1, round(240 / substeps)) if substeps > 0 else DEFAULT_FPS


# -- the mapping ----------------------------------------------------------------------------
def lerobot_features(ds: GraspDataset, cfg: LeRobotExportConfig) -> dict[str, dict[str, Any]]:
    """LeRobot feature dict of an export of ``ds`` (shapes channel-last, dtypes numpy names)."""
    kind = "video" if cfg.video else "image"
    hwc = ["height", "width", "channels"]
    height, width = ds.frame(ds.episodes[0].start)["rgb"].shape[:2]
    features: dict[str, dict[str, Any]] = {
        SCENE_KEY: {"dtype": kind, "shape": (height, width, 3), "names": hwc}
    }
    for lv in cfg.levels:
        size = int(ds.level(lv, ds.episodes[0].start).shape[-1])
        for view in LEVEL_VIEW_NAMES[lv]:
            features[level_key(lv, view)] = {"dtype": kind, "shape": (size, size, 3), "names": hwc}
    features[MASK_KEY] = {"dtype": "image", "shape": (height, width, 3), "names": hwc}
    features[STATE_KEY] = {"dtype": "float32", "shape": (2,), "names": list(STATE_NAMES)}
    features[TARGET_KEY] = {"dtype": "int32", "shape": (1,), "names": None}
    features[ACTION_KEY] = {"dtype": "float32", "shape": (6,), "names": list(ACTION_NAMES)}
    features[REWARD_KEY] = {"dtype": "float32", "shape": (1,), "names": None}
    features[DONE_KEY] = {"dtype": "bool", "shape": (1,), "names": None}
    features[SUCCESS_KEY] = {"dtype": "bool", "shape": (1,), "names": None}
    features[TERMINATED_KEY] = {"dtype": "bool", "shape": (1,), "names": None}
    truth_shapes = {
        "truth/gripper_pose": ("float32", (4,), ["x", "y", "z", "yaw"]),
        "truth/target_pose": ("float32", (7,), ["x", "y", "z", "qx", "qy", "qz", "qw"]),
        "truth/grasped": ("bool", (1,), None),
        "truth/held_id": ("int32", (1,), None),
    }
    for name, (dtype, shape, names) in truth_shapes.items():
        if name in ds.frame_arrays:
            features[TRUTH_KEYS[name]] = {"dtype": dtype, "shape": shape, "names": names}
    return features


def episode_frames(ds: GraspDataset, k: int, cfg: LeRobotExportConfig) -> Iterator[dict[str, Any]]:
    """LeRobot frames (``add_frame`` dicts, ``task`` included) of source episode ``k``.

    ``L`` frames (steps ``t = 0 .. L-1``), or ``L + 1`` with ``cfg.terminal_frame``; see the
    module docstring for the mapping. One read per source array.
    """
    ep = ds.episodes[k]
    if ep.length < 1 and not cfg.terminal_frame:
        raise DatasetError(f"episode {k} of {ds.url} has no steps")
    truth = tuple(n for n in TRUTH_KEYS if n in ds.frame_arrays)
    names = ("rgb", "mask", "state", "action", "reward", "done", *truth) + tuple(
        f"levels/{lv}" for lv in cfg.levels
    )
    arrs = ds.episode_arrays(k, names)
    steps, _ = ds.terminated(k)
    terminated = np.concatenate([steps, steps[-1:] if ep.length else np.ones(1, bool)])
    for t in range(ep.length + 1 if cfg.terminal_frame else ep.length):
        done = bool(arrs["done"][t])
        frame: dict[str, Any] = {
            SCENE_KEY: arrs["rgb"][t],
            MASK_KEY: encode_mask(arrs["mask"][t]),
            STATE_KEY: np.asarray(arrs["state"][t], np.float32),
            TARGET_KEY: np.array([ep.target], np.int32),
            ACTION_KEY: np.asarray(arrs["action"][t], np.float32),
            REWARD_KEY: np.array([arrs["reward"][t]], np.float32),
            DONE_KEY: np.array([done]),
            SUCCESS_KEY: np.array([ep.success and done]),
            TERMINATED_KEY: np.array([bool(terminated[t]) and done]),
            "task": cfg.task,
        }
        for name in truth:
            value = np.asarray(arrs[name][t])
            frame[TRUTH_KEYS[name]] = value.reshape(-1).astype(
                np.float32 if value.dtype.kind == "f" else value.dtype
            )
        for lv in cfg.levels:
            for view, image in level_views(arrs[f"levels/{lv}"][t], lv):
                frame[level_key(lv, view)] = image
        yield frame


@contextlib.contextmanager
def _quiet_writers() -> Iterator[None]:
    """Silence what lerobot's writers print per episode (datasets' progress bars, libav's
    encoder statistics and SVT-AV1's banner, numpy's warnings on bool and (1,) features); restore
    the defaults after."""
    import av.logging
    import datasets

    bars = not datasets.are_progress_bars_disabled()
    svt_log = os.environ.get("SVT_LOG")
    datasets.disable_progress_bars()
    os.environ["SVT_LOG"] = "1"  # SVT-AV1 prints its config per video unless told: errors only
    # lerobot resets libav's callback to the native one after each video; the native
    # threshold is what silences x264's per-file statistics
    av.logging.set_libav_level(av.logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Converting input from bool")
            # datasets turns lerobot's (1,) scalar features into floats one by one
            warnings.filterwarnings("ignore", message="Conversion of an array with ndim > 0")
            yield
    finally:
        av.logging.set_libav_level(av.logging.INFO)  # FFmpeg's default threshold
        if svt_log is None:
            os.environ.pop("SVT_LOG", None)
        else:
            os.environ["SVT_LOG"] = svt_log
        if bars:
            datasets.enable_progress_bars()


def _export_meta(
    ds: GraspDataset, cfg: LeRobotExportConfig, fps: int, repo_id: str
) -> dict[str, Any]:
    return {
        "source": ds.url,
        "source_meta": ds.meta,
        "export": {**to_dict(cfg), "fps": fps, "repo_id": repo_id},
        "frames_per_episode": "length + 1 (terminal frame)" if cfg.terminal_frame else "length",
        "episodes": [
            {
                "index": e.index,
                "length": e.length,
                "success": e.success,
                "target": e.target,
                "seed": e.seed,
                "objects": list(e.objects),
            }
            for e in ds.episodes
        ],
        "versions": package_versions(("lerobot", "av")),
    }


@writer_locked("out")
def export_lerobot(
    cfg: LeRobotExportConfig,
    src: str | Path,
    out: str | Path,
    *,
    on_episode: OnEpisode | None = None,
) -> ExportResult:
    """Write the committed episodes of ``src`` as a LeRobot dataset at ``out`` (must not exist).

    ``on_episode(done, total)`` is called after each saved episode. Returns what was written;
    raises :class:`DatasetError` / :class:`ArtifactError` for a bad source or an unmaterialized
    level and :class:`ConfigError` for an existing ``out``.
    """
    from graspsrl.core.pool import normal_scheduling

    try:
        return _export_lerobot(cfg, src, out, on_episode=on_episode)
    finally:
        normal_scheduling()  # libsvtav1 leaves the encoding thread on SCHED_FIFO 99


def _export_lerobot(cfg, src, out, *, on_episode=None):  # type: ignore[no-untyped-def]
    out = Path(out)
    check_new_path(out, "output directory")
    ds = open_source(src)
    require_episodes(ds)
    require_levels(ds, cfg.levels)
    fps = cfg.fps if cfg.fps is not None else control_fps(ds)
    repo_id = cfg.repo_id or f"graspsrl/{out.name}"
    features = lerobot_features(ds, cfg)

    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # ~3.5 s import

    t0 = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    root = staging / "lerobot"
    frames = 0
    try:
        with _quiet_writers():
            lr = LeRobotDataset.create(
                repo_id,
                fps,
                features,
                root=root,
                robot_type=ROBOT_TYPE,
                use_videos=cfg.video,
                vcodec=cfg.vcodec,
            )
            for k in range(len(ds.episodes)):
                for frame in episode_frames(ds, k, cfg):
                    lr.add_frame(frame)
                    frames += 1
                lr.save_episode(parallel_encoding=False)
                if on_episode is not None:
                    on_episode(k + 1, len(ds.episodes))
            lr.finalize()
        shutil.rmtree(root / "images", ignore_errors=True)  # lerobot's emptied PNG staging
        meta = _export_meta(ds, cfg, fps, repo_id)
        (root / EXPORT_META).write_text(json.dumps(meta, indent=1, default=str))
        check_new_path(out, "output directory")
        root.rename(out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return ExportResult(
        out=out,
        repo_id=repo_id,
        episodes=len(ds.episodes),
        frames=frames,
        fps=fps,
        seconds=time.perf_counter() - t0,
        features=tuple(features),
    )
