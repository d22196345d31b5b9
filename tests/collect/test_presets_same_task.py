"""Every preset is the same task: the physics never depends on the preset's render size or
renderer, so the same 10 bins give the same outcome, bin by bin, in ``tiny``, ``cpu`` and
``paper``, for the paper's script and for the expert. (8 objects a bin instead of v2's 35
keeps the test to a minute: the claim is about the physics, which the density does not touch.)"""

from __future__ import annotations

import dataclasses

from graspsrl.collect import world_config
from graspsrl.collect.rollout import play_bins

RENDER_FIELDS = {"width", "height", "renderer"}


def test_presets_differ_only_in_rendering():
    worlds = {name: dataclasses.asdict(world_config(name)) for name in ("tiny", "cpu", "paper")}
    for name, fields in worlds.items():
        differ = {k for k, v in fields.items() if v != worlds["paper"][k]}
        assert differ <= RENDER_FIELDS, (name, differ)


def test_same_ten_bins_same_outcomes_in_every_preset():
    outcomes = {}
    for preset in ("tiny", "cpu", "paper"):
        cfg = dataclasses.replace(world_config(preset), split="test", num_objects=8)
        outcomes[preset] = {
            policy: [
                (r["outcome"], r["length"], r["target"])
                for r in play_bins(cfg, policy, bins=10, seed=11)
            ]  # fmt: skip
            for policy in ("scripted", "expert")
        }
    assert outcomes["tiny"] == outcomes["cpu"] == outcomes["paper"]
    # The bins are not all alike: the comparison has something to compare.
    assert len({o for o, _, _ in outcomes["tiny"]["scripted"]}) >= 2
