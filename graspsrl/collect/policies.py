"""The world's own policies by name: the paper's script (noisy or noise-free) and the expert.

``make_policy(name, env, seed)`` gives an object with ``act(obs, info) -> (6,) float32``.
``scripted`` is π_scripted as the paper collects it (σ = 0.05), ``scripted-clean`` the same
script noise-free, ``expert`` the privileged planner (:class:`ExpertPolicy`, noise-free unless
``noise_std`` is given: a noisier tier).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from graspsrl.collect.expert import ExpertPolicy
from graspsrl.collect.scripted import NOISE_STD, ScriptedPolicy
from graspsrl.errors import ConfigError

POLICIES = ("scripted", "scripted-clean", "expert")
"""The built-in policy names (``--policy`` of ``collect``, ``rollout`` and ``rl eval``)."""


def make_policy(name: str, env: Any, seed: int, *, noise_std: float | None = None) -> Any:
    """The policy ``name`` acting in ``env`` (the expert reads its ground truth), seeded.

    ``noise_std`` overrides the policy's Gaussian action noise σ (action units): by default
    0.05 for ``scripted``, 0 for ``scripted-clean`` and ``expert``.
    """
    if name not in POLICIES:
        raise ConfigError(f"unknown policy {name!r}; known: {', '.join(POLICIES)}")
    if noise_std is not None and not (0.0 <= noise_std <= 1.0):
        raise ConfigError(f"noise must be in 0..1 (action units), got {noise_std}")
    if name == "expert":
        base = getattr(env, "unwrapped", env)
        return ExpertPolicy(base, seed=seed, noise_std=0.0 if noise_std is None else noise_std)
    default = NOISE_STD if name == "scripted" else 0.0
    return ScriptedPolicy(seed=seed, noise_std=default if noise_std is None else noise_std)


def bin_seed(seed: int, k: int) -> int:
    """The reset seed of paired bin ``k`` (the same for every policy; ``rl eval``'s bins)."""
    return int(np.random.SeedSequence([int(seed), int(k)]).generate_state(1)[0])
