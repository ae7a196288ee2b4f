"""`hsarnn reach`: the map from the stack's position to where a policy first closes its fingers, checked on a
policy whose answer is known: the teacher's lesson at C replayed open loop, blind to the stack."""

from __future__ import annotations

import json

import numpy as np

from robot.reach import CLOSING, ReachConfig, markdown, reach_map, write


class Replay:
    """The lesson's commands in order, whatever the camera sees."""

    def __init__(self, commands: np.ndarray):
        self.commands, self.step = commands, 0

    def reset(self) -> None:
        self.step = 0

    def act(self, image, joints):
        command = self.commands[self.step]
        self.step += 1
        return command, np.zeros(10)


def test_a_blind_replay_closes_at_the_lessons_step_and_place_and_takes_the_cup_only_near_its_lesson(task, demo_c, tmp_path):
    config = ReachConfig(step_mm=25.0)
    rows = reach_map(Replay(demo_c.commands), config, task)
    assert [round(r.stack_y * 1000) for r in rows] == list(range(-100, 101, 25))
    close = int(np.argmax(demo_c.commands[:, 7] < CLOSING))  # the lesson's own first close
    hand = [r.hand_y for r in rows]
    assert all(r.closed and r.step == close for r in rows)
    assert max(hand) - min(hand) < 1e-3, "a blind replay must close at the same place wherever the stack is"
    # the lesson's C stack stood at Y 0 (no jitter): its first grasp is over it
    assert abs(np.mean(hand)) < 0.01
    assert [r.grasped for r in rows] == [abs(r.stack_y) < 0.01 for r in rows]
    paths = write("replay", rows, tmp_path, config)
    assert json.loads(paths[0].read_text())["rows"][4]["grasped"] is True
    assert "| +0 (C*) |" in markdown("replay", rows) and paths[2].stat().st_size > 0


def test_reach_runs_each_model_on_the_blend_its_record_deploys_it_with(tmp_path):
    """`hsarnn reach` as `sweep`: a model shipped on a blend reaches as `deployed` runs it, not on measured joints."""
    import pytest
    import torch

    from reference.artifact import save_artifact
    from reference.config import named_config
    from reference.data import synthetic_dataset
    from reference.model import DPLModel
    from robot.cli import main
    from robot.evaluate import EvalConfig, deployed, policy

    torch.manual_seed(3)
    model = tmp_path / "m.safetensors"
    save_artifact(DPLModel(named_config("sarnn")), synthetic_dataset(1, 4, 64, 8, seed=1).joint_bounds, model)
    model.with_suffix(".json").write_text(json.dumps({"deploy": {"feedback": 1.0, "feedback_joints": [7]}}))
    config = ReachConfig(step_mm=100.0)
    expected = reach_map(deployed(policy(model, "rust"), EvalConfig(feedback=1.0, feedback_joints=(7,))), config)
    assert main(["reach", str(model), "--step-mm", "100", "--out", str(tmp_path / "out")]) == 0
    rows = json.loads((tmp_path / "out" / "m_reach.json").read_text())["rows"]
    assert [r["hand_y"] for r in rows] == pytest.approx([r.hand_y for r in expected], abs=1e-9)
    measured = reach_map(policy(model, "rust"), config)  # what reach ran before it read the record
    assert max(abs(r["hand_y"] - m.hand_y) for r, m in zip(rows, measured)) > 1e-4
