"""Online RL on SRL encoders: D4PG and DDPG, K robots, one replay, the paper's variants.

Three subpackages by role, Acme's way (drawn in ``docs/architecture.md``):

- :mod:`graspsrl.rl.agent` — the parts, each usable and tested alone: networks, the
  categorical projection, the D4PG/DDPG learners (:mod:`~graspsrl.rl.agent.learning`) and
  the conv-training one (:mod:`~graspsrl.rl.agent.pixel`), replays, the adder, acting
  (policy, noise, scripted-policy schedule, the episode loop), the encoders' observers, and
  :mod:`~graspsrl.rl.agent.variants`: one builder per variant (frozen, interleaved, pure)
  that makes the learner, replay, policy and observer.
- :mod:`graspsrl.rl.loop` — training: the driver (:func:`train`), the learner loop, the
  robots (the worker function a backend runs), the run directory and the prefill.
- :mod:`graspsrl.rl.use` — using a trained run: :func:`evaluate`, :func:`load_policy`,
  :func:`plot_runs`, diagnostics, the gymnasium wrappers, grasp behaviour. It never
  imports the loop.

:class:`RLRun` (:mod:`graspsrl.rl.run`) is the whole run, exactly what ``config.json``
stores; :class:`RLConfig` (:mod:`graspsrl.rl.config`) is its algorithm's part. The loop
and the use of a run load lazily: ``import graspsrl.rl`` stays light.
"""

from __future__ import annotations

from typing import Any

from graspsrl.rl.agent.acting import ActorPolicy, perturb, scripted_probability, use_scripted
from graspsrl.rl.agent.distributional import project_distribution
from graspsrl.rl.agent.learning import (
    LEARNERS,
    ActorCriticLearner,
    D4PGLearner,
    DDPGLearner,
    load_learner,
    make_learner,
)
from graspsrl.rl.agent.networks import Actor, Critic, DistributionalCritic
from graspsrl.rl.agent.replay import Batch, ImageBatch, ImageReplay, Replay, RingReplay
from graspsrl.rl.config import ALGOS, VARIANTS, RLConfig, return_bounds, rl_config
from graspsrl.rl.run import (
    Backend,
    EncoderDesc,
    EncoderSpec,
    Prefill,
    RLRun,
    new_run,
    read_run,
    write_run,
)

__all__ = [
    "ALGOS",
    "LEARNERS",
    "VARIANTS",
    "Actor",
    "ActorCriticLearner",
    "ActorPolicy",
    "Backend",
    "Batch",
    "Critic",
    "D4PGLearner",
    "DDPGLearner",
    "DistributionalCritic",
    "EncoderDesc",
    "EncoderSpec",
    "EvalResult",
    "ImageBatch",
    "ImageReplay",
    "LoadedPolicy",
    "PixelLearner",
    "PixelPolicy",
    "Prefill",
    "RLConfig",
    "RLRun",
    "RLTrainResult",
    "Replay",
    "RingReplay",
    "TrainProgress",
    "evaluate",
    "load_learner",
    "load_pixel_learner",
    "load_policy",
    "make_learner",
    "make_pixel_learner",
    "new_run",
    "perturb",
    "plot_runs",
    "project_distribution",
    "read_run",
    "return_bounds",
    "rl_config",
    "scripted_probability",
    "train",
    "use_scripted",
    "write_run",
]

_LAZY = {
    "train": "graspsrl.rl.loop.driver",
    "RLTrainResult": "graspsrl.rl.loop.driver",
    "TrainProgress": "graspsrl.rl.loop.learner_loop",
    "evaluate": "graspsrl.rl.use.evaluate",
    "EvalResult": "graspsrl.rl.use.evaluate",
    "plot_runs": "graspsrl.rl.use.plot",
    "load_policy": "graspsrl.rl.use.policy",
    "LoadedPolicy": "graspsrl.rl.use.policy",
    "PixelLearner": "graspsrl.rl.agent.pixel",
    "PixelPolicy": "graspsrl.rl.agent.pixel",
    "load_pixel_learner": "graspsrl.rl.agent.pixel",
    "make_pixel_learner": "graspsrl.rl.agent.pixel",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'graspsrl.rl' has no attribute {name!r}")
