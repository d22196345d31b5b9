"""``evaluate(run)``: the trained actor (or the scripted policy) on test objects.

One test world (the run's world with ``split="test"``) is seeded once with ``seed`` and
persists across episodes as in training: a grasped object leaves the bin, the bin is
refilled when empty or after a collision. The actor acts without noise. The same ``seed``
gives the same first bin to every policy, so ``policy="scripted"`` is the baseline on the
same test objects. The result carries the Wilson 95 % interval of the success rate.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspsrl.collect import (
    ClutterGraspEnv,
    RolloutStats,
    ScriptedPolicy,
    WorldConfig,
)
from graspsrl.config import from_dict, require
from graspsrl.datasets.recorder import EpisodeRecorder
from graspsrl.datasets.writer import ShardWriter, create_dataset
from graspsrl.rl.robot import Observer, Timings, load_policy, play_episode
from graspsrl.rl.train import CHECKPOINT_DIR, read_run_config

POLICIES = ("actor", "scripted")


@dataclass(frozen=True)
class EvalResult:
    """Success of one policy on test objects."""

    policy: str
    """``actor`` (the run's learner, noise-free) or ``scripted``."""
    learner_step: int
    """Learner step of the evaluated actor (0 for the scripted policy)."""
    stats: RolloutStats
    """Episodes, successes, ``success_rate`` with its Wilson 95 % ``ci95``, lengths, speed."""

    def to_json(self) -> dict[str, Any]:
        return {"policy": self.policy, "learner_step": self.learner_step, **self.stats.to_json()}


RECORDING_DIR = "episodes"


def _recording(
    run: Path, env: Any, world: WorldConfig, policy: str, seed: int, learner_step: int
) -> ShardWriter:
    """A fresh dataset at ``RUN/episodes`` for this evaluation's episodes (one shard)."""
    from graspsrl.collect.collector import world_meta

    config = {"source": "rl eval", "run": str(run), "policy": policy, "learner_step": learner_step}
    path = run / RECORDING_DIR
    create_dataset(path, world_meta(env, world, config, seed), overwrite=True)
    return ShardWriter(
        path,
        worker=0,
        height=world.height,
        width=world.width,
        slot_frames=world.max_steps + 1,
        max_objects=world.num_objects,
        seed=seed,
    )


def evaluate(
    run: str | Path,
    *,
    episodes: int = 100,
    policy: str = "actor",
    seed: int = 0,
    record: bool = True,
    on_episode: Callable[[int, bool], None] | None = None,
) -> EvalResult:
    """Play ``episodes`` test episodes of ``policy`` in the world of RL run ``run``.

    With ``record`` the episodes (frames, masks, actions, rewards, truth) are written as a
    graspsrl dataset at ``RUN/episodes`` (replacing an earlier recording), which
    ``graspsrl export lerobot RUN`` and ``graspsrl view`` read.
    """
    require(episodes >= 1, f"episodes must be >= 1, got {episodes}")
    require(policy in POLICIES, f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
    meta = read_run_config(run)
    world = dataclasses.replace(from_dict(WorldConfig, meta["world"]), split="test")
    timings = Timings()
    learner_step = 0
    if policy == "actor":
        encoder_run = (meta.get("encoder") or {}).get("run")
        actor, encoder, learner_step = load_policy(Path(run) / CHECKPOINT_DIR, encoder_run)
        observe = Observer(encoder, meta["rl"]["level"], timings)

        def act(o: Any, i: Any, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
            return actor.act(latent, state, noise=False)

    else:
        scripted = ScriptedPolicy(seed=seed + 1)

        def observe(o: Any, i: Any) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[misc]
            return np.zeros(0, np.float32), np.asarray(o["state"], np.float32)

        def act(o: Any, i: Any, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
            return scripted.act(o, i)

    env = EpisodeRecorder(ClutterGraspEnv(config=world))
    writer = _recording(Path(run), env, world, policy, seed, learner_step) if record else None
    successes = steps = collisions = respawns = 0
    start = time.perf_counter()
    try:
        for index in range(episodes):
            obs, info = env.reset(seed=seed) if index == 0 else env.reset()
            respawns += int(info["respawned"])
            before = timings.steps
            _, info = play_episode(env, obs, info, act, observe, timings, record=False)  # type: ignore[arg-type]
            if writer is not None:
                writer.append(env.episode())
            steps += timings.steps - before
            successes += int(info["success"])
            collisions += int(info["collision"])
            if on_episode is not None:
                on_episode(index, bool(info["success"]))
    finally:
        env.close()
    elapsed = time.perf_counter() - start
    stats = RolloutStats.from_counts(
        episodes=episodes,
        successes=successes,
        steps=steps,
        seconds=elapsed,
        collisions=collisions,
        respawns=respawns,
    )
    return EvalResult(policy, learner_step, stats)
