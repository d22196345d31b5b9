"""π_scripted's plan, as the paper describes it (Data collection paragraph):

"An (x, y) coordinate above the center of the target object is chosen, the open gripper is
lowered to table level in three random descent steps. The gripper is then closed and it
returns to the original height in three ascent steps." The noise-free script (σ = 0) is
checked step by step over many seeds: where it aims, how it descends and ascends, when it
closes and terminates, and that its random yaw spans the workspace's range.
"""

from __future__ import annotations

import numpy as np

from graspsrl.collect.scripted import EPISODE_STEPS, ScriptedPolicy
from graspsrl.collect.world import FLOOR_Z, WORKSPACE

TARGET = np.array([0.60, -0.08, 0.05, 0, 0, 0, 1], np.float32)
START = np.array([0.52, 0.0, FLOOR_Z + 0.6 * WORKSPACE.z_high, 0.0], np.float32)
OBS = {"state": np.array([1.0, 0.6 * WORKSPACE.z_high], np.float32)}


def plan(seed: int) -> np.ndarray:
    """The (7, 6) noise-free actions of one episode, read through ``act``."""
    policy = ScriptedPolicy(seed=seed, noise_std=0.0)
    steps = [
        policy.act(OBS, {"step": k, "target_pose": TARGET, "gripper_pose": START})
        for k in range(EPISODE_STEPS + 2)  # past the script: its last action again
    ]
    out = np.stack(steps)
    np.testing.assert_array_equal(out[EPISODE_STEPS:], out[[EPISODE_STEPS - 1] * 2])
    return out[:EPISODE_STEPS]


def test_the_script_descends_closes_ascends_and_terminates() -> None:
    start_z = float(WORKSPACE.to_action(START[:3].astype(np.float64), 0.0)[2])
    assert -0.9 < start_z < 0.9  # the start height is interior: the clips are not in play
    xy = WORKSPACE.to_action(TARGET[:3].astype(np.float64), 0.0)[:2]
    downs, ups, yaws = [], [], []
    for seed in range(300):
        p = plan(seed)
        assert p.shape == (7, 6) and p.dtype == np.float32
        np.testing.assert_allclose(p[:, :2], np.tile(xy, (7, 1)), atol=1e-6)  # over the target
        z = p[:, 2]
        assert z[0] >= z[1] >= z[2] == -1.0 == z[3]  # three descent steps to table level
        assert z[3] <= z[4] <= z[5] <= z[6]  # three ascent steps ...
        assert abs(z[6] - start_z) < 1e-6  # ... back to the original height
        assert np.all(p[:3, 4] == 1.0) and np.all(p[3:, 4] == -1.0)  # open, then closed
        assert np.all(p[:-1, 5] == -1.0) and p[-1, 5] == 1.0  # terminates at the last step
        assert np.all(p[:, 3] == p[0, 3])  # one yaw per episode
        downs += [z[0], z[1]]
        ups += [z[4], z[5]]
        yaws.append(p[0, 3])
    for heights in (np.array(downs), np.array(ups)):
        # uniform between the table and the start height (never below, never above, and
        # never exactly at the table: the intermediate heights are drawn, not clipped)
        assert heights.min() > -1.0 and heights.max() < start_z
        assert heights.min() < -0.9 and heights.max() > start_z - 0.1
        width = start_z + 1.0  # U(-1, start_z): mean at the middle, 5 standard errors
        se = width / np.sqrt(12 * len(heights))
        assert abs(heights.mean() - (-1.0 + start_z) / 2) < 5 * se
    yaws = np.array(yaws)  # in action units: yaw / yaw_range, uniform in [-1, 1]
    se = 2.0 / np.sqrt(12 * len(yaws))
    assert yaws.min() < -0.95 and yaws.max() > 0.95 and abs(yaws.mean()) < 5 * se


def test_seeded_plans_repeat_and_differ_between_seeds() -> None:
    np.testing.assert_array_equal(plan(3), plan(3))
    assert not np.array_equal(plan(3), plan(4))
