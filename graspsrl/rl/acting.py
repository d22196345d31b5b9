"""The robot side of acting: the actor policy, exploration noise, the scripted-policy mix.

The paper explores with two policies: ``π_scripted`` (lower onto the target in three
random steps, close, lift in three steps) and ``π_actor``. An episode uses the scripted
policy with a probability that starts at 1 and falls linearly to 0.05
(:func:`scripted_probability`); the choice is made once per episode, since the scripted
motion is a multi-step sequence. Gaussian noise ``N(0, σ²)``, σ = 0.05, is added to the
actions of both policies and the result clipped to [-1, 1] (:func:`perturb`). Evaluation
runs the actor alone without noise.

Every random draw comes from a ``np.random.Generator`` the caller owns.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from graspsrl.errors import ConfigError
from graspsrl.rl.config import RLConfig
from graspsrl.rl.networks import ACTION_DIM, LATENT_DIM, STATE_DIM, Actor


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
