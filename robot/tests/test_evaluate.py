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
    # each trial's stack offset, in the file and the record alike, is a jitter inside the evaluation's 3 mm
    offsets = np.array(on_disk["positions"]["C"]["stack_offset_mm"])
    np.testing.assert_allclose(trials.stack_offset * 1e3, offsets, atol=1e-3)
    assert offsets.shape == (2, 2) and np.all(np.abs(offsets) <= 3) and not np.allclose(offsets[0], offsets[1])
    assert trials.points.shape[:2] == (2, 30) and trials.points.shape[2] % 2 == 0
    assert ((trials.points >= 0) & (trials.points <= 1)).all()  # [x, y] over the attention map, as the gif draws them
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


def test_eval_and_sweep_deploy_a_model_on_the_blend_its_record_names(artifacts, tmp_path, capsys):
    """`hsarnn ship` writes the blend a model is run with into MODEL.json; eval and sweep take it from there unless
    told otherwise, and an artifact without a record runs on measured joints."""
    import shutil

    from robot.cli import main
    from robot.evaluate import recorded_blend, recorded_smooth
    from robot.sweep import sweep

    shipped = tmp_path / "models" / "hsarnnst.safetensors"
    shipped.parent.mkdir()
    shutil.copyfile(artifacts["hsarnnst"], shipped)
    shipped.with_suffix(".json").write_text(json.dumps({"deploy": {"feedback": 0.5, "feedback_joints": [7],
                                                                   "smooth": 0.25}}))
    assert recorded_blend(shipped) == (0.5, (7,)) and recorded_blend(artifacts["sarnn"]) == (0.0, None)
    assert recorded_smooth(shipped) == (0.25, 0.0) and recorded_smooth(artifacts["sarnn"]) == (0.0, 0.0)

    def run(*flags):
        out = tmp_path / f"eval{len(flags)}"
        assert main(["eval", "--model", str(shipped), "--positions", "C", "--trials", "1", "--steps", "3",
                     "--out", str(out), *flags]) == 0
        return json.loads((out / "hsarnnst.json").read_text())

    result = run()
    assert (result["feedback"], result["feedback_joints"], result["smooth"]) == (0.5, [7], 0.25)
    assert "as its record" in capsys.readouterr().err
    assert run("--feedback", "0")["feedback"] == 0.0
    assert run("--feedback", "0", "--smooth", "0")["smooth"] == 0.0
    assert [run("--time-smooth", "0.125", "--speed", "3")[key] for key in ("smooth", "time_smooth")] == [0.5, 0.125]
    sweep([artifacts["sarnn"], shipped], [1.0], tmp_path / "sweep", trials=1, positions=("C",), progress=False, steps=3)
    assert [[json.loads((tmp_path / "sweep" / "1x" / f"{m}.json").read_text())[key] for key in ("feedback", "smooth")]
            for m in ("sarnn", "hsarnnst")] == [[0.0, 0.0], [0.5, 0.25]]
    shipped.with_suffix(".json").write_text(json.dumps({"deploy": {"feedback": "half"}}))
    with pytest.raises(ValueError, match="hsarnnst.json: deploy"):
        recorded_blend(shipped)
    shipped.with_suffix(".json").write_text(json.dumps({"deploy": {"feedback": 0.5, "smooth": 1}}))
    with pytest.raises(ValueError, match=r"hsarnnst.json: deploy: smooth 1 is not a number in \[0, 1\)"):
        recorded_smooth(shipped)
    shipped.with_suffix(".json").write_text(json.dumps({"deploy": {"feedback": 0.5, "smooth": 0.5, "time_smooth": 0.5}}))
    with pytest.raises(ValueError, match="hsarnnst.json: deploy: smooth 0.5 and time_smooth 0.5: one or the other"):
        recorded_smooth(shipped)


def test_time_smooth_keeps_one_time_constant_at_every_speed(artifacts, tmp_path):
    """EvalConfig.time_smooth S: at kx each control step keeps S ** (1 / k), so a command stepped from 0 to 1 has
    closed 1 - S of the gap after one lesson step (100 ms) at every speed: k control steps at kx, one at 1x."""
    from robot.cli import main
    from robot.evaluate import Smoothed, recorded_smooth

    for speed in (1.0, 2.0, 3.0):
        agent = Smoothed(_Constant(0.0), EvalConfig(speed=speed, time_smooth=0.3).step_smooth)
        frame = np.zeros((64, 64, 3), np.uint8)
        agent.act(frame, np.zeros(8))
        agent.agent.value = 1.0
        sent = [agent.act(frame, np.zeros(8))[0][0] for _ in range(int(speed))]
        assert abs(sent[-1] - 0.7) < 1e-12, (speed, sent)
    assert EvalConfig(speed=3.0, smooth=0.3).step_smooth == 0.3  # smooth stays per control step
    with pytest.raises(ValueError, match="EvalConfig: smooth 0.5 and time_smooth 0.5: one or the other"):
        EvalConfig(smooth=0.5, time_smooth=0.5)
    with pytest.raises(ValueError, match=r"EvalConfig.time_smooth: 1.0 is not in \[0, 1\)"):
        EvalConfig(time_smooth=1.0)
    shipped = tmp_path / "sarnn.safetensors"
    shipped.write_bytes(artifacts["sarnn"].read_bytes())
    shipped.with_suffix(".json").write_text(json.dumps({"model_config": {"joint_dim": 8}, "deploy": {"feedback": 0.0}}))
    assert main(["deploy", str(shipped), "--feedback", "0.75", "--time-smooth", "0.3", "--reason", "in time"]) == 0
    assert recorded_smooth(shipped) == (0.0, 0.3)
    assert main(["eval", "--model", str(shipped), "--positions", "C", "--trials", "1", "--steps", "3", "--speed", "3",
                 "--out", str(tmp_path / "eval")]) == 0
    result = json.loads((tmp_path / "eval" / "sarnn.json").read_text())
    assert (result["feedback"], result["time_smooth"]) == (0.75, 0.3)
    assert abs(result["smooth"] - 0.3 ** (1 / 3)) < 1e-15


def test_ship_records_the_joints_its_blend_takes_for_eval(tmp_path, capsys):
    """`hsarnn ship --feedback 1 --feedback-joints 7` of a kept run: eval reads back the fingers on the model's own
    commands and the arm on measured joints; a joint the model lacks is refused."""
    from robot.cli import main
    from robot.evaluate import recorded_blend, recorded_smooth

    out = tmp_path / "sarnnst"
    assert main(["ship", "models/wip/sarnnst_own", "--out", str(out), "--feedback", "1", "--feedback-joints", "7"]) == 0
    assert recorded_blend(out.with_suffix(".safetensors")) == (1.0, (7,))
    assert main(["ship", "models/wip/sarnnst_own", "--out", str(out), "--feedback-joints", "8"]) == 2
    assert "feedback_joints: [8] names a joint outside the model's 8" in capsys.readouterr().err
    # `hsarnn deploy` gives the shipped record another blend, which eval then reads
    assert main(["deploy", str(out.with_suffix(".safetensors")), "--feedback", "0.75", "--reason", "a test"]) == 0
    assert recorded_blend(out.with_suffix(".safetensors")) == (0.75, None)
    assert main(["deploy", str(out.with_suffix(".safetensors")), "--feedback", "0.75", "--smooth", "0.5",
                 "--reason", "smoothed"]) == 0
    assert recorded_smooth(out.with_suffix(".safetensors")) == (0.5, 0.0)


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


class _Recorder:
    """A policy that records its joint inputs and commands them plus one."""
    name = "recorder"

    def __init__(self):
        self.inputs = []

    def reset(self):
        pass

    def act(self, image, joints):
        self.inputs.append(joints.copy())
        return joints + 1.0, np.zeros(10)


class _Constant:
    """A policy that commands `value` on every joint."""
    name = "constant"

    def __init__(self, value):
        self.value = value

    def reset(self):
        pass

    def act(self, image, joints):
        return np.full(8, self.value), np.zeros(10)


@pytest.mark.parametrize("share, joints", [(0.5, (7,)), (0.25, None), (1.0, (0, 7))])
def test_feedback_blends_the_previous_command_into_the_named_joints(share, joints):
    from robot.evaluate import Feedback

    agent = Feedback(_Recorder(), share, joints)
    frame = np.zeros((64, 64, 3), np.uint8)
    measured = [np.arange(8, dtype=np.float64) * k for k in (1.0, 2.0, 3.0)]
    commands = [agent.act(frame, m)[0] for m in measured]
    named = list(joints) if joints is not None else list(range(8))
    seen = agent.agent.inputs
    np.testing.assert_array_equal(seen[0], measured[0])  # nothing to blend at a trial's first step
    for t in (1, 2):
        expected = measured[t].copy()
        expected[named] = (1 - share) * measured[t][named] + share * commands[t - 1][named]
        np.testing.assert_allclose(seen[t], expected, rtol=0, atol=1e-12)
    assert np.all(measured[1] == np.arange(8) * 2.0), "the caller's measured joints are not changed"
    agent.reset()
    agent.act(frame, measured[2])
    np.testing.assert_array_equal(seen[-1], measured[2])  # a new trial starts from the measured joints


@pytest.mark.parametrize("share", [0.25, 0.5])
def test_smoothed_sends_a_moving_average_of_the_commands_and_keeps_the_raw_ones_inside(share):
    from robot.evaluate import Feedback, Smoothed

    inner = Feedback(_Recorder(), 1.0)
    agent = Smoothed(inner, share)
    frame = np.zeros((64, 64, 3), np.uint8)
    measured = [np.full(8, v) for v in (0.0, 4.0, 8.0)]
    sent = [agent.act(frame, m)[0] for m in measured]
    # raw commands: the recorder's input plus one, its input its own previous raw command (Feedback share 1)
    np.testing.assert_array_equal(sent[0], np.full(8, 1.0))
    np.testing.assert_allclose(sent[1], np.full(8, share * 1.0 + (1 - share) * 2.0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(sent[2], np.full(8, share * sent[1][0] + (1 - share) * 3.0), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(inner.agent.inputs[2], np.full(8, 2.0))  # fed back raw, not sent
    agent.reset()
    np.testing.assert_array_equal(agent.act(frame, measured[2])[0], np.full(8, 9.0))  # a new trial: no history


def test_evaluate_records_its_smoothing_and_refuses_a_share_outside_0_1(artifacts, tmp_path):
    for bad in (1.0, -0.1):
        with pytest.raises(ValueError, match=f"EvalConfig.smooth: {bad}"):
            EvalConfig(smooth=bad)
    config = EvalConfig(positions=("C",), trials=2, steps=12, smooth=0.5)
    result = evaluate(artifacts["sarnn"], "rust", tmp_path, config, progress=False)
    assert result["smooth"] == 0.5
    sent = read_trials(tmp_path / "trajectories" / "sarnn" / "C.npz").commanded[0]
    plain = evaluate(artifacts["sarnn"], "rust", tmp_path / "plain", EvalConfig(positions=("C",), trials=2, steps=12),
                     progress=False)
    raw = read_trials(tmp_path / "plain" / "trajectories" / "sarnn" / "C.npz").commanded[0]
    assert plain["smooth"] == 0.0
    np.testing.assert_array_equal(sent[0], raw[0])  # the same first command; after it the arm moves otherwise
    assert not np.allclose(sent[1:], raw[1:])


def test_evaluate_records_its_feedback_and_refuses_a_share_outside_0_1(artifacts, tmp_path):
    with pytest.raises(ValueError, match="EvalConfig.feedback: 1.5"):
        EvalConfig(feedback=1.5)
    config = EvalConfig(positions=("C",), trials=2, steps=12, feedback=0.5, feedback_joints=(7,))
    result = evaluate(artifacts["sarnn"], "rust", tmp_path, config, progress=False)
    assert (result["feedback"], result["feedback_joints"]) == (0.5, (7,))
    trials = read_trials(tmp_path / "trajectories" / "sarnn" / "C.npz")
    plain = evaluate(artifacts["sarnn"], "rust", tmp_path / "plain", EvalConfig(positions=("C",), trials=2, steps=12),
                     progress=False)
    again = read_trials(tmp_path / "plain" / "trajectories" / "sarnn" / "C.npz")
    assert plain["feedback"] == 0.0
    # the first step is the same; after it, the blended gripper input changes what the model commands
    np.testing.assert_array_equal(trials.commanded[0, 0], again.commanded[0, 0])
    assert not np.allclose(trials.commanded[0, 1:], again.commanded[0, 1:])
