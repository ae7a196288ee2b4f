"""The scripted teacher does the whole task everywhere; its recording replays
open loop at 1x, and at 3x the arm visibly lags; the dataset it writes passes
the reference's validation."""

from __future__ import annotations

import numpy as np
import pytest

from reference.data import load_dataset, save_dataset
from robot.collect import CollectConfig, collect, to_dataset
from robot.scene import POSITIONS
from robot.task import StackingTask
from robot.teacher import HOME, Teacher, TeacherConfig


@pytest.fixture(scope="module")
def task():
    task = StackingTask()
    yield task
    task.close()


@pytest.fixture(scope="module")
def demo_c(task):
    task.reset("C", HOME)
    return Teacher().run(task, "C")


@pytest.mark.parametrize("position", [p for p in POSITIONS if p != "C"])
def test_teacher_succeeds_at_every_position(task, position):
    task.reset(position, HOME, jitter=0.003, rng=np.random.default_rng(4))
    demo = Teacher().run(task, position)
    assert demo.outcome.success, demo.outcome.reason
    assert task.grasped == {0, 1, 2}
    assert demo.images.shape == (400, 64, 64, 3) and demo.joints.shape == (400, 8)


def test_home_is_the_hand_pointing_down_above_the_table():
    from robot.ik import DOWN, ArmIK

    position, rotation = ArmIK().fk.forward(HOME, "tcp")
    np.testing.assert_allclose(position[0], [0.35, 0.0, 0.35], atol=1e-4)
    np.testing.assert_allclose(rotation[0], DOWN, atol=1e-3)


def test_teacher_moves_slowly_and_smoothly(demo_c):
    assert demo_c.outcome.success, demo_c.outcome.reason
    speed = np.abs(np.diff(demo_c.commands[:, :7], axis=0)).max() * 10  # rad/s at 10 Hz
    assert speed < 0.6, f"fastest joint command {speed:.2f} rad/s: a joystick teacher is slow"


def lag(commands: np.ndarray, measured: np.ndarray) -> float:
    """RMS arm-joint error between each command and the joints measured when the next one is sent."""
    return float(np.sqrt(np.mean(np.square(measured[1:, :7] - commands[:-1, :7]))))


def test_replay_open_loop_at_1x_succeeds_and_3x_lags(task, demo_c):
    task.reset("C", HOME)
    slow = lag(demo_c.commands, task.play(demo_c.commands, 0.1))
    assert task.outcome().success, task.outcome().reason
    task.reset("C", HOME)
    fast = lag(demo_c.commands, task.play(demo_c.commands, 0.1 / 3))
    assert fast > 2 * slow, f"3x lag {fast:.4f} rad should be well above 1x lag {slow:.4f} rad"


def test_collected_dataset_passes_validation(tmp_path):
    config = CollectConfig(positions=("A",), per_position=1, seed=3, jitter=0.002)
    teacher = TeacherConfig(steps=400)
    demos, seeds = collect(config, teacher, progress=False)
    save_dataset(to_dataset(demos, seeds, config, teacher), tmp_path)
    data = load_dataset(tmp_path)
    assert data.shape == (1, 400, 8) and data.meta["positions"] == ["A"] and data.meta["rate_hz"] == 10.0
    assert data.meta["joint_names"][7] == "finger_joint1"
