import numpy as np
import pytest

from robot.analyze import hand_positions
from robot.closes import close_steps, markdown, position_closes, summary, trial_closes
from robot.fk_pinocchio import PinocchioFK
from robot.scene import POSITIONS, Layout
from robot.synthetic import nominal_path
from robot.trajectories import TrialSet
from robot.urdf import ARM_URDF, HAND_FRAME, read_joints


def test_close_steps_are_where_the_fingers_close_from_open():
    fingers = np.array([0.04, 0.037, 0.035, 0.0365, 0.035, 0.04, 0.03, 0.037, 0.03, 0.039, 0.03])
    # a wide grasp hovering about 36 mm is one close; 37 mm is not open again, so 0.03 after it is no new close
    assert close_steps(fingers) == [2, 6, 10]


def test_sink_is_the_lowest_height_after_the_close():
    fingers = np.array([0.04, 0.03, 0.03, 0.03, 0.03, 0.04])
    hand = np.zeros((6, 3))
    hand[:, 1] = 0.012
    hand[:, 2] = [0.10, 0.095, 0.093, 0.094, 0.080, 0.1]  # 0.080 lies past the 2-step window
    (got,) = trial_closes(hand, fingers, stack_y=0.01, window=2)
    assert got == {"step": 1, "dy_mm": 2.0, "z_mm": 95.0, "sink_mm": -2.0}
    hand[2:, 2] = 0.099  # rising after the close: no sink
    assert trial_closes(hand, fingers, 0.01, 2)[0]["sink_mm"] == 0.0


def test_closes_follow_the_hand_by_independent_kinematics():
    import hsarnn

    steps = 60
    trial = nominal_path(steps)
    trial[:, 7] = np.where((np.arange(steps) // 15) % 2 == 1, 0.03, 0.04)  # closes at 15 and 45
    names = tuple(read_joints(ARM_URDF).names)
    trials = TrialSet("m", "D", trial[None], trial[None], names, np.array([True]), 30.0)
    (got,) = position_closes(trials, hand_positions(hsarnn.Kinematics(str(ARM_URDF)), trials, trial[None], HAND_FRAME))
    assert [c["step"] for c in got["closes"]] == [15, 45] and got["success"] is True
    hand = PinocchioFK(ARM_URDF).forward(trial, HAND_FRAME)[0]
    for c in got["closes"]:
        s = c["step"]
        assert c["dy_mm"] == pytest.approx((hand[s, 1] - POSITIONS["D"]) * 1000, abs=0.06)
        assert c["z_mm"] == pytest.approx(hand[s, 2] * 1000, abs=0.06)
        assert c["sink_mm"] == pytest.approx((hand[s:s + 31, 2].min() - hand[s, 2]) * 1000, abs=0.11)  # 1 s at 30 Hz
    # the fingers open at 30 from the first grasp: the first release, against the first bottom cup's place at D
    (release,) = got["releases"]
    assert release["step"] == 30
    left = Layout().pyramid("D")[0]
    assert left[1] == pytest.approx(POSITIONS["D"] - 0.0415)
    assert release["dy_mm"] == pytest.approx((hand[30, 1] - left[1]) * 1000, abs=0.06)


def test_the_summary_gives_each_close_and_release_over_the_trials():
    close = lambda dy: {"dy_mm": dy, "z_mm": 100.0, "sink_mm": 0.0}
    trials = [{"success": True, "closes": [close(2.0), close(10.0)], "releases": [{"dy_mm": -4.0}]},
              {"success": False, "closes": [close(4.0)], "releases": [{"dy_mm": 6.0}, {"dy_mm": 1.0}],
               "stack_offset_mm": [1.5, -2.0]}]
    assert summary(trials) == ["50", "+3 ± 1", "+10 ± 0", "", "+1 ± 5", "+1 ± 0"]
    text = markdown({"m": {"B": trials}})
    assert "| B | 50 | +3 ± 1 | +10 ± 0 |  | +1 ± 5 | +1 ± 0 |" in text
    assert "| 0 | yes | +2 / 100 / 0.0; +10 / 100 / 0.0 | -4 |  |" in text  # a file without the stack's offset
    assert "| 1 | no | +4 / 100 / 0.0 | +6; +1 | +1.5, -2.0 |" in text


def test_a_position_off_the_line_is_refused():
    trial = nominal_path(5)
    trials = TrialSet("m", "F", trial[None], trial[None], tuple(read_joints(ARM_URDF).names), None, 10.0)
    with pytest.raises(ValueError, match="position 'F'"):
        position_closes(trials, np.zeros((1, 5, 3)))
