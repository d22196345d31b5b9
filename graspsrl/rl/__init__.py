"""Online RL on SRL encoders: D4PG and DDPG learners, replays, acting, the paper's variants.

Each part stands alone (and is tested alone): :mod:`~graspsrl.rl.networks` (actor and
critics), :mod:`~graspsrl.rl.distributional` (the categorical projection),
:mod:`~graspsrl.rl.learning` (one SGD step, targets, checkpoints),
:mod:`~graspsrl.rl.replay` (ring buffers of latent or image transitions),
:mod:`~graspsrl.rl.acting` (actor policy, noise, scripted-policy schedule) and
:mod:`~graspsrl.rl.pixel_variants` (``--variant interleaved|pure``: the conv trained online with
the RL losses, plus L_SRL when interleaved; lazy, it imports the SRL stage). The loop wires
them along Acme's seams: :mod:`~graspsrl.rl.actors` (one robot's worker function),
:mod:`~graspsrl.rl.adder` (episode → replay), :mod:`~graspsrl.rl.learner_loop` (updates,
logs, checkpoints), :mod:`~graspsrl.rl.driver` (:func:`train`: K robots, one replay, one
learner, the paper's evaluation protocol; re-exported by :mod:`graspsrl.rl.train`),
:func:`evaluate` (test objects) and :func:`plot_runs` (success curves). Those three import
the pybullet world, so they load lazily: ``import graspsrl.rl`` stays light.
"""

from __future__ import annotations

from typing import Any

from graspsrl.rl.acting import ActorPolicy, perturb, scripted_probability, use_scripted
from graspsrl.rl.config import ALGOS, VARIANTS, RLConfig, return_bounds, rl_config
from graspsrl.rl.distributional import project_distribution
from graspsrl.rl.learning import (
    LEARNERS,
    ActorCriticLearner,
    D4PGLearner,
    DDPGLearner,
    load_learner,
    make_learner,
)
from graspsrl.rl.networks import Actor, Critic, DistributionalCritic
from graspsrl.rl.replay import Batch, ImageBatch, ImageReplay, Replay, RingReplay

__all__ = [
    "ALGOS",
    "EvalResult",
    "TrainResult",
    "LEARNERS",
    "VARIANTS",
    "Actor",
    "ActorCriticLearner",
    "ActorPolicy",
    "Batch",
    "Critic",
    "D4PGLearner",
    "DDPGLearner",
    "DistributionalCritic",
    "EncoderSpec",
    "ImageBatch",
    "ImageReplay",
    "PixelLearner",
    "PixelPolicy",
    "RingReplay",
    "RLConfig",
    "Replay",
    "load_learner",
    "load_pixel_learner",
    "make_pixel_learner",
    "evaluate",
    "make_learner",
    "perturb",
    "plot_runs",
    "project_distribution",
    "return_bounds",
    "rl_config",
    "scripted_probability",
    "train",
    "use_scripted",
]

_LAZY = {
    "train": "graspsrl.rl.train",
    "TrainResult": "graspsrl.rl.train",
    "evaluate": "graspsrl.rl.evaluate",
    "EvalResult": "graspsrl.rl.evaluate",
    "plot_runs": "graspsrl.rl.plot",
    "EncoderSpec": "graspsrl.rl.pixel_variants",
    "load_policy": "graspsrl.rl.policy",
    "LoadedPolicy": "graspsrl.rl.policy",
    "PixelLearner": "graspsrl.rl.pixel_variants",
    "PixelPolicy": "graspsrl.rl.pixel_variants",
    "load_pixel_learner": "graspsrl.rl.pixel_variants",
    "make_pixel_learner": "graspsrl.rl.pixel_variants",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'graspsrl.rl' has no attribute {name!r}")
