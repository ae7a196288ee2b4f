"""The project's arm URDF against Franka's published modified-DH table, and the
joint table every FK backend shares."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot.fk_pinocchio import PinocchioFK
from robot.urdf import ARM_URDF, HAND_FRAME, UrdfError, read_joints

# Franka Emika Panda, modified DH (a, d, alpha) per joint, then the flange.
PANDA_DH = [(0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2), (0.0825, 0.0, math.pi / 2),
            (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2), (0.088, 0.0, math.pi / 2)]
FLANGE_D = 0.107
TCP_OFFSET = 0.1034


def _modified_dh(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Craig's convention: Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


def dh_tcp(q: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    for (a, d, alpha), theta in zip(PANDA_DH, q):
        t = t @ _modified_dh(a, d, alpha, theta)
    t = t @ _modified_dh(0.0, FLANGE_D, 0.0, -math.pi / 4)  # flange, hand turned by -pi/4
    return t @ _modified_dh(0.0, TCP_OFFSET, 0.0, 0.0)


def test_joint_table_of_the_arm():
    table = read_joints(ARM_URDF)
    assert table.names == tuple(f"joint{i}" for i in range(1, 8)) + ("finger_joint1",)
    (mimic,) = [j for j in table.joints if j.mimic is not None]
    assert (mimic.name, mimic.mimic.leader, mimic.mimic.multiplier) == ("finger_joint2", "finger_joint1", 1.0)
    assert HAND_FRAME in table.links
    q = table.sample(200, np.random.default_rng(0))
    lower, upper = np.array([j.lower for j in table.independent]), np.array([j.upper for j in table.independent])
    assert ((q >= lower) & (q <= upper)).all()
    assert table.full(q[0])["finger_joint2"] == q[0, 7]


def test_arm_matches_the_published_dh_table():
    fk = PinocchioFK(ARM_URDF)
    q = fk.table.sample(100, np.random.default_rng(1))
    positions, rotations = fk.forward(q, HAND_FRAME)
    for row, p, r in zip(q, positions, rotations):
        expected = dh_tcp(row[:7])
        np.testing.assert_allclose(p, expected[:3, 3], atol=1e-12)
        np.testing.assert_allclose(r, expected[:3, :3], atol=1e-12)


def test_flange_at_zero_is_where_franka_says():
    # All joints at zero: the flange sits 0.088 m forward and 0.926 m up (0.333 + 0.316 + 0.384 - 0.107).
    fk = PinocchioFK(ARM_URDF)
    position, _ = fk.forward(np.zeros(8), "hand")
    np.testing.assert_allclose(position[0], [0.088, 0.0, 0.926], atol=1e-12)


def test_fingers_mirror_each_other():
    fk = PinocchioFK(ARM_URDF)
    q = np.zeros(8)
    q[7] = 0.03
    left, _ = fk.forward(q, "left_finger")
    right, _ = fk.forward(q, "right_finger")
    hand, rot = fk.forward(q, "hand")
    offset_left, offset_right = rot[0].T @ (left[0] - hand[0]), rot[0].T @ (right[0] - hand[0])
    np.testing.assert_allclose(offset_left, [0, 0.03, 0.0584], atol=1e-12)
    np.testing.assert_allclose(offset_right, [0, -0.03, 0.0584], atol=1e-12)


def test_joints_are_matched_by_name():
    fk = PinocchioFK(ARM_URDF)
    q = fk.table.sample(5, np.random.default_rng(2))
    order = list(reversed(fk.joint_names))
    by_name, _ = fk.forward(q[:, ::-1], HAND_FRAME, joint_names=order)
    in_order, _ = fk.forward(q, HAND_FRAME)
    np.testing.assert_array_equal(by_name, in_order)


@pytest.mark.parametrize("text, message", [
    ("<robot name='r'><link name='a'/>", "cannot read URDF"),
    ("<model/>", "not <robot>"),
    ("<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/>"
     "<child link='b'/><limit lower='1' upper='-1'/></joint></robot>", "joint j has limits"),
    ("<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='prismatic'><parent link='a'/>"
     "<child link='b'/><limit lower='0' upper='1'/><mimic joint='k'/></joint></robot>", "mimics k"),
])
def test_bad_urdf_is_refused_naming_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(UrdfError, match=message) as info:
        read_joints(path)
    assert "bad.urdf" in str(info.value)


def test_unknown_and_missing_joints_are_named():
    table = read_joints(ARM_URDF)
    with pytest.raises(UrdfError, match="no independent joint named elbow"):
        table.columns(list(table.names) + ["elbow"])
    with pytest.raises(UrdfError, match="missing for joint7"):
        table.columns([n for n in table.names if n != "joint7"])
    with pytest.raises(UrdfError, match="no frame named gripper_tip"):
        PinocchioFK(ARM_URDF).forward(np.zeros(8), "gripper_tip")
