"""``graspsrl.rl.train.train``: the RL stage's entry point, kept where callers import it.

The stage is split along Acme's seams (see :mod:`graspsrl.rl.driver`):
:mod:`~graspsrl.rl.actors` (robots), :mod:`~graspsrl.rl.adder` (episode → replay),
:mod:`~graspsrl.rl.learner_loop` (updates, logs, checkpoints), :mod:`~graspsrl.rl.driver`
(wires them) and :mod:`~graspsrl.rl.run_dir` (the run directory and its checkpoint).
This module re-exports their public names.
"""

from __future__ import annotations

from graspsrl.rl.driver import BACKENDS, TrainResult, train
from graspsrl.rl.learner_loop import TrainProgress
from graspsrl.rl.run_dir import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    METRICS_FILE,
    REPLAY_DIR,
    REPLAY_FILE,
    RUN_FORMAT,
    STATE_FILE,
    describe_encoder,
    read_run_config,
)

__all__ = [
    "BACKENDS",
    "CHECKPOINT_DIR",
    "CONFIG_FILE",
    "METRICS_FILE",
    "REPLAY_DIR",
    "REPLAY_FILE",
    "RUN_FORMAT",
    "STATE_FILE",
    "TrainProgress",
    "TrainResult",
    "describe_encoder",
    "read_run_config",
    "train",
]
