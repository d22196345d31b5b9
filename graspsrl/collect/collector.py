"""Parallel collection into a sharded Zarr dataset: ``collect(config, out)``.

K workers (processes, one pybullet client each) play the config's policy in
:class:`ClutterGraspEnv` (the paper's script by default; ``policy: expert`` gives an expert
dataset, and a comma list such as ``expert,scripted`` a mixed-quality one, each episode's
policy drawn from its seed and recorded in the episode table); worker k writes shard group
``shards/w{k:03d}`` only.

Seeding: episode e of shard k starts with ``env.reset(seed=episode_seed(S, k, e))`` — a
fresh bin of objects — so every episode is a function of (config, S, k, e) alone. That makes
a seeded dataset byte-identical across runs *and* across kill + ``--resume`` (the paper's
"grasped object removed, bin refilled when empty" dynamics are exercised by the RL robots,
which keep one bin across episodes).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspsrl.collect.config import WorldConfig, world_config
from graspsrl.config import from_dict, require, to_dict
from graspsrl.core.lock import writer_lock
from graspsrl.core.pool import BACKENDS, Pool
from graspsrl.datasets import schema, store
from graspsrl.datasets.recorder import EpisodeRecorder
from graspsrl.datasets.writer import EpisodeData, ShardWriter, create_dataset, is_dataset
from graspsrl.errors import DatasetError
from graspsrl.versions import package_versions


@dataclass(frozen=True)
class CollectConfig:
    """What ``graspsrl collect`` runs; saved in the dataset's root attrs."""

    world: WorldConfig = field(default_factory=WorldConfig)
    """The world (render size, objects, split, MDP) the scripted policy acts in."""
    episodes: int = 100
    """Episodes to commit in total (across all workers)."""
    workers: int = 2
    """Worker processes, each writing its own shard group."""
    seed: int = 0
    """Root seed; episode seeds derive from (seed, worker, episode)."""
    clevel: int = 5
    """zstd level of the lossless blosc compression of rgb and mask."""
    backend: str = "process"
    """How workers run: process (parallel), inline (in this process, for debugging) or ray
    (Ray actors, local or on a cluster: ``collect(..., address=)``)."""
    policy: str = "scripted"
    """Who plays: ``scripted`` (the paper's, σ 0.05), ``scripted-clean``, ``expert``, or a
    comma list of them (a mixed-quality dataset: each episode's policy is drawn uniformly from
    the list by its seed)."""
    noise: float | None = None
    """Gaussian action noise σ [action units] for every listed policy (None: each policy's
    own: 0.05 scripted, 0 scripted-clean and expert): ``expert`` with ``noise: 0.1`` is a
    noisier expert tier."""

    def __post_init__(self) -> None:
        require(self.episodes >= 1, f"episodes must be >= 1, got {self.episodes}")
        require(1 <= self.workers <= 64, f"workers must be in 1..64, got {self.workers}")
        require(self.seed >= 0, f"seed must be >= 0, got {self.seed}")
        require(1 <= self.clevel <= 9, f"clevel must be in 1..9, got {self.clevel}")
        require(self.backend in BACKENDS, f"backend must be one of {', '.join(BACKENDS)}")
        from graspsrl.collect.policies import POLICIES

        names = self.policies()
        bad = [n for n in names if n not in POLICIES]
        require(
            not bad and len(names) >= 1,
            f"unknown policy {', '.join(bad) or repr(self.policy)}; known: {', '.join(POLICIES)}",
        )
        require(
            self.noise is None or 0.0 <= self.noise <= 1.0,
            f"noise must be in 0..1 (action units), got {self.noise}",
        )

    def policies(self) -> list[str]:
        """The policy names of :attr:`policy`, in order (the episode table's indices)."""
        return [n.strip() for n in self.policy.split(",") if n.strip()]

    def policy_table(self) -> list[dict[str, Any]]:
        """``meta["policies"]``: each listed policy's name and action noise σ."""
        from graspsrl.collect.scripted import NOISE_STD

        own = {"scripted": NOISE_STD, "scripted-clean": 0.0, "expert": 0.0}
        return [
            {"name": n, "noise": own.get(n, 0.0) if self.noise is None else float(self.noise)}
            for n in self.policies()
        ]


_EPISODES = {"tiny": 8, "cpu": 1000, "paper": 10000}


def collect_config(preset: str) -> CollectConfig:
    """Preset collection: ``tiny`` (8 episodes, small world), ``cpu``, ``paper``."""
    return CollectConfig(world=world_config(preset), episodes=_EPISODES[preset])


def episode_seed(seed: int, worker: int, episode: int) -> int:
    """A 32-bit seed for episode ``episode`` of worker ``worker`` (SeedSequence-derived)."""
    return int(np.random.SeedSequence([seed, worker, episode]).generate_state(1)[0])


def run_episode(env: Any, policy: Any, seed: int) -> EpisodeData:
    """Roll one episode of ``policy`` from ``env.reset(seed=seed)``, keeping every frame."""
    rec = env if isinstance(env, EpisodeRecorder) else EpisodeRecorder(env)
    obs, info = rec.reset(seed=seed)
    done = False
    while not done:
        obs, _, terminated, truncated, info = rec.step(policy.act(obs, info))
        done = bool(terminated or truncated)
    return rec.episode()


def _worker(index: int, payload: dict[str, Any], outbox: Any, inbox: Any) -> None:
    """Collection worker: append scripted episodes to shard ``index`` until its quota."""
    from graspsrl.collect.env import ClutterGraspEnv
    from graspsrl.collect.policies import make_policy

    cfg = from_dict(CollectConfig, payload["config"])
    names = cfg.policies()
    world = cfg.world
    shard = int(payload["worker"])
    writer = ShardWriter(
        payload["path"],
        worker=shard,
        height=world.height,
        width=world.width,
        slot_frames=world.max_steps + 1,
        max_objects=world.num_objects,
        clevel=cfg.clevel,
        seed=cfg.seed,
        fence=payload.get("fence"),
    )
    goal = writer.committed + int(payload["quota"])
    env = EpisodeRecorder(ClutterGraspEnv(config=world))
    try:
        while writer.committed < goal:
            t0 = time.perf_counter()
            seed = episode_seed(cfg.seed, shard, writer.committed)
            which = int(np.random.default_rng(seed).integers(len(names))) if len(names) > 1 else 0
            agent = make_policy(names[which], env.env, seed, noise_std=cfg.noise)
            ep = dataclasses.replace(run_episode(env, agent, seed), policy=which)
            writer.append(ep)
            outbox.put(
                {
                    "event": "episode",
                    "worker": shard,
                    "steps": ep.length,
                    "success": ep.success,
                    "seconds": time.perf_counter() - t0,
                }
            )
    finally:
        env.close()


@dataclass
class CollectResult:
    path: str
    episodes: int
    committed_before: int
    successes: int
    steps: int
    seconds: float


def dataset_meta(cfg: CollectConfig) -> dict[str, Any]:
    """Root attrs of a new dataset: config, seed, camera, split, renderer, robot, versions."""
    from graspsrl.collect.env import ClutterGraspEnv

    env = ClutterGraspEnv(config=cfg.world)
    try:
        meta = world_meta(env, cfg.world, to_dict(cfg), cfg.seed)
    finally:
        env.close()
    meta[schema.POLICIES_KEY] = cfg.policy_table()
    return meta


def world_meta(env: Any, world: WorldConfig, config: dict[str, Any], seed: int) -> dict[str, Any]:
    """Root attrs of a dataset recorded in ``env`` (``config["world"]`` must be ``world``)."""
    _, info = env.reset(seed=seed)
    return {
        "format": schema.FORMAT,
        "schema_version": schema.SCHEMA_VERSION,
        "kind": "dataset",
        "config": {**config, "world": to_dict(world)},
        "seed": seed,
        "slot_frames": world.max_steps + 1,
        "camera": env.unwrapped.camera,
        "split": env.unwrapped.split,
        "renderer": world.renderer,
        "world_version": world.world_version,
        "robot_ids": [int(i) for i in info["robot_ids"]],
        "versions": package_versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _existing_committed(path: str) -> tuple[dict[str, Any], dict[int, int]]:
    from graspsrl.datasets.reader import open_dataset

    ds = open_dataset(path)
    counts = {int(name[1:]): ds.shard_info(name)["committed"] for name in ds.shards}
    return ds.meta, counts


def resume_config(path: str | Path, requested: CollectConfig) -> CollectConfig:
    """The config to continue ``path`` with: the stored world/seed, the requested size."""
    meta, _ = _existing_committed(str(path))
    return _resumed(path, meta, requested)


def _resumed(path: str | Path, meta: dict[str, Any], requested: CollectConfig) -> CollectConfig:
    """:func:`resume_config` from the dataset's root attrs ``meta``, already read."""
    stored = from_dict(CollectConfig, meta["config"])
    if to_dict(stored.world) != to_dict(requested.world) or stored.seed != requested.seed:
        raise DatasetError(
            f"{path} was collected with another world or seed; resume takes the stored one "
            "(drop --preset/--config/--split/--seed, or use --overwrite)"
        )
    return dataclasses.replace(
        stored, episodes=requested.episodes, workers=requested.workers, backend=requested.backend
    )


def plan_quotas(total: int, workers: int, committed: dict[int, int]) -> list[int]:
    """Episodes each worker still writes so that exactly ``total`` are committed."""
    remaining = max(0, total - sum(committed.values()))
    return [remaining // workers + (1 if k < remaining % workers else 0) for k in range(workers)]


def collect(
    cfg: CollectConfig,
    out: str | Path,
    *,
    resume: bool = False,
    overwrite: bool = False,
    on_episode: Callable[[dict[str, Any]], None] | None = None,
    address: str | None = None,
) -> CollectResult:
    """Collect ``cfg.episodes`` committed episodes into ``out`` (created, or resumed).

    ``address`` is the Ray cluster of ``backend="ray"`` (None: a local Ray); every worker
    must reach ``out``. Holds ``out``'s writer lock throughout (:mod:`graspsrl.core.lock`):
    a second writer is refused, and the workers commit only while the lock is still ours.
    """
    with writer_lock(str(out)) as lock:
        return _collect(cfg, out, lock.fence, resume, overwrite, on_episode, address)


def _collect(
    cfg: CollectConfig,
    out: str | Path,
    fence: dict[str, Any],
    resume: bool,
    overwrite: bool,
    on_episode: Callable[[dict[str, Any]], None] | None,
    address: str | None,
) -> CollectResult:
    if cfg.backend == "ray":  # no Ray, or no cluster at ``address``: fail before writing
        from graspsrl.core.ray_backend import connect

        connect(address)
    path = str(out)
    if resume and store.exists(path):
        if not is_dataset(path):
            raise DatasetError(f"cannot resume {path}: it is not a graspsrl dataset")
        meta, committed = _existing_committed(path)  # one read: we hold the writer lock
        cfg = _resumed(path, meta, cfg)
    else:
        if store.exists(path) and not overwrite:
            create_dataset(path, {}, overwrite=False)  # raises the one-line "exists" error
        create_dataset(path, dataset_meta(cfg), overwrite=overwrite)
        _, committed = _existing_committed(path)
    before = sum(committed.values())
    quotas = plan_quotas(cfg.episodes, cfg.workers, committed)
    payloads: list[dict[str, Any]] = [
        {"config": to_dict(cfg), "path": path, "worker": k, "quota": q, "fence": fence}
        for k, q in enumerate(quotas)
        if q > 0
    ]
    from graspsrl.datasets.card import remove_card, write_card
    from graspsrl.datasets.writer import name_shards

    name_shards(path, [schema.shard_name(int(p["worker"])) for p in payloads])  # before writers
    if payloads:
        remove_card(path)  # rewritten at the end: a killed run leaves no stale card
    t0 = time.perf_counter()
    successes = steps = done = 0
    if payloads:
        with Pool(_worker, payloads, backend=cfg.backend, address=address) as pool:
            for msg in pool.messages():
                done += 1
                successes += int(msg["success"])
                steps += int(msg["steps"])
                if on_episode is not None:
                    on_episode(msg)
    write_card(path)
    return CollectResult(
        path=path,
        episodes=before + done,
        committed_before=before,
        successes=successes,
        steps=steps,
        seconds=time.perf_counter() - t0,
    )
