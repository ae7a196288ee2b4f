"""The MuJoCo scene: cups that stay nested, deterministic offscreen rendering,
and servos that track slow commands closely and lag at three times the speed."""

from __future__ import annotations

import numpy as np
import pytest

from robot.scene import CAMERA, build_model, cup_qpos, mujoco, reset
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
    """RMS arm-joint error (rad) at each command of a 40 s reach replayed `speed` times faster."""
    data = mujoco.MjData(model)
    path = nominal_path(400)
    reset(model, data, "C", path[0])
    servo = Servo(model, data)
    physics_steps = int(round(0.1 / speed / model.opt.timestep))
    errors = []
    for q in path:
        servo.command(q)
        for _ in range(physics_steps):
            servo.physics_step()
        errors.append(servo.measured()[:7] - q[:7])
    return float(np.sqrt(np.mean(np.square(errors))))


def test_servos_track_at_1x_and_lag_at_3x(model):
    slow, fast = tracking_error(model, 1), tracking_error(model, 3)
    assert slow < 5e-3, f"1x tracking error {slow:.4f} rad"
    assert fast > 2.5 * slow, f"3x ({fast:.4f} rad) should lag clearly more than 1x ({slow:.4f} rad)"
