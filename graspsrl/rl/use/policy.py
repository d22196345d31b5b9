"""``load_policy(RUN)``: a trained actor as a policy object for any RL or robotics code.

    from graspsrl.rl import load_policy
    policy = load_policy("runs/d4pg")            # an RL run of `graspsrl rl train`
    action = policy.act(obs, info)               # (6,) float32 in [-1, 1], noise-free

``obs`` may be the raw env's observation (``rgb``, ``mask``, ``state``: the run's own
observer disentangles and encodes it, ``info`` supplies the ids and, for truth runs, the
poses) or any wrapped one of :mod:`graspsrl.rl.use.wrappers`: ``{"latent", "state"}`` (used as
is), ``{"truth", "state"}`` (truth runs), ``{"level", "state"}`` (encoded by the run's
encoder). The object is built from the run's ``config.json`` and ``checkpoint/``
(safetensors) only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspsrl.errors import ConfigError
from graspsrl.rl.agent.encoders import Timings, standardize
from graspsrl.rl.agent.variants import variant_of
from graspsrl.rl.run import CHECKPOINT_DIR, read_run


class LoadedPolicy:
    """A run's noise-free actor: ``act(obs, info) -> (6,)`` float32 (see the module doc)."""

    def __init__(self, run: str | Path) -> None:
        self.run = Path(run)
        self.spec = read_run(run)
        """The run's :class:`~graspsrl.rl.run.RLRun` (its ``config.json``)."""
        self.level = self.spec.rl.level
        self.encoder_kind = self.spec.encoder.kind
        self.timings = Timings()
        self.actor, self.observe, self.learner_step = variant_of(self.spec).trained(
            self.spec, self.run / CHECKPOINT_DIR, self.timings
        )

    def latent(self, obs: dict[str, Any], info: dict[str, Any] | None) -> np.ndarray:
        """The actor's input vector for ``obs`` (raw or wrapped)."""
        if "latent" in obs:
            return np.asarray(obs["latent"], np.float32)
        if "truth" in obs:
            if self.encoder_kind != "truth":
                raise ConfigError(f"{self.run} acts on {self.encoder_kind} latents, not truth")
            return standardize(obs["truth"], self.spec.encoder)
        if "level" in obs:
            encoder = getattr(self.observe, "encoder", None)
            if encoder is None:
                raise ConfigError(f"{self.run} has no image encoder for a level observation")
            with torch.no_grad():
                z = encoder(torch.from_numpy(np.asarray(obs["level"], np.uint8))[None])[0]
            return z.numpy().astype(np.float32)
        if info is None:
            raise ConfigError("a raw observation needs the env's info to be observed")
        latent, _ = self.observe(obs, info)
        return np.asarray(latent, np.float32)

    def act(self, obs: dict[str, Any], info: dict[str, Any] | None = None) -> np.ndarray:
        """The noise-free action ``(6,)`` float32 in [-1, 1] for one observation."""
        state = np.asarray(obs["state"], np.float32)
        return self.actor.act(self.latent(obs, info), state, noise=False)

    __call__ = act


def load_policy(run: str | Path) -> LoadedPolicy:
    """The trained actor of RL run ``run`` as a :class:`LoadedPolicy`."""
    return LoadedPolicy(run)
