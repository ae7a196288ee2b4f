"""The closed-loop evaluator: both backends drive the simulator alike, and the
files it writes are what `hsarnn analyze` and the README read."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from reference.artifact import save_artifact
from reference.config import named_config
from reference.model import DPLModel
from robot.evaluate import EvalConfig, evaluate, policy, run_trial
from robot.task import StackingTask
from robot.trajectories import read_trials

pytest.importorskip("hsarnn")

BOUNDS = np.array([[-0.5, -1.0, -0.5, -2.9, -0.5, 1.5, -1.5, 0.0], [0.5, 0.5, 0.5, -1.5, 0.5, 3.0, 0.5, 0.04]], np.float32)


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory):
    root = tmp_path_factory.mktemp("artifacts")
    paths = {}
    for name in ("sarnn", "hsarnnst"):
        torch.manual_seed(1)
        paths[name] = root / f"{name}.safetensors"
        save_artifact(DPLModel(named_config(name)), BOUNDS, paths[name])
    return paths


@pytest.mark.parametrize("name", ["sarnn", "hsarnnst"])
def test_rust_and_torch_backends_drive_the_same_trial(artifacts, name):
    task, config = StackingTask(), EvalConfig(steps=40)
    try:
        trials = [run_trial(task, policy(artifacts[name], backend), "B", 0, config) for backend in ("rust", "torch")]
    finally:
        task.close()
    rust, reference = trials
    # f32 engine against f32 PyTorch (parity_tests bound one step at 1e-5); the simulator must not amplify it
    np.testing.assert_allclose(rust.commanded, reference.commanded, atol=1e-4)
    np.testing.assert_allclose(rust.measured, reference.measured, atol=1e-4)


def test_evaluate_writes_table_trajectories_and_gif(artifacts, tmp_path):
    config = EvalConfig(positions=("C", "D"), trials=2, steps=30)
    result = evaluate(artifacts["sarnn"], "rust", tmp_path, config, progress=False)
    assert set(result["positions"]) == {"C", "D"} and result["positions"]["C"]["taught"]
    assert not result["positions"]["D"]["taught"]
    assert len(result["positions"]["C"]["latency_ms"]) == 2 and result["latency_ms"]["p50"] > 0
    on_disk = json.loads((tmp_path / "sarnn.json").read_text())
    assert on_disk["average_success_rate"] == result["average_success_rate"]
    table = (tmp_path / "table.md").read_text()
    assert table.count("| sarnn |") == 4 and "C*" in table and "Cups grasped" in table
    assert all(0 <= n <= 3 for n in on_disk["positions"]["C"]["cups_grasped"])
    assert len(on_disk["positions"]["C"]["carried"]) == 2 and "nested cup went up" in table
    assert len(on_disk["positions"]["C"]["sunk_mm"]) == 2 and "sank into the stack" in table
    assert all(s >= 0 for s in on_disk["positions"]["C"]["sunk_mm"])
    trials = read_trials(tmp_path / "trajectories" / "sarnn" / "C.npz")
    assert trials.commanded.shape == (2, 30, 8) and trials.rate_hz == 30.0
    assert (tmp_path / "sarnn_C.gif").stat().st_size > 1000


def test_sweep_tabulates_success_by_speed(artifacts, tmp_path):
    from robot.sweep import sweep

    table = sweep([artifacts["sarnn"], artifacts["hsarnnst"]], [1.0, 3.0], tmp_path, trials=1, positions=("B", "C"),
                  progress=False, steps=8)
    assert list(table) == ["sarnn", "hsarnnst"] and list(table["sarnn"]) == [1.0, 3.0]
    for speed in ("1x", "3x"):
        assert {p.name for p in (tmp_path / speed).glob("*.json")} == {"sarnn.json", "hsarnnst.json"}
    # the figures come from the per-speed results: change one and the summary follows
    from robot.sweep import summarise

    path = tmp_path / "3x" / "sarnn.json"
    result = json.loads(path.read_text())
    result["positions"]["C"]["success_rate"], result["positions"]["B"]["success_rate"] = 1.0, 0.5
    path.write_text(json.dumps(result))
    cell = summarise(tmp_path)["sarnn"][3.0]
    assert (cell["all"], cell["taught"], cell["untaught"]) == (0.75, 1.0, 0.5)
    assert "| sarnn | 0 (0 / 0) | 75 (100 / 50) |" in (tmp_path / "sweep.md").read_text()
    assert (tmp_path / "success_vs_speed.png").stat().st_size > 1000


@pytest.mark.parametrize("backend", ["rust", "torch"])
def test_both_in_process_backends_refuse_non_finite_readings_alike(artifacts, backend):
    agent = policy(artifacts["sarnn"], backend)
    agent.reset()
    frame, joints = np.zeros((64, 64, 3), np.uint8), BOUNDS.mean(axis=0).astype(np.float64)
    command, _ = agent.act(frame, joints)
    assert ((command >= BOUNDS[0]) & (command <= BOUNDS[1])).all(), "commands stay within the joint bounds"
    joints[5] = np.nan
    with pytest.raises(ValueError, match="joints: value 5 is not finite"):
        agent.act(frame, joints)
