"""The scripted teacher does the whole task everywhere at 1x, 2x and 3x; the
measured joints of its recordings replay open loop at 1x, and at 3x the arm
lags more; the dataset it writes passes the reference's validation and names
the servos it was recorded with."""

from __future__ import annotations

import numpy as np
import pytest

from reference.data import load_dataset, save_dataset
from robot.collect import CollectConfig, collect, to_dataset
from robot.scene import POSITIONS
from robot.servo import ServoConfig
from robot.task import StackingTask
from robot.teacher import HOME, OPEN, Teacher, TeacherConfig


@pytest.mark.parametrize("speed", [1, 2, 3])
@pytest.mark.parametrize("position", list(POSITIONS))
def test_teacher_stacks_at_every_position_and_speed(task, position, speed):
    """The task is feasible at every evaluated speed: the teacher itself, k times faster (same 400 steps at 10k Hz,
    replanned per cup, closed loop), stacks the cups. One seed per case here; the README has more."""
    task.reset(position, HOME, jitter=0.003, rng=np.random.default_rng([speed, ord(position)]))
    demo = Teacher(TeacherConfig(rate_hz=10.0 * speed)).run(task, position, image_noise=0.01, rng=np.random.default_rng(speed))
    task.advance(1.0)
    assert task.outcome().success, task.outcome().reason
    assert task.grasped == {0, 1, 2}
    assert demo.images.shape == (400, 64, 64, 3) and demo.joints.shape == (400, 8)


def test_home_is_the_hand_pointing_down_above_the_table():
    from robot.ik import DOWN, ArmIK

    position, rotation = ArmIK().fk.forward(HOME, "tcp")
    np.testing.assert_allclose(position[0], [0.35, 0.0, 0.35], atol=1e-4)
    np.testing.assert_allclose(rotation[0], DOWN, atol=1e-3)


def test_teacher_is_slow_enough_for_the_arm_at_3x(demo_c):
    """The 1x plan leaves the arm the room to play it three times faster: its commands, 30 Hz apart, stay within
    Franka's joint speed limits and, to 10% (the plan is timed to the limits on the sampled joint paths), within
    its acceleration limits."""
    from robot.servo import ServoConfig, speed_limits

    assert demo_c.outcome.success, demo_c.outcome.reason
    period = 1 / 30
    velocity = np.diff(demo_c.commands[:, :7], axis=0) / period
    acceleration = np.diff(velocity, axis=0) / period
    config = ServoConfig()
    assert np.all(np.abs(velocity).max(axis=0) <= speed_limits(config)[:7]), np.abs(velocity).max(axis=0)
    assert np.all(np.abs(acceleration).max(axis=0) <= 1.1 * np.array(config.acceleration_limit[:7])), \
        np.abs(acceleration).max(axis=0)


def test_replaying_the_measured_joints_succeeds_at_1x_everywhere_and_lags_at_3x():
    """A model that copies its lesson perfectly commands the next measured joints: sent open loop at 1x, they
    stack the cups at every position a demonstration was recorded at; at 3x the hand lags clearly more."""
    from robot.feasibility import replay_measured
    from robot.fk_pinocchio import PinocchioFK
    from robot.urdf import ARM_URDF

    config = CollectConfig(jitter=0.003)
    demos, seeds = collect(config, progress=False)
    task, fk = StackingTask(), PinocchioFK(ARM_URDF)
    try:
        for demo, seed in zip(demos, seeds):
            slow = replay_measured(task, fk, demo, 1, seed, config.jitter)
            assert slow.success, f"{demo.position}: {slow.reason}"
        fast = replay_measured(task, fk, demos[1], 3, seeds[1], config.jitter)
    finally:
        task.close()
    assert fast.hand_lag_mean_mm > 2 * slow.hand_lag_mean_mm, (fast, slow)
def test_collected_dataset_passes_validation(tmp_path):
    config = CollectConfig(positions=("A",), per_position=1, seed=3, jitter=0.002)
    teacher = TeacherConfig(steps=400)
    demos, seeds = collect(config, teacher, progress=False)
    save_dataset(to_dataset(demos, seeds, config, teacher), tmp_path)
    data = load_dataset(tmp_path)
    assert data.shape == (1, 400, 8) and data.meta["positions"] == ["A"] and data.meta["rate_hz"] == 10.0
    assert data.meta["joint_names"][7] == "finger_joint1"
    assert data.meta["servo"] == ServoConfig().to_dict()


def test_a_lesson_that_lifted_a_nested_cup_is_taught_again(monkeypatch):
    """collect keeps a lesson only if it stacked without lifting a nested cup with the held one: the first attempt,
    made to record such a cup, is replaced by the next attempt's seed."""
    original, calls = Teacher.run, []

    def wedging_once(self, task, *args, **kwargs):
        demo = original(self, task, *args, **kwargs)
        calls.append(demo.outcome.success)
        if len(calls) == 1:
            task.carried.add((1, 0))
        return demo

    monkeypatch.setattr(Teacher, "run", wedging_once)
    demos, seeds = collect(CollectConfig(positions=("C",), per_position=1, seed=0), TeacherConfig(), progress=False)
    assert calls == [True, True] and seeds == [1000] and len(demos) == 1


def test_train_warns_about_demonstrations_of_another_arm(capsys, tmp_path):
    from robot.cli import _warn_if_recorded_on_another_arm

    current = ServoConfig().to_dict()
    _warn_if_recorded_on_another_arm({"servo": current}, tmp_path)
    _warn_if_recorded_on_another_arm({}, tmp_path)  # a dataset from elsewhere (a real robot's) has no record
    assert capsys.readouterr().err == ""
    _warn_if_recorded_on_another_arm({"servo": {**current, "kd": [0.0] * 8}}, tmp_path)
    err = capsys.readouterr().err
    assert "warning" in err and "kd" in err and str(tmp_path) in err


def _closing_steps(demo, below: float = OPEN - 1e-6) -> np.ndarray:
    """The steps at which the finger command falls below `below` (by default: starts to close), one per grasp."""
    closing = demo.commands[:, 7] < below
    return np.flatnonzero(closing[1:] & ~closing[:-1]) + 1


def _held_readings_mm(demo) -> np.ndarray:
    """The fingers' reading (mm) 6 periods after each closing command: on the cup, before the lift."""
    return demo.joints[_closing_steps(demo, 0.035) + 6, 7] * 1000


def test_a_grasp_aimed_off_the_axis_stalls_the_fingers_wider_and_the_lesson_still_stacks(task, demo_c):
    """TeacherConfig.aim_error: each grasp aims U(-a, a) off the cup's axis along the fingers (one draw per cup from
    the run's generator), and the fingers, stopped by the far wall, read wider the further off they aim (measured:
    about 30.3, 31.5 and 32.4 mm at 1.3, 2.8 and 4.0 mm), where the centred lesson's read 30 mm."""
    task.reset("C", HOME)
    aimed = Teacher(TeacherConfig(aim_error=0.005)).run(task, "C", rng=np.random.default_rng(7))
    assert aimed.outcome.success, aimed.outcome.reason
    aims = np.abs(np.random.default_rng(7).uniform(-0.005, 0.005, size=3)) * 1000
    held, centred = _held_readings_mm(aimed), _held_readings_mm(demo_c)
    assert len(held) == 3 and np.all(np.abs(centred - 30.0) < 0.5)
    assert list(np.argsort(held)) == list(np.argsort(aims))
    assert held.max() - centred.max() > 1.5  # the 4 mm aim


def test_a_lesson_with_tempo_gives_each_cup_its_drawn_share_and_still_stacks(task, demo_c):
    """TeacherConfig.tempo: the three cups' shares of the 378 steps follow one U(0.8, 1.2) draw each from the run's
    generator, rescaled to the same total; within its share a cup's moves stretch and its pauses (1.6 s) do not,
    so each grasp closes where the nominal lesson's does, its moving time scaled by the share's."""
    task.reset("C", HOME)
    lesson = Teacher(TeacherConfig(tempo=0.2)).run(task, "C", rng=np.random.default_rng(7))
    assert lesson.outcome.success, lesson.outcome.reason
    scale = np.random.default_rng(7).uniform(0.8, 1.2, 3)
    shares = np.diff(np.round(np.r_[0.0, np.cumsum(scale)] / scale.sum() * 378))
    assert shares.sum() == 378 and np.ptp(shares) > 10
    starts, nominal_starts = np.r_[0, np.cumsum(shares)[:2]], np.array([0, 126, 252])
    pauses = 16  # settle 3 + close 5 + settle 3 + open 5 steps per cup
    before = _closing_steps(demo_c) - nominal_starts - 3  # moving steps before the grasp's settle
    expected = starts + 3 + before * (shares - pauses) / (126 - pauses)
    np.testing.assert_allclose(_closing_steps(lesson), expected, atol=2)
    with pytest.raises(ValueError, match="tempo"):
        TeacherConfig(tempo=1.0)


def test_a_lesson_with_a_wrist_turn_grasps_each_cup_turned_by_its_share_and_still_stacks(task, demo_c):
    """TeacherConfig.wrist_turn: the hand takes the first, second and third cup turned by 0, +w and -w about the
    vertical (the fingers' line measured by FK of the joints at each grasp), where the plain lesson's three grasps
    all have the fingers along X; the turn is the last joint's (within 0.05 rad), so the second and third carries,
    12 mm of stack apart in the plain lesson, are a whole radian apart in the pose. A turn past MAX_WRIST_TURN is
    refused."""
    from robot.ik import ArmIK
    from robot.teacher import MAX_WRIST_TURN

    fk = ArmIK().fk

    def finger_yaws(demo) -> np.ndarray:
        rotations = fk.forward(demo.joints[_closing_steps(demo) + 3], "tcp")[1]
        return np.arctan2(rotations[:, 1, 1], rotations[:, 0, 1])  # column 1: the fingers' line

    task.reset("C", HOME)
    turned = Teacher(TeacherConfig(wrist_turn=0.5)).run(task, "C")
    assert turned.outcome.success, turned.outcome.reason
    np.testing.assert_allclose(finger_yaws(demo_c), 0.0, atol=0.01)
    np.testing.assert_allclose(finger_yaws(turned), [0.0, 0.5, -0.5], atol=0.01)
    last_joint = turned.joints[_closing_steps(turned) + 3, 6] - demo_c.joints[_closing_steps(demo_c) + 3, 6]
    np.testing.assert_allclose(last_joint, [0.0, -0.5, 0.5], atol=0.05)
    with pytest.raises(ValueError, match="wrist_turn"):
        TeacherConfig(wrist_turn=MAX_WRIST_TURN + 0.1)


def test_a_lesson_with_gripper_steps_commands_each_opening_at_once_on_the_same_clock_and_still_stacks(task, demo_c):
    """TeacherConfig.gripper_step: each finger command goes from open to closed (and back) in one step, where the
    plain lesson ramps it over the move's minimum-jerk time law; the grasps start at the plain lesson's steps (the
    timing is unchanged), and the fingers' first measured step is then the hand's speed over one period (5 mm at
    1x, ServoConfig.gripper_speed), where the plain lesson's is under a millimetre."""
    task.reset("C", HOME)
    stepped = Teacher(TeacherConfig(gripper_step=True)).run(task, "C")
    assert stepped.outcome.success, stepped.outcome.reason
    np.testing.assert_array_equal(_closing_steps(stepped), _closing_steps(demo_c))
    changes = np.flatnonzero(np.diff(stepped.commands[:, 7]))
    assert len(changes) == 6  # three closes and three opens, each a single step
    ramp = np.flatnonzero(np.diff(demo_c.commands[:, 7]))
    assert len(ramp) > 6 * 3  # the plain lesson's ramps take several steps each
    first_step_mm = lambda demo: np.abs(demo.joints[_closing_steps(demo) + 1, 7] - demo.joints[_closing_steps(demo), 7]) * 1e3
    speed_mm = ServoConfig().gripper_speed * 1e3 / 10.0
    np.testing.assert_allclose(first_step_mm(stepped), speed_mm, rtol=0.15)
    assert first_step_mm(demo_c).max() < 1.0


def test_a_lesson_with_a_close_lift_rises_while_the_fingers_close_and_still_stacks(task, demo_c):
    """TeacherConfig.close_lift: from the step the fingers are told to close, the commanded hand rises without a dip
    (by 0.5 mm within four steps, measured 0.7 to 1.5, where the plain lesson stands still to 0.05 mm) and stops once
    it is close_lift higher, before the lift goes on; a close_lift over half the grasp depth is refused."""
    from robot.ik import ArmIK

    fk = ArmIK().fk
    lift = 0.005
    task.reset("C", HOME)
    config = TeacherConfig(gripper_step=True, settle_seconds=0.0, gripper_seconds=0.0, close_lift=lift)
    lifted = Teacher(config).run(task, "C")
    assert lifted.outcome.success, lifted.outcome.reason

    def rise_mm(demo) -> np.ndarray:  # commanded hand height from the step before each close, over 16 steps
        z = fk.forward(demo.commands, "tcp")[0][:, 2]
        return np.array([z[c - 1:c + 15] - z[c - 1] for c in _closing_steps(demo)]) * 1e3

    for rise in rise_mm(lifted):
        low = int(np.argmin(rise[:3]))  # the descent's last tenth of a millimetre may come with the close
        assert rise[low] > -0.15 and rise[4] - rise[low] > 0.5 and np.diff(rise[low:]).min() > -1e-6
        stop = int(np.argmin(np.diff(rise)[3:])) + 3  # the slowest step after the start: the creep's end
        assert abs(rise[stop] - rise[low] - lift * 1e3) < 0.3 and np.diff(rise)[stop] < 0.3
    assert np.abs(rise_mm(demo_c)[:, :5]).max() < 0.05
    with pytest.raises(ValueError, match="close_lift"):
        TeacherConfig(close_lift=TeacherConfig().grasp_depth / 2 + 1e-3)


def test_hsarnn_collect_passes_the_gripper_step_and_the_pauses_to_the_teacher_and_records_them(tmp_path):
    """`hsarnn collect --gripper-step --settle 0 --gripper-pause 0 --close-lift 0.005`: dataset.json names the four,
    and the lesson shows the first three: the fingers' reading falls by the hand's 5 mm in one step, with the arm
    still arriving two steps before (with the default settle it stands still there)."""
    import json

    from robot.cli import main

    assert main(["collect", "--out", str(tmp_path), "--positions", "C", "--gripper-step", "--settle", "0",
                 "--gripper-pause", "0", "--close-lift", "0.005"]) == 0
    meta = json.loads((tmp_path / "dataset.json").read_text())
    recorded = meta["gripper_step"], meta["settle_s"], meta["gripper_pause_s"], meta["close_lift_m"]
    assert recorded == (True, 0.0, 0.0, 0.005)
    joints = load_dataset(tmp_path).joints[0]
    first = int(np.flatnonzero(np.diff(joints[:, 7]) < -0.004)[0])  # the first closing step (5 mm a step)
    arm_moves = np.abs(np.diff(joints[:, :7], axis=0)).max(axis=1)
    assert arm_moves[first - 2] > 1e-3  # the arm was still arriving two steps before: no settle


def test_a_blind_teacher_grasps_where_the_taught_position_puts_the_cups_and_its_lesson_shows_the_stall(task, demo_c):
    """TeacherConfig.blind: with the stack moved 4 mm along the fingers (+X), the blind teacher's hand closes on the
    first cup where the nominal lesson's did (the taught plan, to well under the move), the seeing teacher's 4 mm
    away (on the cup's axis), and only the blind lesson's fingers stall wider than the nominal 30 mm (measured: 33.1
    mm, as a replaying model's at A with the cups 4 to 5 mm off its lesson's; the seeing teacher's 30.0 mm). Both
    lessons stack (this blind one lifts a nested cup with the held one, which `collect` would refuse)."""
    from robot.ik import ArmIK

    fk = ArmIK().fk

    def first_grasp(demo) -> np.ndarray:
        close = np.flatnonzero(demo.commands[:, 7] < 0.035)[0]
        return fk.forward(demo.joints[[close]], "tcp")[0][0] * 1000

    lessons = {}
    for blind in (False, True):
        task.reset("C", HOME, offset=np.array([0.004, 0.0]))
        lessons[blind] = Teacher(TeacherConfig(blind=blind)).run(task, "C")
        assert lessons[blind].outcome.success, (blind, lessons[blind].outcome.reason)
    nominal = first_grasp(demo_c)
    np.testing.assert_allclose(first_grasp(lessons[True])[:2], nominal[:2], atol=0.5)
    np.testing.assert_allclose(first_grasp(lessons[False])[:2], nominal[:2] + [4.0, 0.0], atol=0.5)
    assert _held_readings_mm(lessons[True])[0] > _held_readings_mm(demo_c)[0] + 1.0
    assert abs(_held_readings_mm(lessons[False])[0] - _held_readings_mm(demo_c)[0]) < 0.5


@pytest.mark.parametrize("shift_mm", [-5.0, 5.0])
def test_replay_grasps_cups_moved_5_mm_along_the_fingers(task, demo_c, shift_mm):
    """The grasp rule's 12 mm axis tolerance holds along the fingers' line too: the nominal lesson's joints, replayed
    open loop with the whole stack moved 5 mm along the fingers (world x at the grasp), still take all three cups
    and stack them. (Measured against the cup's radius alone, the stalled fingers stayed 5 mm beyond it: no grasp.)"""
    from robot.scene import cup_qpos

    task.reset("C", HOME)
    for i in range(task.cups):
        task.data.qpos[cup_qpos(task.model, i).start] += shift_mm / 1000
    task.play(demo_c.joints[1:], 0.1)
    task.advance(1.0)
    assert task.grasped == {0, 1, 2}
    assert task.outcome().success, task.outcome().reason


def test_an_open_hand_grasps_nothing(task, demo_c):
    """A grasp needs fingers commanded to close. The lesson's arm motion with the stack moved 9 mm along the
    fingers, its gripper commanded wide open throughout: the hand passes within the grasp distance of each cup's
    wall (checked here, so the rule's command condition is what refuses it) and takes no cup; the same motion with
    the lesson's own gripper commands takes the first."""
    from robot.scene import cup_qpos
    from robot.servo import ARM

    def replay(open_hand: bool) -> bool:
        task.reset("C", HOME)
        for i in range(task.cups):
            task.data.qpos[cup_qpos(task.model, i).start] += 0.009
        within_reach = False
        for command in demo_c.joints[1:]:
            task.command(np.r_[command[:ARM], task.servo.upper[ARM]] if open_hand else command, 0.1)
            task.advance(0.1)
            within_reach |= any(task._within_grasp(i) for i in range(task.cups))
        return within_reach

    assert replay(open_hand=True), "the open hand never came within the grasp distance: the test shows nothing"
    assert task.grasped == set()
    replay(open_hand=False)
    assert 0 in task.grasped or 2 in task.grasped


@pytest.mark.parametrize("press_mm", [0.0, 2.0])
def test_a_hand_that_goes_on_down_after_taking_the_middle_cup_lifts_the_bottom_one_with_it(task, demo_c, press_mm):
    """The nested cups wedge: the teacher's commands at C, except that for 8 periods after the middle cup (cup1) is
    taken the hand is sent press_mm lower (by IK), wedge the bottom cup (cup0) in it, and the lift carries both, so
    the top cup later lands nested on them ("not on top of the two"); the same commands without the press stack.
    Measured: 1 mm is enough, 0.5 mm is not (the models' failures of this kind press 1 to 11 mm)."""
    from robot.fk_pinocchio import PinocchioFK
    from robot.ik import ArmIK
    from robot.urdf import ARM_URDF, HAND_FRAME

    fk = PinocchioFK(ARM_URDF)
    ik = ArmIK(fk)
    task.reset("C", HOME)
    taken, pressed = None, None  # the period the middle cup was taken in; the hand's target below it
    for t, command in enumerate(demo_c.commands):
        if taken is not None and t < taken + 8:
            command = np.r_[ik.solve(pressed, seed=command[:7]), command[7]]
        task.command(command, 0.1)
        task.advance(0.1)
        if taken is None and task.held == 1:
            taken = t
            pressed = fk.forward(demo_c.commands[taken][None], HAND_FRAME)[0][0] - [0.0, 0.0, press_mm / 1000]
    task.advance(1.0)
    assert taken is not None, "the middle cup was never taken: the test shows nothing"
    assert task.sunk.max() < 2e-4, task.sunk  # the teacher's approach does not push the stack; a press after a grasp is not counted
    if press_mm:
        assert task.carried == {(0, 1)}
        assert not task.outcome().success
    else:
        assert task.carried == set()
        assert task.outcome().success, task.outcome().reason


def test_sunk_is_how_far_a_cup_went_below_its_settled_height_before_the_first_lift(task):
    """The top cup set on the table (its settled height, nested, less the bottom cup's) has sunk by the difference;
    once a cup has risen 5 mm, cups moved further down are not counted."""
    from robot.scene import cup_qpos

    task.reset("C", HOME)
    settled = [task.cup_pose(i)[0][2] for i in range(3)]
    assert task.sunk.max() == 0.0
    top, bottom = cup_qpos(task.model, 2), cup_qpos(task.model, 0)
    task.data.qpos[top] = [0.3, 0.2, task.data.qpos[bottom][2], 1.0, 0.0, 0.0, 0.0]
    task.advance(task.model.opt.timestep)
    assert task.sunk[2] == pytest.approx(settled[2] - task.cup_pose(2)[0][2])
    assert task.sunk[2] == pytest.approx(settled[2] - settled[0], abs=1e-3) and task.sunk[2] > 0.015
    assert task.sunk[:2].max() < 1e-4
    before = task.sunk.copy()
    middle = cup_qpos(task.model, 1)
    task.data.qpos[middle.start + 2] += 0.006
    task.advance(task.model.opt.timestep)
    task.data.qpos[middle] = [0.45, 0.2, task.data.qpos[bottom][2], 1.0, 0.0, 0.0, 0.0]
    task.advance(task.model.opt.timestep)
    assert settled[1] - task.cup_pose(1)[0][2] > 0.005, "the middle cup did not go down: the test shows nothing"
    np.testing.assert_array_equal(task.sunk, before)


@pytest.mark.parametrize("tipped", [False, True])
def test_carried_is_a_cup_raised_upright_not_one_knocked_over(task, tipped):
    """With a cup held, a cup 3 cm above where it stood, upright, counts as carried; one lying on its side (its
    mouth's centre 3.9 cm up too) does not."""
    from robot.scene import cup_qpos

    task.reset("C", HOME)
    task._attach(2)  # held where it stands, so the weld pulls nothing
    pose = cup_qpos(task.model, 0)
    task.data.qpos[pose] = [0.3, 0.2, 0.039, np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0] if tipped \
        else [0.3, 0.2, 0.03, 1.0, 0.0, 0.0, 0.0]
    task.advance(task.model.opt.timestep)
    assert task.carried == (set() if tipped else {(0, 2)})
