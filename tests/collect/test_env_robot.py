"""The UR5 URDF is the published DH chain; the gripper reaches the workspace pointing down."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from graspsrl.collect import arm as robot
from graspsrl.collect import world
from graspsrl.collect.arm import DH_A, DH_ALPHA, DH_D, PEDESTAL_HEIGHT, Robot


def _dh_flange(q: np.ndarray) -> np.ndarray:
    """4×4 flange pose in the base frame from the DH parameters."""
    t = np.eye(4)
    for theta, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA, strict=True):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        t = t @ np.array(
            [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d],
             [0, 0, 0, 1]]
        )  # fmt: skip
    return t


@pytest.fixture(scope="module")
def loaded():
    client = p.connect(p.DIRECT)
    yield client, Robot(client, (0.0, 0.0, PEDESTAL_HEIGHT))
    p.disconnect(client)


def test_checked_in_assets_are_what_the_generators_write():
    assert (robot.ASSETS / robot.ROBOT_URDF).read_text() == robot.robot_urdf()
    assert (world.ASSETS / world.BIN_URDF).read_text() == world.bin_urdf()


def test_forward_kinematics_match_the_dh_parameters(loaded):
    client, arm = loaded
    rng = np.random.default_rng(0)
    palm = arm.joints.tcp - 3  # palm, finger_left, finger_right, tcp follow the flange
    assert p.getJointInfo(arm.body, palm, physicsClientId=client)[12].decode() == "palm"
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, size=6)
        arm.reset_arm(list(q), 0.0)
        state = p.getLinkState(
            arm.body, palm, computeForwardKinematics=True, physicsClientId=client
        )
        rot = np.reshape(p.getMatrixFromQuaternion(state[5]), (3, 3))
        expected = _dh_flange(q)
        np.testing.assert_allclose(
            np.asarray(state[4]) - (0, 0, PEDESTAL_HEIGHT), expected[:3, 3], atol=1e-5
        )
        np.testing.assert_allclose(rot, expected[:3, :3], atol=1e-5)


@pytest.mark.parametrize(
    "corner", [(-1, -1, -1, -1), (1, 1, -1, 1), (1, -1, 1, 0.5), (-1, 1, 1, 0)]
)
def test_ik_reaches_the_workspace_corners_pointing_down(loaded, corner):
    client, arm = loaded
    target, yaw = world.WORKSPACE.to_world(np.array(corner, dtype=float))
    arm.reset_arm(list(robot.HOME_JOINTS), robot.FINGER_MAX_OPENING)
    arm.reset_arm(arm.ik(target, yaw), robot.FINGER_MAX_OPENING)
    pos, got_yaw = arm.tcp_pose()
    assert np.linalg.norm(pos - target) < 2e-3
    assert abs(math.remainder(got_yaw - yaw, math.pi)) < 1e-2
    state = p.getLinkState(arm.body, arm.joints.tcp, physicsClientId=client)
    tool_z = np.reshape(p.getMatrixFromQuaternion(state[5]), (3, 3))[:, 2]
    np.testing.assert_allclose(tool_z, (0, 0, -1), atol=1e-3)  # vertical, pointing down
