"""Gymnasium observation wrappers: the paper's observations for any RL code.

The raw env (:class:`~graspsrl.collect.ClutterGraspEnv`) observes ``rgb`` (H, W, 3),
``mask`` (H, W) and ``state`` (2,). These wrappers give what ``graspsrl rl train`` acts on,
computed by the same functions:

- :class:`LevelObservation` — the disentangled level tensor ``level`` (C, 128, 128) uint8
  (:func:`graspsrl.datasets.disentangle`; C = 3, 3, 6, 12 for L0..L3) plus ``state``.
- :class:`EncoderObservation` — a frozen SRL encoder's latent mean ``latent`` (256,)
  float32 of that level tensor, plus ``state``.
- :class:`TruthObservation` — the truth baseline's ground-truth vector ``truth`` (12,)
  float32 (:func:`graspsrl.rl.agent.encoders.truth_state`, from ``info``, never pixels), plus
  ``state``; with ``scene=True`` the ``truth-scene`` baseline's (60,), which adds the expert's
  inputs (:func:`graspsrl.rl.agent.encoders.truth_scene_state`); with ``plan=True`` the
  ``truth-plan`` baseline's (68,), which adds that geometry in the action's units
  (:func:`graspsrl.rl.agent.encoders.truth_plan_state`).

``state`` is the env's (gripper open flag, gripper height [m]). Registered ids (importing
``graspsrl`` registers them; every kwarg of the raw env passes through)::

    gymnasium.make("graspsrl/ClutterGraspL3-v0")                       # level="L3"
    gymnasium.make("graspsrl/ClutterGraspLevel-v0", level="L0")
    gymnasium.make("graspsrl/ClutterGraspLatent-v0", run="runs/srl")   # an SRL run
    gymnasium.make("graspsrl/ClutterGraspTruth-v0")
    gymnasium.make("graspsrl/ClutterGraspTruth-v0", scene=True)         # truth-scene, (60,)
    gymnasium.make("graspsrl/ClutterGraspTruth-v0", plan=True)          # truth-plan, (68,)

Vector envs work through gymnasium: ``gymnasium.make_vec(id, num_envs=K,
vectorization_mode="async", ...)`` runs one env (one pybullet client) per subprocess; each
sub-env is seeded ``seed + i`` by gymnasium's ``reset(seed=seed)``. The encoder wrapper
runs torch with ``threads`` threads (default 1, one core per env process).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from graspsrl.datasets import LEVEL_CHANNELS, disentangle
from graspsrl.rl.agent.encoders import (
    TRUTH_DIM,
    TRUTH_PLAN_DIM,
    TRUTH_SCENE_DIM,
    plan_of,
    scene_of,
    truth_plan_state,
    truth_scene_state,
    truth_state,
)

LEVEL_SIZE = 128


class _InfoObservation(gym.ObservationWrapper):
    """An ObservationWrapper whose :meth:`observation` may read the step's ``info``."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._info: dict[str, Any] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        obs, info = self.env.reset(seed=seed, options=options)
        self._info = info
        return self.observation(obs), info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._info = info
        return self.observation(obs), reward, terminated, truncated, info

    def _state_space(self) -> spaces.Box:
        space = self.env.observation_space["state"]  # type: ignore[index]
        assert isinstance(space, spaces.Box)
        return space


class LevelObservation(_InfoObservation):
    """``{"level": (C, 128, 128) uint8, "state": (2,) float32}`` of level ``level``."""

    def __init__(self, env: gym.Env, level: str = "L3") -> None:
        super().__init__(env)
        if level not in LEVEL_CHANNELS:
            from graspsrl.errors import ConfigError

            raise ConfigError(f"unknown level {level!r}; known: {', '.join(LEVEL_CHANNELS)}")
        self.level = level
        shape = (LEVEL_CHANNELS[level], LEVEL_SIZE, LEVEL_SIZE)
        self.observation_space = spaces.Dict(
            {"level": spaces.Box(0, 255, shape, np.uint8), "state": self._state_space()}
        )

    def level_tensor(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        info = self._info
        return disentangle(
            obs["rgb"],
            obs["mask"],
            robot_ids=info["robot_ids"],
            target_id=info["target_id"],
            level=self.level,
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            "level": self.level_tensor(observation),
            "state": np.asarray(observation["state"], np.float32),
        }


class EncoderObservation(LevelObservation):
    """``{"latent": (256,) float32, "state": (2,) float32}``: a frozen SRL encoder's latent.

    ``run`` is an SRL run directory (``graspsrl srl train``); the level is the run's.
    """

    def __init__(self, env: gym.Env, run: str | Path, *, threads: int | None = 1) -> None:
        from graspsrl.srl import load_encoder
        from graspsrl.srl.checkpoint import read_run_info

        info = read_run_info(run)
        super().__init__(env, level=info.config.level)
        if threads is not None:
            torch.set_num_threads(threads)
        self.run = str(run)
        self.encoder = load_encoder(run)
        dim = int(getattr(self.encoder, "latent_dim", 256))
        self.observation_space = spaces.Dict(
            {
                "latent": spaces.Box(-np.inf, np.inf, (dim,), np.float32),
                "state": self._state_space(),
            }
        )

    @torch.no_grad()
    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        x = torch.from_numpy(self.level_tensor(observation))[None]
        latent = self.encoder(x)[0].numpy().astype(np.float32)
        return {"latent": latent, "state": np.asarray(observation["state"], np.float32)}


class TruthObservation(_InfoObservation):
    """``{"truth": (12,) float32, "state": (2,) float32}``: the ground-truth baseline's state;
    with ``scene`` ``"truth"`` is the ``truth-scene`` baseline's (60,), with ``plan`` the
    ``truth-plan`` baseline's (68,) (the env's world must set ``scene_truth``, as
    :func:`make_truth_env` does)."""

    def __init__(self, env: gym.Env, scene: bool = False, plan: bool = False) -> None:
        super().__init__(env)
        self.plan = bool(plan)
        self.scene = bool(scene) or self.plan
        # positions [m] unbounded (an object can leave the bin); sin/cos in [-1, 1]; flags {0, 1}
        inf = np.inf
        low = np.array([-inf] * 3 + [-1.0] * 2 + [-inf] * 3 + [-1.0] * 2 + [0.0] * 2, np.float32)
        high = np.array([inf] * 3 + [1.0] * 2 + [inf] * 3 + [1.0] * 2 + [1.0] * 2, np.float32)
        assert low.shape == (TRUTH_DIM,)
        if self.scene:  # the scene's lengths are unbounded, its sin/cos (at 16:18) in [-1, 1]
            low = np.concatenate([low, np.full(TRUTH_SCENE_DIM - TRUTH_DIM, -inf, np.float32)])
            high = np.concatenate([high, np.full(TRUTH_SCENE_DIM - TRUTH_DIM, inf, np.float32)])
            low[TRUTH_DIM + 4 : TRUTH_DIM + 6], high[TRUTH_DIM + 4 : TRUTH_DIM + 6] = -1.0, 1.0
        if self.plan:  # action values, not clipped (a target can lie outside the workspace)
            more = TRUTH_PLAN_DIM - TRUTH_SCENE_DIM
            low = np.concatenate([low, np.full(more, -inf, np.float32)])
            high = np.concatenate([high, np.full(more, inf, np.float32)])
        self.observation_space = spaces.Dict(
            {
                "truth": spaces.Box(low, high, dtype=np.float32),
                "state": self._state_space(),
            }
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        state = np.asarray(observation["state"], np.float32)
        info = self._info
        held = float(int(info.get("held_id", -1)) >= 0)
        truth = truth_state(info["gripper_pose"], info["target_pose"], state[0], held)
        if self.scene:
            truth = truth_scene_state(truth, scene_of(info))
        if self.plan:
            truth = truth_plan_state(truth, plan_of(info))
        return {"truth": truth, "state": state}


def make_level_env(level: str = "L3", **kwargs: Any) -> gym.Env:
    """The raw env (``kwargs``: ``preset``, ``config``) wrapped in :class:`LevelObservation`."""
    from graspsrl.collect.env import ClutterGraspEnv

    return LevelObservation(ClutterGraspEnv(**kwargs), level=level)


def make_latent_env(run: str | Path, threads: int | None = 1, **kwargs: Any) -> gym.Env:
    """The raw env wrapped in :class:`EncoderObservation` of SRL run ``run``."""
    from graspsrl.collect.env import ClutterGraspEnv

    return EncoderObservation(ClutterGraspEnv(**kwargs), run, threads=threads)


def make_truth_env(scene: bool = False, plan: bool = False, **kwargs: Any) -> gym.Env:
    """The raw env wrapped in :class:`TruthObservation`; ``scene=True`` turns the world's
    ``scene_truth`` on and observes the ``truth-scene`` baseline's (60,) vector, ``plan=True``
    the ``truth-plan`` baseline's (68,). Unless
    ``render_mode="rgb_array"`` asks for frames, the camera is not rendered (the observation
    holds none)."""
    import dataclasses

    from graspsrl.collect.env import ClutterGraspEnv

    env = ClutterGraspEnv(**kwargs)
    if (scene or plan) and not env.config.scene_truth:
        env.config = dataclasses.replace(env.config, scene_truth=True)
    if env.render_mode != "rgb_array":
        env.config = dataclasses.replace(env.config, render_images=False)
    return TruthObservation(env, scene=scene, plan=plan)
