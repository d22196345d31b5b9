"""D4PG and DDPG learners: a problem with a known optimum, targets, checkpoints."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl import (
    ActorPolicy,
    D4PGLearner,
    DDPGLearner,
    Replay,
    RLConfig,
    load_learner,
    make_learner,
    rl_config,
)
from graspsrl.rl.agent.learning import META_FILE, WEIGHTS_FILE, soft_update

DIMS = {"latent_dim": 3, "state_dim": 1, "action_dim": 2}


def optimal_action(latent: np.ndarray) -> np.ndarray:
    """f(s) (N, 2) in [-0.5, 0.5]: the action with the highest reward in state s."""
    return 0.5 * latent[:, :2]


def bandit_replay(n: int, seed: int) -> Replay:
    """One-step contextual bandit: s ~ U(-1, 1)³, a ~ U(-1, 1)², r = 1 − ‖a − f(s)‖², terminal.

    Q*(s, a) = r(s, a), so the best value is Q*(s, f(s)) = 1 in every state.
    """
    rng = np.random.default_rng(seed)
    latent = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
    state = rng.uniform(0, 1, (n, 1)).astype(np.float32)
    action = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    reward = 1.0 - ((action - optimal_action(latent)) ** 2).sum(axis=1)
    replay = Replay(n, seed=seed, **DIMS)
    replay.add(latent, state, action, reward, np.zeros(n), latent, state)
    return replay


def bandit_config(algo: str, **changes: object) -> RLConfig:
    # Rewards lie in [1 − 2·1.5², 1] = [−3.5, 1]: the atoms must cover them.
    # The actor learns at 1e-3 (the paper's 1e-4 would need ~10x the updates of a unit test).
    base = RLConfig(
        algo=algo,
        steps=1000,
        batch_size=128,
        replay_capacity=4096,
        warmup=0,
        v_min=-4.0,
        v_max=2.0,
        actor_hidden=(64, 64),
        critic_hidden=(64, 64),
        lr_actor=1e-3,
        seed=0,
    )
    return dataclasses.replace(base, **changes)


@pytest.mark.parametrize("algo", ["d4pg", "ddpg"])
def test_learner_reaches_the_known_optimum_of_a_bandit(algo: str) -> None:
    cfg = bandit_config(algo)
    replay = bandit_replay(4096, seed=0)
    learner = make_learner(cfg, **DIMS)
    for _ in range(cfg.steps):
        metrics = learner.sgd_step(replay.sample(cfg.batch_size))
    assert all(np.isfinite(v) for v in metrics.values())

    rng = np.random.default_rng(123)  # held-out states
    latent = rng.uniform(-1, 1, (512, 3)).astype(np.float32)
    state = rng.uniform(0, 1, (512, 1)).astype(np.float32)
    z, s = torch.from_numpy(latent), torch.from_numpy(state)
    action = learner.act(z, s).numpy()  # (512, 2)
    q = learner.value(z, s).numpy()  # (512,) learned Q(s, π(s))

    error = np.abs(action - optimal_action(latent))  # (512, 2)
    true_value = 1.0 - (error**2).sum(axis=1)  # the actor's real reward
    assert error.mean() < 0.1, f"actor mean |π(s) − f(s)| = {error.mean():.3f}"
    assert true_value.mean() > 0.97
    assert abs(q.mean() - 1.0) < 0.1, f"learned Q(s, π(s)) = {q.mean():.3f}, Q* = 1"


def test_td_target_bootstraps_through_the_target_networks() -> None:
    # r = 0 and discount 1 everywhere: DDPG's critic must regress to γ · Q'(s', π'(s')).
    cfg = bandit_config("ddpg", tau=1.0, gamma=0.5, batch_norm=False)
    learner = DDPGLearner(cfg, **DIMS)
    with torch.no_grad():
        learner.target_critic.body[-1].bias.fill_(1.0)  # Q' ≈ 1 everywhere
        learner.target_critic.body[-1].weight.zero_()
    replay = bandit_replay(256, seed=1)
    batch = replay.sample(64)
    batch = batch._replace(reward=torch.zeros(64), discount=torch.ones(64))
    metrics = learner.sgd_step(batch)
    assert metrics["target_q"] == pytest.approx(0.5)


def test_d4pg_terminal_target_is_the_reward_alone() -> None:
    cfg = bandit_config("d4pg")
    learner = D4PGLearner(cfg, **DIMS)
    batch = bandit_replay(256, seed=2).sample(64)
    batch = batch._replace(reward=torch.full((64,), 0.5), discount=torch.zeros(64))
    metrics = learner.sgd_step(batch)
    assert metrics["target_q"] == pytest.approx(0.5, abs=1e-5)


def test_soft_update_moves_targets_by_tau() -> None:
    cfg = bandit_config("ddpg")
    learner = DDPGLearner(cfg, **DIMS)
    online, target = learner.critic, learner.target_critic
    with torch.no_grad():
        for p in online.parameters():
            p.add_(1.0)
    before = {k: v.clone() for k, v in target.state_dict().items()}
    soft_update(target, online, 0.25)
    after, source = target.state_dict(), online.state_dict()
    for k, old in before.items():
        if old.is_floating_point():
            torch.testing.assert_close(after[k], 0.75 * old + 0.25 * source[k])
        else:
            assert torch.equal(after[k], source[k])


def test_same_seed_same_updates_and_global_rng_untouched() -> None:
    cfg = bandit_config("d4pg", actor_hidden=(16,), critic_hidden=(16,))
    torch.manual_seed(7)
    expected_draw = torch.rand(1)
    torch.manual_seed(7)
    learners = [D4PGLearner(cfg, **DIMS) for _ in range(2)]
    assert torch.equal(torch.rand(1), expected_draw)  # building learners used a forked RNG
    replay = bandit_replay(256, seed=3)
    batches = [replay.sample(32) for _ in range(5)]
    runs = [[learner.sgd_step(b) for b in batches] for learner in learners]
    assert runs[0] == runs[1]


def test_robot_policy_matches_the_learner_before_and_after_a_refresh() -> None:
    cfg = bandit_config("ddpg")
    learner = make_learner(cfg, **DIMS)
    policy = ActorPolicy(cfg, seed=0, **DIMS)
    latent, state = np.array([0.2, -0.4, 0.9], np.float32), np.array([0.5], np.float32)
    z, s = torch.from_numpy(latent)[None], torch.from_numpy(state)[None]
    np.testing.assert_array_equal(policy.act(latent, state, noise=False), learner.act(z, s)[0])
    replay = bandit_replay(512, seed=4)
    for _ in range(20):
        learner.sgd_step(replay.sample(64))
    policy.update(learner.get_actor_weights(), learner.steps)
    assert policy.learner_step == 20
    np.testing.assert_allclose(policy.act(latent, state, noise=False), learner.act(z, s)[0].numpy())


@pytest.mark.parametrize("algo", ["d4pg", "ddpg"])
def test_checkpoint_round_trip_resumes_exactly(algo: str, tmp_path: Path) -> None:
    cfg = bandit_config(algo, actor_hidden=(16, 16), critic_hidden=(16, 16))
    replay = bandit_replay(512, seed=5)
    batches = [replay.sample(32) for _ in range(6)]
    learner = make_learner(cfg, **DIMS)
    for b in batches[:3]:
        learner.sgd_step(b)
    learner.save(tmp_path / "ckpt")
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == [META_FILE, WEIGHTS_FILE]
    meta = json.loads((tmp_path / "ckpt" / META_FILE).read_text())
    assert meta["algo"] == algo and meta["steps"] == 3

    resumed = load_learner(tmp_path / "ckpt")
    assert type(resumed) is type(learner) and resumed.steps == 3
    assert resumed.config == cfg
    # Adam moments and BN statistics came back too: the next updates are identical.
    assert [resumed.sgd_step(b) for b in batches[3:]] == [learner.sgd_step(b) for b in batches[3:]]


def test_restore_refuses_a_foreign_or_missing_checkpoint(tmp_path: Path) -> None:
    ddpg = DDPGLearner(bandit_config("ddpg"), **DIMS)
    ddpg.save(tmp_path / "ddpg")
    d4pg = D4PGLearner(bandit_config("d4pg"), **DIMS)
    with pytest.raises(ArtifactError, match="is for 'ddpg'"):
        d4pg.restore(tmp_path / "ddpg")
    wider = DDPGLearner(bandit_config("ddpg", critic_hidden=(32, 32)), **DIMS)
    with pytest.raises(ArtifactError, match="does not fit"):
        wider.restore(tmp_path / "ddpg")
    with pytest.raises(ArtifactError, match="not found"):
        load_learner(tmp_path / "nowhere")
    (tmp_path / "ddpg" / WEIGHTS_FILE).write_bytes(b"not safetensors")
    with pytest.raises(ArtifactError, match="cannot read"):
        load_learner(tmp_path / "ddpg")


def test_config_validation_names_the_problem() -> None:
    with pytest.raises(ConfigError, match="unknown algo 'td3'; known: d4pg, ddpg"):
        RLConfig(algo="td3")
    with pytest.raises(ConfigError, match="unknown variant"):
        RLConfig(variant="mixed")
    with pytest.raises(ConfigError, match="v_min"):
        RLConfig(v_min=1.0, v_max=0.0)
    with pytest.raises(ConfigError, match="warmup"):
        RLConfig(replay_capacity=10, warmup=11, batch_size=4)
    with pytest.raises(ConfigError, match="needs algo 'd4pg'"):
        D4PGLearner(RLConfig(algo="ddpg"))
    for preset in ("tiny", "cpu", "paper"):
        assert rl_config(preset).noise_sigma == 0.05
    assert rl_config("paper").actor_hidden == (400, 300)


@pytest.mark.parametrize("algo", ["d4pg", "ddpg"])
def test_critic_layer_norm_normalises_each_sample_learns_and_resumes(
    algo: str, tmp_path: Path
) -> None:
    """``critic_layer_norm``: the critic and its target put a LayerNorm after every hidden
    Linear (no BatchNorm, so a sample's value does not depend on its batch), the actor is
    unchanged, the bandit's optimum is still found, a checkpoint resumes it exactly, and it
    cannot be set beside ``batch_norm``."""
    with pytest.raises(ConfigError, match="critic_layer_norm replaces the critic's BatchNorm"):
        bandit_config(algo, critic_layer_norm=True)
    cfg = bandit_config(algo, critic_layer_norm=True, batch_norm=False)
    learner = make_learner(cfg, **DIMS)
    for net in (learner.critic, learner.target_critic):
        norms = [m for m in net.modules() if isinstance(m, torch.nn.LayerNorm)]
        assert [n.normalized_shape for n in norms] == [(64,), (64,)]
        assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in net.modules())
        hidden = [m for m in net.body if isinstance(m, torch.nn.Linear)][:-1]
        assert all(m.bias is None for m in hidden)  # the LayerNorm's shift replaces it
    assert not any(isinstance(m, torch.nn.LayerNorm) for m in learner.actor.modules())
    replay = bandit_replay(4096, seed=0)
    batch = replay.sample(16)
    learner.critic.train()
    one = learner.q_value(learner.critic, batch.latent[:1], batch.state[:1], batch.action[:1])
    many = learner.q_value(learner.critic, batch.latent, batch.state, batch.action)
    torch.testing.assert_close(one, many[:1])  # per sample, in train mode too
    for _ in range(cfg.steps):
        learner.sgd_step(replay.sample(cfg.batch_size))
    rng = np.random.default_rng(123)
    latent = rng.uniform(-1, 1, (512, 3)).astype(np.float32)
    state = rng.uniform(0, 1, (512, 1)).astype(np.float32)
    action = learner.act(torch.from_numpy(latent), torch.from_numpy(state)).numpy()
    assert np.abs(action - optimal_action(latent)).mean() < 0.1
    batches = [replay.sample(32) for _ in range(3)]
    learner.save(tmp_path / "ckpt")
    resumed = load_learner(tmp_path / "ckpt")
    assert resumed.config.critic_layer_norm
    assert [resumed.sgd_step(b) for b in batches] == [learner.sgd_step(b) for b in batches]
