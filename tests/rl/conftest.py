"""RL fixtures: a frozen encoder from a short SRL run on the real tiny dataset."""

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
