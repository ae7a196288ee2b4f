"""The MuJoCo scene: cups that stay nested, deterministic offscreen rendering,
and servos that reach each command within its period, inside the Panda's
speed, acceleration and torque limits."""

from __future__ import annotations

import numpy as np
import pytest

from robot.scene import CAMERA, Layout, build_model, cup_qpos, mujoco, reset
from robot.servo import Servo
from robot.synthetic import nominal_path
from robot.teacher import HOME


@pytest.fixture(scope="module")
def model():
    return build_model()


def test_nested_cups_settle_and_stay(model):
    data = mujoco.MjData(model)
    reset(model, data, "C", HOME)
    servo = Servo(model, data)
    for _ in range(250):  # 0.5 s to settle
        servo.physics_step()
    settled = np.array([data.qpos[cup_qpos(model, i)][:3] for i in range(3)])
    for _ in range(500):  # then 1 s more must change nothing
        servo.physics_step()
    later = np.array([data.qpos[cup_qpos(model, i)][:3] for i in range(3)])
    np.testing.assert_allclose(later, settled, atol=1e-3)
    assert np.all(np.diff(later[:, 2]) > 0.01), f"cups should sit on one another, heights {later[:, 2]}"
    np.testing.assert_allclose(later[:, :2], [[0.5, 0.0]] * 3, atol=3e-3)


@pytest.mark.parametrize("offset", [None, np.array([0.004, -0.01])])
def test_reset_returns_where_the_stack_went(model, offset):
    data = mujoco.MjData(model)
    moved = reset(model, data, "D", HOME, jitter=0.003, rng=np.random.default_rng(7), offset=offset)
    # every cup of the stack, read back from the simulator, against the layout's D and the returned displacement
    cups = np.array([data.qpos[cup_qpos(model, i)][:2] for i in range(3)])
    np.testing.assert_allclose(cups - Layout().start("D")[:2], [moved] * 3, atol=1e-12)
    jitter = moved - (0 if offset is None else offset)
    assert np.all(np.abs(jitter) <= 0.003) and np.all(jitter != 0)


def render(model, position: str, seed: int) -> np.ndarray:
    data = mujoco.MjData(model)
    reset(model, data, position, HOME, jitter=0.005, rng=np.random.default_rng(seed))
    with mujoco.Renderer(model, 64, 64) as renderer:
        renderer.update_scene(data, camera=CAMERA)
        return renderer.render().copy()


def test_rendering_is_deterministic_for_a_seed(model):
    first, again, other = render(model, "C", 1), render(model, "C", 1), render(model, "C", 2)
    assert first.shape == (64, 64, 3) and first.dtype == np.uint8
    np.testing.assert_array_equal(first, again)
    assert (first != other).any(), "a different seed moves the cups, so the image must change"
    assert first.std() > 10, "the camera should see the scene, not a flat colour"


def tracking_error(model, speed: int) -> float:
    """RMS arm-joint error (rad) at the end of each command's period, a 40 s reach replayed `speed` times faster."""
    data = mujoco.MjData(model)
    path = nominal_path(400)
    reset(model, data, "C", path[0])
    servo = Servo(model, data)
    period = 0.1 / speed
    errors = []
    for q in path:
        servo.command(q, period)
        for _ in range(int(round(period / model.opt.timestep))):
            servo.physics_step()
        errors.append(servo.measured()[:7] - q[:7])
    return float(np.sqrt(np.mean(np.square(errors))))


def test_servos_reach_each_command_by_the_end_of_its_period(model):
    # the reach peaks at 0.9 rad/s and 0.4 rad/s^2 at 3x, within every joint's limits: velocity feed-forward
    # leaves well under a milliradian; the error still grows with speed (finite stiffness)
    slow, fast = tracking_error(model, 1), tracking_error(model, 3)
    assert slow < 3e-4, f"1x tracking error {slow:.2e} rad"
    assert slow < fast < 1e-3, f"3x tracking error {fast:.2e} rad against {slow:.2e} at 1x"


def test_servos_keep_franka_speed_acceleration_and_torque_limits(model):
    """A command far beyond what the arm can do in one period (a 1 rad jump of every arm joint in 33 ms): the
    setpoint moves within the published speed and acceleration limits, the drives within their torques."""
    from robot.servo import ServoConfig, speed_limits
    from robot.urdf import ARM_URDF, read_joints

    data = mujoco.MjData(model)
    reset(model, data, "C", HOME)
    servo = Servo(model, data)
    config = ServoConfig()
    speed, acceleration = speed_limits(config), np.array(config.acceleration_limit)
    effort = np.array([j.effort for j in read_joints(ARM_URDF).independent])
    target = HOME + np.r_[np.where(HOME[:7] > 0, -1.0, 1.0) * np.array([1, 0.5, 1, 0.8, 1, 1, 1]), -0.03]
    servo.command(target, 1 / 30)
    velocities, torques = [], []
    for _ in range(1000):  # 2 s
        servo.physics_step()
        velocities.append(servo.velocity.copy())
        torques.append(data.qfrc_actuator[[model.joint(n).dofadr[0] for n in read_joints(ARM_URDF).names]])
    velocities, torques = np.array(velocities), np.array(torques)
    assert np.all(np.abs(velocities) <= speed + 1e-9)
    assert np.all(np.abs(np.diff(velocities[:, :7], axis=0)) / model.opt.timestep <= acceleration[:7] * (1 + 1e-9))
    assert np.all(np.abs(torques) <= effort + 1e-6), f"torque {np.abs(torques).max(axis=0)} against {effort}"
    assert np.abs(velocities[:, 0]).max() == pytest.approx(speed[0]), "joint 1 (1 rad at 15 rad/s^2) reaches its speed limit"
    np.testing.assert_allclose(servo.measured(), servo.target, atol=2e-3)  # and then arrive


def test_a_command_needs_a_positive_period(model):
    servo = Servo(model, mujoco.MjData(model))
    with pytest.raises(ValueError, match="duration"):
        servo.command(HOME, 0.0)
