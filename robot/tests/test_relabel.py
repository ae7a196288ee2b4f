import numpy as np
import pytest

from robot.relabel import align, lesson_phases, relabelled_targets, trial_phases


def _column(values):
    return np.asarray(values, dtype=float)[:, None]


def test_alignment_of_a_trial_that_dwells_is_the_hand_computed_warp():
    # trial 0, 1, 1, 2 against lesson 0, 1, 2 in one phase: the dwell at 1 matches lesson step 1 twice
    index = align(_column([0, 1, 1, 2]), _column([0, 1, 2]), np.zeros(4, int), np.zeros(3, int))
    np.testing.assert_array_equal(index, [0, 1, 1, 2])
    # a trial that stops early ends wherever in the lesson it fits best
    np.testing.assert_array_equal(align(_column([0, 1]), _column([0, 1, 2, 3]), np.zeros(2, int), np.zeros(4, int)), [0, 1])
    # a trial step matched with several lesson steps (the trial is faster) takes the last of them
    np.testing.assert_array_equal(align(_column([0, 1, 3]), _column([0, 1, 2.5, 3]), np.zeros(3, int), np.zeros(4, int)),
                                  [0, 1, 3])


def test_phases_count_grasps_and_releases():
    fingers = np.array([40, 40, 34, 30, 30, 37, 40, 40, 31.0]) * 1e-3
    np.testing.assert_array_equal(lesson_phases(fingers), [0, 0, 1, 1, 1, 2, 2, 2, 3])
    # held after each step; the observation before a step sees the hand as the step before left it
    np.testing.assert_array_equal(trial_phases(np.array([-1, 0, 0, -1, -1, 2])), [0, 0, 1, 1, 2, 2])


def _lesson():
    """A reach (joint 0 from 0 to 1 over steps 0..9), a grasp (the fingers from 1 to 0 at step 10), a lift (joint 0
    from 1 to 2 over steps 11..19)."""
    reach = np.linspace(0.0, 1.0, 10)
    arm = np.concatenate([reach, [1.0], np.linspace(1.1, 2.0, 9)])
    fingers = np.where(np.arange(20) < 10, 1.0, 0.0)
    return np.stack([arm, fingers], axis=1).astype(np.float32)  # the datasets' dtype, which the targets keep


def test_a_late_grasp_is_taught_to_close_and_then_to_go_on_as_the_lesson():
    lesson = _lesson()
    lesson_phase = lesson_phases(lesson[:, 1])
    # the trial arrives on time, waits five steps with the fingers open, then closes and lifts as the lesson did
    trial = np.concatenate([lesson[:10], np.repeat(lesson[9:10], 5, axis=0), lesson[10:15]])
    held = np.where(np.arange(20) >= 14, 0, -1)  # the hand holds the cup after the close at step 15's command...
    phase = trial_phases(held)  # ...so the observations from step 15 on are in the holding phase
    assert phase[14] == 0 and phase[15] == 1
    index = align(trial, lesson, phase, lesson_phase)
    np.testing.assert_array_equal(index[:15], list(range(10)) + [9] * 5)
    np.testing.assert_array_equal(index[15:], [10, 11, 12, 13, 14])
    targets = relabelled_targets(trial, lesson, index)
    assert np.isnan(targets[0]).all()
    # the first waiting step (9) is taught the lesson's next step, to close the fingers; the dwell after it is not
    # taught (relabelled_targets: a reading one step on, taught at every step of a dwell, would hold it)
    np.testing.assert_array_equal(targets[10], lesson[10])
    assert np.isnan(targets[11:16]).all()
    np.testing.assert_array_equal(targets[16:], lesson[11:15])


def test_steps_in_a_phase_the_lesson_never_reaches_are_not_taught():
    lesson = _lesson()
    trial = lesson.copy()
    held = np.where(np.arange(20) >= 9, 0, -1)
    held[15:] = -1  # the trial lets the cup go at step 15: a phase that the lesson (which never opens) lacks
    index = align(trial, lesson, trial_phases(held), lesson_phases(lesson[:, 1]))
    assert (index[:16] >= 0).all() and (index[16:] == -1).all()
    targets = relabelled_targets(trial, lesson, index)
    assert np.isfinite(targets[1:17]).all() and np.isnan(targets[17:]).all()


def test_a_trial_that_starts_in_a_phase_the_lesson_lacks_has_no_labels():
    lesson = np.zeros((5, 2))  # fingers never move: one phase
    index = align(np.zeros((4, 2)), lesson, np.array([1, 1, 1, 1]), lesson_phases(lesson[:, 1]))
    assert (index == -1).all()


@pytest.mark.parametrize("wrong", ["held", "lesson"])
def test_phases_must_match_for_steps_to_match(wrong):
    # the same poses in different phases never pair: the hand over the stack before and after a grasp
    lesson, trial = _column([0, 1, 0, 1]), _column([0, 1, 0, 1])
    lesson_phase, trial_phase = np.array([0, 0, 1, 1]), np.array([0, 0, 1, 1])
    if wrong == "held":
        trial_phase = np.array([0, 0, 0, 1])
    else:
        lesson_phase = np.array([0, 1, 1, 1])
    index = align(trial, lesson, trial_phase, lesson_phase)
    assert all(lesson_phase[s] == trial_phase[t] for t, s in enumerate(index))


def test_relabel_writes_the_lessons_and_labelled_trials_that_train(demo_c, tmp_path):
    """`hsarnn relabel` on the teacher's lesson at C, cut to its first 60 steps (the reach and the first grasp), with
    an untrained model: the dataset holds the lesson with its own joints as targets and each trial with targets
    that are rows of the lesson, in the lesson's order, one step after the trial's; `hsarnn train` takes it."""
    import json

    import torch

    from reference.artifact import save_artifact
    from reference.config import named_config
    from reference.data import Dataset, load_dataset, save_dataset
    from reference.model import DPLModel
    from robot.cli import main

    steps = 60
    joints = demo_c.joints[:steps].astype(np.float32)
    span = joints.max(0) - joints.min(0) + 1e-3
    bounds = np.stack([joints.min(0) - 0.5 * span, joints.max(0) + 0.5 * span]).astype(np.float32)
    save_dataset(Dataset(demo_c.images[None, :steps], joints[None], bounds, {"rate_hz": 10.0, "positions": ["C"]}),
                 tmp_path / "lessons")
    torch.manual_seed(0)
    save_artifact(DPLModel(named_config("sarnn")), bounds, tmp_path / "model.safetensors")
    main(["relabel", "--model", str(tmp_path / "model.safetensors"), "--data", str(tmp_path / "lessons"),
          "--out", str(tmp_path / "relabelled"), "--trials", "2", "--seed", "7", "--feedback", "0.5"])
    data = load_dataset(tmp_path / "relabelled")
    assert data.shape == (3, steps, 8) and data.meta["positions"] == ["C", "C", "C"]
    np.testing.assert_array_equal(data.targets[0], joints)
    record = data.meta["relabelled"]
    assert record["feedback"] == 0.5 and [r["trial"] for r in record["rollouts"]] == [0, 1]
    for n, rollout in zip((1, 2), record["rollouts"]):
        labelled = ~np.isnan(data.targets[n]).all(-1)
        assert not labelled[0] and labelled.sum() == rollout["steps_taught"] > 0
        rows = [int(np.flatnonzero((joints == row).all(-1))[0]) for row in data.targets[n][labelled]]
        assert rows == sorted(rows) and min(rows) >= 1  # a lesson step's successor, never the lesson's first
    assert not np.array_equal(data.joints[1], data.joints[2])  # the trials' seeds move the cups differently
    main(["train", "--model", "sarnn", "--data", str(tmp_path / "relabelled"), "--out", str(tmp_path / "run"),
          "--preset", "quick", "--epochs", "1", "--threads", "1"])
    row = json.loads((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()[-1])
    assert row["epoch"] == 1 and np.isfinite(row["joint_loss"])


def _lesson_at(y, ik):
    """A 4-step lesson reaching down towards (0.45, y), fingers closing."""
    from robot.ik import DOWN

    seed, rows = None, []
    for step, z in enumerate(np.linspace(0.25, 0.10, 4)):
        seed = ik.solve([0.45, y, z], DOWN, seed=seed)
        rows.append(np.r_[seed, 0.04 - 0.003 * step])
    return np.array(rows)


@pytest.mark.parametrize("position, neighbours, share", [("D", (1, 2), 0.5), ("B", (0, 1), 0.5)])
def test_an_untaught_position_is_labelled_from_its_neighbours_hand_mix(position, neighbours, share):
    """At D (Y 0.05) the expert puts the hand halfway between C's (0) and E's (0.10) hands; at a taught position it
    is the lesson itself."""
    from robot.ik import ArmIK
    from robot.relabel import experts
    from robot.urdf import HAND_FRAME

    ik = ArmIK()
    names = [f"joint{i}" for i in range(1, 8)] + ["finger_joint1"]
    joints = np.stack([_lesson_at(y, ik) for y in (-0.10, 0.0, 0.10)])
    (name, lesson, expert), = experts(joints, ["A", "C", "E"], position, names)
    assert lesson is None and name == f"lesson {neighbours[0]} x 0.5 + lesson {neighbours[1]} x 0.5"
    hands = [ik.fk.forward(joints[n], HAND_FRAME, names)[0] for n in neighbours]
    mixed = ik.fk.forward(expert, HAND_FRAME, names)[0]
    assert np.abs(mixed - (share * hands[0] + (1 - share) * hands[1])).max() < 1e-5
    assert np.abs(mixed[:, 1] - {"B": -0.05, "D": 0.05}[position]).max() < 1e-5
    (name, lesson, expert), = experts(joints, ["A", "C", "E"], "C", names)
    assert name == "lesson 1" and lesson == 1 and np.array_equal(expert, joints[1])


def test_a_position_past_the_lessons_is_refused():
    from robot.relabel import experts

    with pytest.raises(ValueError, match="position A is not between two of the lessons' positions"):
        experts(np.zeros((2, 4, 8)), ["C", "E"], "A", None)
    with pytest.raises(ValueError, match="'Q' is not one of"):
        experts(np.zeros((2, 4, 8)), ["C", "E"], "Q", None)
    with pytest.raises(ValueError, match="'lab' is not one of"):
        experts(np.zeros((2, 4, 8)), ["C", "lab"], "D", None)


def test_relabel_at_a_position_between_the_lessons_labels_from_their_mix(demo_c, tmp_path):
    """`hsarnn relabel --positions D` with C's 60-step lesson given as the lessons at C and at E: D's trials are
    labelled from the two lessons' hand mix (here the lesson itself, both being the same), in the lesson's order."""
    import torch

    from reference.artifact import save_artifact
    from reference.config import named_config
    from reference.data import Dataset, load_dataset, save_dataset
    from reference.model import DPLModel
    from robot.cli import main

    steps = 60
    joints = demo_c.joints[:steps].astype(np.float32)
    span = joints.max(0) - joints.min(0) + 1e-3
    bounds = np.stack([joints.min(0) - 0.5 * span, joints.max(0) + 0.5 * span]).astype(np.float32)
    names = [f"joint{i}" for i in range(1, 8)] + ["finger_joint1"]
    save_dataset(Dataset(np.stack([demo_c.images[:steps]] * 2), np.stack([joints] * 2), bounds,
                         {"rate_hz": 10.0, "positions": ["C", "E"], "joint_names": names}), tmp_path / "lessons")
    torch.manual_seed(0)
    save_artifact(DPLModel(named_config("sarnn")), bounds, tmp_path / "model.safetensors")
    main(["relabel", "--model", str(tmp_path / "model.safetensors"), "--data", str(tmp_path / "lessons"),
          "--out", str(tmp_path / "relabelled"), "--trials", "1", "--positions", "D"])
    data = load_dataset(tmp_path / "relabelled")
    assert data.meta["positions"] == ["C", "E", "D"] and data.meta["relabelled"]["positions"] == ["D"]
    (rollout,) = data.meta["relabelled"]["rollouts"]
    assert rollout["expert"] == "lesson 0 x 0.5 + lesson 1 x 0.5" and rollout["lesson"] is None
    labelled = ~np.isnan(data.targets[2]).all(-1)
    assert labelled.sum() == rollout["steps_taught"] > 0
    # the mix of a lesson with itself is the lesson, to the IK's tolerance
    rows = [int(np.abs(joints - row).max(-1).argmin()) for row in data.targets[2][labelled]]
    assert np.abs(data.targets[2][labelled] - joints[rows]).max() < 1e-3
    assert rows == sorted(rows) and min(rows) >= 1
