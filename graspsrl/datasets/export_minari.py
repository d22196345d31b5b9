"""``export_minari(config, src)``: a graspsrl dataset as a Minari dataset (offline RL).

Minari is where D4RL's datasets went; torchrl, tianshou and d3rlpy read it. The export is
written by minari itself (``minari.create_dataset_from_buffers``, then
``update_dataset_from_buffer`` per block of episodes), so
``minari.load_dataset(ID)`` opens it wherever ``MINARI_DATASETS_PATH`` (default
``~/.minari/datasets``) points, and ``recover_environment()`` gives the graspsrl env in the
dataset's own world.

Mapping of a source episode of ``L`` steps (``L + 1`` frames, see
:mod:`graspsrl.datasets.schema`) onto a Minari episode::

    observations   Dict(rgb (L+1,H,W,3) uint8, mask (L+1,H,W) int16, state (L+1,2) float32)
                   x_0 .. x_T: Minari's convention, one more observation than actions
    actions        (L, 6) float32 in [-1, 1]
    rewards        (L,) float32
    terminations   (L,) bool   the step ended the episode in a terminal state: the policy's
                               stop, a success or a collision (format 1.4's ``terminated``)
    truncations    (L,) bool   the step ended it by running out of time (done, not terminated)
    infos          per frame (L+1 rows), under the env's own info keys: target_id (int32),
                   gripper_pose (4,), target_pose (7,), grasped (bool), held_id (int32,
                   format 1.1+), success (bool: the episode's, on its last frame)
    seed           the episode's reset seed; id: the source's episode index

Images are stored losslessly (``jpeg_encoding=False``). For datasets older than format 1.4
the terminations are derived (:meth:`GraspDataset.terminated`); an episode that ran its
``max_steps`` without a stop or a success is exported as a truncation and counted in
:attr:`MinariResult.unknown_terminations` (a collision on its last step cannot be told
from a timeout), and the dataset's description says so.

The env spec is ``graspsrl/ClutterGrasp-v0`` with ``kwargs={"config": <the source's world
config>}``, so ``recover_environment()`` builds exactly the world the data came from
(its render size, objects, split and MDP).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspsrl.config import require
from graspsrl.datasets.reader import GraspDataset
from graspsrl.errors import ConfigError, DatasetError

ENV_ID = "graspsrl/ClutterGrasp-v0"
"""The env id of the spec (registered by ``import graspsrl``)."""
ENTRY_POINT = "graspsrl.collect.env:ClutterGraspEnv"
BLOCK = 16
"""Episodes handed to minari per write (memory stays at a block's frames)."""
DATA_FORMATS = ("hdf5", "arrow")
_DATASET_ID = re.compile(r"^([A-Za-z0-9_.-]+/){0,2}[A-Za-z0-9_.]+(-[A-Za-z0-9_.]+)*-v\d+$")

OnEpisode = Callable[[int, int], None]


@dataclass(frozen=True)
class MinariExportConfig:
    """What ``graspsrl export minari`` writes."""

    dataset_id: str
    """Minari id ``(namespace/)name-vN``, e.g. ``graspsrl/tiny-scripted-v0``."""
    root: str | None = None
    """Directory of Minari datasets (``MINARI_DATASETS_PATH``); ``None``: minari's default."""
    data_format: str = "hdf5"
    """Minari storage: hdf5 (its default) or arrow."""
    author: str | None = None
    author_email: str | None = None
    code_permalink: str | None = None
    algorithm_name: str | None = None
    """Who acted; ``None``: the source's recorded policy (``scripted`` for collections)."""

    def __post_init__(self) -> None:
        require(
            bool(_DATASET_ID.match(self.dataset_id)),
            f"minari dataset id must look like namespace/name-v0, got {self.dataset_id!r}",
        )
        require(
            self.data_format in DATA_FORMATS,
            f"unknown data format {self.data_format!r}; known: {', '.join(DATA_FORMATS)}",
        )


@dataclass(frozen=True)
class MinariResult:
    """What an export wrote."""

    dataset_id: str
    path: Path
    episodes: int
    steps: int
    seconds: float
    unknown_terminations: int
    """Episodes whose termination the source (format < 1.4) could not tell: exported as
    truncations."""


@contextlib.contextmanager
def datasets_root(root: str | None) -> Iterator[Path]:
    """Minari's datasets directory for the duration (``MINARI_DATASETS_PATH`` set to
    ``root`` when given, restored after)."""
    from minari.storage.datasets_root_dir import get_dataset_path

    old = os.environ.get("MINARI_DATASETS_PATH")
    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield get_dataset_path()
    finally:
        if root is not None:
            if old is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = old


def env_spec(ds: GraspDataset) -> Any:
    """The gymnasium EnvSpec of the source's world (JSON kwargs: minari stores it)."""
    import dataclasses

    import gymnasium

    import graspsrl  # noqa: F401 - registers the env id

    world = dict(ds.config.get("world", {}))
    spec = gymnasium.spec(ENV_ID)
    return dataclasses.replace(spec, entry_point=ENTRY_POINT, kwargs={"config": world})


def episode_buffer(ds: GraspDataset, k: int) -> tuple[Any, bool]:
    """Minari's ``EpisodeBuffer`` of source episode ``k`` (see the module docstring), and
    whether its termination was known."""
    from minari.data_collector.episode_buffer import EpisodeBuffer

    ep = ds.episodes[k]
    if ep.length < 1:
        raise DatasetError(f"episode {k} of {ds.url} has no steps")
    names = ["rgb", "mask", "state", "action", "reward", "done"]
    truth = [n for n in ("truth/gripper_pose", "truth/target_pose", "truth/grasped",
                         "truth/held_id") if n in ds.frame_arrays]  # fmt: skip
    a = ds.episode_arrays(k, names + truth)
    n = ep.length
    terminated, source = ds.terminated(k)
    done = np.asarray(a["done"][:n], bool)
    success = np.zeros(n + 1, bool)
    success[n] = ep.success
    infos: dict[str, np.ndarray] = {"target_id": np.full(n + 1, ep.target, np.int32)}
    for name in truth:
        infos[name.split("/", 1)[1]] = np.asarray(a[name])
    infos["success"] = success
    buf = EpisodeBuffer(
        id=k,
        seed=int(ep.seed),
        observations={"rgb": a["rgb"], "mask": a["mask"], "state": a["state"]},
        actions=np.asarray(a["action"][:n], np.float32),
        rewards=[float(r) for r in a["reward"][:n]],
        terminations=[bool(t) for t in terminated],
        truncations=[bool(t) for t in done & ~terminated],
        infos=infos,
    )
    return buf, source != "unknown"


def _description(ds: GraspDataset, unknown: int) -> str:
    world = ds.config.get("world", {})
    text = (
        f"graspsrl grasping in clutter (UR5, parallel gripper, {world.get('num_objects')} "
        f"objects, {world.get('width')}x{world.get('height')} px, T={world.get('max_steps')}); "
        f"exported from {ds.url} (dataset id {ds.id}, format "
        f"{ds.format_version[0]}.{ds.format_version[1]}). Observations: rgb, mask (body id "
        "per pixel, -1 background), state (gripper open, gripper height [m]); infos: target_id "
        "and the truth arrays (evaluation only)."
    )
    if unknown:
        text += (
            f" {unknown} episodes ran max_steps without a stop or a success and were stored "
            "before format 1.4: exported as truncations (a collision on their last step "
            "cannot be told from a timeout)."
        )
    return text


def export_minari(
    cfg: MinariExportConfig, src: str | Path, *, on_episode: OnEpisode | None = None
) -> MinariResult:
    """Write the committed episodes of ``src`` (a dataset, or an RL run's episodes) as the
    Minari dataset ``cfg.dataset_id``; refuses an id that exists.

    ``on_episode(done, total)`` after each episode. Raises :class:`DatasetError` for a bad
    source and :class:`ConfigError` for an existing id.
    """
    from graspsrl.datasets.export_lerobot import open_source, require_episodes

    ds = open_source(src)
    require_episodes(ds)
    t0 = time.perf_counter()
    with datasets_root(cfg.root) as root:
        path = root / cfg.dataset_id
        if path.exists():
            raise ConfigError(f"minari dataset {cfg.dataset_id} already exists: {path}")
        try:
            steps, unknown = _write(cfg, ds, on_episode)
        except BaseException:
            shutil.rmtree(path, ignore_errors=True)  # never a half dataset under the id
            raise
    return MinariResult(
        dataset_id=cfg.dataset_id,
        path=path,
        episodes=len(ds.episodes),
        steps=steps,
        seconds=time.perf_counter() - t0,
        unknown_terminations=unknown,
    )


def _write(
    cfg: MinariExportConfig, ds: GraspDataset, on_episode: OnEpisode | None
) -> tuple[int, int]:
    import minari

    total = len(ds.episodes)
    unknown = sum(ds.terminated(k)[1] == "unknown" for k in range(total))
    algorithm = cfg.algorithm_name or str(ds.config.get("policy", "scripted"))
    dataset = None
    steps = 0
    for lo in range(0, total, BLOCK):
        block = []
        for k in range(lo, min(lo + BLOCK, total)):
            buf, _ = episode_buffer(ds, k)
            block.append(buf)
            steps += len(buf)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", module="minari")  # "author is None" and kin
            if dataset is None:
                dataset = minari.create_dataset_from_buffers(
                    cfg.dataset_id,
                    block,
                    env=env_spec(ds),
                    algorithm_name=algorithm,
                    author=cfg.author,
                    author_email=cfg.author_email,
                    code_permalink=cfg.code_permalink,
                    description=_description(ds, unknown),
                    data_format=cfg.data_format,
                    requirements=["graspsrl"],
                    jpeg_encoding=False,
                )
            else:
                dataset.update_dataset_from_buffer(block)
        if on_episode is not None:
            on_episode(min(lo + BLOCK, total), total)
    return steps, unknown
