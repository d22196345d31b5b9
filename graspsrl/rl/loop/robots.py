"""One RL robot: env → observer → policy → transitions, for the learner of the driver.

What the robot observes and acts with is its run's variant's business
(:meth:`graspsrl.rl.agent.variants.Variant.acting`): for ``frozen`` the encoder's latent and
an :class:`~graspsrl.rl.agent.acting.ActorPolicy`; for the variants that train the encoder
(``interleaved``, ``pure``) the level images themselves — transitions ``(obs, state, action,
reward, discount, next_obs, next_state)`` with uint8 ``obs`` — and a
:class:`~graspsrl.rl.agent.pixel.PixelPolicy` (the learner's conv + actor, both refreshed
with every weight message).

A robot owns a training world (train objects, the bin persists across episodes as in the
paper) and, for the evaluation protocol, a test world (test objects). Each training
episode is played by the scripted policy or the actor
(:func:`~graspsrl.rl.agent.acting.use_scripted`, drawn once per episode from the schedule at
the learner step of the weights it holds), with σ-noise on either
(:class:`~graspsrl.collect.ScriptedPolicy` adds its own σ = 0.05; ``explore_policy: expert``
plays the privileged :class:`~graspsrl.collect.ExpertPolicy` in its place, a labelled arm's
choice); with ``yaw_turn_prob`` an
actor's episode may turn its wrist a quarter turn at every step (the other grasp axis).
Every step becomes one replay transition; the terminal step (grasp attempt, collision, or
step 15) has discount 0.

:func:`run_robot` is the worker function a backend runs
(``target(index, payload, outbox, inbox)``, see :mod:`graspsrl.core.pool`): it plays
episodes until it reads ``{"event": "stop"}``. Messages it sends::

    {"event": "want_weights", "worker"}                       ask for the newest actor
    {"event": "episode", "worker", "attempt", "success", "scripted", "turned", "length",
     "collision", "transitions": {field: (N, ...)}}           one training episode
                       (float32; images uint8 (N, C, 128, 128))
    {"event": "eval", "worker", "attempt", "learner_step", "successes", "trials"}
    {"event": "timings", "worker", ...seconds per part}       on stop

and the driver answers ``want_weights`` with ``{"event": "weights", "step", "weights":
{name: np.ndarray}}``. A payload is ``{"run": RLRun.to_json(), "generation", "attempts"}``
(:func:`robot_payload`); payloads and messages are plain dicts of JSON values and numpy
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
from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np
import torch

from graspsrl.collect import ClutterGraspEnv, ExpertPolicy, ScriptedPolicy
from graspsrl.rl.agent.acting import (
    Info,
    Obs,
    outcomes,
    play_episode,
    turn_yaw,
    use_scripted,
)
from graspsrl.rl.agent.encoders import Timings
from graspsrl.rl.agent.variants import variant_of
from graspsrl.rl.run import RLRun


class Episode(NamedTuple):
    """One training episode's transitions and outcome."""

    transitions: dict[str, np.ndarray]
    """The fields of :class:`~graspsrl.rl.agent.replay.Batch` (or ``ImageBatch``),
    stacked (N, ...)."""
    success: bool
    scripted: bool
    length: int
    collision: bool
    turned: bool = False
    """The actor's episode turned its wrist a quarter turn (``yaw_turn_prob``)."""


class RLRobot:
    """A robot of the paper's protocol; :meth:`work` plays one episode (and evaluates when due).

    ``run`` gives the training world (its ``split`` is forced to ``train``; evaluation uses
    the same world on ``test`` objects) and, through its variant, the policy and observer.
    ``attempts`` continues a resumed robot's count.
    """

    def __init__(
        self, run: RLRun, robot_id: int, *, generation: int = 0, attempts: int = 0
    ) -> None:
        config = run.rl
        self.config = config
        self.robot_id = robot_id
        seeds = np.random.SeedSequence(config.seed, spawn_key=(robot_id, generation)).spawn(5)
        env_seed, scripted_seed, choice_seed, noise_seed, eval_seed = seeds
        self.timings = Timings()
        variant = variant_of(run)
        self.policy, self.observe = variant.acting(run, self.timings)
        self.obs_key = variant.obs_key
        self.world = dataclasses.replace(run.world, split="train")
        self.test_world = dataclasses.replace(run.world, split="test")
        self.env = ClutterGraspEnv(config=self.world)
        self._test_env: ClutterGraspEnv | None = None
        self._env_seed = int(env_seed.generate_state(1)[0])
        self._eval_rng = np.random.default_rng(eval_seed)
        explore_seed = int(scripted_seed.generate_state(1)[0])
        self.scripted: ScriptedPolicy | ExpertPolicy = (
            ExpertPolicy(self.env, seed=explore_seed, noise_std=config.noise_sigma)
            if config.explore_policy == "expert"
            else ScriptedPolicy(seed=explore_seed)
        )
        """The exploring policy (``explore_policy``): the script, or the privileged expert."""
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
                "turned": episode.turned,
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
        turn = (  # no draw at 0: a run without the turn plays the episodes it always did
            not scripted
            and self.config.yaw_turn_prob > 0
            and bool(self.choice_rng.random() < self.config.yaw_turn_prob)
        )

        def act(o: Obs, i: Info, latent: np.ndarray, state: np.ndarray) -> np.ndarray:
            if scripted:
                return self.scripted.act(o, i)  # σ noise included (the script's own 0.05)
            action = self.policy.act(latent, state, noise=True)
            return turn_yaw(action) if turn else action

        transitions, info = play_episode(
            self.env, obs, info, act, self.observe, self.timings, obs_key=self.obs_key
        )
        length = len(transitions["reward"])
        self.attempts += 1
        self._steps_since_refresh += length
        return Episode(
            transitions, bool(info["success"]), scripted, length, bool(info["collision"]), turn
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


def robot_payloads(run: RLRun, state: dict[str, Any]) -> list[dict[str, Any]]:
    """The JSON-able payload of each robot :func:`run_robot` plays (the index is separate):
    the run, the resume count (``generation``) and the robot's attempts so far. Robots in
    their own process run one torch thread; inline robots leave the learner's setting."""
    threads = None if run.backend.name == "inline" else 1
    return [
        {
            "run": run.to_json(),
            "generation": int(state["generation"]),
            "attempts": int(state["attempts"][i]),
            "torch_threads": threads,
        }
        for i in range(run.rl.robots)
    ]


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
    if payload.get("torch_threads"):
        torch.set_num_threads(int(payload["torch_threads"]))  # one core per robot process
    robot = RLRobot(
        RLRun.from_json(payload["run"]),
        index,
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
