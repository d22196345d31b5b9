"""A UR5 arm with a two-finger parallel gripper: URDF from the published DH parameters, IK, control.

The arm's kinematics are Universal Robots' published Denavit–Hartenberg parameters of the UR5
(``a``, ``d``, ``alpha`` below, in metres and radians), its masses and centres of mass, its
joint limits (±2π, π rad/s) and torques (150 N·m for the three large joints, 28 N·m for the
wrist). Each DH transform ``Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)`` becomes a URDF revolute joint
about ``z`` (the ``Rz(θ_i)``) whose *next* joint's origin carries the constant part
``Tz(d_i)·Tx(a_i)·Rx(α_i)``. Collision geometry is one cylinder per link segment plus one
cylinder per joint housing. The arm stands on a pedestal (part of the base link).

The gripper hangs from the flange (DH frame 6, ``z`` out of the flange): a palm box and two
finger pads on prismatic joints along the tool's ``y`` axis, each opening 0..4.25 cm (a stroke
of 8.5 cm, like a Robotiq 2F-85). The *tool point* (TCP, link ``tcp``) lies between the
fingertips. The gripper is kept vertical (tool ``z`` = world ``-z``); its only free rotation
is the wrist yaw.

Control: position motors on every joint. The arm follows IK solutions of waypoints on the
straight line between Cartesian targets; the fingers are driven towards open/closed with a
bounded force and hold objects by friction alone (no constraints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

ASSETS = Path(__file__).parent / "assets"
ROBOT_URDF = "ur5_gripper.urdf"

# Universal Robots UR5, published DH parameters (m, rad).
DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
# Link masses (kg) and centres of mass in DH frame i (m), from the same publication.
LINK_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
LINK_COM = (
    (0.0, -0.02561, 0.00193),
    (0.2125, 0.0, 0.11336),
    (0.15, 0.0, 0.0265),
    (0.0, -0.0018, 0.01634),
    (0.0, 0.0018, 0.01634),
    (0.0, 0.0, -0.001159),
)
JOINT_EFFORT = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
JOINT_VELOCITY = math.pi  # rad/s, all six joints
JOINT_LIMIT = 2 * math.pi
LINK_RADIUS = (0.060, 0.054, 0.045, 0.040, 0.040, 0.038)
ARM_JOINTS = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
)

PEDESTAL_HEIGHT = 0.30
"""The arm's base sits on a 30 cm pedestal beside the bin [m]."""

# Gripper geometry (m, kg).
PALM_SIZE = (0.05, 0.125, 0.04)
FINGER_SIZE = (0.022, 0.012, 0.065)
FINGER_MAX_OPENING = 0.0425
"""Travel of each finger from the centre line: the stroke is twice this [m]."""
PALM_MASS = 0.4
FINGER_MASS = 0.06
TCP_OFFSET = PALM_SIZE[2] + FINGER_SIZE[2]
"""Distance from the flange to the tool point between the fingertips [m]."""

# A comfortable elbow-up, tool-down configuration that IK starts from (rad).
HOME_JOINTS = (2.92, -1.271, 2.091, -2.39, -1.571, -1.792)


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _segment_cylinder(vector: tuple[float, float, float], radius: float) -> tuple[str, str] | None:
    """Origin + geometry XML of a cylinder from the link origin to ``vector``; None if too short."""
    v = np.asarray(vector, dtype=float)
    length = float(np.linalg.norm(v))
    if length < 1e-6:
        return None
    u = v / length
    # Rotate the cylinder's z axis onto u: roll about x then pitch about y (URDF rpy).
    pitch = math.atan2(u[0], math.hypot(u[1], u[2]))
    roll = math.atan2(-u[1], u[2])
    mid = v / 2
    origin = f'<origin xyz="{_fmt(*mid)}" rpy="{_fmt(roll, pitch, 0.0)}"/>'
    geometry = f'<geometry><cylinder radius="{radius:.6g}" length="{length:.6g}"/></geometry>'
    return origin, geometry


def _shape(origin: str, geometry: str, rgba: str) -> str:
    material = "c" + rgba.replace(" ", "_").replace(".", "")
    return (
        f'    <visual>{origin}{geometry}<material name="{material}"><color rgba="{rgba}"/>'
        f"</material></visual>\n    <collision>{origin}{geometry}</collision>\n"
    )


def _inertial(mass: float, com: tuple[float, float, float], extent: float) -> str:
    inertia = mass * extent * extent / 12.0 + 1e-5
    return (
        f'    <inertial><origin xyz="{_fmt(*com)}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{inertia:.6g}" ixy="0" ixz="0" iyy="{inertia:.6g}" iyz="0" '
        f'izz="{inertia:.6g}"/></inertial>\n'
    )


def _dh_fixed(i: int) -> np.ndarray:
    """The constant 4×4 part ``Tz(d_i)·Tx(a_i)·Rx(α_i)`` of DH transform ``i``."""
    ca, sa = math.cos(DH_ALPHA[i]), math.sin(DH_ALPHA[i])
    return np.array(
        [[1, 0, 0, DH_A[i]], [0, ca, -sa, 0], [0, sa, ca, DH_D[i]], [0, 0, 0, 1]], dtype=float
    )


def _arm_links() -> list[str]:
    links = []
    grey, blue = "0.72 0.74 0.78 1", "0.25 0.45 0.75 1"
    for i in range(6):
        name = f"link_{i + 1}"
        body = ""
        housing = (
            '<origin xyz="0 0 0" rpy="0 0 0"/>',
            f'<geometry><cylinder radius="{LINK_RADIUS[i]:.6g}" '
            f'length="{2.1 * LINK_RADIUS[i]:.6g}"/></geometry>',
        )
        body += _shape(*housing, blue if i % 2 else grey)
        seg = _segment_cylinder((DH_A[i], 0.0, DH_D[i]), 0.8 * LINK_RADIUS[i])
        if seg is not None:
            body += _shape(*seg, grey)
        com = (_dh_fixed(i) @ np.array([*LINK_COM[i], 1.0]))[:3]
        extent = max(abs(DH_A[i]), abs(DH_D[i]), 2 * LINK_RADIUS[i])
        links.append(
            f'  <link name="{name}">\n'
            + _inertial(LINK_MASS[i], tuple(com), extent)
            + body
            + "  </link>\n"
        )
    return links


def _arm_joints() -> list[str]:
    joints = []
    for i in range(6):
        parent = "base_link" if i == 0 else f"link_{i}"
        if i == 0:
            xyz, rpy = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            xyz, rpy = (DH_A[i - 1], 0.0, DH_D[i - 1]), (DH_ALPHA[i - 1], 0.0, 0.0)
        joints.append(
            f'  <joint name="{ARM_JOINTS[i]}" type="revolute">\n'
            f'    <parent link="{parent}"/><child link="link_{i + 1}"/>\n'
            f'    <origin xyz="{_fmt(*xyz)}" rpy="{_fmt(*rpy)}"/><axis xyz="0 0 1"/>\n'
            f'    <limit lower="{-JOINT_LIMIT:.6g}" upper="{JOINT_LIMIT:.6g}" '
            f'effort="{JOINT_EFFORT[i]:.6g}" velocity="{JOINT_VELOCITY:.6g}"/>\n'
            f'    <dynamics damping="0.5" friction="0"/>\n'
            "  </joint>\n"
        )
    return joints


def _base_link() -> str:
    h = PEDESTAL_HEIGHT
    pedestal = (
        f'<origin xyz="0 0 {-h / 2:.6g}" rpy="0 0 0"/>',
        f'<geometry><box size="0.16 0.16 {h:.6g}"/></geometry>',
    )
    base = (
        '<origin xyz="0 0 0.02" rpy="0 0 0"/>',
        '<geometry><cylinder radius="0.075" length="0.04"/></geometry>',
    )
    return (
        '  <link name="base_link">\n'
        '    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>\n'
        + _shape(*pedestal, "0.35 0.35 0.38 1")
        + _shape(*base, "0.72 0.74 0.78 1")
        + "  </link>\n"
    )


def _gripper(stroke: float = 2 * FINGER_MAX_OPENING, pad_width: float = FINGER_SIZE[0]) -> str:
    fx, fy, fz = pad_width, FINGER_SIZE[1], FINGER_SIZE[2]
    px, pz = max(PALM_SIZE[0], pad_width), PALM_SIZE[2]
    py = max(PALM_SIZE[1], stroke + 2 * fy + 0.016)  # the palm spans the open fingers
    palm = (
        f'<origin xyz="0 0 {pz / 2:.6g}" rpy="0 0 0"/>',
        f'<geometry><box size="{_fmt(px, py, pz)}"/></geometry>',
    )
    out = (
        '  <joint name="flange" type="fixed"><parent link="link_6"/><child link="palm"/>\n'
        f'    <origin xyz="0 0 {DH_D[5]:.6g}" rpy="0 0 0"/></joint>\n'
        '  <link name="palm">\n'
        + _inertial(PALM_MASS, (0.0, 0.0, pz / 2), py)
        + _shape(*palm, "0.15 0.15 0.17 1")
        + "  </link>\n"
    )
    for side, sign in (("left", 1.0), ("right", -1.0)):
        pad = (
            f'<origin xyz="0 {sign * fy / 2:.6g} {fz / 2:.6g}" rpy="0 0 0"/>',
            f'<geometry><box size="{_fmt(fx, fy, fz)}"/></geometry>',
        )
        out += (
            f'  <joint name="finger_{side}" type="prismatic">\n'
            f'    <parent link="palm"/><child link="finger_{side}"/>\n'
            f'    <origin xyz="0 0 {pz:.6g}" rpy="0 0 0"/><axis xyz="0 {sign:.6g} 0"/>\n'
            f'    <limit lower="0" upper="{stroke / 2:.6g}" effort="100" velocity="0.5"/>\n'
            '    <dynamics damping="0.1" friction="0"/>\n'
            "  </joint>\n"
            f'  <link name="finger_{side}">\n'
            + _inertial(FINGER_MASS, (0.0, sign * fy / 2, fz / 2), fz)
            + _shape(*pad, "0.1 0.1 0.1 1")
            + "  </link>\n"
        )
    out += (
        '  <joint name="tcp" type="fixed"><parent link="palm"/><child link="tcp"/>\n'
        f'    <origin xyz="0 0 {TCP_OFFSET:.6g}" rpy="0 0 0"/></joint>\n'
        '  <link name="tcp">\n'
        '    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/>'
        '<inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>\n'
        "  </link>\n"
    )
    return out


def robot_urdf(stroke: float = 2 * FINGER_MAX_OPENING, pad_width: float = FINGER_SIZE[0]) -> str:
    """The URDF text of the UR5 + gripper: ``stroke`` (full opening) and ``pad_width`` [m].

    With the defaults (8.5 cm, 2.2 cm) it is what ``assets/ur5_gripper.urdf`` holds.
    """
    parts = ['<?xml version="1.0"?>\n<!-- generated by graspsrl.collect.arm.robot_urdf -->\n']
    parts.append('<robot name="ur5_parallel_gripper">\n')
    parts.append(_base_link())
    for link, joint in zip(_arm_links(), _arm_joints(), strict=True):
        parts.append(joint)
        parts.append(link)
    parts.append(_gripper(stroke, pad_width))
    parts.append("</robot>\n")
    return "".join(parts)


def write_assets(directory: Path = ASSETS) -> Path:
    """(Re)write the robot URDF under ``directory``; returns its path."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / ROBOT_URDF
    path.write_text(robot_urdf())
    return path


def robot_urdf_path(stroke: float, pad_width: float) -> Path:
    """A URDF file of the robot with this gripper: the shipped asset for the default gripper,
    else a generated file in the temp dir, named by its content's hash (written atomically)."""
    if abs(stroke - 2 * FINGER_MAX_OPENING) < 1e-9 and abs(pad_width - FINGER_SIZE[0]) < 1e-9:
        return ASSETS / ROBOT_URDF
    import hashlib
    import os
    import tempfile

    text = robot_urdf(stroke, pad_width)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"graspsrl-ur5-{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def down_orientation(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a tool pointing straight down, turned by ``yaw`` [rad]."""
    # R = Rz(yaw) · Rx(pi): as a quaternion, q = (cos(y/2), sin(y/2)) ⊗ (x-axis, pi).
    h = yaw / 2
    return (math.cos(h), math.sin(h), 0.0, 0.0)


def wrap_half_pi(angle: float) -> float:
    """Map an angle to [-π/2, π/2): a parallel gripper is symmetric under a half turn."""
    return (angle + math.pi / 2) % math.pi - math.pi / 2


@dataclass(frozen=True)
class RobotJoints:
    """pybullet joint indices of the loaded robot."""

    arm: tuple[int, ...]
    fingers: tuple[int, int]
    tcp: int
    movable: tuple[int, ...]


class Robot:
    """The UR5 + gripper in one pybullet client: load, IK to a tool pose, motor targets, sensing.

    Positions are world metres; ``yaw`` is the tool's rotation about world ``z`` [rad].
    """

    def __init__(
        self,
        client: int,
        base_position: tuple[float, float, float],
        *,
        stroke: float = 2 * FINGER_MAX_OPENING,
        pad_width: float = FINGER_SIZE[0],
    ) -> None:
        self.client = client
        self.stroke = float(stroke)
        """Full opening between the pads [m]."""
        self.max_opening = self.stroke / 2
        """Travel of each finger from the centre line [m]."""
        self.pad_width = float(pad_width)
        path = robot_urdf_path(self.stroke, self.pad_width)
        self.body = p.loadURDF(
            str(path),
            basePosition=base_position,
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        names = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=client)):
            info = p.getJointInfo(self.body, j, physicsClientId=client)
            names[info[1].decode()] = (j, info[2])
        arm = tuple(names[n][0] for n in ARM_JOINTS)
        fingers = (names["finger_left"][0], names["finger_right"][0])
        movable = tuple(j for j, kind in sorted(names.values()) if kind != p.JOINT_FIXED)
        self.joints = RobotJoints(arm=arm, fingers=fingers, tcp=names["tcp"][0], movable=movable)
        for j in range(-1, p.getNumJoints(self.body, physicsClientId=client)):
            p.changeDynamics(
                self.body, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=client
            )

    def set_finger_friction(self, friction: float, spinning: float = 0.002) -> None:
        """Pad friction: ``friction`` lateral, ``spinning`` torsional [m], anchored contacts."""
        for j in self.joints.fingers:
            p.changeDynamics(
                self.body,
                j,
                lateralFriction=friction,
                spinningFriction=spinning,
                frictionAnchor=True,
                physicsClientId=self.client,
            )

    def ik(self, position: np.ndarray, yaw: float) -> list[float]:
        """Arm joint angles (6,) [rad] that put the tool point at ``position`` pointing down.

        Damped least squares from the current joint state (so successive targets stay on one
        branch), iterated to a 1e-6 residual: sub-millimetre over the workspace.
        """
        q = p.calculateInverseKinematics(
            self.body,
            self.joints.tcp,
            targetPosition=[float(v) for v in position],
            targetOrientation=down_orientation(yaw),
            maxNumIterations=200,
            residualThreshold=1e-6,
            physicsClientId=self.client,
        )
        return list(q[:6])

    def reset_arm(self, joints: list[float] | tuple[float, ...], opening: float) -> None:
        """Teleport the arm to ``joints`` and the fingers to ``opening``; motors hold them."""
        for j, q in zip(self.joints.arm, joints, strict=True):
            p.resetJointState(self.body, j, q, 0.0, physicsClientId=self.client)
        for j in self.joints.fingers:
            p.resetJointState(self.body, j, opening, 0.0, physicsClientId=self.client)
        self.drive_arm(list(joints))

    def drive_arm(self, joints: list[float]) -> None:
        p.setJointMotorControlArray(
            self.body,
            self.joints.arm,
            p.POSITION_CONTROL,
            targetPositions=joints,
            forces=JOINT_EFFORT,
            physicsClientId=self.client,
        )

    def drive_fingers(self, opening: float, force: float) -> None:
        p.setJointMotorControlArray(
            self.body,
            self.joints.fingers,
            p.POSITION_CONTROL,
            targetPositions=[opening, opening],
            forces=[force, force],
            physicsClientId=self.client,
        )

    def tcp_pose(self) -> tuple[np.ndarray, float]:
        """Tool point position (3,) [m, world] and its yaw in [-π/2, π/2) [rad]."""
        state = p.getLinkState(
            self.body, self.joints.tcp, computeForwardKinematics=True, physicsClientId=self.client
        )
        pos = np.asarray(state[4], dtype=float)
        m = p.getMatrixFromQuaternion(state[5])
        yaw = wrap_half_pi(math.atan2(m[3], m[0]))  # tool x axis in world
        return pos, yaw

    def held_object(self, candidates: tuple[int, ...], target: int = -1) -> int:
        """The object both finger pads touch, or -1: ``target`` when the pads touch it (with or
        without a neighbour pinched beside it: the gripper contains the target), otherwise the
        lowest such id among ``candidates``."""
        left, right = self.joints.fingers
        touched_left = {
            c[2]
            for c in p.getContactPoints(
                bodyA=self.body, linkIndexA=left, physicsClientId=self.client
            )
        }
        if not touched_left:
            return -1
        touched_right = {
            c[2]
            for c in p.getContactPoints(
                bodyA=self.body, linkIndexA=right, physicsClientId=self.client
            )
        }
        both = sorted(b for b in touched_left & touched_right if b in candidates)
        if target in both:
            return target
        return both[0] if both else -1

    def touches(self, body: int) -> bool:
        """Whether any robot link is in contact with ``body``."""
        return bool(p.getContactPoints(bodyA=self.body, bodyB=body, physicsClientId=self.client))
