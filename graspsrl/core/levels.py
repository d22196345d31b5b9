"""The disentanglement levels' names (the paper's L0–L3), one definition for every stage."""

from __future__ import annotations

LEVELS = ("L0", "L1", "L2", "L3")
"""L0 raw RGB, L1 + target mask, L2 + gripper mask, L3 + per-object masks (see
:mod:`graspsrl.datasets.disentangle` for what each level's channels hold)."""
