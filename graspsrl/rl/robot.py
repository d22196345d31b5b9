"""One RL robot: env → ``disentangle`` → frozen encoder → latent → transitions.

A robot owns a training world (train objects, the bin persists across episodes as in the
paper) and, for the evaluation protocol, a test world (test objects). Each training
episode is played by the scripted policy or the actor (:func:`~graspsrl.rl.acting.use_scripted`,
drawn once per episode from the schedule at the learner step of the weights it holds), with
σ-noise on either (:class:`~graspsrl.collect.ScriptedPolicy` adds its own σ = 0.05). Every
step becomes one replay transition; the terminal step (grasp attempt, collision, or step 15)
has discount 0.

:func:`run_robot` is the worker function a backend runs
(``target(index, payload, outbox, inbox)``, see :mod:`graspsrl.collect.pool`): it plays
episodes until it reads ``{"event": "stop"}``. Messages it sends::

    {"event": "want_weights", "worker"}                       ask for the newest actor
    {"event": "episode", "worker", "attempt", "success", "scripted", "length",
     "collision", "transitions": {field: (N, ...) float32}}   one training episode
    {"event": "eval", "worker", "attempt", "learner_step", "successes", "trials"}
    {"event": "timings", "worker", ...seconds per part}       on stop

and the driver answers ``want_weights`` with ``{"event": "weights", "step", "weights":
{name: np.ndarray}}``. Payloads and messages are plain dicts of JSON values and numpy
arrays, so a distributed engine can carry them.

Seeding: robot ``i`` of a run with seed ``S`` derives every generator (env, scripted
policy, schedule draws, actor noise, evaluation scenes) from
``SeedSequence(S, spawn_key=(i, generation))``; ``generation`` counts resumes, so a
resumed robot does not replay the episodes it already played.
"""

from __future__ import annotations

import dataclasses
import queue as queue_mod
import time
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from graspsrl.collect import ClutterGraspEnv, ScriptedPolicy, WorldConfig
from graspsrl.config import from_dict
from graspsrl.datasets import LEVEL_CHANNELS, disentangle
from graspsrl.errors import ConfigError
from graspsrl.rl.acting import ActorPolicy, use_scripted
from graspsrl.rl.config import RLConfig
from graspsrl.rl.replay import Batch

Obs = dict[str, np.ndarray]
Info = dict[str, Any]


class Timings:
    """Seconds a robot spent per part of its steps (``env`` = physics + render)."""

    def __init__(self) -> None:
        self.env = self.disentangle = self.encode = self.act = 0.0
        self.steps = 0

    def as_dict(self) -> dict[str, float]:
        return {
            "steps": self.steps,
            "env_s": self.env,
            "disentangle_s": self.disentangle,
            "encode_s": self.encode,
            "act_s": self.act,
        }


class Observer:
    """``(obs, info) -> (latent (L,), state (2,))`` float32 through ``disentangle`` + encoder.

    ``encoder`` maps a uint8 level tensor ``(1, C, 128, 128)`` to ``(1, L)`` latents
    (:func:`graspsrl.srl.load_encoder`).
    """

    def __init__(self, encoder: nn.Module, level: str, timings: Timings | None = None) -> None:
        self.encoder = encoder
        self.level = level
        self.timings = timings if timings is not None else Timings()

    def __call__(self, obs: Obs, info: Info) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        x = disentangle(
            obs["rgb"],
            obs["mask"],
            robot_ids=info["robot_ids"],
            target_id=info["target_id"],
            level=self.level,
        )  # (C, 128, 128) uint8
        t1 = time.perf_counter()
        with torch.no_grad():
            latent = self.encoder(torch.from_numpy(x)[None])[0]  # (L,)
        t2 = time.perf_counter()
        self.timings.disentangle += t1 - t0
        self.timings.encode += t2 - t1
        state = np.asarray(obs["state"], dtype=np.float32)  # (2,)
        return latent.numpy().astype(np.float32, copy=False), state


class Episode(NamedTuple):
    """One training episode's transitions and outcome."""

    transitions: dict[str, np.ndarray]
    """The fields of :class:`~graspsrl.rl.replay.Batch`, stacked: (N, ...) float32."""
    success: bool
    scripted: bool
    length: int
    collision: bool


def play_episode(
    env: ClutterGraspEnv,
    obs: Obs,
    info: Info,
    act: Callable[[Obs, Info, np.ndarray, np.ndarray], np.ndarray],
    observe: Callable[[Obs, Info], tuple[np.ndarray, np.ndarray]],
    timings: Timings,
    *,
    record: bool = True,
) -> tuple[dict[str, np.ndarray], Info]:
    """Play one episode from ``(obs, info)`` (just reset); ``act(obs, info, latent, state)``.

    Returns the stacked transitions (empty dict unless ``record``) and the last ``info``.
    Unless ``record`` the terminal observation is not encoded (evaluation needs no s_T).
    """
    rows: dict[str, list[Any]] = {k: [] for k in Batch._fields}
    latent, state = observe(obs, info)
    done = False
    while not done:
        t0 = time.perf_counter()
        action = np.clip(act(obs, info, latent, state), -1.0, 1.0).astype(np.float32)  # (6,)
        t1 = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(action)
        timings.act += t1 - t0
        timings.env += time.perf_counter() - t1
        timings.steps += 1
        done = bool(terminated or truncated)
        if not record:
            if not done:
                latent, state = observe(obs, info)
            continue
        next_latent, next_state = observe(obs, info)
        for key, value in (
            ("latent", latent),
            ("state", state),
            ("action", action),
            ("reward", reward),
            ("discount", 0.0 if done else 1.0),
            ("next_latent", next_latent),
            ("next_state", next_state),
        ):
            rows[key].append(value)
        latent, state = next_latent, next_state
    if not record:
        return {}, info
    return {k: np.asarray(v, dtype=np.float32) for k, v in rows.items()}, info


class RLRobot:
    """A robot of the paper's protocol; :meth:`work` plays one episode (and evaluates when due).

    ``encoder`` is the frozen SRL encoder (uint8 ``(1, C, 128, 128)`` → ``(1, L)``);
    ``world`` the training world (its ``split`` is forced to ``train``; evaluation uses the
    same world on ``test`` objects). ``attempts`` continues a resumed robot's count.
    """

    def __init__(
        self,
        config: RLConfig,
        world: WorldConfig,
        encoder: nn.Module,
        *,
        robot_id: int,
        generation: int = 0,
        attempts: int = 0,
        latent_dim: int = 256,
    ) -> None:
        in_channels = getattr(encoder, "in_channels", LEVEL_CHANNELS[config.level])
        if in_channels != LEVEL_CHANNELS[config.level]:
            raise ConfigError(
                f"encoder reads {in_channels} channels but level {config.level} has "
                f"{LEVEL_CHANNELS[config.level]}"
            )
        self.config = config
        self.robot_id = robot_id
        seeds = np.random.SeedSequence(config.seed, spawn_key=(robot_id, generation)).spawn(5)
        env_seed, scripted_seed, choice_seed, noise_seed, eval_seed = seeds
        self.timings = Timings()
        self.observe = Observer(encoder, config.level, self.timings)
        self.world = dataclasses.replace(world, split="train")
        self.test_world = dataclasses.replace(world, split="test")
        self.env = ClutterGraspEnv(config=self.world)
        self._test_env: ClutterGraspEnv | None = None
        self._env_seed = int(env_seed.generate_state(1)[0])
        self._eval_rng = np.random.default_rng(eval_seed)
        self.scripted = ScriptedPolicy(seed=int(scripted_seed.generate_state(1)[0]))
        self.policy = ActorPolicy(config, latent_dim=latent_dim, seed=0)
        self.policy.rng = np.random.default_rng(noise_seed)
        self.choice_rng = np.random.default_rng(choice_seed)
        self.attempts = attempts
        self._steps_since_refresh = 0
        self._started = False

    # -- messages ------------------------------------------------------------------------

    def receive(self, message: dict[str, Any]) -> None:
        """Apply a driver message (``weights``); unknown events are ignored."""
        if message.get("event") == "weights":
            weights = {k: torch.as_tensor(np.asarray(v)) for k, v in message["weights"].items()}
            self.policy.update(weights, int(message["step"]))

    def work(self) -> list[dict[str, Any]]:
        """Play one training episode; return the messages for the driver."""
        episode = self.run_episode()
        out: list[dict[str, Any]] = [
            {
                "event": "episode",
                "worker": self.robot_id,
                "attempt": self.attempts,
                "success": episode.success,
                "scripted": episode.scripted,
                "length": episode.length,
                "collision": episode.collision,
                "transitions": episode.transitions,
            }
        ]
        cfg = self.config
        if cfg.eval_trials > 0 and self.attempts % cfg.eval_every_attempts == 0:
            successes = self.evaluate(cfg.eval_trials)
            out.append(
                {
                    "event": "eval",
                    "worker": self.robot_id,
                    "attempt": self.attempts,
                    "learner_step": self.policy.learner_step,
                    "successes": successes,
                    "trials": cfg.eval_trials,
                }
            )
        if self._steps_since_refresh >= cfg.policy_refresh_steps:
            self._steps_since_refresh = 0
            out.append({"event": "want_weights", "worker": self.robot_id})
        return out

    # -- episodes ------------------------------------------------------------------------

    def run_episode(self) -> Episode:
        """One training episode on train objects (scripted or actor, with noise)."""
        if not self._started:
            obs, info = self.env.reset(seed=self._env_seed)
            self._started = True
        else:
            obs, info = self.env.reset()
        scripted = use_scripted(self.choice_rng, self.policy.learner_step, self.config)

        def act(o: Obs, i: Info, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
            if scripted:
                return self.scripted.act(o, i)  # σ = 0.05 noise included
            return self.policy.act(latent, state, noise=True)

        transitions, info = play_episode(self.env, obs, info, act, self.observe, self.timings)
        length = len(transitions["reward"])
        self.attempts += 1
        self._steps_since_refresh += length
        return Episode(
            transitions, bool(info["success"]), scripted, length, bool(info["collision"])
        )

    def evaluate(self, trials: int) -> int:
        """The paper's protocol: a fresh bin of test objects, ``trials`` noise-free actor grasps."""
        if self._test_env is None:
            self._test_env = ClutterGraspEnv(config=self.test_world)
        env = self._test_env
        seed = int(self._eval_rng.integers(2**31))
        successes = 0
        for trial in range(trials):
            obs, info = env.reset(seed=seed) if trial == 0 else env.reset()

            def act(o: Obs, i: Info, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
                return self.policy.act(latent, state, noise=False)

            _, info = play_episode(env, obs, info, act, self.observe, self.timings, record=False)
            successes += int(info["success"])
        return successes

    def close(self) -> None:
        self.env.close()
        if self._test_env is not None:
            self._test_env.close()


def robot_payload(
    config: RLConfig,
    world: WorldConfig,
    encoder_run: str,
    *,
    generation: int,
    attempts: int,
) -> dict[str, Any]:
    """The JSON-able payload :func:`run_robot` needs (one per robot; the index is separate)."""
    from graspsrl.config import to_dict

    return {
        "rl": to_dict(config),
        "world": to_dict(world),
        "encoder": str(encoder_run),
        "generation": generation,
        "attempts": attempts,
    }


def _drain(inbox: Any) -> Iterator[dict[str, Any]]:
    while True:
        try:
            yield inbox.get_nowait()
        except queue_mod.Empty:
            return


def run_robot(index: int, payload: dict[str, Any], outbox: Any, inbox: Any) -> None:
    """Worker function: build robot ``index`` from ``payload`` and play until ``stop``.

    It first asks for the learner's weights and waits for them, then alternates between
    reading its inbox (weights, stop) and :meth:`RLRobot.work`.
    """
    from graspsrl.srl import load_encoder

    torch.set_num_threads(1)  # this process's own pool: one core per robot
    config = from_dict(RLConfig, payload["rl"])
    world = from_dict(WorldConfig, payload["world"])
    encoder = load_encoder(payload["encoder"])
    robot = RLRobot(
        config,
        world,
        encoder,
        robot_id=index,
        generation=int(payload["generation"]),
        attempts=int(payload["attempts"]),
    )
    try:
        outbox.put({"event": "want_weights", "worker": index})
        first = inbox.get()  # the driver answers at once; "stop" may come instead
        if first.get("event") == "stop":
            return
        robot.receive(first)
        while True:
            for message in _drain(inbox):
                if message.get("event") == "stop":
                    outbox.put({"event": "timings", "worker": index, **robot.timings.as_dict()})
                    return
                robot.receive(message)
            for message in robot.work():
                outbox.put(message)
    finally:
        robot.close()
