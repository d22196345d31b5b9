"""The categorical projection of C51 / D4PG (Bellemare et al. 2017, Barth-Maron et al. 2018).

A categorical return distribution puts probability ``p_j`` on atom ``z_j``; the Bellman
target ``r + γ_t z_j`` falls between atoms, so it is projected back onto the support.
The projection is a sum of triangular (“hat”) kernels, exact whether a target lands
between two atoms or exactly on one:

    T̂z_j        = clamp(r + γ_t · z_j, v_min, v_max)
    (Φ T̂Z)_i    = Σ_j  clamp(1 − |T̂z_j − z_i| / Δz, 0, 1) · p_j

A target between ``z_i`` and ``z_{i+1}`` splits its mass between them by linear
interpolation; a target on ``z_i`` gives all of it to ``z_i``; targets beyond the support are
clamped to the edge atom. With ``γ_t = 0`` (a terminal step) every ``T̂z_j`` is ``r``, so
the projection is the two-atom interpolation of ``r`` alone.

Only the two atoms around ``T̂z_j`` have a non-zero kernel, so the code computes the
kernel's two values (``1 − frac`` below, ``frac`` above, with ``frac = 0`` on an atom) and
scatters them: O(B·K), not O(B·K²).
"""

from __future__ import annotations

import torch


def project_distribution(
    next_probs: torch.Tensor,
    rewards: torch.Tensor,
    discounts: torch.Tensor,
    atoms: torch.Tensor,
) -> torch.Tensor:
    """Project ``r + γ_t Z'`` onto ``atoms``: ``(B, K), (B,), (B,), (K,) -> (B, K)``.

    ``next_probs`` are the target distribution's probabilities on ``atoms`` (rows sum to 1);
    ``discounts`` are ``γ · (1 − done)``: 0 on the terminal step (the grasp attempt or step
    15). ``atoms`` must be evenly spaced and increasing. Each output row sums to the
    corresponding input row's sum. No gradient flows through the atoms' positions.
    """
    if next_probs.dim() != 2:
        raise ValueError(f"next_probs must be (B, K), got shape {tuple(next_probs.shape)}")
    batch, num_atoms = next_probs.shape
    if atoms.shape != (num_atoms,) or num_atoms < 2:
        raise ValueError(
            f"atoms must be ({num_atoms},) with K >= 2 to match next_probs, "
            f"got shape {tuple(atoms.shape)}"
        )
    for name, value in (("rewards", rewards), ("discounts", discounts)):
        if value.shape != (batch,):
            raise ValueError(f"{name} must be ({batch},), got shape {tuple(value.shape)}")
    v_min, v_max = atoms[0], atoms[-1]
    delta = (v_max - v_min) / (num_atoms - 1)  # Δz, scalar
    target_z = rewards[:, None] + discounts[:, None] * atoms[None, :]  # (B, K): T̂z_j
    target_z = target_z.clamp(min=v_min, max=v_max)  # (B, K)
    position = ((target_z - v_min) / delta).clamp(0, num_atoms - 1)  # (B, K) in atom units
    lower = position.floor().clamp(max=num_atoms - 1)  # (B, K) index of the atom at or below
    upper_weight = position - lower  # (B, K): 0 exactly on an atom, mass of the atom above
    lower_idx = lower.long()  # (B, K)
    upper_idx = (lower_idx + 1).clamp(max=num_atoms - 1)  # (B, K)
    projected = torch.zeros_like(next_probs)  # (B, K)
    projected.scatter_add_(1, lower_idx, next_probs * (1.0 - upper_weight))
    projected.scatter_add_(1, upper_idx, next_probs * upper_weight)
    return projected  # (B, K)
