"""RL fixtures: a frozen encoder from a short SRL run on the real tiny dataset; a prefill
dataset collected in the light world."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def encoder_run(tiny_dataset: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An fm_ae SRL run at L3 (16 steps: the encoder is poor, the plumbing is real)."""
    from graspsrl.srl import srl_config, train

    cfg = dataclasses.replace(
        srl_config("tiny"),
        model="fm_ae",
        level="L3",
        steps=16,
        batch_size=4,
        lr=1e-2,
        log_every=4,
        eval_every=16,
        checkpoint_every=16,
        val_batches=1,
        grid_samples=2,
        in_memory=True,
        device="cpu",
    )
    out = tmp_path_factory.mktemp("rl_encoder") / "srl"
    train(cfg, tiny_dataset, out)
    return out


@pytest.fixture(scope="session")
def light_dataset(tmp_path_factory: pytest.TempPathFactory) -> str:
    """Path of a real tiny dataset collected in the light world (:mod:`tests.worlds`): 8
    scripted episodes, one shard (collected in this process), no levels. The prefill of the
    truth runs that play that world: a prefill must match its run's world, and the shared
    ``tiny_dataset`` is v2's 35 objects a bin."""
    from graspsrl.collect.collector import collect, collect_config
    from tests.worlds import light_world

    path = tmp_path_factory.mktemp("light") / "data"
    cfg = collect_config("tiny")
    world = light_world(cfg.world)
    collect(dataclasses.replace(cfg, world=world, workers=1, backend="inline"), path)
    return str(path)
