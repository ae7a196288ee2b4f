"""`hsarnn train --eval-every`: the simulator judges the current weights in closed
loop during training (in processes of their own), on a tiny run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robot.cli import main
from reference.data import save_dataset, synthetic_dataset
from reference.train import load_checkpoint


def test_train_with_closed_loop_check_logs_success_and_keeps_best(tmp_path):
    data = synthetic_dataset(sequences=1, steps=20, image_size=64, joint_dim=8, seed=1)
    data.meta["positions"] = ["C"]
    save_dataset(data, tmp_path / "data")
    code = main(["train", "--model", "sarnn", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                 "--preset", "quick", "--epochs", "1", "--eval-every", "1", "--eval-speeds", "1,3", "--eval-trials", "1"])
    assert code == 0
    (row,) = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    for key in ("success", "cups_grasped", "success_1x", "success_3x", "cups_grasped_1x", "cups_grasped_3x",
                "success_1x_C", "success_3x_C"):
        assert 0.0 <= row[f"closed_loop_{key}"] <= (3.0 if "cups" in key else 1.0), key
    assert (tmp_path / "run" / "best.safetensors").is_file()
    assert load_checkpoint(tmp_path / "run")["best"]["epoch"] == 1


def test_closed_loop_check_judges_the_positions_it_is_given(tmp_path):
    data = synthetic_dataset(sequences=1, steps=20, image_size=64, joint_dim=8, seed=1)
    data.meta["positions"] = ["C"]
    save_dataset(data, tmp_path / "data")
    code = main(["train", "--model", "sarnn", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                 "--preset", "quick", "--epochs", "1", "--eval-every", "1", "--eval-speeds", "3", "--eval-trials", "1",
                 "--eval-positions", "B, D"])
    assert code == 0
    (row,) = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert {k for k in row if k.startswith("closed_loop_success_3x_")} == {"closed_loop_success_3x_B",
                                                                         "closed_loop_success_3x_D"}


def test_an_unknown_check_position_is_refused_before_training(tmp_path, capsys):
    save_dataset(synthetic_dataset(sequences=1, steps=20, image_size=64, joint_dim=8, seed=1), tmp_path / "data")
    code = main(["train", "--model", "sarnn", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                 "--preset", "quick", "--epochs", "1", "--eval-every", "1", "--eval-positions", "B,F"])
    assert code == 2
    assert "--eval-positions: 'B,F': each must be one of A, B, C, D, E" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("flag, value, field", [("--eval-time-smooth", "1.5", "time_smooth"),
                                                 ("--eval-feedback", "-0.5", "feedback")])
def test_an_out_of_range_check_deploy_is_refused_before_training(tmp_path, capsys, flag, value, field):
    save_dataset(synthetic_dataset(sequences=1, steps=20, image_size=64, joint_dim=8, seed=1), tmp_path / "data")
    code = main(["train", "--model", "sarnn", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                 "--preset", "quick", "--epochs", "1", "--eval-every", "1", flag, value])
    assert code == 2
    assert f"EvalConfig.{field}: {float(value)} is not in [0, 1" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("feedback, joints, time_smooth, flags", [
    (0.0, None, 0.0, ["--feedback", "0.0", "--smooth", "0"]),
    (0.5, (7,), 0.0, ["--feedback", "0.5", "--smooth", "0", "--feedback-joints", "7"]),
    (0.25, None, 0.0, ["--feedback", "0.25", "--smooth", "0"]),
    (0.5, (), 0.0, ["--feedback", "0.5", "--smooth", "0"]),  # TrainConfig's every joint
    (0.75, None, 0.3, ["--feedback", "0.75", "--smooth", "0", "--time-smooth", "0.3"])])  # the shipped HSARNNST's deploy
def test_closed_loop_check_runs_its_trials_at_the_seed_and_deploy_it_is_given(tmp_path, monkeypatch, feedback, joints,
                                                                              time_smooth, flags):
    import subprocess

    from robot.cli import _closed_loop

    commands = []

    def fake_eval(command, **_):
        commands.append(command)
        out = Path(command[command.index("--out") + 1])
        out.mkdir(parents=True)
        positions = {"A": {"success_rate": 0.5, "cups_grasped": [3, 1]}}
        (out / "m.json").write_text(json.dumps({"average_success_rate": 0.5, "positions": positions}))
        return subprocess.CompletedProcess(command, 0, "", "")

    monkeypatch.setattr(subprocess, "run", fake_eval)
    metrics = _closed_loop(tmp_path / "m.safetensors", "A", (1.0,), 2, seed=7, feedback=feedback, feedback_joints=joints,
                           time_smooth=time_smooth)
    (command,) = commands
    assert command[command.index("--seed") + 1] == "7" and command[command.index("--trials") + 1] == "2"
    # named even when 0, so that a record beside the artifact (`recorded_blend`, `recorded_smooth`) never chooses them
    assert command[command.index("--out") + 2:] == flags
    assert metrics["success"] == 0.5 and metrics["cups_grasped"] == 2.0 and metrics["success_1x_A"] == 0.5


@pytest.mark.parametrize("flag", ["--st-sigma", "--finger-st-sigma"])
def test_st_sigma_is_refused_for_a_model_without_the_softmax_transformation(tmp_path, capsys, flag):
    save_dataset(synthetic_dataset(sequences=1, steps=20, image_size=64, joint_dim=8, seed=1), tmp_path / "data")
    code = main(["train", "--model", "hsarnn", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                 "--preset", "quick", "--epochs", "1", flag, "0.005"])
    assert code == 2
    assert f"{flag}: hsarnn has no Softmax Transformation" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_ignore_points_idle_names_the_shipped_visions_idle_points(tmp_path, capsys):
    """`--ignore-points idle` on the shipped vision: the first frames at A, C and E, as the camera sees them before
    the arm moves, make it name points 2 and 4, the two the twentieth sitting found idling on bare table (the
    shipped models' --ignore-points 2,4); without --vision-from it is refused before training."""
    import numpy as np

    from reference.data import Dataset
    from robot.task import StackingTask
    from robot.teacher import HOME

    task = StackingTask()
    frames, joints = [], []
    for position in "ACE":
        task.reset(position, HOME)
        image, measured = task.observe()
        frames.append(np.stack([image] * 2))
        joints.append(np.stack([measured] * 2))
    task.close()
    joints = np.stack(joints).astype(np.float32)
    bounds = np.stack([joints.min((0, 1)) - 0.5, joints.max((0, 1)) + 0.5]).astype(np.float32)
    save_dataset(Dataset(np.stack(frames), joints, bounds, {"rate_hz": 10.0, "positions": list("ACE")}), tmp_path / "d")
    base = ["train", "--model", "sarnn", "--data", str(tmp_path / "d"), "--preset", "quick", "--epochs", "1",
            "--ignore-points", "idle"]
    assert main(base + ["--out", str(tmp_path / "refused")]) == 2
    assert "needs --vision-from" in capsys.readouterr().err
    assert main(base + ["--out", str(tmp_path / "run"), "--vision-from", "models/hsarnn.safetensors"]) == 0
    assert "--ignore-points idle: 2,4 " in capsys.readouterr().err
    assert list(load_checkpoint(tmp_path / "run")["train_config"]["ignored_points"]) == [2, 4]
