"""D4PG and DDPG learners: one SGD step on a replay batch, target networks, checkpoints.

Both learners share the update's skeleton (:meth:`ActorCriticLearner.sgd_step`):

1. **critic** — minimise the algorithm's TD loss on replay ``(s, a, r, d, s')``;
2. **actor** — ascend the critic's value of the actor's own action,
   ``J(θ) = E_s[Q_ω(s, π_θ(s))]`` (the paper's Eq. 1; D4PG's ``Q = E[Z]``, Eq. 6);
3. **targets** — ``θ' ← (1 − τ) θ' + τ θ`` and ``ω' ← (1 − τ) ω' + τ ω``.

and differ in the critic: DDPG's is a scalar fitted by MSE to
``r + γ d Q_ω'(s', π_θ'(s'))`` (Eq. 3); D4PG's is a 51-atom categorical distribution fitted by
cross-entropy (KL up to a constant) to the projection of ``r + γ d Z_ω'(s', π_θ'(s'))``
onto its atoms (Eq. 5, :func:`~graspsrl.rl.agent.distributional.project_distribution`). As in the
paper, our D4PG is DDPG plus the distributional critic: no N-step returns, no prioritised
replay. ``d`` is the replay's environment discount (0 on the terminal step).

BatchNorm modes are documented in :mod:`graspsrl.rl.agent.networks`. Initialisation is seeded
by ``config.seed`` under a forked torch RNG, so building a learner leaves the global RNG
untouched. Checkpoints are one safetensors file (all four networks and both Adam states)
plus one JSON file (algorithm, step, dims, config, Adam hyper-parameters, versions).
"""

from __future__ import annotations

import contextlib
import copy
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar, Protocol

import torch
import torch.nn.functional as F
from safetensors.torch import load_file
from torch import nn

from graspsrl.config import from_dict, to_dict
from graspsrl.core.checkpoint import (
    load_optimizer_state,
    optimizer_state,
    save_safetensors_atomic,
)
from graspsrl.core.files import write_json_atomic
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl.agent.distributional import project_distribution
from graspsrl.rl.agent.networks import (
    ACTION_DIM,
    LATENT_DIM,
    STATE_DIM,
    Actor,
    Critic,
    DistributionalCritic,
)
from graspsrl.rl.agent.replay import Batch
from graspsrl.rl.config import RLConfig
from graspsrl.versions import package_versions

WEIGHTS_FILE = "learner.safetensors"
META_FILE = "learner.json"
LEARNER_FORMAT = "graspsrl.learner/1"
PIXEL_FORMAT = "graspsrl.pixel_learner/1"
"""Format of the checkpoints of :mod:`graspsrl.rl.agent.pixel` (written with the same files)."""
_NETWORKS = ("actor", "critic", "target_actor", "target_critic")
_OPTIMIZERS = ("actor_opt", "critic_opt")


@torch.no_grad()
def soft_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """``target ← (1 − τ) target + τ online`` on weights and float buffers (BN statistics).

    Integer buffers (BatchNorm's ``num_batches_tracked``) are copied.
    """
    online_state = online.state_dict()
    for name, t in target.state_dict().items():
        o = online_state[name]
        if t.is_floating_point():
            t.lerp_(o, tau)
        else:
            t.copy_(o)


@contextlib.contextmanager
def _frozen(module: nn.Module) -> Iterator[None]:
    """Let gradients flow through ``module`` to its inputs without touching its parameters."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


class ActorCriticLearner:
    """Shared machinery of :class:`D4PGLearner` and :class:`DDPGLearner`.

    Subclasses define the critic (:meth:`make_critic`), its TD loss (:meth:`critic_loss`)
    and its value of an action (:meth:`q_value`).
    """

    algo: ClassVar[str]

    def __init__(
        self,
        config: RLConfig,
        *,
        latent_dim: int = LATENT_DIM,
        state_dim: int = STATE_DIM,
        action_dim: int = ACTION_DIM,
        device: str | torch.device = "cpu",
    ) -> None:
        if config.algo != self.algo:
            raise ConfigError(
                f"{type(self).__name__} needs algo {self.algo!r}, got {config.algo!r}"
            )
        self.config = config
        self.dims = {"latent_dim": latent_dim, "state_dim": state_dim, "action_dim": action_dim}
        self.device = torch.device(device)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            self.actor = Actor(
                config.actor_hidden, batch_norm=config.batch_norm, layer_norm=False, **self.dims
            )
            self.critic = self.make_critic()
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.target_actor = copy.deepcopy(self.actor).eval().requires_grad_(False)
        self.target_critic = copy.deepcopy(self.critic).eval().requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.lr_actor)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.lr_critic)
        self.steps = 0
        """SGD steps taken so far."""

    # -- the algorithm -------------------------------------------------------------------

    def make_critic(self) -> nn.Module:
        raise NotImplementedError

    def critic_loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The critic's TD loss on ``batch`` (scalar) and detached metrics."""
        raise NotImplementedError

    def q_value(
        self, critic: nn.Module, latent: torch.Tensor, state: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        """``critic``'s expected return of ``action``: ``(B, L), (B, S), (B, A) -> (B,)``."""
        raise NotImplementedError

    def sgd_step(self, batch: Batch, bc_mask: torch.Tensor | None = None) -> dict[str, float]:
        """One update of critic, actor and targets on ``batch``; returns scalar metrics.

        ``bc_mask`` (B,) in {0, 1}: the rows the behaviour-cloning term may clone (the
        replay's scripted marks, ``bc_source: scripted``); None = every row.
        """
        batch = Batch(*(x.to(self.device, non_blocking=True) for x in batch))
        critic_loss, metrics = self.critic_step(batch)
        actor_loss = self.actor_step(batch, bc_mask=bc_mask)
        self.update_targets()
        self.steps += 1
        metrics = {"critic_loss": critic_loss, "actor_loss": actor_loss, **metrics}
        return {k: float(v) for k, v in metrics.items()}

    # The three parts of an update, also driven by the pixel learners (graspsrl.rl.agent.pixel),
    # which compute ``batch.latent`` with a trained encoder and add an auxiliary loss.

    def critic_step(
        self, batch: Batch, extra_loss: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Minimise the TD loss (+ ``extra_loss``) by one critic-optimiser step.

        Returns the detached TD loss and the critic's metrics. The online critic runs in
        train mode. Gradients reach whatever ``batch.latent`` was computed from.
        """
        # L(ω) = TD loss (Eq. 3 DDPG / Eq. 5 D4PG) [+ extra, e.g. w_c·L_SRL (Eq. 10)]
        self.critic.train()
        critic_loss, metrics = self.critic_loss(batch)
        total = critic_loss if extra_loss is None else critic_loss + extra_loss
        self.critic_opt.zero_grad(set_to_none=True)
        total.backward()
        self.critic_opt.step()
        return critic_loss.detach(), metrics

    def actor_step(
        self,
        batch: Batch,
        extra_loss: torch.Tensor | None = None,
        bc_mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Ascend ``J(θ) = E[Q_ω(s, π_θ(s))]`` (+ minimise ``extra_loss``) by one actor step.

        The critic is a fixed function here (eval mode, parameters frozen); gradients flow
        through it to the action and to ``batch.latent``. Returns the detached actor loss.
        """
        # L(θ) = −E[Q_ω(s, π_θ(s))]  (Eq. 1; D4PG: Q = E[Z], Eq. 6) [+ extra, e.g. w_a·L_SRL]
        self.actor.train()
        self.critic.eval()
        with _frozen(self.critic):
            action = self.actor(batch.latent, batch.state)  # (B, A)
            q = self.q_value(self.critic, batch.latent, batch.state, action)  # (B,)
            actor_loss = -q.mean()
            total = actor_loss if extra_loss is None else actor_loss + extra_loss
            if self.config.bc_weight > 0:
                bc = self.q_filtered_bc(batch, action, q, bc_mask)
                total = total + self.config.bc_weight * bc
            self.actor_opt.zero_grad(set_to_none=True)
            total.backward()
        self.actor_opt.step()
        return actor_loss.detach()

    def q_filtered_bc(
        self,
        batch: Batch,
        action: torch.Tensor,
        q_actor: torch.Tensor,
        mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``E[1[Q(s, a) > Q(s, π(s))]·‖π(s) − a‖²]``: (B, A) actor actions, (B,) their Q -> ().

        Without ``bc_filter`` the indicator is 1 everywhere. The filter (Nair et al. 2018)
        is computed without gradient: only the squared distance to the stored action
        ``batch.action`` trains the actor. ``mask`` (B,) in {0, 1} restricts the term to the
        marked rows (Nair et al. clone only demonstrations): the mean is then over those
        rows, ``Σ m·1[·]·‖·‖² / max(Σ m, 1)``, so λ weighs one cloned row alike whatever
        share of the batch is scripted; a batch without a marked row gives 0.
        """
        with torch.no_grad():
            if self.config.bc_filter:
                q_stored = self.q_value(self.critic, batch.latent, batch.state, batch.action)
                keep = (q_stored > q_actor.detach()).float()  # (B,)
            else:
                keep = torch.ones_like(q_actor)
        dist = (action - batch.action).pow(2).sum(dim=1)  # (B,)
        if mask is None:
            return (keep * dist).mean()
        mask = mask.to(dist.device, dist.dtype)
        return (mask * keep * dist).sum() / mask.sum().clamp(min=1.0)

    def update_targets(self) -> None:
        """Soft targets: θ' ← (1 − τ) θ' + τ θ, ω' ← (1 − τ) ω' + τ ω."""
        soft_update(self.target_actor, self.actor, self.config.tau)
        soft_update(self.target_critic, self.critic, self.config.tau)

    # -- acting and inspection -----------------------------------------------------------

    def get_actor_weights(self) -> dict[str, torch.Tensor]:
        """A CPU copy of the online actor's ``state_dict`` (weights and BN statistics)."""
        return {k: v.detach().to("cpu", copy=True) for k, v in self.actor.state_dict().items()}

    def get_policy_weights(self) -> dict[str, torch.Tensor]:
        """What a robot's policy loads: here the actor's weights (see :class:`Learner`)."""
        return self.get_actor_weights()

    @torch.no_grad()
    def value(
        self, latent: torch.Tensor, state: torch.Tensor, action: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Eval-mode ``Q(s, a)`` (``a = π(s)`` if None): ``(B, L), (B, S)[, (B, A)] -> (B,)``."""
        self.actor.eval()
        self.critic.eval()
        latent, state = latent.to(self.device), state.to(self.device)
        a = self.actor(latent, state) if action is None else action.to(self.device)
        return self.q_value(self.critic, latent, state, a)

    @torch.no_grad()
    def act(self, latent: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Eval-mode noise-free ``π(s)``: ``(B, L), (B, S) -> (B, A)``."""
        self.actor.eval()
        return self.actor(latent.to(self.device), state.to(self.device))

    # -- persistence ---------------------------------------------------------------------

    def state_dict(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        """``(tensors, metadata)``: every tensor to restore the learner, and JSON-able rest."""
        tensors: dict[str, torch.Tensor] = {}
        meta: dict[str, Any] = {
            "format": LEARNER_FORMAT,
            "algo": self.algo,
            "steps": self.steps,
            "dims": self.dims,
            "config": to_dict(self.config),
            "versions": package_versions(),
        }
        for name in _NETWORKS:
            for k, v in getattr(self, name).state_dict().items():
                tensors[f"{name}.{k}"] = v.detach().to("cpu").contiguous().clone()
        for name in _OPTIMIZERS:  # "<name>/<param>/<slot>": graspsrl.core.checkpoint's scheme
            optim_tensors, meta[name] = optimizer_state(getattr(self, name), name)
            tensors.update(optim_tensors)
        return tensors, meta

    def load_state_dict(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict`; a foreign or mismatched checkpoint is an ArtifactError."""
        if meta.get("format") != LEARNER_FORMAT:
            raise ArtifactError("not a graspsrl learner checkpoint")
        if meta.get("algo") != self.algo:
            raise ArtifactError(f"checkpoint is for {meta.get('algo')!r}, not {self.algo!r}")
        if meta.get("dims") != self.dims:
            raise ArtifactError(f"checkpoint dims {meta.get('dims')} differ from {self.dims}")
        try:
            for name in _NETWORKS:
                prefix = f"{name}."
                sub = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
                getattr(self, name).load_state_dict(sub, strict=True)
            for name in _OPTIMIZERS:
                saved, opt_tensors = _optimizer_entry(name, tensors, meta[name])
                load_optimizer_state(getattr(self, name), opt_tensors, saved, name)
        except (RuntimeError, KeyError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0]
            raise ArtifactError(f"checkpoint does not fit this learner: {first}") from None
        self.steps = int(meta["steps"])

    def save(self, directory: str | Path) -> Path:
        """Write ``learner.safetensors`` + ``learner.json`` under ``directory`` (atomically)."""
        return write_learner_checkpoint(directory, *self.state_dict())

    def restore(self, directory: str | Path) -> None:
        """Load a checkpoint written by :meth:`save` into this learner."""
        tensors, meta = read_learner_checkpoint(Path(directory))
        self.load_state_dict(tensors, meta)


class Learner(Protocol):
    """What the training driver needs of a learner (latent or pixel)."""

    config: RLConfig
    steps: int

    def sgd_step(self, batch: Any, bc_mask: torch.Tensor | None = None) -> dict[str, float]: ...

    def get_policy_weights(self) -> dict[str, torch.Tensor]: ...

    def save(self, directory: str | Path) -> Path: ...


def write_learner_checkpoint(
    directory: str | Path, tensors: dict[str, torch.Tensor], meta: dict[str, Any]
) -> Path:
    """``learner.safetensors`` (``tensors``) + ``learner.json`` (``meta``), each atomically."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    save_safetensors_atomic(out / WEIGHTS_FILE, tensors)
    write_json_atomic(out / META_FILE, meta)
    return out


def _optimizer_entry(
    name: str, tensors: dict[str, torch.Tensor], saved: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """``(meta, tensors)`` of optimizer ``name`` in the core scheme.

    Checkpoints before the shared scheme keyed ``<name>.<param>.<slot>`` with ``"extra"``
    scalars; they are translated, so they still resume.
    """
    if "extra" not in saved:
        return saved, tensors
    head = f"{name}."
    legacy = {
        f"{name}/{k[len(head) :].replace('.', '/', 1)}": v
        for k, v in tensors.items()
        if k.startswith(head)
    }
    return {"param_groups": saved["param_groups"], "scalars": saved["extra"]}, legacy


def read_learner_checkpoint(directory: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """``(tensors, meta)`` of a checkpoint written by :func:`write_learner_checkpoint`."""
    weights, meta_path = directory / WEIGHTS_FILE, directory / META_FILE
    for p in (weights, meta_path):
        if not p.is_file():
            raise ArtifactError(f"learner checkpoint file not found: {p}")
    try:
        meta = json.loads(meta_path.read_text())
        tensors = load_file(str(weights))
    except Exception as exc:  # noqa: BLE001 - any read error becomes one line
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ArtifactError(f"cannot read learner checkpoint in {directory}: {first}") from None
    if not isinstance(meta, dict):
        raise ArtifactError(f"{meta_path} is not a graspsrl learner checkpoint")
    return tensors, meta


class DDPGLearner(ActorCriticLearner):
    """DDPG (Lillicrap et al. 2016): scalar critic, MSE TD loss."""

    algo = "ddpg"

    def make_critic(self) -> nn.Module:
        cfg = self.config
        return Critic(
            cfg.critic_hidden,
            batch_norm=cfg.batch_norm,
            layer_norm=cfg.critic_layer_norm,
            **self.dims,
        )

    def critic_loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        # L(ω) = E[(r + γ d Q_ω'(s', π_θ'(s')) − Q_ω(s, a))²]          (Eq. 3)
        with torch.no_grad():
            next_action = self.target_actor(batch.next_latent, batch.next_state)  # (B, A)
            next_q = self.target_critic(batch.next_latent, batch.next_state, next_action)  # (B,)
            target = batch.reward + self.config.gamma * batch.discount * next_q  # (B,)
        q = self.critic(batch.latent, batch.state, batch.action)  # (B,)
        loss = F.mse_loss(q, target)
        return loss, {"q": q.detach().mean(), "target_q": target.mean()}

    def q_value(
        self, critic: nn.Module, latent: torch.Tensor, state: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        return critic(latent, state, action)  # (B,)


class D4PGLearner(ActorCriticLearner):
    """D4PG as in the paper: DDPG with a categorical critic of ``num_atoms`` atoms."""

    algo = "d4pg"
    critic: DistributionalCritic
    target_critic: DistributionalCritic

    def make_critic(self) -> nn.Module:
        cfg = self.config
        return DistributionalCritic(
            cfg.critic_hidden,
            num_atoms=cfg.num_atoms,
            v_min=cfg.v_min,
            v_max=cfg.v_max,
            batch_norm=cfg.batch_norm,
            layer_norm=cfg.critic_layer_norm,
            **self.dims,
        )

    def critic_loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        # L(ω) = E[CE(Φ(r + γ d Z_ω'(s', π_θ'(s'))), Z_ω(s, a))]        (Eq. 5, d = KL)
        atoms = self.critic.atoms  # (K,)
        with torch.no_grad():
            next_action = self.target_actor(batch.next_latent, batch.next_state)  # (B, A)
            next_logits = self.target_critic(batch.next_latent, batch.next_state, next_action)
            next_probs = torch.softmax(next_logits, dim=-1)  # (B, K)
            discounts = self.config.gamma * batch.discount  # (B,)
            target = project_distribution(next_probs, batch.reward, discounts, atoms)  # (B, K)
        logits = self.critic(batch.latent, batch.state, batch.action)  # (B, K)
        loss = -(target * torch.log_softmax(logits, dim=-1)).sum(dim=-1).mean()
        q = self.critic.expected(logits.detach())  # (B,)
        return loss, {"q": q.mean(), "target_q": (target * atoms).sum(dim=-1).mean()}

    def q_value(
        self, critic: nn.Module, latent: torch.Tensor, state: torch.Tensor, action: torch.Tensor
    ) -> torch.Tensor:
        assert isinstance(critic, DistributionalCritic)
        return critic.expected(critic(latent, state, action))  # (B,) = Σ_k p_k z_k


LEARNERS: dict[str, type[ActorCriticLearner]] = {"d4pg": D4PGLearner, "ddpg": DDPGLearner}
"""The learner of each algo in :data:`graspsrl.rl.config.ALGOS`."""


def make_learner(
    config: RLConfig,
    *,
    latent_dim: int = LATENT_DIM,
    state_dim: int = STATE_DIM,
    action_dim: int = ACTION_DIM,
    device: str | torch.device = "cpu",
) -> ActorCriticLearner:
    """The learner of ``config.algo``."""
    if config.algo not in LEARNERS:
        raise ConfigError(f"unknown algo {config.algo!r}; known: {', '.join(LEARNERS)}")
    return LEARNERS[config.algo](
        config, latent_dim=latent_dim, state_dim=state_dim, action_dim=action_dim, device=device
    )


def load_learner(
    directory: str | Path, *, device: str | torch.device = "cpu"
) -> ActorCriticLearner:
    """Rebuild the learner saved in ``directory`` (its config and dims come from the JSON)."""
    path = Path(directory)
    tensors, meta = read_learner_checkpoint(path)
    if meta.get("format") == PIXEL_FORMAT:
        raise ArtifactError(
            f"{path} holds a {meta.get('variant')!r} learner with its own encoder; "
            "load it with graspsrl.rl.load_pixel_learner"
        )
    try:
        config = from_dict(RLConfig, meta["config"])
        dims = {k: int(v) for k, v in meta["dims"].items()}
    except (KeyError, TypeError, AttributeError, ConfigError) as exc:
        raise ArtifactError(
            f"{path / META_FILE} is not a graspsrl learner checkpoint: {exc}"
        ) from None
    learner = make_learner(config, device=device, **dims)
    learner.load_state_dict(tensors, meta)
    return learner
