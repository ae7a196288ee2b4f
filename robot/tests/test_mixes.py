import numpy as np
import pytest

from robot.ik import DOWN, ArmIK
from robot.mixes import hand_mix, hand_mix_table, mix_weights
from robot.urdf import HAND_FRAME

NAMES = [f"joint{i}" for i in range(1, 8)] + ["finger_joint1"]


@pytest.fixture(scope="module")
def lessons():
    """Two 6-step lessons, the hand going down to a grasp 20 cm apart along Y, fingers closing, wrists turned apart."""
    ik = ArmIK()
    out = []
    for y, yaw in ((-0.10, 0.3), (0.10, -0.2)):
        turn = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        seed, rows = None, []
        for step, z in enumerate(np.linspace(0.25, 0.08, 6)):
            seed = ik.solve([0.45, y, z], turn @ DOWN, seed=seed)
            rows.append(np.r_[seed, 0.04 - 0.002 * step])
        out.append(np.array(rows))
    return ik, out


def test_a_hand_mix_puts_the_hand_at_the_mix_of_the_lessons_hands(lessons):
    ik, (first, second) = lessons
    mixed = hand_mix(first, second, mix_weights(5), NAMES, ik)
    assert np.allclose(mixed[0], second) and np.allclose(mixed[-1], first)
    p1, r1 = ik.fk.forward(first, HAND_FRAME, NAMES)
    p2, r2 = ik.fk.forward(second, HAND_FRAME, NAMES)
    for g, lam in enumerate(mix_weights(5)):
        position, rotation = ik.fk.forward(mixed[g], HAND_FRAME, NAMES)
        assert np.abs(position - (lam * p1 + (1 - lam) * p2)).max() < 1e-5
        # the hand stays pointing down, turned by the lessons' turns mixed (0.3 and -0.2 rad)
        assert np.allclose(rotation[:, :, 2], [0.0, 0.0, -1.0], atol=1e-5)
        yaw = np.arctan2(rotation[:, 1, 1], rotation[:, 0, 1])
        assert np.allclose(yaw, lam * 0.3 + (1 - lam) * -0.2, atol=1e-4)
        assert np.allclose(mixed[g, :, 7], lam * first[:, 7] + (1 - lam) * second[:, 7])
    # the joint-space midpoint, which the hand mix replaces, is millimetres off
    linear, _ = ik.fk.forward(0.5 * (first + second), HAND_FRAME, NAMES)
    assert np.abs(linear - 0.5 * (p1 + p2)).max() > 1e-3


def test_the_table_holds_each_pair_both_ways_and_nan_where_not_mixed(lessons):
    _, (first, second) = lessons
    joints = np.stack([first, second, first])
    pairs = np.array([[False, True, False], [True, False, False], [False, False, False]])
    table = hand_mix_table(joints, pairs, NAMES, count=3, progress=False)
    assert table.shape == (3, 3, 3, 6, 8)
    assert np.allclose(table[0, 1], table[1, 0, ::-1])
    assert np.allclose(table[0, 1, -1], first) and np.allclose(table[0, 1, 0], second)
    assert np.isnan(table[0, 2]).all() and np.isnan(table[2, 2]).all()
    with pytest.raises(ValueError, match="2 or more"):
        mix_weights(1)
