"""graspsrl: learn to grasp a chosen object in clutter from disentangled camera images.

Importing the package registers the gymnasium environment ``graspsrl/ClutterGrasp-v0``
(the entry point is imported lazily, so ``import graspsrl`` stays cheap). It is the paper's
world by default; ``gymnasium.make(ENV_ID, preset="tiny")`` gives the same task at 128², and
``config=WorldConfig(...)`` any world.
"""

from __future__ import annotations

__version__ = "0.1.0"

ENV_ID = "graspsrl/ClutterGrasp-v0"


def _register_env() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="graspsrl.collect.env:ClutterGraspEnv")


_register_env()
