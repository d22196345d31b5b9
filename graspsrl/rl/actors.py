"""One RL robot: env → ``disentangle`` → frozen encoder → latent → transitions.

In the variants that train the encoder (``interleaved``, ``pure``; see
:mod:`graspsrl.rl.pixel_variants`) the robot sends the level images themselves — transitions
``(obs, state, action, reward, discount, next_obs, next_state)`` with uint8 ``obs`` — and
acts with a :class:`~graspsrl.rl.pixel_variants.PixelPolicy` (the learner's conv + actor, both
refreshed with every weight message).

A robot owns a training world (train objects, the bin persists across episodes as in the
paper) and, for the evaluation protocol, a test world (test objects). Each training
episode is played by the scripted policy or the actor (:func:`~graspsrl.rl.acting.use_scripted`,
drawn once per episode from the schedule at the learner step of the weights it holds), with
σ-noise on either (:class:`~graspsrl.collect.ScriptedPolicy` adds its own σ = 0.05). Every
step becomes one replay transition; the terminal step (grasp attempt, collision, or step 15)
has discount 0.

:func:`run_robot` is the worker function a backend runs
(``target(index, payload, outbox, inbox)``, see :mod:`graspsrl.core.pool`): it plays
episodes until it reads ``{"event": "stop"}``. Messages it sends::

    {"event": "want_weights", "worker"}                       ask for the newest actor
    {"event": "episode", "worker", "attempt", "success", "scripted", "length",
     "collision", "transitions": {field: (N, ...)}}           one training episode
                       (float32; images uint8 (N, C, 128, 128))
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
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from graspsrl.collect import ClutterGraspEnv, ScriptedPolicy, WorldConfig
from graspsrl.collect.world import FLOOR_Z
from graspsrl.config import from_dict
from graspsrl.datasets import LEVEL_CHANNELS
from graspsrl.errors import ConfigError
from graspsrl.rl.acting import ActorPolicy, use_scripted
from graspsrl.rl.config import RLConfig
from graspsrl.rl.encoders import Observer, Timings, TruthObserver, make_observer
from graspsrl.rl.pixel_variants import EncoderSpec, PixelPolicy

Obs = dict[str, np.ndarray]
Info = dict[str, Any]

__all__ = ["Observer", "Timings", "TruthObserver", "RLRobot", "play_episode", "run_robot"]


def outcomes(info: Info, lift_height: float) -> tuple[bool, bool]:
    """``(target success, any-object success)`` of an episode from its last ``info``.

    Both need an end without collision and the tool point ``lift_height`` above the floor;
    the first needs the target between the pads (``info["grasped"]``), the second any
    object (``info["held_id"] >= 0``): the paper's L0 rule.
    """
    if info.get("collision"):
        return False, False
    lifted = float(info["gripper_pose"][2]) - FLOOR_Z >= lift_height
    return bool(info["grasped"]), bool(lifted and int(info["held_id"]) >= 0)


class Episode(NamedTuple):
    """One training episode's transitions and outcome."""

    transitions: dict[str, np.ndarray]
    """The fields of :class:`~graspsrl.rl.replay.Batch` (or ``ImageBatch``), stacked (N, ...)."""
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
    obs_key: str = "latent",
) -> tuple[dict[str, np.ndarray], Info]:
    """Play one episode from ``(obs, info)`` (just reset); ``act(obs, info, latent, state)``.

    Returns the stacked transitions (empty dict unless ``record``) and the last ``info``;
    the observation fields are ``obs_key`` and ``next_<obs_key>`` (``latent``: float32;
    ``obs``: the uint8 level images). Unless ``record`` the terminal observation is not
    encoded (evaluation needs no s_T).
    """
    next_key = f"next_{obs_key}"
    fields = (obs_key, "state", "action", "reward", "discount", next_key, "next_state")
    rows: dict[str, list[Any]] = {k: [] for k in fields}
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
        values = (latent, state, action, reward, 0.0 if done else 1.0, next_latent, next_state)
        for key, value in zip(fields, values, strict=True):
            rows[key].append(value)
        latent, state = next_latent, next_state
    if not record:
        return {}, info
    return {k: _stack(v) for k, v in rows.items()}, info


def _stack(values: list[Any]) -> np.ndarray:
    """Rows -> (N, ...): images stay uint8, every other field becomes float32."""
    array = np.asarray(values)
    return array if array.dtype == np.uint8 else array.astype(np.float32)


class RLRobot:
    """A robot of the paper's protocol; :meth:`work` plays one episode (and evaluates when due).

    ``encoder`` is the frozen SRL encoder (uint8 ``(1, C, 128, 128)`` → ``(1, L)``) of
    ``--variant frozen``; the pixel variants pass ``None`` and the ``spec`` of their conv
    instead. ``world`` is the training world (its ``split`` is forced to ``train``;
    evaluation uses the same world on ``test`` objects). ``attempts`` continues a resumed
    robot's count.
    """

    def __init__(
        self,
        config: RLConfig,
        world: WorldConfig,
        encoder: nn.Module | None,
        *,
        robot_id: int,
        generation: int = 0,
        attempts: int = 0,
        latent_dim: int = 256,
        spec: EncoderSpec | None = None,
        observer: Callable[[Obs, Info], tuple[np.ndarray, np.ndarray]] | None = None,
    ) -> None:
        if observer is not None and encoder is None and config.variant == "frozen":
            encoder = getattr(observer, "encoder", None)
        has_observer = encoder is not None or observer is not None
        if (config.variant == "frozen") != has_observer or (
            config.variant != "frozen" and spec is None
        ):
            raise ConfigError(
                f"a {config.variant!r} robot needs "
                + ("a frozen encoder" if config.variant == "frozen" else "an encoder spec")
            )
        in_channels = getattr(encoder, "in_channels", None) or (
            spec.channels if spec is not None else LEVEL_CHANNELS[config.level]
        )
        if isinstance(observer, TruthObserver):
            in_channels = LEVEL_CHANNELS[config.level]  # no image is read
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
        if observer is not None:
            observer.timings = self.timings  # type: ignore[attr-defined]
            self.observe = observer
        else:
            self.observe = Observer(encoder, config.level, self.timings)
        self.obs_key = "latent" if config.variant == "frozen" else "obs"
        self.world = dataclasses.replace(world, split="train")
        self.test_world = dataclasses.replace(world, split="test")
        self.env = ClutterGraspEnv(config=self.world)
        self._test_env: ClutterGraspEnv | None = None
        self._env_seed = int(env_seed.generate_state(1)[0])
        self._eval_rng = np.random.default_rng(eval_seed)
        self.scripted = ScriptedPolicy(seed=int(scripted_seed.generate_state(1)[0]))
        self.policy: ActorPolicy = (
            ActorPolicy(config, latent_dim=latent_dim, seed=0)
            if spec is None
            else PixelPolicy(config, spec, seed=0)
        )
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
            counts = self.evaluate(cfg.eval_trials)
            out.append(
                {
                    "event": "eval",
                    "worker": self.robot_id,
                    "attempt": self.attempts,
                    "learner_step": self.policy.learner_step,
                    **counts,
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

        transitions, info = play_episode(
            self.env, obs, info, act, self.observe, self.timings, obs_key=self.obs_key
        )
        length = len(transitions["reward"])
        self.attempts += 1
        self._steps_since_refresh += length
        return Episode(
            transitions, bool(info["success"]), scripted, length, bool(info["collision"])
        )

    def evaluate(self, trials: int) -> dict[str, int]:
        """The paper's protocol: a fresh bin of test objects, ``trials`` noise-free actor grasps.

        Returns ``{"successes"`` (the run's rule), ``"target_successes"``,
        ``"any_successes"}``; its time goes to ``timings.eval_s``, not to the training parts.
        """
        t0 = time.perf_counter()
        parts = self.timings.as_dict()
        if self._test_env is None:
            self._test_env = ClutterGraspEnv(config=self.test_world)
        env = self._test_env
        seed = int(self._eval_rng.integers(2**31))
        counts = {"successes": 0, "target_successes": 0, "any_successes": 0}
        steps_before = self.timings.steps
        for trial in range(trials):
            obs, info = env.reset(seed=seed) if trial == 0 else env.reset()

            def act(o: Obs, i: Info, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
                return self.policy.act(latent, state, noise=False)

            _, info = play_episode(env, obs, info, act, self.observe, self.timings, record=False)
            target, any_object = outcomes(info, self.world.lift_height)
            counts["successes"] += int(info["success"])
            counts["target_successes"] += int(target)
            counts["any_successes"] += int(any_object)
        # Evaluation time is its own part: take it back out of the training parts.
        t = self.timings
        t.env, t.disentangle = parts["env_s"], parts["disentangle_s"]
        t.encode, t.act = parts["encode_s"], parts["act_s"]
        t.eval_steps += t.steps - steps_before
        t.steps = steps_before
        t.eval_s += time.perf_counter() - t0
        return counts

    def close(self) -> None:
        self.env.close()
        if self._test_env is not None:
            self._test_env.close()


def load_policy(
    checkpoint: str | Path, encoder_run: str | None
) -> tuple[ActorPolicy, nn.Module | None, int]:
    """A run's noise-free acting policy: ``(policy, observer encoder, learner step)``.

    ``frozen`` checkpoints give an :class:`ActorPolicy` and the frozen encoder of
    ``encoder_run`` (for :class:`Observer`); pixel-variant checkpoints a
    :class:`~graspsrl.rl.pixel_variants.PixelPolicy` holding the trained conv, and ``None`` (the
    observer then passes the level image through).
    """
    from graspsrl.rl.learning import PIXEL_FORMAT, load_learner, read_checkpoint
    from graspsrl.rl.pixel_variants import load_pixel_learner

    path = Path(checkpoint)
    _, meta = read_checkpoint(path)
    if meta.get("format") == PIXEL_FORMAT:
        pixel = load_pixel_learner(path)
        policy: ActorPolicy = PixelPolicy(pixel.config, pixel.spec)
        policy.update(pixel.get_policy_weights(), pixel.steps)
        return policy, None, pixel.steps
    from graspsrl.srl import load_encoder

    if encoder_run is None:
        raise ConfigError(f"{path} is a frozen-encoder learner but its run names no encoder")
    learner = load_learner(path)
    policy = ActorPolicy(learner.config, latent_dim=learner.dims["latent_dim"])
    policy.update(learner.get_actor_weights(), learner.steps)
    return policy, load_encoder(encoder_run), learner.steps


def load_acting(
    checkpoint: str | Path, encoder: dict[str, Any] | None, level: str, timings: Timings
) -> tuple[ActorPolicy, Callable[[Obs, Info], tuple[np.ndarray, np.ndarray]], int]:
    """A run's noise-free policy and the observer it acts on: ``(policy, observe, step)``.

    ``encoder`` is the run's encoder description (``config.json``'s ``"encoder"``): an SRL
    run, ``random`` or ``truth`` for ``frozen`` runs; pixel-variant checkpoints carry their
    own conv and observe the level image.
    """
    from graspsrl.rl.encoders import kind
    from graspsrl.rl.learning import PIXEL_FORMAT, load_learner, read_checkpoint

    path = Path(checkpoint)
    _, meta = read_checkpoint(path)
    if meta.get("format") == PIXEL_FORMAT or encoder is None:
        policy, module, step = load_policy(path, None if encoder is None else encoder.get("run"))
        return policy, Observer(module, level, timings), step
    learner = load_learner(path)
    policy = ActorPolicy(learner.config, latent_dim=learner.dims["latent_dim"])
    policy.update(learner.get_actor_weights(), learner.steps)
    if kind(encoder) == "srl" and encoder.get("run") is None:
        raise ConfigError(f"{path} is a frozen-encoder learner but its run names no encoder")
    return policy, make_observer(encoder, level, timings), learner.steps


def robot_payload(
    config: RLConfig,
    world: WorldConfig,
    encoder: dict[str, Any] | str | None,
    *,
    generation: int,
    attempts: int,
    spec: EncoderSpec | None = None,
) -> dict[str, Any]:
    """The JSON-able payload :func:`run_robot` needs (one per robot; the index is separate).

    ``encoder`` is the frozen encoder's description (:mod:`graspsrl.rl.encoders`; an SRL
    run path is accepted too) for ``frozen``; ``spec`` the conv of a pixel variant (its
    weights come with the first weight message).
    """
    from graspsrl.config import to_dict
    from graspsrl.rl.encoders import latent_dim

    if isinstance(encoder, str | Path):
        encoder = {"kind": "srl", "run": str(encoder)}
    return {
        "rl": to_dict(config),
        "world": to_dict(world),
        "latent_dim": 256 if encoder is None else latent_dim(encoder),
        "encoder": encoder,
        "spec": None if spec is None else to_dict(spec),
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
    torch.set_num_threads(1)  # this process's own pool: one core per robot
    config = from_dict(RLConfig, payload["rl"])
    world = from_dict(WorldConfig, payload["world"])
    spec = None if payload.get("spec") is None else from_dict(EncoderSpec, payload["spec"])
    observer = None
    if spec is None:
        desc = payload["encoder"]
        if isinstance(desc, str):  # an SRL run path (payloads written before kinds)
            desc = {"kind": "srl", "run": desc}
        observer = make_observer(desc, config.level)
    robot = RLRobot(
        config,
        world,
        None,
        robot_id=index,
        generation=int(payload["generation"]),
        attempts=int(payload["attempts"]),
        spec=spec,
        latent_dim=int(payload.get("latent_dim", 256)),
        observer=observer,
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
