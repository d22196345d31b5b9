"""SRL fixtures: short training runs on the real tiny dataset, trained once per session."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import pytest

from graspsrl.srl import SRLConfig, TrainResult, srl_config, train

# A fast schedule for tests: 16 steps of 4 samples at lr 1e-2 from RAM.
FAST = {
    "steps": 16,
    "batch_size": 4,
    "lr": 1e-2,
    "log_every": 4,
    "eval_every": 16,
    "checkpoint_every": 16,
    "val_batches": 1,
    "grid_samples": 2,
    "in_memory": True,
    "device": "cpu",
}


# Plain FM regresses the encoder's own (stop-gradient) output: scale-free and drifting,
# it diverges at lr 1e-2 (see graspsrl.srl.models), so it is checked at the tiny preset's
# lr 1e-3. Every other model trains at 1e-2 here.
FAST_LR = {"fm": 1e-3}


def fast_config(model: str, **overrides: object) -> SRLConfig:
    values = {**FAST, "lr": FAST_LR.get(model, FAST["lr"]), **overrides}
    return dataclasses.replace(srl_config("tiny"), model=model, **values)


@pytest.fixture(scope="session")
def srl_run(
    tiny_dataset: str, tmp_path_factory: pytest.TempPathFactory
) -> Callable[[str], TrainResult]:
    """``srl_run(model)`` -> the TrainResult of a FAST run of ``model`` at L3 (cached)."""
    cache: dict[str, TrainResult] = {}
    root = tmp_path_factory.mktemp("srl_runs")

    def get(model: str) -> TrainResult:
        if model not in cache:
            cache[model] = train(fast_config(model), tiny_dataset, Path(root) / model)
        return cache[model]

    return get
