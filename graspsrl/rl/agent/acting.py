"""The robot side of acting: the actor policy, exploration noise, the scripted-policy mix.

The paper explores with two policies: ``π_scripted`` (lower onto the target in three
random steps, close, lift in three steps) and ``π_actor``. An episode uses the scripted
policy with a probability that starts at 1 and falls linearly to 0.05
(:func:`scripted_probability`); the choice is made once per episode, since the scripted
motion is a multi-step sequence. Gaussian noise ``N(0, σ²)``, σ = 0.05, is added to the
actions of both policies and the result clipped to [-1, 1] (:func:`perturb`). Evaluation
runs the actor alone without noise.

Every random draw comes from a ``np.random.Generator`` the caller owns.

:func:`play_episode` is the one episode loop of training robots and of ``rl eval``:
env → observer → policy → env, recording the transitions when asked.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import numpy as np
import torch

from graspsrl.collect.world import FLOOR_Z
from graspsrl.errors import ConfigError
from graspsrl.rl.agent.encoders import Timings
from graspsrl.rl.agent.networks import ACTION_DIM, LATENT_DIM, STATE_DIM, Actor
from graspsrl.rl.config import RLConfig

Obs = dict[str, np.ndarray]
Info = dict[str, Any]
Observe = Callable[[Obs, Info], tuple[np.ndarray, np.ndarray]]
"""``(obs, info) -> (latent or level image, state (2,))``: an observer of
:mod:`graspsrl.rl.agent.encoders`."""
Act = Callable[[Obs, Info, np.ndarray, np.ndarray], np.ndarray]
"""``(obs, info, latent, state) -> action (6,)``."""


class Env(Protocol):
    """What :func:`play_episode` needs of an env (a gymnasium ``step``)."""

    def step(self, action: np.ndarray) -> tuple[Obs, float, bool, bool, Info]: ...


def scripted_probability(step: int, horizon: int, start: float = 1.0, end: float = 0.05) -> float:
    """The scripted policy's probability at ``step``: ``start`` → ``end`` linearly over ``horizon``.

    ``step`` and ``horizon`` share a unit (learner updates in :class:`RLConfig`); from
    ``horizon`` on the probability stays at ``end``.
    """
    if horizon < 1:
        raise ConfigError(f"scripted horizon must be >= 1, got {horizon}")
    if step < 0:
        raise ConfigError(f"step must be >= 0, got {step}")
    fraction = min(step / horizon, 1.0)
    return start + (end - start) * fraction


def use_scripted(rng: np.random.Generator, step: int, config: RLConfig) -> bool:
    """Draw, for one episode starting at learner ``step``, whether the scripted policy acts."""
    p = scripted_probability(
        step, config.scripted_horizon, config.scripted_start, config.scripted_end
    )
    return bool(rng.random() < p)


def perturb(action: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """``clip(a + N(0, σ² I), -1, 1)``: ``(A,) -> (A,)`` float32; σ = 0 returns a clipped copy."""
    a = np.asarray(action, dtype=np.float32)
    if sigma > 0:
        a = a + rng.normal(0.0, sigma, size=a.shape).astype(np.float32)
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def turn_yaw(action: np.ndarray) -> np.ndarray:
    """The same action with the wrist a quarter turn away: ``(A,) -> (A,)`` float32, the yaw
    (index 3; ±1 is ±90°, and a half turn is the same parallel grasp) moved by +1 and wrapped
    into [-1, 1)."""
    a = np.array(action, dtype=np.float32)
    a[3] = np.float32((float(a[3]) + 2.0) % 2.0 - 1.0)
    return a


class ActorPolicy:
    """``π_actor`` for one robot: an eval-mode :class:`Actor` refreshed with learner weights.

    Before the first :meth:`update` it holds the actor a learner built from the same
    config starts with (same seed, same initialisation), so robots and learner agree from
    step 0. ``learner_step`` is the step of the weights it holds.
    """

    def __init__(
        self,
        config: RLConfig,
        *,
        latent_dim: int = LATENT_DIM,
        state_dim: int = STATE_DIM,
        action_dim: int = ACTION_DIM,
        seed: int = 0,
    ) -> None:
        self.config = config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            self.actor = Actor(
                config.actor_hidden,
                latent_dim=latent_dim,
                state_dim=state_dim,
                action_dim=action_dim,
                batch_norm=config.batch_norm,
            )
        self.actor.eval().requires_grad_(False)
        self.rng = np.random.default_rng(seed)
        self.learner_step = 0

    def update(self, weights: Mapping[str, torch.Tensor], step: int) -> None:
        """Load the learner's actor weights (:meth:`ActorCriticLearner.get_actor_weights`)."""
        self.actor.load_state_dict(dict(weights), strict=True)
        self.actor.eval()
        self.learner_step = int(step)

    @torch.no_grad()
    def act(self, latent: np.ndarray, state: np.ndarray, *, noise: bool = True) -> np.ndarray:
        """``latent (L,), state (S,) -> action (A,)`` float32 in [-1, 1], σ-noise if ``noise``."""
        z = torch.as_tensor(np.asarray(latent, dtype=np.float32))[None]  # (1, L)
        s = torch.as_tensor(np.asarray(state, dtype=np.float32))[None]  # (1, S)
        action = self.actor(z, s)[0].numpy()  # (A,)
        return perturb(action, self.config.noise_sigma if noise else 0.0, self.rng)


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


def play_episode(
    env: Env,
    obs: Obs,
    info: Info,
    act: Act,
    observe: Observe,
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
