"""Forward kinematics three ways: the Rust FK (hsarnn.Kinematics) and
pytorch-kinematics against Pinocchio, on the project's arm and on the real arms
shipped by example-robot-data, 1000 configurations within the limits each."""

from __future__ import annotations

import sysconfig
import zlib
from pathlib import Path

import numpy as np
import pytest
import torch

from robot.fk_pinocchio import PinocchioFK
from robot.fk_torch import TorchFK
from robot.urdf import ARM_URDF, HAND_FRAME

from .tolerance import assert_close

hsarnn = pytest.importorskip("hsarnn")

SAMPLES = 1000


def example_robot_data() -> Path:
    """The PyPI package example-robot-data is data only, installed under site-packages/cmeel.prefix/share."""
    robots = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
    if not robots.is_dir():
        raise FileNotFoundError(f"{robots}: example-robot-data is not installed (pip install example-robot-data)")
    return robots


# (name, URDF relative to example-robot-data's robots/ or None for ours, frames: the tool frame,
# a frame behind a fixed joint, a mimic finger where the arm has one)
ROBOTS = [
    ("hsarnn_arm", None, [HAND_FRAME, "hand", "right_finger"]),
    ("ur5", "ur_description/urdf/ur5_robot.urdf", ["tool0", "ee_link", "wrist_3_link"]),
    ("panda", "panda_description/urdf/panda.urdf", ["panda_hand_tcp", "panda_link8", "panda_rightfinger"]),
    ("xarm7", "xarm_description/urdf/xarm7.urdf", ["link_eef", "link7"]),
    ("jaco2", "kinova_description/robots/kinova.urdf", ["j2s6s200_end_effector", "j2s6s200_link_6", "j2s6s200_link_finger_tip_1"]),
    ("z1", "z1_description/urdf/z1.urdf", ["gripperMover", "gripperStator", "link06"]),
]


def urdf_of(relative: str | None) -> Path:
    return ARM_URDF if relative is None else example_robot_data() / relative


def rotation_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between rotations, from the skew part of a^T b: exact to rounding for small angles, unlike arccos."""
    m = np.einsum("tji,tjk->tik", a, b)
    vee = 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=1)
    return np.arcsin(np.clip(np.linalg.norm(vee, axis=1), 0.0, 1.0))


@pytest.fixture(scope="module", params=ROBOTS, ids=[r[0] for r in ROBOTS])
def robot(request):
    name, relative, frames = request.param
    path = urdf_of(relative)
    reference = PinocchioFK(path)
    q = reference.table.sample(SAMPLES, np.random.default_rng(zlib.crc32(name.encode())))
    truth = {frame: reference.forward(q, frame) for frame in frames}
    return name, path, frames, q, truth


def test_rust_matches_pinocchio(robot, record):
    name, path, frames, q, truth = robot
    kinematics = hsarnn.Kinematics(str(path))
    assert tuple(kinematics.joint_names) == PinocchioFK(path).joint_names
    for frame in frames:
        positions, rotations = kinematics.fk(q, frame)
        # same f64 products in a different order: rounding only
        err = assert_close(positions, truth[frame][0], 1e-12, f"{name} {frame} position (m)")
        angle = float(rotation_error(rotations, truth[frame][1]).max())
        assert angle <= 1e-12, f"{name} {frame}: rotation error {angle:.3g} rad"
        record("kinematics", f"{name} {frame}", "float64", "Rust position (m)", err, 1e-12)
        record("kinematics", f"{name} {frame}", "float64", "Rust rotation (rad)", angle, 1e-12)


# pytorch-kinematics parses URDF offsets as float32 even for a float64 chain: ~1e-7 m against Pinocchio.
@pytest.mark.parametrize("dtype, tolerance", [(torch.float64, 1e-6), (torch.float32, 1e-5)], ids=["float64", "float32"])
def test_pytorch_kinematics_matches_pinocchio(robot, record, dtype, tolerance):
    name, path, frames, q, truth = robot
    fk = TorchFK(path, dtype=dtype)
    for frame in frames:
        positions, rotations = fk.forward(q, frame)
        err = assert_close(positions, truth[frame][0], tolerance, f"{name} {frame} position (m), pytorch-kinematics {dtype}")
        angle = float(rotation_error(rotations, truth[frame][1]).max())
        assert angle <= 10 * tolerance, f"{name} {frame}: rotation error {angle:.3g} rad"
        record("kinematics", f"{name} {frame}", str(dtype).removeprefix("torch."), "pytorch-kinematics position (m)", err, tolerance)


def test_joints_are_matched_by_name_in_rust():
    kinematics = hsarnn.Kinematics(str(ARM_URDF))
    q = PinocchioFK(ARM_URDF).table.sample(4, np.random.default_rng(5))
    names = list(kinematics.joint_names)
    shuffled = [3, 0, 7, 1, 6, 2, 5, 4]
    by_name, _ = kinematics.fk(np.ascontiguousarray(q[:, shuffled]), HAND_FRAME, [names[i] for i in shuffled])
    in_order, _ = kinematics.fk(q, HAND_FRAME)
    np.testing.assert_array_equal(by_name, in_order)


def test_project_arm_is_the_panda_of_example_robot_data():
    # the same published kinematics, written independently: same tool point for the same joint values
    ours = hsarnn.Kinematics(str(ARM_URDF))
    panda = hsarnn.Kinematics(str(urdf_of("panda_description/urdf/panda.urdf")))
    q = PinocchioFK(ARM_URDF).table.sample(200, np.random.default_rng(6))
    assert_close(ours.fk(q, HAND_FRAME)[0], panda.fk(q, "panda_hand_tcp")[0], 1e-12, "tcp vs panda_hand_tcp")


@pytest.mark.parametrize("call, message", [
    (lambda k: k.fk(np.zeros((2, 8)), "gripper_tip"), r"no frame \(link\) named gripper_tip"),
    (lambda k: k.fk(np.zeros((2, 7)), HAND_FRAME), "7 columns|14 joint values, expected a multiple of 8"),
    (lambda k: k.fk(np.zeros((2, 2)), HAND_FRAME, ["joint1", "elbow"]), "no independent movable joint named elbow"),
    (lambda k: k.fk(np.zeros((2, 1)), HAND_FRAME, ["joint1"]), "joint values missing for joint2"),
    (lambda k: k.fk(np.zeros((2, 8), dtype=np.float32), HAND_FRAME), "float64|f64"),
])
def test_rust_errors_name_the_item(call, message):
    kinematics = hsarnn.Kinematics(str(ARM_URDF))
    with pytest.raises((ValueError, TypeError), match=message):
        call(kinematics)


def test_rust_refuses_malformed_urdf_naming_the_file(tmp_path):
    bad = tmp_path / "cut.urdf"
    bad.write_text(ARM_URDF.read_text()[:2000])
    with pytest.raises(ValueError, match="cut.urdf: malformed URDF"):
        hsarnn.Kinematics(str(bad))
    with pytest.raises(ValueError, match="missing.urdf: cannot read file"):
        hsarnn.Kinematics(str(tmp_path / "missing.urdf"))


def test_pytorch_kinematics_gradient_is_pinocchio_jacobian():
    fk, reference = TorchFK(ARM_URDF), PinocchioFK(ARM_URDF)
    q = reference.table.sample(5, np.random.default_rng(8))
    for row in q:
        jacobian = torch.autograd.functional.jacobian(
            lambda x: fk.forward_torch(x[None], HAND_FRAME)[0, :3, 3], torch.as_tensor(row))
        assert_close(jacobian.numpy(), reference.position_jacobian(row, HAND_FRAME), 1e-6, "d tcp / d q")
