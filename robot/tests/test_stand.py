"""`hsarnn stand`: the lessons' waypoints and the model's departures from them, as reference.rollout finds them."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from reference.artifact import load_artifact, save_artifact
from reference.config import named_config
from reference.data import save_dataset, synthetic_dataset
from reference.model import DPLModel
from reference.rollout import standstills
from robot.cli import main


def test_stand_reports_every_waypoint_of_every_lesson_as_standstills_finds_it(tmp_path, capsys):
    data = synthetic_dataset(sequences=2, steps=16, image_size=24, joint_dim=8, seed=5)
    low, high = data.joint_bounds
    data.joints[:, 6:9, :-1] = data.joints[:, 5:6, :-1]  # both lessons rest from step 6 to 8 (the fingers move on)
    data.joints[1, 12:14, :-1] = data.joints[1, 11:12, :-1]  # the second rests again at 12 and 13
    data.joints = np.clip(data.joints, low, high).astype(np.float32)
    data.meta["positions"] = ["A", "C"]
    save_dataset(data, tmp_path / "data")
    torch.manual_seed(0)
    save_artifact(DPLModel(named_config("sarnn", image_size=(24, 24))), data.joint_bounds, tmp_path / "m.safetensors")

    assert main(["stand", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"),
                 "--steps", "4", "--feedback", "0.5", "--out", str(tmp_path / "stand.json")]) == 0
    found = json.loads((tmp_path / "stand.json").read_text())
    model = load_artifact(tmp_path / "m.safetensors").model
    expected = standstills(model, data.image_tensor(), data.joint_tensor(), 4, 0.5)
    assert [(s["lesson"], s["step"], s["departure"]) for s in found["standstills"]] == \
        [(["A", "C"][e.sequence], e.step, e.departure) for e in expected]
    assert {(s["lesson"], s["step"]) for s in found["standstills"]} >= {("A", 6), ("C", 6), ("C", 12)}
    assert found["feedback"] == 0.5 and found["steps"] == 4
    table = capsys.readouterr().out
    assert "| A |" in table and "| C |" in table

    # a shipped record's blend at its joints: the fingers on the model's own commands, the arm measured
    (tmp_path / "m.json").write_text(json.dumps({"deploy": {"feedback": 1.0, "feedback_joints": [7]}}))
    assert main(["stand", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"),
                 "--steps", "4", "--out", str(tmp_path / "fingers.json")]) == 0
    found = json.loads((tmp_path / "fingers.json").read_text())
    assert (found["feedback"], found["feedback_joints"]) == (1.0, [7])
    expected = standstills(model, data.image_tensor(), data.joint_tensor(), 4, 1.0, fed_joints=[7])
    assert [s["departure"] for s in found["standstills"]] == [e.departure for e in expected]
    assert "on the blend 1 at joints 7 (the others measured)" in capsys.readouterr().out

    assert main(["stand", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"),
                 "--steps", "0"]) == 2
    assert "--steps" in capsys.readouterr().err
