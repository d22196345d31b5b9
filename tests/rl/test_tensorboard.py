"""TensorBoard event files beside metrics.jsonl, read back with tensorboard's own reader."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from graspsrl.core.tblog import TENSORBOARD_DIR, MetricsLog
from graspsrl.errors import ConfigError
from graspsrl.rl import Backend, new_run, rl_config, train
from tests.worlds import light_world


def _events(run: Path) -> EventAccumulator:
    acc = EventAccumulator(str(run / TENSORBOARD_DIR), size_guidance={"images": 0})
    acc.Reload()
    return acc


def test_rl_train_writes_losses_q_rates_and_eval_intervals(tmp_path: Path) -> None:
    cfg = dataclasses.replace(
        rl_config("tiny"), robots=1, steps=20, warmup=16, log_every=5, eval_every_attempts=2,
        eval_trials=1, checkpoint_every=10,
    )  # fmt: skip
    out = tmp_path / "run"
    train(new_run(cfg, "truth", world=light_world(), backend=Backend("inline")), out)
    tags = set(_events(out).Tags()["scalars"])
    for tag in (
        "learner/critic_loss",
        "learner/actor_loss",
        "learner/q",
        "learner/updates_per_s",
        "learner/time_split/update",
        "eval/success_rate",
        "eval/success_ci95_high",
    ):
        assert tag in tags, tag  # fmt: skip
    losses = _events(out).Scalars("learner/critic_loss")
    assert [e.step for e in losses] == [5, 10, 15, 20]


def test_srl_train_writes_losses_and_reconstruction_grids(tiny_dataset: str, tmp_path: Path):
    from graspsrl.srl import srl_config
    from graspsrl.srl import train as srl_train

    cfg = dataclasses.replace(
        srl_config("tiny"), model="ae", level="L0", steps=4, batch_size=2, log_every=2,
        eval_every=4, checkpoint_every=4, val_batches=1, grid_samples=1, device="cpu",
    )  # fmt: skip
    out = tmp_path / "srl"
    srl_train(cfg, tiny_dataset, out)
    acc = _events(out)
    assert "train/loss" in acc.Tags()["scalars"] and "val/loss" in acc.Tags()["scalars"]
    assert "val/reconstruction" in acc.Tags()["images"]
    assert [e.step for e in acc.Scalars("train/loss")] == [2, 4]


def test_log_none_writes_no_event_files(tmp_path: Path) -> None:
    log = MetricsLog(tmp_path, "none")
    log.row({"step": 1, "loss": 1.0}, prefix="train")
    log.close()
    assert not (tmp_path / TENSORBOARD_DIR).exists()
    with pytest.raises(ConfigError, match="unknown log"):
        MetricsLog(tmp_path, "wandb")
