"""The variants that train the conv: image replay, pixel learners, robots, CLI, resume."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from graspsrl.cli.main import main
from graspsrl.collect import world_config
from graspsrl.errors import ArtifactError, ConfigError
from graspsrl.rl import (
    EncoderDesc,
    EncoderSpec,
    ImageBatch,
    ImageReplay,
    Replay,
    RLConfig,
    RLRun,
    load_learner,
    new_run,
    rl_config,
    train,
)
from graspsrl.rl.agent.encoders import Timings
from graspsrl.rl.agent.learning import PIXEL_FORMAT
from graspsrl.rl.agent.pixel import (
    PixelLearner,
    PixelPolicy,
    load_pixel_learner,
    make_pixel_learner,
)
from graspsrl.rl.agent.variants import BUILDERS
from graspsrl.rl.run import CHECKPOINT_DIR, METRICS_FILE, REPLAY_DIR, STATE_FILE, encoder_spec
from tests.worlds import LIGHT_SET, light_world

C = 3  # L0/L1 images keep the synthetic unit tests cheap; the end-to-end runs use L3


def image_transitions(start: int, n: int, channels: int = C) -> dict[str, np.ndarray]:
    """N transitions whose images are filled with their insertion index i (mod 100)."""
    i = np.arange(start, start + n)
    pixels = (i % 100).astype(np.uint8)[:, None, None, None]
    image = np.broadcast_to(pixels, (n, channels, 128, 128))
    return {
        "obs": np.ascontiguousarray(image),
        "state": np.stack([i, -i], axis=1).astype(np.float32),
        "action": np.repeat((i / 1000)[:, None], 6, axis=1).astype(np.float32),
        "reward": i.astype(np.float32),
        "discount": (i % 2 == 0).astype(np.float32),
        "next_obs": np.ascontiguousarray(image + 100),
        "next_state": np.stack([i + 0.5, -i], axis=1).astype(np.float32),
    }


def random_batch(n: int = 4, seed: int = 0) -> ImageBatch:
    """A fixed batch of random blocky images (8×8 blocks of 16² pixels) and the rest."""
    rng = np.random.default_rng(seed)

    def images() -> np.ndarray:
        blocks = rng.integers(0, 256, (n, C, 8, 8), dtype=np.uint8)
        return np.repeat(np.repeat(blocks, 16, axis=2), 16, axis=3)  # (n, C, 128, 128)

    replay = ImageReplay(n, channels=C, seed=seed)
    obs, nxt = images(), images()
    replay.add(
        obs,
        rng.uniform(0, 1, (n, 2)),
        rng.uniform(-1, 1, (n, 6)),
        np.full(n, -0.05),
        np.ones(n),
        nxt,
        rng.uniform(0, 1, (n, 2)),
    )
    return replay.sample(n)


def pixel_config(variant: str, **changes: Any) -> RLConfig:
    base = dataclasses.replace(rl_config("tiny"), variant=variant, batch_size=4)
    return dataclasses.replace(base, **changes)


def params(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.named_parameters()}


def max_change(before: dict[str, torch.Tensor], module: torch.nn.Module) -> float:
    return max(float((p.detach() - before[k]).abs().max()) for k, p in module.named_parameters())


# -- the image replay ----------------------------------------------------------------------


def test_image_replay_keeps_rows_aligned_and_round_trips(tmp_path: Path) -> None:
    replay = ImageReplay(6, channels=C, warmup=2, seed=1)
    assert replay.nbytes_per_transition == C * 128 * 128 * 2 + 12 * 4
    replay.add(**image_transitions(0, 9))  # wrapped: rows hold 6, 7, 8, 3, 4, 5
    batch = replay.sample(64)
    assert batch.obs.dtype == torch.uint8 and batch.obs.shape == (64, C, 128, 128)
    i = batch.reward.long()  # (64,)
    assert sorted(set(i.tolist())) == [3, 4, 5, 6, 7, 8]
    assert torch.equal(batch.obs[:, :, 5, 7].long(), i[:, None].expand(-1, C))
    assert torch.equal(batch.next_obs[:, 0, 0, 0].long(), i + 100)
    torch.testing.assert_close(batch.state, torch.stack([i, -i], dim=1).float())

    replay.save(tmp_path / "images.safetensors")
    loaded = ImageReplay.load(tmp_path / "images.safetensors")
    assert (len(loaded), loaded.capacity, loaded.warmup, loaded.inserted) == (6, 6, 2, 9)
    assert loaded.channels == C
    for x, y in zip(replay.sample(16), loaded.sample(16), strict=True):
        assert x.dtype == y.dtype and torch.equal(x, y)
    replay.add(**image_transitions(9, 2))
    loaded.add(**image_transitions(9, 2))  # the cursor came back: the same rows are replaced
    for x, y in zip(replay.sample(32), loaded.sample(32), strict=True):
        assert torch.equal(x, y)


def test_image_replay_refuses_bad_input(tmp_path: Path) -> None:
    replay = ImageReplay(4, channels=C)
    bad = image_transitions(0, 2)
    bad["obs"] = bad["obs"].astype(np.float32)
    with pytest.raises(ValueError, match="obs must be uint8"):
        replay.add(**bad)
    with pytest.raises(ValueError, match="obs must have shape"):
        replay.add(**image_transitions(0, 2, channels=12))
    latent_keys = {"latent": np.zeros(4), "next_latent": np.zeros(4)}
    with pytest.raises(ValueError, match="fields"):
        replay.extend(latent_keys)
    latent = Replay(4, latent_dim=4)
    latent.add(np.zeros(4), np.zeros(2), np.zeros(6), 0.0, 1.0, np.zeros(4), np.zeros(2))
    latent.save(tmp_path / "latent.safetensors")
    with pytest.raises(ArtifactError, match="not an image replay"):
        ImageReplay.load(tmp_path / "latent.safetensors")


def test_variant_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="init_from_encoder applies to variant 'interleaved'"):
        pixel_config("pure", init_from_encoder=True)
    with pytest.raises(ConfigError, match="must not exceed image_replay_capacity"):
        pixel_config("pure", image_replay_capacity=32, warmup=64)
    with pytest.raises(ConfigError, match="unknown encoder_network 'huge'"):
        pixel_config("pure", encoder_network="huge")
    with pytest.raises(ConfigError, match="srl_weight_actor"):
        pixel_config("interleaved", srl_weight_actor=-1.0)
    with pytest.raises(ConfigError, match="does not fit SRL model"):
        PixelLearner(pixel_config("pure"), EncoderSpec("tiny", C, "fm_ae"))
    with pytest.raises(ConfigError, match="needs --encoder"):
        encoder_spec(pixel_config("interleaved"), None)
    assert encoder_spec(pixel_config("pure", encoder_network="cpu", level="L2"), None) == (
        EncoderSpec("cpu", 6)
    )


# -- the pixel learners --------------------------------------------------------------------


def test_interleaved_srl_loss_falls_and_trains_the_shared_conv() -> None:
    """FM+AE+D4PG on a fixed batch: L_SRL is in the update, falls, and moves φ and ψ."""
    learner = PixelLearner(pixel_config("interleaved"), EncoderSpec("tiny", C, "fm_ae"))
    assert learner.srl is not None and learner.encoder is learner.srl.encoder
    # φ and the SRL heads ψ sit in both optimisers (the paper's two losses, Eq. 10).
    n_shared = len(list(learner.srl.parameters()))
    assert [len(g["params"]) for g in learner.rl.critic_opt.param_groups][1] == n_shared
    assert [len(g["params"]) for g in learner.rl.actor_opt.param_groups][1] == n_shared
    encoder, decoder = params(learner.encoder), params(learner.srl.decoder)  # type: ignore[arg-type]
    target = params(learner.target_encoder)
    batch = random_batch()
    rows = [learner.sgd_step(batch) for _ in range(12)]
    assert {"srl_loss", "srl_fm", "srl_recon", "critic_loss", "actor_loss"} <= set(rows[0])
    assert all(np.isfinite(list(r.values())).all() for r in rows)
    srl = [r["srl_loss"] for r in rows]
    assert srl[-1] < 0.8 * srl[0], f"L_SRL {srl[0]:.0f} -> {srl[-1]:.0f}"
    assert max_change(encoder, learner.encoder) > 1e-3
    assert max_change(decoder, learner.srl.decoder) > 1e-3  # type: ignore[arg-type]
    # φ' trails φ by τ per update: it moved, by less than φ did.
    assert 0 < max_change(target, learner.target_encoder) < max_change(encoder, learner.encoder)
    assert learner.steps == 12

    # w_a = w_c = 0: no L_SRL in the update, the decoder gets no gradient at all.
    plain = PixelLearner(
        pixel_config("interleaved", srl_weight_actor=0.0, srl_weight_critic=0.0),
        EncoderSpec("tiny", C, "fm_ae"),
    )
    assert plain.srl is not None
    decoder = params(plain.srl.decoder)  # type: ignore[arg-type]
    encoder = params(plain.encoder)
    metrics = plain.sgd_step(batch)
    assert "srl_loss" not in metrics
    assert max_change(decoder, plain.srl.decoder) == 0.0  # type: ignore[arg-type]
    assert max_change(encoder, plain.encoder) > 0.0  # the RL losses alone still train φ


@pytest.mark.parametrize("actor_trains_encoder", [True, False])
def test_pure_conv_is_trained_by_the_losses_the_config_names(actor_trains_encoder: bool) -> None:
    # A vanishing critic learning rate isolates the actor step's effect on φ.
    cfg = pixel_config("pure", lr_critic=1e-30, actor_trains_encoder=actor_trains_encoder)
    learner = PixelLearner(cfg, EncoderSpec("tiny", C))
    assert learner.srl is None
    assert len(learner.rl.actor_opt.param_groups) == (2 if actor_trains_encoder else 1)
    encoder = params(learner.encoder)
    metrics = learner.sgd_step(random_batch())
    assert set(metrics) == {"critic_loss", "actor_loss", "q", "target_q"}
    moved = max_change(encoder, learner.encoder)
    if actor_trains_encoder:
        assert moved > 1e-6  # Adam's first step moves each parameter by ~lr_actor = 1e-4
    else:
        assert moved < 1e-20


def test_checkpoint_round_trip_resumes_exactly(tmp_path: Path) -> None:
    # β-VAE: the SRL loss draws posterior samples, so the generator's state must come back.
    cfg = pixel_config("interleaved", actor_trains_encoder=False, algo="ddpg")
    spec = EncoderSpec("tiny", C, "beta_vae", beta=0.1)
    batches = [random_batch(seed=s) for s in range(3)]
    learner = PixelLearner(cfg, spec)
    for b in batches[:2]:
        learner.sgd_step(b)
    learner.save(tmp_path / "ckpt")
    meta = json.loads((tmp_path / "ckpt" / "learner.json").read_text())
    assert meta["format"] == PIXEL_FORMAT and meta["variant"] == "interleaved"
    assert meta["spec"]["srl_model"] == "beta_vae" and meta["steps"] == 2
    resumed = load_pixel_learner(tmp_path / "ckpt")
    assert resumed.steps == 2 and resumed.config == cfg and resumed.spec == spec
    assert resumed.sgd_step(batches[2]) == learner.sgd_step(batches[2])

    with pytest.raises(ArtifactError, match="load_pixel_learner"):
        load_learner(tmp_path / "ckpt")
    other = PixelLearner(cfg, EncoderSpec("cpu", C, "beta_vae"))
    with pytest.raises(ArtifactError, match="differs"):
        other.restore(tmp_path / "ckpt")


def test_robot_policy_acts_like_the_learner_after_a_refresh(tmp_path: Path) -> None:
    cfg = pixel_config("pure")
    spec = EncoderSpec("tiny", C)
    learner = PixelLearner(cfg, spec)
    for seed in range(2):
        learner.sgd_step(random_batch(seed=seed))
    policy = PixelPolicy(cfg, spec)
    policy.update(learner.get_policy_weights(), learner.steps)
    batch = random_batch(seed=5)
    expected = learner.act(batch.obs[:1], batch.state[:1])[0].numpy()  # (6,)
    image, state = batch.obs[0].numpy(), batch.state[0].numpy()
    np.testing.assert_allclose(policy.act(image, state, noise=False), expected, atol=1e-6)
    assert policy.learner_step == 2

    learner.save(tmp_path / "ckpt")
    run = RLRun(cfg, EncoderDesc(kind="none", level=cfg.level), world_config("tiny"), network=spec)
    loaded, observe, step = BUILDERS["pure"].trained(run, tmp_path / "ckpt", Timings())
    assert isinstance(loaded, PixelPolicy) and getattr(observe, "encoder", 0) is None
    assert step == 2
    np.testing.assert_allclose(loaded.act(image, state, noise=False), expected, atol=1e-6)


def test_load_policy_of_a_frozen_run_uses_the_srl_encoder(
    encoder_run: Path, tmp_path: Path
) -> None:
    from graspsrl.rl import ActorPolicy, make_learner
    from graspsrl.srl import LatentEncoder

    learner = make_learner(rl_config("tiny"))
    learner.save(tmp_path / "ckpt")
    world = world_config("tiny")
    run = RLRun(rl_config("tiny"), EncoderDesc(kind="srl", run=str(encoder_run)), world)
    policy, observe, step = BUILDERS["frozen"].trained(run, tmp_path / "ckpt", Timings())
    encoder = getattr(observe, "encoder", None)
    assert type(policy) is ActorPolicy and isinstance(encoder, LatentEncoder) and step == 0
    no_encoder = RLRun(rl_config("tiny"), EncoderDesc(kind="srl", run=None), world)
    with pytest.raises(ConfigError, match="names no encoder"):
        BUILDERS["frozen"].trained(no_encoder, tmp_path / "ckpt", Timings())


def test_init_from_encoder_starts_from_the_srl_run(encoder_run: Path) -> None:
    from graspsrl.srl import load_model

    spec = encoder_spec(pixel_config("interleaved"), encoder_run)
    assert spec == EncoderSpec("tiny", 12, "fm_ae", beta=0.1, alpha=0.1)
    srl, _, _ = load_model(encoder_run)
    warm = make_pixel_learner(
        pixel_config("interleaved", level="L3", init_from_encoder=True),
        spec,
        encoder_run=encoder_run,
    )
    cold = make_pixel_learner(pixel_config("interleaved", level="L3"), spec)
    assert warm.srl is not None and cold.srl is not None
    for name, value in srl.state_dict().items():
        assert torch.equal(warm.srl.state_dict()[name], value), name
    for name, value in warm.encoder.state_dict().items():
        assert torch.equal(warm.target_encoder.state_dict()[name], value), name
    weight = "rows.conv0.0.weight"
    assert not torch.equal(cold.encoder.state_dict()[weight], warm.encoder.state_dict()[weight])


# -- end to end: robots, replay, learner, checkpoints, resume --------------------------------


def learner_rows(run: Path) -> list[dict[str, Any]]:
    lines = (run / METRICS_FILE).read_text().splitlines()
    return [r for r in map(json.loads, lines) if r["event"] == "learner"]


def test_cli_trains_interleaved_then_resumes(encoder_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "itlv"
    config = tmp_path / "rl.json"
    overrides = {"warmup": 8, "batch_size": 4, "eval_every_attempts": 2, "eval_trials": 1}
    config.write_text(json.dumps({**overrides, "log_every": 1, "checkpoint_every": 2}))
    argv = ["rl", "train", "--encoder", str(encoder_run), "--level", "L3", "--out", str(run)]
    common = ["--variant", "interleaved", "--robots", "1", "--backend", "inline", *LIGHT_SET]
    main([*argv, *common, "--steps", "2", "--config", str(config)])

    saved = json.loads((run / "config.json").read_text())
    assert saved["rl"]["variant"] == "interleaved"
    assert saved["network"] == {
        "network": "tiny",
        "channels": 12,
        "srl_model": "fm_ae",
        "beta": 0.1,
        "alpha": 0.1,
        "coord_conv": False,
    }
    rows = learner_rows(run)
    assert [r["step"] for r in rows] == [1, 2]
    lines = (run / METRICS_FILE).read_text().splitlines()
    evals = [r for r in map(json.loads, lines) if r["event"] == "eval"]
    assert evals and all(r["trials"] == 1 for r in evals)  # the robot's conv+actor on test objects
    assert all(float(r["srl_loss"]) > 0 and np.isfinite(r["srl_recon"]) for r in rows)
    ckpt = run / CHECKPOINT_DIR
    replay = ImageReplay.load_any(ckpt / REPLAY_DIR)
    images = replay.arrays()["obs"]
    assert images.dtype == np.uint8 and images.shape[1:] == (12, 128, 128)
    assert len(replay) == replay.inserted >= 8 and int(images.max()) > 0  # real L3 levels
    first = load_pixel_learner(ckpt)
    assert first.steps == 2
    weights = {k: v.clone() for k, v in first.encoder.state_dict().items()}

    main([*argv, *common, "--steps", "4", "--resume"])
    state = json.loads((ckpt / STATE_FILE).read_text())
    assert state["step"] == 4 and state["generation"] == 1
    assert [r["step"] for r in learner_rows(run)] == [1, 2, 3, 4]
    resumed = load_pixel_learner(ckpt)
    reloaded = ImageReplay.load_any(ckpt / REPLAY_DIR)
    assert resumed.steps == 4 and reloaded.inserted >= replay.inserted
    conv = "rows.conv0.0.weight"
    assert not torch.equal(resumed.encoder.state_dict()[conv], weights[conv])  # φ kept training


def test_pure_trains_without_an_srl_run_with_robot_processes(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="needs --encoder RUN"):
        train(new_run(pixel_config("pure"), None, world=world_config("tiny")), tmp_path / "no")
    with pytest.raises(ConfigError, match="'frozen' needs --encoder"):
        train(new_run(rl_config("tiny"), None, world=world_config("tiny")), tmp_path / "no")
    cfg = pixel_config(
        "pure",
        level="L1",
        encoder_network="tiny",
        robots=1,
        steps=2,
        warmup=8,
        eval_trials=0,
        log_every=1,
        checkpoint_every=2,
    )
    result = train(new_run(cfg, None, world=light_world()), tmp_path / "pure")
    assert result.steps == 2 and result.transitions >= 8
    saved = json.loads((tmp_path / "pure" / "config.json").read_text())
    assert saved["encoder"]["run"] is None
    assert saved["network"]["srl_model"] is None and saved["network"]["channels"] == 3
    rows = learner_rows(tmp_path / "pure")
    assert [r["step"] for r in rows] == [1, 2] and "srl_loss" not in rows[0]
    learner = load_pixel_learner(tmp_path / "pure" / CHECKPOINT_DIR)
    assert learner.config.variant == "pure" and learner.srl is None
    replay = ImageReplay.load_any(tmp_path / "pure" / CHECKPOINT_DIR / REPLAY_DIR)
    assert replay.arrays()["obs"].shape[1:] == (3, 128, 128)
    # One terminal transition per episode the robot played.
    assert int((replay.arrays()["discount"] == 0).sum()) == result.episodes
