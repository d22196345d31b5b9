"""Play a policy for N episodes; summarise success (Wilson 95 %), episode length and speed.

The world persists across episodes as in the paper (grasped objects are removed, the bin is
refilled when empty or after a collision); only the first reset is seeded, so a run is
reproducible from ``seed``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from graspsrl.collect.config import WorldConfig
from graspsrl.collect.env import ClutterGraspEnv
from graspsrl.collect.policies import POLICIES, bin_seed, make_policy
from graspsrl.config import require
from graspsrl.core.stats import wilson_interval as wilson_interval  # re-export

OUTCOMES = ("success", "empty", "other", "lost", "collision")
"""Episode outcome classes: success; an *empty* close (nothing between the pads); *other*
object held instead of the target; target *lost* (held at some step, not at the end); a
*collision* (a robot link touched the bin)."""


def classify(infos: list[dict[str, Any]], attempts: list[str] | None = None) -> str:
    """The outcome class (:data:`OUTCOMES`) of one episode from its steps' infos.

    ``attempts`` (the expert's record) classes a failed episode by its last attempt.
    """
    last = infos[-1]
    if last["success"]:
        return "success"
    if last["collision"]:
        return "collision"
    target = int(last["target_id"])
    if attempts:
        tail = attempts[-1]
        return "lost" if tail == "held" else tail
    if any(int(i["held_id"]) == target for i in infos):
        return "lost"
    if any(int(i["held_id"]) >= 0 for i in infos):
        return "other"
    return "empty"


def play_bins(
    config: WorldConfig,
    policy: str,
    *,
    bins: int,
    seed: int = 7,
    bin_trials: int = 1,
    noise_std: float | None = None,
    first_bin: int = 0,
    env: ClutterGraspEnv | None = None,
) -> list[dict[str, Any]]:
    """Play ``policy`` on ``bins`` paired bins (bin k from ``reset(seed=bin_seed(seed, k))``,
    then ``bin_trials`` trials with the pile persisting); one record per episode:
    ``{"bin", "trial", "outcome", "success", "length", "target", "reachable", "clearance"}``
    (the last two from the expert's first plan, else ``None``)."""
    require(bins >= 1 and bin_trials >= 1, "bins and bin_trials must be >= 1")
    own = env is None
    env = env if env is not None else ClutterGraspEnv(config=config)
    records = []
    try:
        for k in range(first_bin, first_bin + bins):
            for trial in range(bin_trials):
                if trial == 0:
                    obs, info = env.reset(seed=bin_seed(seed, k))
                else:
                    obs, info = env.reset()
                agent = make_policy(policy, env, bin_seed(seed + 1, k) + trial, noise_std=noise_std)
                infos = []
                done = False
                while not done:
                    obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
                    infos.append(info)
                    done = terminated or truncated
                first = getattr(agent, "first_plan", None)  # the expert's, else None
                records.append(
                    {
                        "bin": k,
                        "trial": trial,
                        "outcome": classify(infos, getattr(agent, "attempts", None)),
                        "success": bool(info["success"]),
                        "length": len(infos),
                        "target": int(info["target_id"]),
                        "reachable": bool(first.reachable) if first else None,
                        "clearance": float(first.clearance) if first else None,
                    }
                )
    finally:
        if own:
            env.close()
    return records


@dataclass(frozen=True)
class RolloutStats:
    """Summary of a rollout run."""

    episodes: int
    """Episodes played."""
    successes: int
    """Episodes that ended in success."""
    success_rate: float
    """successes / episodes."""
    ci95: tuple[float, float]
    """Wilson score 95 % interval of the success rate."""
    mean_length: float
    """Mean number of steps per episode."""
    steps_per_s: float
    """Environment steps per wall-clock second (resets included in the time)."""
    collisions: int
    """Episodes that ended with the robot touching the bin."""
    respawns: int
    """Times the bin was refilled (the first fill included)."""

    @classmethod
    def from_counts(
        cls,
        *,
        episodes: int,
        successes: int,
        steps: int,
        seconds: float,
        collisions: int,
        respawns: int,
    ) -> RolloutStats:
        """Rates and the Wilson 95 % interval from a rollout's raw counts."""
        return cls(
            episodes=episodes,
            successes=successes,
            success_rate=successes / episodes,
            ci95=wilson_interval(successes, episodes),
            mean_length=steps / episodes,
            steps_per_s=steps / seconds if seconds > 0 else float("inf"),
            collisions=collisions,
            respawns=respawns,
        )

    def to_json(self) -> dict[str, object]:
        return {
            "success_rate": self.success_rate,
            "ci95": list(self.ci95),
            "episodes": self.episodes,
            "successes": self.successes,
            "mean_length": self.mean_length,
            "steps_per_s": self.steps_per_s,
            "collisions": self.collisions,
            "respawns": self.respawns,
        }


def rollout(
    config: WorldConfig,
    *,
    episodes: int,
    policy: str = "scripted",
    seed: int = 0,
    on_episode: Callable[[int, bool], None] | None = None,
) -> RolloutStats:
    """Play ``episodes`` episodes of ``policy`` in a fresh env seeded with ``seed``.

    ``on_episode(index, success)`` is called after each episode (for progress bars).
    """
    require(episodes >= 1, f"episodes must be >= 1, got {episodes}")
    require(policy in POLICIES, f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
    env = ClutterGraspEnv(config=config)
    agent = make_policy(policy, env, seed + 1)
    successes = steps = collisions = respawns = 0
    start = time.perf_counter()
    try:
        obs, info = env.reset(seed=seed)
        for index in range(episodes):
            if index > 0:
                obs, info = env.reset()
            respawns += int(info["respawned"])
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
                steps += 1
                done = terminated or truncated
            successes += int(info["success"])
            collisions += int(info["collision"])
            if on_episode is not None:
                on_episode(index, bool(info["success"]))
    finally:
        env.close()
    elapsed = time.perf_counter() - start
    return RolloutStats.from_counts(
        episodes=episodes,
        successes=successes,
        steps=steps,
        seconds=elapsed,
        collisions=collisions,
        respawns=respawns,
    )
