"""``graspsrl rl diagnose RUN``: what the critic believes about the run's replay.

When an actor does not learn, the first question is whether the critic separates good from
bad experience. :func:`critic_diagnostics` loads the run's checkpoint (learner and replay)
and reports the critic's expected return ``Q(s, a)`` (eval mode, no gradient) on three
groups of stored transitions:

- ``success``: the last step of a successful episode (reward > 0);
- ``failed_terminal``: the last step of a failed episode (discount 0, reward < 0);
- ``nonterminal``: every other step;

and ``Q(s, π(s))``, the value of the actor's own action, on the same non-terminal states.
A critic that has learned the task gives ``success`` ≈ +0.95 and ``failed_terminal`` ≈
−0.05; the gap between ``Q(s, π(s))`` and ``Q(s, a)`` on non-terminal steps says whether
the actor found actions the critic rates above the replay's. Up to ``max_rows`` rows per
group are used (the newest first).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspsrl.errors import ArtifactError
from graspsrl.rl.agent.learning import ActorCriticLearner
from graspsrl.rl.agent.replay import Batch
from graspsrl.rl.agent.variants import variant_of
from graspsrl.rl.run import CHECKPOINT_DIR, STATE_FILE, read_run


def _newest(index: np.ndarray, cursor: int, size: int, max_rows: int) -> np.ndarray:
    """The ``max_rows`` newest of ``index`` (rows of a ring whose next write is ``cursor``)."""
    age = (cursor - 1 - index) % max(size, 1)
    return index[np.argsort(age)[:max_rows]]


@torch.no_grad()
def critic_diagnostics(run: str | Path, *, max_rows: int = 5000) -> dict[str, Any]:
    """Mean, std and count of the critic's Q per replay group (see the module doc)."""
    spec = read_run(run)
    if spec.rl.variant != "frozen":
        raise ArtifactError(f"{run}: diagnose reads a latent replay (variant frozen)")
    ckpt = Path(run) / CHECKPOINT_DIR
    if not (ckpt / STATE_FILE).is_file():
        raise ArtifactError(f"{run} has no checkpoint yet")
    learner, replay = variant_of(spec).restore(ckpt, torch.device("cpu"))
    assert isinstance(learner, ActorCriticLearner)
    data = replay.arrays()
    size = len(replay)
    reward, discount = data["reward"][:size], data["discount"][:size]
    groups = {
        "success": np.flatnonzero(reward > 0),
        "failed_terminal": np.flatnonzero((discount == 0) & (reward < 0)),
        "nonterminal": np.flatnonzero(discount > 0),
    }
    learner.actor.eval()
    learner.critic.eval()
    out: dict[str, Any] = {"step": learner.steps, "replay_size": size, "groups": {}}
    cursor = int(getattr(replay, "_cursor", size))
    for name, idx in groups.items():
        rows = _newest(idx, cursor, size, max_rows)
        if len(rows) == 0:
            out["groups"][name] = {"count": 0, "q_mean": None, "q_std": None}
            continue
        batch = Batch(*(torch.as_tensor(data[k][rows]) for k in Batch._fields))
        q = learner.q_value(learner.critic, batch.latent, batch.state, batch.action).numpy()
        entry = {"count": int(len(idx)), "q_mean": float(q.mean()), "q_std": float(q.std())}
        if name == "nonterminal":
            pi = learner.actor(batch.latent, batch.state)
            q_pi = learner.q_value(learner.critic, batch.latent, batch.state, pi).numpy()
            entry["q_actor_mean"] = float(q_pi.mean())
            entry["actor_terminate_rate"] = float((pi[:, 5] > 0.5).float().mean())
            entry["actor_close_rate"] = float((pi[:, 4] <= 0.5).float().mean())
        out["groups"][name] = entry
    ok, bad = out["groups"]["success"], out["groups"]["failed_terminal"]
    if ok["q_mean"] is not None and bad["q_mean"] is not None:
        out["q_gap_success_minus_failed"] = ok["q_mean"] - bad["q_mean"]
    return out
