import json

import pytest

from reference.record import redeploy


def _shipped(tmp_path, deploy):
    (tmp_path / "m.safetensors").write_bytes(b"weights")
    (tmp_path / "m.json").write_text(json.dumps({"model": "hsarnnst", "model_config": {"joint_dim": 8},
                                                 "deploy": deploy}))
    return tmp_path / "m.safetensors"


def test_a_new_blend_is_recorded_with_the_one_it_replaces(tmp_path):
    model = _shipped(tmp_path, {"feedback": 0.5, "feedback_joints": None})
    redeploy(model, 0.75, None, "3x checks at seed 5")
    redeploy(model, 1.0, (7,), "fingers only")
    record = json.loads((tmp_path / "m.json").read_text())
    assert record["deploy"] == {"feedback": 1.0, "feedback_joints": [7]}
    assert [(h["deploy"], h["replaced_by"], h["reason"]) for h in record["deploy_history"]] == [
        ({"feedback": 0.5, "feedback_joints": None}, {"feedback": 0.75, "feedback_joints": None}, "3x checks at seed 5"),
        ({"feedback": 0.75, "feedback_joints": None}, {"feedback": 1.0, "feedback_joints": [7]}, "fingers only")]
    assert (tmp_path / "m.safetensors").read_bytes() == b"weights"


def test_smoothing_is_recorded_where_it_is_not_0(tmp_path):
    model = _shipped(tmp_path, {"feedback": 0.5, "feedback_joints": None})
    redeploy(model, 0.5, None, "3x with smoothing", smooth=0.5)
    assert json.loads((tmp_path / "m.json").read_text())["deploy"] == {"feedback": 0.5, "feedback_joints": None,
                                                                       "smooth": 0.5}
    redeploy(model, 0.5, None, "without")
    record = json.loads((tmp_path / "m.json").read_text())
    assert record["deploy"] == {"feedback": 0.5, "feedback_joints": None}
    assert record["deploy_history"][-1]["deploy"]["smooth"] == 0.5
    redeploy(model, 0.75, None, "in time", time_smooth=0.3)
    assert json.loads((tmp_path / "m.json").read_text())["deploy"] == {"feedback": 0.75, "feedback_joints": None,
                                                                       "time_smooth": 0.3}


@pytest.mark.parametrize("feedback, joints, reason, smooth, time_smooth, message", [
    (1.5, None, "r", 0.0, 0.0, "feedback: 1.5 is not in"),
    (0.5, (8,), "r", 0.0, 0.0, r"feedback_joints: \[8\] names a joint outside"),
    (0.5, None, " ", 0.0, 0.0, "needs a reason"), (0.5, None, "r", 1.0, 0.0, r"smooth: 1.0 is not in \[0, 1\)"),
    (0.5, None, "r", -0.1, 0.0, "smooth: -0.1 is not in"),
    (0.5, None, "r", 0.0, 1.0, r"time_smooth: 1.0 is not in \[0, 1\)"),
    (0.5, None, "r", 0.5, 0.3, "smooth 0.5 and time_smooth 0.3: one or the other")])
def test_a_bad_blend_leaves_the_record_as_it_was(tmp_path, feedback, joints, reason, smooth, time_smooth, message):
    model = _shipped(tmp_path, {"feedback": 0.5, "feedback_joints": None})
    before = (tmp_path / "m.json").read_text()
    with pytest.raises(ValueError, match=message):
        redeploy(model, feedback, joints, reason, smooth, time_smooth)
    assert (tmp_path / "m.json").read_text() == before


def test_a_model_without_a_record_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"none\.json: missing"):
        redeploy(tmp_path / "none.safetensors", 0.5, None, "r")
