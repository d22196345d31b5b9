"""ScriptedPolicy: three descents, close, three ascents + terminate; σ = 0.05 noise."""

from __future__ import annotations

import numpy as np
import pytest

from graspsrl.collect import ScriptedPolicy
from graspsrl.collect.scripted import EPISODE_STEPS, NOISE_STD
from graspsrl.collect.world import FLOOR_Z, WORKSPACE

TARGET = np.array([0.60, -0.08, 0.05, 0, 0, 0, 1], np.float32)
START = np.array([0.52, 0.0, FLOOR_Z + WORKSPACE.z_high, 0.0], np.float32)


def _episode(policy: ScriptedPolicy) -> np.ndarray:
    obs = {"state": np.array([1.0, WORKSPACE.z_high], np.float32)}
    return np.stack(
        [
            policy.act(obs, {"step": t, "target_pose": TARGET, "gripper_pose": START})
            for t in range(EPISODE_STEPS)
        ]
    )


def test_script_shape_over_the_target():
    actions = _episode(ScriptedPolicy(seed=0))  # (7, 6)
    assert actions.shape == (7, 6) and actions.dtype == np.float32
    xy = WORKSPACE.to_action(TARGET[:3].astype(np.float64), 0.0)[:2]
    np.testing.assert_allclose(actions[:, :2], np.broadcast_to(xy, (7, 2)), atol=4 * NOISE_STD)
    z = actions[:, 2]
    assert np.all(np.diff(z[:3]) < 4 * NOISE_STD)  # three descent steps ...
    assert z[2] == pytest.approx(-1.0, abs=4 * NOISE_STD)  # ... down to table level,
    assert z[3] == pytest.approx(-1.0, abs=4 * NOISE_STD)  # closing there,
    assert z[6] == pytest.approx(1.0, abs=4 * NOISE_STD)  # and back to the start height.
    assert np.all(actions[:3, 4] > 0.5) and np.all(actions[3:, 4] < 0.5)  # open, then closed
    assert np.all(actions[:6, 5] < 0.5) and actions[6, 5] > 0.5  # terminate on the last ascent
    assert np.ptp(actions[:, 3]) < 8 * NOISE_STD  # one yaw for the whole episode


def test_noise_is_gaussian_with_sigma_005():
    policy = ScriptedPolicy(seed=1)
    # The gripper and terminate commands are ±1 before noise and clipped to [-1, 1] after it:
    # noise pushing outward is clipped away (half the draws), noise pushing inward remains.
    cmds = np.concatenate([_episode(policy)[:, 4:] for _ in range(300)]).ravel()
    assert np.all(np.abs(cmds) <= 1.0)
    inward = 1.0 - np.abs(cmds[np.abs(cmds) < 1.0])  # half-normal draws
    assert len(inward) == pytest.approx(len(cmds) / 2, rel=0.15)
    assert np.sqrt(np.mean(inward**2)) == pytest.approx(NOISE_STD, rel=0.1)


def test_seeded_and_randomised_per_episode():
    a, b = _episode(ScriptedPolicy(seed=3)), _episode(ScriptedPolicy(seed=3))
    np.testing.assert_array_equal(a, b)
    policy = ScriptedPolicy(seed=3)
    first, second = _episode(policy), _episode(policy)
    assert abs(first[0, 3] - second[0, 3]) > 1e-3  # a new yaw each episode
