import numpy as np

from robot.teacher import TeacherConfig
from robot.tolerance import ToleranceConfig, lessons_teacher, measure, table


def test_the_lessons_teacher_is_read_back_from_their_dataset(tmp_path):
    """robot.collect's dataset.json round-trips to the TeacherConfig that wrote it, the lessons' length as steps."""
    from reference.data import save_dataset
    from robot.collect import CollectConfig, to_dataset
    from robot.task import Outcome
    from robot.teacher import Demonstration

    teacher = TeacherConfig(steps=5, tempo=0.1, wrist_turn=0.5, gripper_step=True, settle_seconds=0.0,
                            gripper_seconds=0.2, close_lift=0.007, aim_error=0.002)
    demo = Demonstration("C", np.zeros((5, 8, 8, 3), np.uint8), np.random.default_rng(0).normal(size=(5, 8)),
                         np.zeros((5, 8)), Outcome(True, "stacked"))
    save_dataset(to_dataset([demo], [0], CollectConfig(("C",)), teacher), tmp_path / "lessons")
    assert lessons_teacher(tmp_path / "lessons") == teacher


def test_a_hand_that_sinks_while_closing_lifts_the_nested_cup_and_one_that_rises_does_not():
    """The eighth sitting's press, reproduced without a model: at D, 1x, the teacher stacks when its hand rises
    7 mm as the fingers close (the lessons' close lift), and lifts the cup below with the one it takes when its hand
    goes 4 mm down instead."""
    config = ToleranceConfig(position="D", dy=(0.0,), close_z=(0.007, -0.004))
    teacher = TeacherConfig(wrist_turn=0.5, gripper_step=True, settle_seconds=0.0, gripper_seconds=0.0,
                            close_lift=0.007)
    rise, sink = measure(teacher, config, progress=False)
    assert rise["success"] and rise["carried"] == [] and rise["cups_grasped"] == 3
    assert not sink["success"] and sink["carried"]
    lines = table([rise, sink], config).splitlines()
    assert lines[2] == "| dy | +7 mm | -4 mm |"
    assert lines[4].startswith("| 0 mm | stacked | ") and lines[4].endswith(f"({len(sink['carried'])}) |")
