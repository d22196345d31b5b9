"""graspsrl: learn to grasp a chosen object in clutter from disentangled camera images.

Importing the package registers the gymnasium environment ``graspsrl/ClutterGrasp-v0``
(the entry point is imported lazily, so ``import graspsrl`` stays cheap). It is the paper's
world by default; ``gymnasium.make(ENV_ID, preset="tiny")`` gives the same task at 128², and
``config=WorldConfig(...)`` any world.
"""

from __future__ import annotations

__version__ = "0.1.0"

ENV_ID = "graspsrl/ClutterGrasp-v0"


WRAPPED_ENV_IDS = {
    "graspsrl/ClutterGraspLevel-v0": ("graspsrl.rl.use.wrappers:make_level_env", {}),
    "graspsrl/ClutterGraspL3-v0": ("graspsrl.rl.use.wrappers:make_level_env", {"level": "L3"}),
    "graspsrl/ClutterGraspLatent-v0": ("graspsrl.rl.use.wrappers:make_latent_env", {}),
    "graspsrl/ClutterGraspTruth-v0": ("graspsrl.rl.use.wrappers:make_truth_env", {}),
}
"""The observation wrappers of :mod:`graspsrl.rl.use.wrappers` as env ids (entry point, kwargs)."""


def _register_env() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="graspsrl.collect.env:ClutterGraspEnv")
    for env_id, (entry_point, kwargs) in WRAPPED_ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, kwargs=kwargs)


_register_env()
