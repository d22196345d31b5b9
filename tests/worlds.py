"""The light world: the tiny preset's world with 5 objects a bin instead of v2's 35.

A bin's reset is most of an episode's cost (about 1.5 s with 35 objects, 0.25 s with 5), so
the tests whose point is a run, a store, a loop or a resume, not how full the bin is, play
this world. One definition, in each form a test hands a world over.
"""

from __future__ import annotations

import dataclasses

from graspsrl.collect import WorldConfig, world_config

LIGHT_OBJECTS = 5
"""Objects a bin in the light world."""

LIGHT_SECTION = {"num_objects": LIGHT_OBJECTS}
"""The light world as a world section over the tiny preset (an experiment scale's
``dataset: {world: ...}``, a ``--world`` file's content)."""

LIGHT_SET = ("--set", f"world.num_objects={LIGHT_OBJECTS}")
"""The light world as options of the commands that take ``--set world.FIELD=VALUE`` over
the tiny preset (``collect``, ``rollout``, ``rl train``)."""


def light_world(base: WorldConfig | None = None) -> WorldConfig:
    """``base`` (the tiny preset's world) with :data:`LIGHT_OBJECTS` objects a bin."""
    return dataclasses.replace(base or world_config("tiny"), **LIGHT_SECTION)
