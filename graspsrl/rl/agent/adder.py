"""The adder: one episode's transitions → the rows the replay stores (Acme's seam).

A robot sends an episode as stacked one-step transitions ``(obs, state, action, reward,
discount, next_obs, next_state)`` (``obs`` is ``latent`` for the frozen variant). With
``n_step = 1`` they are stored as they are. With ``n > 1`` (Acme's D4PG uses 5; the paper
does not say, so the ``paper`` preset keeps 1) row ``t`` becomes the n-step transition

    R_t = Σ_{k<m} γ^k r_{t+k},   s' = s_{t+m},   discount = γ^{m−1} · Π_{k<m} d_{t+k}

with ``m = min(n, N − t)`` (it never crosses the episode's end). The learner multiplies the
stored discount by γ once more, so its target is ``R_t + γ^m Π d · Q'(s_{t+m})`` — the
n-step TD target — without any change to the learner.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


def n_step_transitions(
    transitions: Mapping[str, np.ndarray], n: int, gamma: float
) -> dict[str, np.ndarray]:
    """One episode's one-step transitions (N rows, in order) → its n-step transitions.

    Fields other than ``reward``, ``discount`` and the ``next_*`` ones keep row ``t``;
    ``next_*`` come from row ``t + m − 1``. ``n = 1`` returns the input unchanged.
    """
    if n < 1:
        raise ValueError(f"n_step must be >= 1, got {n}")
    out = {k: np.asarray(v) for k, v in transitions.items()}
    if n == 1 or not out:
        return out
    reward = out["reward"].astype(np.float64)
    discount = out["discount"].astype(np.float64)
    count = len(reward)
    m = np.minimum(n, count - np.arange(count))  # (N,) steps aggregated per row
    last = np.arange(count) + m - 1  # (N,) row whose next_* closes the window
    new_reward = np.zeros(count)
    new_discount = np.ones(count)
    for t in range(count):
        for k in range(int(m[t])):
            new_reward[t] += gamma**k * reward[t + k] * np.prod(discount[t : t + k])
            new_discount[t] *= discount[t + k]
        new_discount[t] *= gamma ** (int(m[t]) - 1)
    out["reward"] = new_reward.astype(np.float32)
    out["discount"] = new_discount.astype(np.float32)
    for key in list(out):
        if key.startswith("next_"):
            out[key] = out[key][last]
    return out


class NStepAdder:
    """Episode → replay (Acme's ``Adder``): :func:`n_step_transitions`, then ``extend``."""

    def __init__(self, replay: Any, *, n_step: int, gamma: float) -> None:
        if n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {n_step}")
        self.replay = replay
        """Anything with ``extend(fields)``: :class:`~graspsrl.rl.agent.replay.RingReplay`."""
        self.n_step = n_step
        self.gamma = gamma

    def add_episode(
        self,
        transitions: Mapping[str, np.ndarray],
        *,
        scripted: bool = False,
        success: bool = False,
    ) -> int:
        """Insert one episode's one-step transitions (N rows, in order); returns N.

        ``scripted`` marks the rows as the scripted policy's, ``success`` as an episode's
        that succeeded (the replay's ``scripted`` mark bits).
        """
        rows = n_step_transitions(transitions, self.n_step, self.gamma)
        self.replay.extend(rows, scripted=scripted, success=success)
        return len(rows["reward"]) if rows else 0
