"""What more than one stage uses, below every stage (imports none of them).

- :mod:`~graspsrl.core.pool`: the worker function's backends (spawn processes, inline,
  Ray actors: :mod:`~graspsrl.core.ray_backend`);
- :mod:`~graspsrl.core.files`: atomic JSON/text writes, directory swaps, metrics-log trimming;
- :mod:`~graspsrl.core.checkpoint`: safetensors with optimizer state in one key scheme;
- :mod:`~graspsrl.core.device`: the ``auto``/``cpu``/``cuda`` rule;
- :mod:`~graspsrl.core.levels`: the level names L0–L3;
- :mod:`~graspsrl.core.stats`: the Wilson interval of success rates.

Layers, bottom up: ``core`` (with :mod:`graspsrl.config`, :mod:`graspsrl.errors`,
:mod:`graspsrl.versions`) → ``datasets`` → ``collect``, ``srl`` → ``rl`` → ``pipeline``,
``cli`` (``tests/test_layers.py`` checks it).
"""

from __future__ import annotations

from graspsrl.core.levels import LEVELS

__all__ = ["LEVELS"]
