"""Actor and critics on the RL state: SRL latent (256,) + gripper state (2,) [+ action (6,)].

The paper's actor/critic figure is not in its text; its stated rule is that every FC layer
but the last uses batch normalisation and ReLU. We keep that rule: each hidden layer is
``Linear → BatchNorm1d → ReLU`` (the Linear has no bias when BatchNorm follows it, since
BatchNorm's shift replaces it) and the output layer is a plain ``Linear`` whose weights and
bias start in ``U(−3e−3, 3e−3)`` as in DDPG (Lillicrap et al. 2016), so initial actions are
near 0 and initial values near 0 (uniform for D4PG's softmax).

The critic takes the action at its input, concatenated with the latent and the gripper
state (Acme's D4PG critic does the same); DDPG's original inserts it at the second layer,
which matters for low-dimensional states, not for a 258-d latent input.

BatchNorm modes (the learner and the robots follow them; see ``learning.py``):

- acting (batch of 1) uses ``eval()`` — running statistics; train mode cannot normalise
  one sample;
- the critic's TD loss runs the online critic in ``train()`` on replay (s, a);
- the actor's loss evaluates the critic in ``eval()`` (a fixed function of the action,
  so π's new actions do not shift the critic's statistics) and the actor in ``train()``;
- target networks are always in ``eval()``; their running statistics are soft-updated
  with the weights.

Sizes are chosen per preset in :mod:`graspsrl.rl.config` (``paper``: 400-300).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from graspsrl.rl.config import ACTION_DIM, LATENT_DIM, STATE_DIM

__all__ = ["ACTION_DIM", "LATENT_DIM", "STATE_DIM", "Actor", "Critic", "DistributionalCritic"]

_FINAL_INIT = 3e-3


def mlp(
    in_dim: int,
    hidden: Sequence[int],
    out_dim: int,
    *,
    batch_norm: bool = True,
    layer_norm: bool = False,
) -> nn.Sequential:
    """``(B, in_dim) -> (B, out_dim)``: ``[Linear → BatchNorm1d → ReLU] × len(hidden) → Linear``.

    ``layer_norm`` puts a ``LayerNorm`` (per sample, with its own gain and shift) where the
    BatchNorm would be; the two are exclusive. The last Linear starts in ``U(−3e−3, 3e−3)``
    (weights and bias).
    """
    if batch_norm and layer_norm:
        raise ValueError("an MLP takes batch_norm or layer_norm, not both")
    normed = batch_norm or layer_norm
    layers: list[nn.Module] = []
    width_in = in_dim
    for width in hidden:
        layers.append(nn.Linear(width_in, width, bias=not normed))
        if batch_norm:
            layers.append(nn.BatchNorm1d(width))
        elif layer_norm:
            layers.append(nn.LayerNorm(width))
        layers.append(nn.ReLU())
        width_in = width
    last = nn.Linear(width_in, out_dim)
    nn.init.uniform_(last.weight, -_FINAL_INIT, _FINAL_INIT)
    nn.init.uniform_(last.bias, -_FINAL_INIT, _FINAL_INIT)
    layers.append(last)
    return nn.Sequential(*layers)


class Head(nn.Module):
    """The MLP body every actor and critic shares: ``mlp(L + S [+ A], hidden, out)`` on the
    concatenated latent (B, L), state (B, S) and, for a critic, action (B, A)."""

    with_action = False
    """Whether the body also reads the action (the critics)."""

    def __init__(
        self,
        hidden: Sequence[int] = (400, 300),
        *,
        latent_dim: int = LATENT_DIM,
        state_dim: int = STATE_DIM,
        action_dim: int = ACTION_DIM,
        batch_norm: bool = True,
        layer_norm: bool = False,
        outputs: int | None = None,
    ) -> None:
        super().__init__()
        self.latent_dim, self.state_dim, self.action_dim = latent_dim, state_dim, action_dim
        inputs = latent_dim + state_dim + (action_dim if self.with_action else 0)
        out = outputs if outputs is not None else self.default_outputs()
        self.body = mlp(inputs, hidden, out, batch_norm=batch_norm, layer_norm=layer_norm)

    def default_outputs(self) -> int:
        """Width of the last layer when ``outputs`` is not given."""
        return 1


class Actor(Head):
    """Deterministic policy π_θ: ``latent (B, L), state (B, S) -> action (B, A)`` in [-1, 1]."""

    def default_outputs(self) -> int:
        return self.action_dim

    def forward(self, latent: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        x = torch.cat([latent, state], dim=-1)  # (B, L + S)
        return torch.tanh(self.body(x))  # (B, A)


class Critic(Head):
    """DDPG's critic Q_ω: ``latent (B, L), state (B, S), action (B, A) -> Q (B,)``."""

    with_action = True

    def forward(
        self, latent: torch.Tensor, state: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        x = torch.cat([latent, state, action], dim=-1)  # (B, L + S + A)
        return self.body(x).squeeze(-1)  # (B,)


class DistributionalCritic(Head):
    """D4PG's critic Z_ω: ``latent, state, action -> logits (B, K)`` over fixed atoms.

    ``atoms`` (K,) are ``linspace(v_min, v_max, K)`` in return units; the return's
    distribution is ``softmax(logits)`` on them and Q = Σ_k p_k z_k (:meth:`expected`).
    ``dims``: :class:`Head`'s ``latent_dim``, ``state_dim``, ``action_dim``, ``batch_norm``,
    ``layer_norm``.
    """

    with_action = True
    atoms: torch.Tensor

    def __init__(
        self,
        hidden: Sequence[int] = (400, 300),
        *,
        num_atoms: int = 51,
        v_min: float = -0.8,
        v_max: float = 1.2,
        **dims: Any,
    ) -> None:
        super().__init__(hidden, outputs=num_atoms, **dims)
        # Not persistent: atoms are config, not weights (never soft-updated nor saved).
        atoms = torch.linspace(v_min, v_max, num_atoms, dtype=torch.float32)
        self.register_buffer("atoms", atoms, persistent=False)

    def forward(
        self, latent: torch.Tensor, state: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        x = torch.cat([latent, state, action], dim=-1)  # (B, L + S + A)
        return self.body(x)  # (B, K) logits

    def expected(self, logits: torch.Tensor) -> torch.Tensor:
        """``logits (B, K) -> Q (B,)``: the mean of the categorical return distribution."""
        return (torch.softmax(logits, dim=-1) * self.atoms).sum(dim=-1)
