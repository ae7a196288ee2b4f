import numpy as np
import pytest

from robot.analyze import hand_positions
from robot.fk_pinocchio import PinocchioFK
from robot.releases import position_releases, release_steps, trial_releases
from robot.synthetic import nominal_path
from robot.trajectories import TrialSet
from robot.urdf import ARM_URDF, HAND_FRAME, read_joints


def test_release_steps_are_where_the_fingers_open_from_a_grasp():
    fingers = np.array([0.04, 0.03, 0.03, 0.037, 0.039, 0.04, 0.0353, 0.0349, 0.0352, 0.0348, 0.04])
    # 0.04 at the start is open, not a release; a wide grasp hovering about 35 mm is one grasp, released once
    assert release_steps(fingers) == [4, 10]


def test_offsets_are_against_the_lessons_release_of_the_same_rank():
    lesson_fingers = np.array([0.03, 0.04, 0.03, 0.04])
    lesson_hand = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 2, 0]], float)
    fingers = np.array([0.03, 0.03, 0.04, 0.03, 0.04, 0.03, 0.04])  # late, then one release too many
    hand = np.zeros((7, 3))
    hand[2], hand[4] = [1, 0.005, 0], [0, 2, -0.003]
    got = trial_releases(hand, fingers, lesson_hand, lesson_fingers)
    assert got["steps"] == [2, 4, 6] and got["lesson_steps"] == [1, 3]
    assert got["offsets_mm"] == [[0.0, 5.0, 0.0], [0.0, 0.0, -3.0]]


def test_release_offsets_follow_the_hand_by_independent_kinematics():
    import hsarnn

    steps = 60
    lesson = nominal_path(steps)
    lesson[:, 7] = np.where((np.arange(steps) // 15) % 2 == 1, 0.03, 0.04)  # closes at 15 and 45, opens at 30
    trial = lesson.copy()
    trial[:, 0] += 0.02  # the base turned: the hand is elsewhere at every release
    names = tuple(read_joints(ARM_URDF).names)
    trials = TrialSet("m", "A", trial[None], trial[None], names, np.array([False]), 10.0)
    kinematics = hsarnn.Kinematics(str(ARM_URDF))
    (got,) = position_releases(trials, hand_positions(kinematics, trials, trial[None], HAND_FRAME), lesson,
                               hand_positions(kinematics, trials, lesson[None], HAND_FRAME)[0])
    assert got["steps"] == got["lesson_steps"] == [30]
    fk = PinocchioFK(ARM_URDF)
    expected = (fk.forward(trial[30:31], HAND_FRAME)[0] - fk.forward(lesson[30:31], HAND_FRAME)[0])[0] * 1000
    assert np.linalg.norm(expected) > 5  # the test can fail
    assert got["offsets_mm"][0] == pytest.approx(expected.tolist(), abs=0.06)  # rounded to 0.1 mm
    assert got["success"] is False
