"""``evaluate(run)``: the trained actor (or a scripted baseline) on test objects.

Paired evaluation (the default): episode ``k`` starts from ``reset(seed=bin_seed(seed,
k))``, a fresh bin of test objects that depends only on ``(seed, k)``, so every policy —
the actor, ``scripted`` (σ = 0.05 as collected) and ``scripted-clean`` (σ = 0) — faces
exactly the same bins and targets, and their difference is not scene luck.
``paired=False`` is the persistent pile of training instead (seeded once, a grasped object
leaves the bin, refilled when empty or after a collision).

``bin_trials=K`` (paired) is the paper's evaluation: "20 objects were randomly chosen from
the test dataset ... Each robot performed 10 grasping trials" (Sec. IV, ``K = 10``). Episode
``k`` is trial ``k % K`` of bin ``k // K``; the bin starts from ``reset(seed=bin_seed(seed,
k // K))`` and then persists through its trials, as in training: a grasped object leaves it,
objects a failed grasp pushed stay where they were, and a collision refills it. Every policy
meets the same bins at their first trial, so the bin (not the trial) is the paired unit.
``K = 1`` (the default) gives every episode a fresh bin.

The actor acts without noise. Each result carries target success and any-object success
(the paper's L0 rule), each with its Wilson 95 % interval; ``success_rate`` is the run's
own rule (any-object for a run on L0).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graspsrl.collect import (
    ClutterGraspEnv,
    RolloutStats,
    WorldConfig,
)
from graspsrl.collect.rollout import OUTCOMES, classify
from graspsrl.collect.world import close_angle, wall_distance, wall_normal
from graspsrl.config import require
from graspsrl.core.files import recover_swap, swap_dir
from graspsrl.datasets.recorder import EpisodeRecorder
from graspsrl.datasets.writer import ShardWriter, create_dataset
from graspsrl.rl.agent.acting import Act, Observe, outcomes, play_episode
from graspsrl.rl.agent.encoders import Timings
from graspsrl.rl.agent.variants import variant_of
from graspsrl.rl.run import CHECKPOINT_DIR, read_run

BASELINE_POLICIES = ("scripted", "scripted-clean", "expert", "random")
"""The policies :func:`baseline_acting` builds: no learning, the same bins as the actor."""
POLICIES = ("actor", "scripted", "scripted-clean", "expert")
"""What ``rl eval`` plays: the run's actor, the two scripts (as collected, noise-free) and the
privileged expert (the world's ceiling)."""


def check_bin_trials(
    bin_trials: int, paired: bool, episodes: int | None = None, *, cli: bool = False
) -> None:
    """Refuse a ``bin_trials`` that :func:`play_policy` cannot play (one-line ConfigError);
    ``cli`` names the ``rl eval`` flags instead of the arguments."""
    eps, bins = ("--episodes", "--bin-trials") if cli else ("episodes", "bin_trials")
    require(bin_trials >= 1, f"{bins} must be >= 1, got {bin_trials}")
    require(
        episodes is None or episodes % bin_trials == 0,
        f"{eps} ({episodes}) must be a multiple of {bins} ({bin_trials})",
    )
    require(paired or bin_trials == 1, f"{bins} > 1 needs paired bins, not --persistent")


def _wall_geometry(
    seen: list[dict[str, Any]], last: dict[str, Any], actions: list[np.ndarray]
) -> tuple[float, float | None]:
    """An episode's ``wall_cm``: the target's start distance to the bin's nearest inner wall
    [cm, 0.1] (a property of the bin), and ``close_angle_deg``: the angle [deg, 0–90] between
    the fingers' opening direction at the first close (the wrist's yaw once the first action
    with ``g`` ≤ 0.5 is done) and that wall's normal, None when no action closed. ``seen`` are
    the infos each action was chosen on (``seen[0]`` the reset's), ``last`` the final one."""
    x, y = (float(v) for v in seen[0]["target_pose"][:2])
    wall_cm = round(100 * wall_distance(x, y), 1)
    closes = [k for k, a in enumerate(actions) if float(a[4]) <= 0.5]
    if not closes:
        return wall_cm, None
    after = [*seen[1:], last][closes[0]]
    return wall_cm, round(close_angle(float(after["gripper_pose"][3]), wall_normal(x, y)), 1)


def bin_seed(seed: int, k: int) -> int:
    """The reset seed of paired bin ``k`` (the same for every policy evaluated)."""
    return int(np.random.SeedSequence([int(seed), int(k)]).generate_state(1)[0])


@dataclass(frozen=True)
class EvalResult:
    """Success of one policy on test objects."""

    policy: str
    """``actor`` (the run's learner, noise-free), ``scripted`` or ``scripted-clean``."""
    learner_step: int
    """Learner step of the evaluated actor (0 for the scripted policy)."""
    stats: RolloutStats
    """Episodes, successes (the run's rule), ``success_rate`` with its Wilson 95 % ``ci95``."""
    target_successes: int = 0
    """Episodes that ended holding the target above the lift height."""
    any_successes: int = 0
    """Episodes that ended holding any object above the lift height (paper's L0 rule)."""
    terminations: int = 0
    """Episodes the policy ended itself (terminate command), not by collision or T."""
    closes: int = 0
    """Episodes in which the policy closed the gripper at least once."""
    paired: bool = True
    seed: int = 0
    bin_trials: int = 1
    """Trials played in each seeded bin (1: a fresh bin per episode; 10: the paper's)."""
    per_episode: dict[str, list[Any]] | None = None
    """Each episode's bin seed and 0/1 outcomes (``success``, ``target``, ``any``), in order
    (:func:`play_policy`), and its ``outcome`` class; ``graspsrl compare`` pairs eval JSONs
    by them. ``wall_cm`` is the target's start distance to the bin's nearest inner wall [cm]
    and ``close_angle_deg`` the angle between the fingers' opening direction at the first
    close and that wall's normal [deg; 0: towards the wall, 90: along it; None: no close];
    ``graspsrl compare --bands`` splits the bins by ``wall_cm``."""
    outcomes: dict[str, int] | None = None
    """Episodes per outcome class (:data:`graspsrl.collect.rollout.OUTCOMES`: success, an
    empty close, another object held, the target lost after it was held, a collision with the
    bin), classed from each step's info as the world calibration classes the scripts'."""

    def to_json(self) -> dict[str, Any]:
        from graspsrl.core.stats import wilson_interval

        n = self.stats.episodes
        return {
            "policy": self.policy,
            "learner_step": self.learner_step,
            **self.stats.to_json(),
            "target_success_rate": self.target_successes / n,
            "target_ci95": list(wilson_interval(self.target_successes, n)),
            "any_success_rate": self.any_successes / n,
            "any_ci95": list(wilson_interval(self.any_successes, n)),
            "termination_rate": self.terminations / n,
            "close_rate": self.closes / n,
            "paired": self.paired,
            "seed": self.seed,
            "bin_trials": self.bin_trials,
            **({"outcomes": self.outcomes} if self.outcomes is not None else {}),
            **({"per_episode": self.per_episode} if self.per_episode is not None else {}),
        }


RECORDING_DIR = "episodes"


def recording_dir(run: str | Path, policy: str = "actor", bin_trials: int = 1) -> Path:
    """Where ``rl eval`` records ``policy``'s episodes: ``RUN/episodes`` for the actor (what
    ``graspsrl export lerobot RUN`` and ``graspsrl view`` read), ``RUN/episodes-<policy>`` for
    a scripted one, so evaluating the scripts beside an actor never replaces its recording.
    With ``bin_trials`` K > 1 the name ends in ``-binsK`` (``RUN/episodes-bins10``), so the
    paper's protocol and the fresh-bin one keep their own recordings."""
    name = RECORDING_DIR if policy == "actor" else f"{RECORDING_DIR}-{policy}"
    if bin_trials > 1:
        name += f"-bins{bin_trials}"
    return Path(run) / name


def _recording(
    path: Path, env: Any, world: WorldConfig, config: dict[str, Any], seed: int
) -> ShardWriter:
    """A fresh one-shard dataset at ``path`` for the episodes played (replacing one there)."""
    from graspsrl.collect.collector import world_meta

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


def baseline_acting(policy: str, seed: int, noise_std: float | None = None) -> tuple[Act, Observe]:
    """``act, observe`` of a baseline of :data:`BASELINE_POLICIES`: ``scripted`` (σ = 0.05),
    ``scripted-clean`` (σ = 0), ``expert`` (the privileged planner, noise-free unless
    ``noise_std``; it reads the env's ground truth, so :func:`play_policy` binds it to its env
    through ``act.bind_env``) or ``random`` (uniform actions in the box, seeded); none of them
    reads a latent. The one place ``rl eval`` and ``rollout`` build a baseline."""
    require(
        policy in BASELINE_POLICIES,
        f"unknown policy {policy!r}; known: {', '.join(BASELINE_POLICIES)}",
    )
    if policy == "random":
        rng = np.random.default_rng(seed + 1)

        def act(o: Any, i: Any, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
            return rng.uniform(-1.0, 1.0, size=6).astype(np.float32)

    else:
        from graspsrl.collect.policies import make_policy

        holder: dict[str, Any] = {}
        if policy != "expert":
            holder["policy"] = make_policy(policy, None, seed + 1, noise_std=noise_std)

        def act(o: Any, i: Any, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
            return holder["policy"].act(o, i)

        def bind_env(env: Any) -> None:
            if policy == "expert":
                holder["policy"] = make_policy(policy, env, seed + 1, noise_std=noise_std)

        act.bind_env = bind_env  # type: ignore[attr-defined]

    def observe(o: Any, i: Any) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0, np.float32), np.asarray(o["state"], np.float32)

    return act, observe


def play_policy(
    world: WorldConfig,
    act: Act,
    observe: Observe,
    *,
    episodes: int,
    seed: int = 0,
    paired: bool = True,
    bin_trials: int = 1,
    record_to: Path | None = None,
    record_config: dict[str, Any] | None = None,
    timings: Timings | None = None,
    on_episode: Callable[[int, bool], None] | None = None,
) -> dict[str, Any]:
    """The one episode loop of ``rl eval`` and ``graspsrl rollout``: play ``episodes``.

    Returns ``{"stats": RolloutStats, "target", "any", "terminate", "close"}`` (counts) and
    ``"per_episode"``: ``{"bin_seed", "success", "target", "any", "outcome", "wall_cm",
    "close_angle_deg"}``, one entry per episode in order (the seed of the bin it was played
    in, None when unpaired; 0/1 outcomes; the outcome class; the walls' geometry, see
    :class:`EvalResult`), which ``graspsrl compare`` pairs bin by bin as it pairs
    recordings.
    ``record_to`` writes the episodes as a graspsrl dataset there. ``bin_trials`` K plays K
    episodes in each seeded bin (see the module doc); ``paired`` is needed for K > 1.
    """
    check_bin_trials(bin_trials, paired)
    if record_to is not None and not world.render_images:  # a recording keeps its frames
        world = dataclasses.replace(world, render_images=True)
    timings = timings if timings is not None else Timings()
    actions: list[np.ndarray] = []

    seen: list[dict[str, Any]] = []  # the infos each action was chosen on, this episode

    def acting(o: Any, i: Any, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
        a = act(o, i, latent, state)
        actions.append(np.asarray(a))
        seen.append(i)
        return a

    base_env = ClutterGraspEnv(config=world)
    env = EpisodeRecorder(base_env)
    bind_env = getattr(act, "bind_env", None)
    if bind_env is not None:  # a privileged policy (the expert) reads this env's ground truth
        bind_env(base_env)
    writer = None
    if record_to is not None:
        writer = _recording(Path(record_to), env, world, dict(record_config or {}), seed)
    counts = dict.fromkeys(
        ("success", "target", "any", "steps", "collision", "respawn", "terminate", "close"), 0
    )
    per_episode: dict[str, list[Any]] = {
        k: [] for k in ("bin_seed", "success", "target", "any", "outcome", "wall_cm",
                        "close_angle_deg")
    }  # fmt: skip
    classes = dict.fromkeys(OUTCOMES, 0)
    start = time.perf_counter()
    try:
        for index in range(episodes):
            per_episode["bin_seed"].append(
                int(bin_seed(seed, index // bin_trials)) if paired else None
            )
            if paired and index % bin_trials == 0:
                obs, info = env.reset(seed=bin_seed(seed, index // bin_trials))
            elif paired:
                obs, info = env.reset()  # the next trial in the same bin
            else:
                obs, info = env.reset(seed=seed) if index == 0 else env.reset()
            counts["respawn"] += int(info["respawned"])
            before = timings.steps
            actions.clear()
            seen.clear()
            _, info = play_episode(env, obs, info, acting, observe, timings, record=False)
            if writer is not None:
                writer.append(env.episode())
            target, any_object = outcomes(info, world.lift_height)
            counts["steps"] += timings.steps - before
            counts["success"] += int(info["success"])
            counts["target"] += int(target)
            counts["any"] += int(any_object)
            counts["collision"] += int(info["collision"])
            counts["terminate"] += int(float(np.clip(actions[-1][5], -1, 1)) > 0.5)
            counts["close"] += int(any(float(a[4]) <= 0.5 for a in actions))
            per_episode["success"].append(int(info["success"]))
            per_episode["target"].append(int(target))
            per_episode["any"].append(int(any_object))
            outcome = classify([*seen[1:], info])  # every step's info: seen[0] is the reset's
            per_episode["outcome"].append(outcome)
            wall_cm, angle = _wall_geometry(seen, info, actions)
            per_episode["wall_cm"].append(wall_cm)
            per_episode["close_angle_deg"].append(angle)
            classes[outcome] += 1
            if on_episode is not None:
                on_episode(index, bool(info["success"]))
    finally:
        env.close()
    stats = RolloutStats.from_counts(
        episodes=episodes,
        successes=counts["success"],
        steps=counts["steps"],
        seconds=time.perf_counter() - start,
        collisions=counts["collision"],
        respawns=counts["respawn"],
    )
    picked = {k: counts[k] for k in ("target", "any", "terminate", "close")}
    return {"stats": stats, **picked, "outcomes": classes, "per_episode": per_episode}


def evaluate(
    run: str | Path,
    *,
    episodes: int = 100,
    policy: str = "actor",
    seed: int = 0,
    record: bool = True,
    paired: bool = True,
    bin_trials: int = 1,
    on_episode: Callable[[int, bool], None] | None = None,
    checkpoint: str | Path | None = None,
) -> EvalResult:
    """Play ``episodes`` test episodes of ``policy`` in the world of RL run ``run``.

    ``checkpoint``: the learner directory the actor is read from (default ``RUN/checkpoint``,
    the run's newest; a snapshot ``RUN/snapshots/step_NNNNNNN`` for a learning curve).

    With ``record`` the episodes (frames, masks, actions, rewards, truth) are written as a
    graspsrl dataset at :func:`recording_dir` (``RUN/episodes`` for the actor, which
    ``graspsrl export lerobot RUN`` and ``graspsrl view`` read). It is staged in a directory of
    its own and replaces the earlier recording of that policy only once every episode is in:
    an evaluation that is killed, fails, or runs beside another leaves the last complete
    recording as it was. See the module doc for ``paired`` and ``bin_trials`` (the paper's
    protocol is ``bin_trials=10``; ``episodes`` must then be a whole number of bins).
    """
    require(episodes >= 1, f"episodes must be >= 1, got {episodes}")
    check_bin_trials(bin_trials, paired, episodes)
    require(policy in POLICIES, f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
    rl_run = read_run(run)
    world = dataclasses.replace(rl_run.world, split="test")
    timings = Timings()
    learner_step = 0
    if policy == "actor":
        learner_dir = Path(checkpoint) if checkpoint is not None else Path(run) / CHECKPOINT_DIR
        actor, observe, learner_step = variant_of(rl_run).trained(rl_run, learner_dir, timings)

        def actor_act(o: Any, i: Any, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
            return actor.act(latent, state, noise=False)

        act: Act = actor_act
    else:
        act, observe = baseline_acting(policy, seed)
    config = {
        "source": "rl eval",
        "run": str(run),
        "policy": policy,
        "learner_step": learner_step,
        "paired": paired,
        "bin_trials": bin_trials,
        **({"checkpoint": str(checkpoint)} if checkpoint is not None else {}),
    }
    final = recording_dir(run, policy, bin_trials)
    recover_swap(final)  # a swap was killed between its renames: the previous one is whole
    staged = final.with_name(f".{final.name}.{os.getpid()}.tmp") if record else None
    try:
        out = play_policy(
            world,
            act,
            observe,
            episodes=episodes,
            seed=seed,
            paired=paired,
            bin_trials=bin_trials,
            record_to=staged,
            record_config=config,
            timings=timings,
            on_episode=on_episode,
        )
        if staged is not None:
            swap_dir(staged, final)
    finally:
        if staged is not None:
            shutil.rmtree(staged, ignore_errors=True)
    return EvalResult(
        policy,
        learner_step,
        out["stats"],
        target_successes=out["target"],
        any_successes=out["any"],
        terminations=out["terminate"],
        closes=out["close"],
        paired=paired,
        seed=seed,
        bin_trials=bin_trials,
        per_episode=out["per_episode"],
        outcomes=out["outcomes"],
    )
