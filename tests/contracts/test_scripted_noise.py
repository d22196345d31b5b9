"""π_scripted's Gaussian noise: zero mean around the clean plan, σ = 0.05, estimated.

"Gaussian noise is added to both π_scripted and π_actor with zero mean and a standard
deviation of 0.05." The estimates use the action dimensions whose clean value is far
from the clip at ±1 (x, y; and the yaw and heights where they are interior), so the
clip does not bias them. With n draws the standard error of the std estimate is
σ/√(2n); the tolerances are more than 5 standard errors and far below 0.01.
"""

from __future__ import annotations

import numpy as np

from graspsrl.collect.scripted import ScriptedPolicy
from graspsrl.collect.world import FLOOR_Z, WORKSPACE

SIGMA = 0.05
TARGET = np.array([0.60, -0.08, 0.05, 0, 0, 0, 1], np.float32)
START = np.array([0.52, 0.0, FLOOR_Z + WORKSPACE.z_high, 0.0], np.float32)
OBS = {"state": np.array([1.0, WORKSPACE.z_high], np.float32)}


def info(step: int) -> dict:
    return {"step": step, "target_pose": TARGET, "gripper_pose": START}


def test_xy_noise_over_many_seeds_is_zero_mean_sigma_005() -> None:
    """Same observation, 3000 seeds × 7 steps: (x, y) scatter around the target's (x, y)."""
    clean_xy = WORKSPACE.to_action(TARGET[:3].astype(np.float64), 0.0)[:2]
    assert np.all(np.abs(clean_xy) < 0.8)  # interior: the clip at ±1 is > 4σ away
    xy = np.concatenate(
        [
            np.stack([p.act(OBS, info(t))[:2] for t in range(7)])
            for p in (ScriptedPolicy(seed=s) for s in range(3000))
        ]
    )  # (21000, 2)
    noise = xy - clean_xy
    n = noise.size
    assert abs(noise.mean()) < 5 * SIGMA / np.sqrt(n)
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=0.0015)
    np.testing.assert_allclose(noise.std(axis=0), SIGMA, atol=0.0015)
    assert abs(noise.std() - SIGMA) < 0.001


def test_noise_at_one_step_is_zero_mean_around_the_plan() -> None:
    """One episode's plan, 20000 draws at step 1: mean = the plan, std = 0.05 per dim."""
    policy = ScriptedPolicy(seed=0)
    policy.act(OBS, info(0))  # makes the episode's plan
    plan = policy._plan[1].copy()  # noiseless action of step 1
    draws = np.stack([policy.act(OBS, info(1)) for _ in range(20000)])
    interior = np.abs(plan) < 0.8  # x, y, yaw and an intermediate height (not the ±1 commands)
    assert interior.sum() >= 3
    np.testing.assert_allclose(draws.mean(axis=0)[interior], plan[interior], atol=0.002)
    np.testing.assert_allclose(draws.std(axis=0)[interior], SIGMA, atol=0.0015)
    # the ±1 commands are clipped: half the draws sit exactly on the bound
    commands = np.abs(plan) == 1.0
    assert commands.sum() >= 2
    on_bound = np.abs(draws[:, commands]) == 1.0
    np.testing.assert_allclose(on_bound.mean(axis=0), 0.5, atol=0.02)
