"""Tests written for the survivors of the mutation pass (issue 11 item 2) that were real.

Each test names what the surviving mutants changed: a checkpoint of the key scheme before
``graspsrl.core.checkpoint`` still resuming, the learner's refusals, the projection's
smallest support and its messages, the SRL losses' logged parts, the forward models'
transition check, the actor weights sent to robots being copies.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl import Replay, load_learner, make_learner, project_distribution, rl_config
from graspsrl.rl.agent.learning import META_FILE, PIXEL_FORMAT, WEIGHTS_FILE
from graspsrl.rl.agent.replay import Batch
from graspsrl.srl import MODELS, build_model
from graspsrl.srl.data import SRLBatch

DIMS = {"latent_dim": 3, "state_dim": 1, "action_dim": 2}


def _trained(algo: str, tmp_path: Path) -> tuple[object, Path]:
    cfg = dataclasses.replace(
        rl_config("tiny"), algo=algo, batch_size=8, actor_hidden=(8,), critic_hidden=(8,)
    )
    learner = make_learner(cfg, **DIMS)
    rng = np.random.default_rng(0)
    replay = Replay(32, seed=0, **DIMS)
    n = 32
    z, s = rng.normal(size=(n, 3)), rng.random((n, 1))
    replay.add(z, s, rng.uniform(-1, 1, (n, 2)), rng.normal(size=n), np.ones(n), z, s)
    for _ in range(3):
        learner.sgd_step(replay.sample(8))
    return learner, learner.save(tmp_path / "ckpt")


@pytest.mark.parametrize("algo", ["d4pg", "ddpg"])
def test_a_checkpoint_of_the_older_optimizer_key_scheme_still_resumes(
    algo: str, tmp_path: Path
) -> None:
    learner, ckpt = _trained(algo, tmp_path)
    tensors = load_file(str(ckpt / WEIGHTS_FILE))
    meta = json.loads((ckpt / META_FILE).read_text())
    old: dict[str, torch.Tensor] = {}
    for key, value in tensors.items():  # "critic_opt/3/exp_avg" -> "critic_opt.3.exp_avg"
        old[key.replace("/", ".")] = value
    for name in ("actor_opt", "critic_opt"):
        meta[name] = {"param_groups": meta[name]["param_groups"], "extra": meta[name]["scalars"]}
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    save_file(old, str(legacy / WEIGHTS_FILE))
    (legacy / META_FILE).write_text(json.dumps(meta))
    restored = load_learner(legacy)
    for name in ("actor_opt", "critic_opt"):
        a, b = getattr(learner, name).state_dict(), getattr(restored, name).state_dict()
        assert json.dumps(a["param_groups"]) == json.dumps(b["param_groups"])  # JSON: lists
        assert a["state"].keys() == b["state"].keys() and a["state"]
        for pid, slots in a["state"].items():
            for slot, value in slots.items():
                assert torch.equal(torch.as_tensor(value), torch.as_tensor(b["state"][pid][slot]))


def test_the_learner_refuses_foreign_checkpoints_by_name(tmp_path: Path) -> None:
    learner, ckpt = _trained("d4pg", tmp_path)
    tensors = load_file(str(ckpt / WEIGHTS_FILE))
    meta = json.loads((ckpt / META_FILE).read_text())
    with pytest.raises(ArtifactError, match="^not a graspsrl learner checkpoint$"):
        learner.load_state_dict(tensors, {**meta, "format": "other"})
    with pytest.raises(ArtifactError, match=r"checkpoint dims \{'latent_dim': 9"):
        learner.load_state_dict(tensors, {**meta, "dims": {**meta["dims"], "latent_dim": 9}})
    with pytest.raises(ArtifactError, match="checkpoint is for 'ddpg', not 'd4pg'"):
        learner.load_state_dict(tensors, {**meta, "algo": "ddpg"})
    partial = {k: v for k, v in tensors.items() if not k.startswith("critic.")}
    with pytest.raises(ArtifactError, match="^checkpoint does not fit this learner: Error"):
        learner.load_state_dict(partial, meta)
    (ckpt / META_FILE).write_text(json.dumps({**meta, "format": PIXEL_FORMAT, "variant": "pure"}))
    with pytest.raises(ArtifactError, match="holds a 'pure' learner.*load_pixel_learner"):
        load_learner(ckpt)
    (ckpt / META_FILE).write_text("[]")
    with pytest.raises(ArtifactError, match=f"{META_FILE} is not a graspsrl learner"):
        load_learner(ckpt)
    (ckpt / WEIGHTS_FILE).write_bytes(b"")
    with pytest.raises(ArtifactError, match="cannot read learner checkpoint in .*: \\w"):
        load_learner(ckpt)


def test_saving_creates_missing_parent_directories(tmp_path: Path) -> None:
    learner, _ = _trained("ddpg", tmp_path)
    out = learner.save(tmp_path / "a" / "b")  # type: ignore[attr-defined]
    assert (out / WEIGHTS_FILE).is_file()
    learner.save(out)  # type: ignore[attr-defined]  # again into the same directory


def test_actor_weights_sent_to_robots_are_copies(tmp_path: Path) -> None:
    learner, _ = _trained("ddpg", tmp_path)
    weights = learner.get_actor_weights()  # type: ignore[attr-defined]
    floats = [k for k, v in weights.items() if v.is_floating_point()]
    for k in floats:
        weights[k].add_(1.0)
    again = learner.get_actor_weights()  # type: ignore[attr-defined]
    assert floats and all(not torch.equal(weights[k], again[k]) for k in floats)
    assert all(v.device.type == "cpu" for v in again.values())


def test_projection_works_on_two_atoms_and_names_a_misshaped_input() -> None:
    atoms = torch.tensor([0.0, 1.0])
    out = project_distribution(torch.tensor([[0.5, 0.5]]), torch.tensor([0.25]),
                               torch.tensor([0.5]), atoms)  # fmt: skip
    # r + γz = 0.25, 0.75: each splits 3:1 / 1:3 between the two atoms
    assert out == pytest.approx(torch.tensor([[0.5, 0.5]]))
    probs = torch.full((2, 2), 0.5)
    with pytest.raises(ValueError, match="^rewards must be"):
        project_distribution(probs, torch.zeros(3), torch.zeros(2), atoms)
    with pytest.raises(ValueError, match="^discounts must be"):
        project_distribution(probs, torch.zeros(2), torch.zeros(3), atoms)


def _batch(transitions: bool) -> SRLBatch:
    g = torch.Generator().manual_seed(0)
    x = torch.rand(2, 3, 128, 128, generator=g) * 2 - 1
    extra = {"action": torch.zeros(2, 6), "x_next": x.flip(0)}
    return SRLBatch(x, torch.zeros(2, 2), torch.zeros(2, 3), torch.zeros(2, 3),
                    **(extra if transitions else {}))  # fmt: skip


@pytest.mark.parametrize("name", MODELS)
def test_every_loss_logs_its_parts_by_name(name: str) -> None:
    model = build_model(name, network="tiny", channels=3)
    parts = model.loss(_batch(transitions=True), torch.Generator().manual_seed(0)).parts
    expected = {"latent_std"}
    if name != "fm":
        expected |= {"recon", "mse"}
    if name.startswith("fm"):
        expected |= {"fm"}
    assert expected <= set(parts), sorted(parts)


@pytest.mark.parametrize("missing", ["action", "x_next"])
def test_forward_models_refuse_a_batch_without_a_whole_transition(missing: str) -> None:
    model = build_model("fm", network="tiny", channels=3)
    batch = _batch(transitions=True)._replace(**{missing: None})
    with pytest.raises(ConfigError, match="'fm' trains on transitions; got frames"):
        model.loss(batch, torch.Generator().manual_seed(0))


@pytest.mark.parametrize("algo", ["d4pg", "ddpg"])
def test_learner_optimisers_targets_and_metric_names(algo: str) -> None:
    """Adam at the paper's two rates (actor 1e-4, critic 1e-3), frozen target networks on
    the learner's device, BatchNorm where the config asks, and the logged metric names."""
    cfg = dataclasses.replace(rl_config("tiny"), algo=algo, lr_actor=1e-4, lr_critic=1e-3)
    learner = make_learner(cfg, latent_dim=8, state_dim=2, action_dim=6)
    assert learner.actor_opt.param_groups[0]["lr"] == 1e-4
    assert learner.critic_opt.param_groups[0]["lr"] == 1e-3
    assert learner.device == torch.device("cpu")
    for net in (learner.target_actor, learner.target_critic):
        assert not net.training and not any(p.requires_grad for p in net.parameters())
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in learner.actor.modules())
    plain = make_learner(dataclasses.replace(cfg, batch_norm=False), latent_dim=8, state_dim=2,
                         action_dim=6)  # fmt: skip
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in plain.actor.modules())
    g = torch.Generator().manual_seed(0)
    b = 16
    batch = Batch(
        latent=torch.randn(b, 8, generator=g),
        state=torch.rand(b, 2, generator=g),
        action=torch.rand(b, 6, generator=g) * 2 - 1,
        reward=torch.full((b,), -0.05),
        discount=torch.ones(b),
        next_latent=torch.randn(b, 8, generator=g),
        next_state=torch.rand(b, 2, generator=g),
    )
    metrics = learner.sgd_step(batch)
    assert {"critic_loss", "actor_loss"} <= set(metrics) and learner.steps == 1
    assert all(isinstance(v, float) for v in metrics.values())
