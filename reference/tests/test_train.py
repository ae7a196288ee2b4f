import dataclasses
import hashlib
import json
import math
import warnings

import numpy as np
import pytest
import torch

from robot.cli import main
from reference.augment import stalled_fingers
from reference.config import MODEL_NAMES, TrainConfig, named_config, preset
from reference.data import Dataset
from reference.rollout import rollout
from reference.train import (CheckpointError, clipped_step, feedback_ramp, feedback_share, learning_rate, load_checkpoint,
                             drift_steps, mix_partners, nearest_lessons, point_loss_ramp, train, unsure_points)

# No augmentation and a constant point-loss weight, so the loss is one fixed function to minimise.
OVERFIT = TrainConfig(epochs=200, lr=1e-2, batch_size=2, point_loss_ramp_epochs=1, image_noise_std=0.0, joint_noise_std=0.0,
                      erasing_p=0.0, brightness=0.0, contrast=0.0, saturation=0.0, hue=0.0, checkpoint_every=1000)
SHORT = TrainConfig(epochs=6, batch_size=1, point_loss_ramp_epochs=4, checkpoint_every=2, seed=5)


def _config(name):
    return named_config(name, image_size=(24, 24))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_overfits_tiny_dataset_by_10x(name, tiny_data, tmp_path):
    losses = []
    train(_config(name), tiny_data, tmp_path, OVERFIT, progress=False, on_epoch_end=lambda epoch, l: losses.append(l["loss"]))
    assert len(losses) == OVERFIT.epochs
    assert losses[-1] < losses[0] / 10, f"{name}: loss {losses[0]:.4g} -> {losses[-1]:.4g}"


def _weights(model):
    return {k: v.clone() for k, v in model.state_dict().items()}


def _assert_same_weights(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), f"tensor {k} differs"


@pytest.mark.parametrize("name", ["sarnn", "hsarnnst"])
def test_same_seed_gives_identical_weights(name, tiny_data, tmp_path):
    a = train(_config(name), tiny_data, tmp_path / "a", SHORT, progress=False)
    b = train(_config(name), tiny_data, tmp_path / "b", SHORT, progress=False)
    _assert_same_weights(_weights(a.model), _weights(b.model))
    c = train(_config(name), tiny_data, tmp_path / "c", TrainConfig(**{**SHORT.__dict__, "seed": 6}), progress=False)
    assert not torch.equal(a.model.joint_head[0].weight, c.model.joint_head[0].weight)


class Crash(RuntimeError):
    pass


@pytest.mark.parametrize("name, ema", [("sarnnst", 0.0), ("hsarnn", 0.0), ("hsarnn", 0.9)])
def test_resume_after_crash_matches_uninterrupted_run(name, ema, tiny_data, tmp_path):
    cfg = TrainConfig(**{**SHORT.__dict__, "ema": ema})
    full = train(_config(name), tiny_data, tmp_path / "full", cfg, progress=False)

    def crash_at_5(epoch, losses):
        if epoch == 5:  # after the epoch-4 checkpoint, before the epoch-6 one
            raise Crash

    with pytest.raises(Crash):
        train(_config(name), tiny_data, tmp_path / "run", cfg, progress=False, on_epoch_end=crash_at_5)
    assert load_checkpoint(tmp_path / "run")["epoch"] == 4
    resumed = train(_config(name), tiny_data, tmp_path / "run", cfg, resume=True, progress=False)
    assert resumed.epochs_run == 2
    _assert_same_weights(_weights(full.model), _weights(resumed.model))
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [1, 2, 3, 4, 5, 6]
    full_rows = [json.loads(line) for line in (tmp_path / "full" / "metrics.jsonl").read_text().splitlines()]
    assert [r["loss"] for r in rows] == [r["loss"] for r in full_rows]
    assert (tmp_path / "run" / "loss_curve.png").stat().st_size > 1000
    ckpt = load_checkpoint(tmp_path / "run" / "checkpoint")
    assert ckpt["epoch"] == 6 and "state" in ckpt["optimizer"]


def test_resume_refuses_a_different_config(tiny_data, tmp_path):
    train(_config("sarnn"), tiny_data, tmp_path, SHORT, progress=False)
    with pytest.raises(CheckpointError, match="model config differs"):
        train(_config("hsarnn"), tiny_data, tmp_path, SHORT, resume=True, progress=False)
    with pytest.raises(CheckpointError, match=r"training config differs in \['lr'\]"):
        train(_config("sarnn"), tiny_data, tmp_path, TrainConfig(**{**SHORT.__dict__, "lr": 0.5}), resume=True, progress=False)


def test_point_loss_ramp_is_eipl_s_curve():
    # EIPL's LossScheduler(decay_end=5, curve_name="s") gives t - sin(2 pi t) / (2 pi) at t = 0, 1/4, 1/2, 3/4, 1
    expected = [0.0, 0.25 - 1 / (2 * math.pi), 0.5, 0.75 + 1 / (2 * math.pi), 1.0]
    assert [point_loss_ramp(e, 5) for e in range(5)] == pytest.approx(expected, abs=1e-15)
    assert point_loss_ramp(5, 5) == point_loss_ramp(10**6, 5) == 1.0 and point_loss_ramp(0, 1) == 0.0
    values = [point_loss_ramp(e, 100) for e in range(101)]
    assert all(b >= a for a, b in zip(values, values[1:]))


def test_presets():
    assert preset("paper").epochs > preset("quick").epochs
    assert preset("quick", epochs=3).epochs == 3
    with pytest.raises(ValueError, match="unknown preset"):
        preset("slow")


def test_cli_train_export_replay(tiny_data, tmp_path, capsys):
    from reference.data import save_dataset

    save_dataset(tiny_data, tmp_path / "data")
    assert main(["train", "--model", "sarnnst", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"), "--epochs", "2"]) == 0
    assert main(["export", str(tmp_path / "run" / "checkpoint"), "--out", str(tmp_path / "m.safetensors")]) == 0
    assert main(["replay", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"), "--out", str(tmp_path / "rep")]) == 0
    summary = json.loads((tmp_path / "rep" / "replay.json").read_text())
    assert summary["model"] == "sarnnst" and set(summary["rmse_normalised"]) == {"A", "C"}
    meta_path = tmp_path / "data" / "dataset.json"
    meta_path.write_text(json.dumps({**json.loads(meta_path.read_text()), "positions": ["C", "C"]}))
    assert main(["replay", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"), "--out", str(tmp_path / "rep2")]) == 0
    repeated = json.loads((tmp_path / "rep2" / "replay.json").read_text())
    assert repeated["rmse_per_sequence"] == summary["rmse_per_sequence"]  # two sequences of one position: both kept
    assert repeated["rmse_normalised"] == {"C": pytest.approx(sum(summary["rmse_per_sequence"]) / 2)}
    assert main(["replay", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"), "--out",
                 str(tmp_path / "rep3"), "--fed-joints", ""]) == 0  # nothing fed back: teacher forcing
    forced = json.loads((tmp_path / "rep3" / "replay.json").read_text())
    assert forced["fed_joints"] == [] and len(forced["rmse_per_joint"]) == tiny_data.shape[2]
    assert main(["replay", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"), "--out",
                 str(tmp_path / "rep4"), "--feedback", "0"]) == 0
    assert forced["rmse_per_sequence"] == json.loads((tmp_path / "rep4" / "replay.json").read_text())["rmse_per_sequence"]
    (tmp_path / "data" / "joints.npy").write_bytes(b"junk")
    assert main(["train", "--model", "sarnn", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "bad")]) == 2
    assert "joints.npy: not a readable .npy array" in capsys.readouterr().err


def test_closed_loop_check_keeps_the_best_weights_and_resumes_with_them(tiny_data, tmp_path):
    """A stand-in check scores epochs 2, 4, 6 as 0.5, 1.0, 0.5: best.safetensors is epoch 4's weights, and a resumed
    run that checks worse again keeps it."""
    from reference.artifact import load_artifact
    from reference.train import ClosedLoopCheck

    scores = iter([0.5, 1.0, 0.5, 0.0])
    seen = []

    def check(artifact):
        seen.append({k: v.clone() for k, v in load_artifact(artifact).model.state_dict().items()})
        return {"success": next(scores), "cups_grasped": 1.0, "success_1x": 0.0}

    cfg = TrainConfig(**{**SHORT.__dict__, "epochs": 6})
    train(_config("sarnn"), tiny_data, tmp_path, cfg, progress=False, closed_loop=ClosedLoopCheck(2, check))
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows if "closed_loop_success" in r] == [2, 4, 6]
    assert [r.get("closed_loop_success") for r in rows if r["epoch"] % 2 == 0] == [0.5, 1.0, 0.5]
    _assert_same_weights(load_artifact(tmp_path / "best.safetensors").model.state_dict(), seen[1])
    assert load_checkpoint(tmp_path)["best"]["epoch"] == 4
    train(_config("sarnn"), tiny_data, tmp_path, TrainConfig(**{**cfg.__dict__, "epochs": 8}), resume=True, progress=False,
          closed_loop=ClosedLoopCheck(2, check))
    _assert_same_weights(load_artifact(tmp_path / "best.safetensors").model.state_dict(), seen[1])
    assert (tmp_path / "loss_curve.png").is_file()

    # what gets shipped: the best weights and a record of the run that made them
    from reference.record import ship

    artifact, record_path = ship(tmp_path, tmp_path / "shipped" / "sarnn")
    _assert_same_weights(load_artifact(artifact).model.state_dict(), seen[1])
    record = json.loads(record_path.read_text())
    assert record["model"] == "sarnn" and record["epochs"] == 8 and record["weights_epoch"] == 4
    assert [c["epoch"] for c in record["closed_loop_checks"]] == [2, 4, 6, 8]
    assert [c["success"] for c in record["closed_loop_checks"]] == [0.5, 1.0, 0.5, 0.0]
    assert record["train_config"]["epochs"] == 8 and record["data_shape"] == list(tiny_data.shape)
    assert set(record["final_losses"]) == {"image_loss", "joint_loss", "point_loss", "loss"}
    assert record["training_seconds"] > 0
    assert record["deploy"] == {"feedback": cfg.feedback, "feedback_joints": None}  # as trained: measured joints
    artifact, record_path = ship(tmp_path, tmp_path / "shipped" / "last", weights="checkpoint", feedback=0.5)
    _assert_same_weights(load_artifact(artifact).model.state_dict(), load_checkpoint(tmp_path)["model"])
    record = json.loads(record_path.read_text())
    assert record["weights_epoch"] == 8 and record["deploy"]["feedback"] == 0.5
    with pytest.raises(ValueError, match="feedback: 1.5"):
        ship(tmp_path, tmp_path / "shipped" / "bad", feedback=1.5)
    # deployed with the fingers on its own commands and the arm on measured joints
    _, record_path = ship(tmp_path, tmp_path / "shipped" / "fingers", feedback=1.0, feedback_joints=(7,))
    assert json.loads(record_path.read_text())["deploy"] == {"feedback": 1.0, "feedback_joints": [7]}
    with pytest.raises(ValueError, match=r"feedback_joints: \[8\] names a joint outside the model's 8"):
        ship(tmp_path, tmp_path / "shipped" / "bad", feedback=1.0, feedback_joints=(8,))
    # a finished run kept without its optimiser state ships its best weights, found again from its checks
    (tmp_path / "checkpoint").unlink()
    artifact, record_path = ship(tmp_path, tmp_path / "shipped" / "kept")
    _assert_same_weights(load_artifact(artifact).model.state_dict(), seen[1])
    assert json.loads(record_path.read_text())["weights_epoch"] == 4
    with pytest.raises(CheckpointError, match="checkpoint: no such checkpoint"):
        ship(tmp_path, tmp_path / "shipped" / "none", weights="checkpoint")


def test_ship_latest_when_the_last_check_is_the_best(tiny_data, tmp_path):
    """The last check scores best, so its weights live in best.safetensors alone: "latest" ships them."""
    from reference.artifact import load_artifact
    from reference.record import ship
    from reference.train import ClosedLoopCheck

    scores = iter([0.5, 1.0])
    cfg = TrainConfig(**{**SHORT.__dict__, "epochs": 4})
    train(_config("sarnn"), tiny_data, tmp_path, cfg, progress=False,
          closed_loop=ClosedLoopCheck(2, lambda artifact: {"success": next(scores), "cups_grasped": 1.0}))
    assert not (tmp_path / "latest.safetensors").exists()
    artifact, record_path = ship(tmp_path, tmp_path / "shipped" / "last", weights="latest")
    _assert_same_weights(load_artifact(artifact).model.state_dict(),
                         load_artifact(tmp_path / "best.safetensors").model.state_dict())
    assert json.loads(record_path.read_text())["weights_epoch"] == 4


def test_closed_loop_check_must_report_success(tiny_data, tmp_path):
    from reference.train import ClosedLoopCheck

    with pytest.raises(ValueError, match="cups_grasped"):
        train(_config("sarnn"), tiny_data, tmp_path, SHORT, progress=False,
              closed_loop=ClosedLoopCheck(2, lambda artifact: {"success": 0.0}))


def test_train_on_eipl_layout_logs_validation_loss(eipl_dir, tmp_path, capsys):
    assert main(["train", "--model", "sarnn", "--data", str(eipl_dir), "--out", str(tmp_path / "run"),
                 "--preset", "quick", "--epochs", "2"]) == 0
    assert "10 Hz" in capsys.readouterr().err  # what is assumed without dataset.json is said
    sessions = json.loads((tmp_path / "run" / "sessions.json").read_text())
    assert len(sessions) == 1 and sessions[0]["machine"]["cores"] >= 1
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 2
    for row in rows:
        assert row["val_joint_loss"] > 0 and row["val_loss"] > 0 and row["val_image_loss"] > 0


@pytest.mark.parametrize("name", ["sarnn", "hsarnnst"])
def test_image_steps_decode_exactly_those_steps(name, tiny_data):
    """The image loss on a subset of steps: the model's outputs there are the full forward's, the joints unchanged."""
    from reference.model import DPLModel
    from reference.train import sequence_losses

    torch.manual_seed(0)
    model = DPLModel(_config(name)).double()
    images, joints = tiny_data.image_tensor().double(), tiny_data.joint_tensor().double()
    steps = torch.tensor([0, 3, 4, 17])
    full, part = model(images, joints), model(images, joints, image_steps=steps)
    torch.testing.assert_close(part.images, full.images[:, steps], rtol=0, atol=1e-12)
    torch.testing.assert_close(part.joint_out, full.joint_out, rtol=0, atol=0)
    expected = torch.nn.functional.mse_loss(full.images[:, steps], images[:, steps + 1])
    torch.testing.assert_close(sequence_losses(model, part, images, joints)["image_loss"], expected)


@pytest.mark.parametrize("steps,length", [(400, 50), (37, 10), (12, 12), (12, 40)])
def test_window_starts_tile_the_sequence_from_step_zero(steps, length):
    from reference.train import window_starts

    for seed in range(20):
        starts = window_starts(steps, min(length, steps), torch.Generator().manual_seed(seed))
        covered = set()
        for start in starts:
            assert 0 <= start <= steps - min(length, steps)
            covered.update(range(start, start + min(length, steps)))
        assert starts[0] == 0 and covered == set(range(steps)), (seed, starts)
        assert len(starts) <= steps // min(length, steps) + 2


@pytest.mark.parametrize("start_windows", [1, 4])
def test_extra_start_windows_come_in_batches_of_their_own(start_windows):
    from reference.train import epoch_batches, window_starts
    cfg = TrainConfig(window=50, burn_in=10, batch_size=4, start_windows=start_windows)
    batches = epoch_batches(torch.arange(3), 400, 50, cfg, torch.Generator().manual_seed(0))
    tiles = len(window_starts(400, 50, torch.Generator().manual_seed(0)))
    pieces = [piece for batch in batches for piece in batch]
    for sequence in range(3):
        assert sum(piece == (sequence, 0) for piece in pieces) == start_windows
        assert sum(piece[0] == sequence for piece in pieces) == tiles + start_windows - 1
    # the extra step-0 windows fill batches of their own: only the tiles' one step-0 window per lesson shares a batch
    # (and so cuts its burn-in) with windows that start later
    shared = [b for b in batches if any(start == 0 for _, start in b) and any(start > 0 for _, start in b)]
    only_starts = [b for b in batches if all(start == 0 for _, start in b)]
    assert len(shared) <= 3
    assert len(only_starts) >= (3 * (start_windows - 1)) // cfg.batch_size


@pytest.mark.parametrize("batch_size", [2, 4])
def test_aligned_windows_share_their_starts_and_batch_one_start_each(batch_size):
    from reference.train import epoch_batches, window_starts
    cfg = TrainConfig(window=50, burn_in=400, batch_size=batch_size, start_windows=3, aligned_windows=True)
    batches = epoch_batches(torch.arange(3), 400, 50, cfg, torch.Generator().manual_seed(0))
    starts = window_starts(400, 50, torch.Generator().manual_seed(0))
    assert all(len({start for _, start in batch}) == 1 and len(batch) <= batch_size for batch in batches)
    pieces = [piece for batch in batches for piece in batch]
    for sequence in range(3):  # the tiles' starts, the same for every lesson, and the extra step-0 windows
        assert sorted(start for i, start in pieces if i == sequence) == sorted(starts + [0, 0])
    with pytest.raises(ValueError, match="aligned_windows"):
        TrainConfig(aligned_windows=True)


def test_start_windows_need_windows():
    with pytest.raises(ValueError, match="start_windows"):
        TrainConfig(start_windows=2)
    with pytest.raises(ValueError, match="start_windows"):
        TrainConfig(window=50, start_windows=0)


def test_window_frames_without_a_hold_are_the_window_and_draw_nothing():
    from reference.train import window_frames

    gen = torch.Generator().manual_seed(3)
    state = gen.get_state()
    assert window_frames(30, 10, 50, TrainConfig(), gen).tolist() == list(range(20, 80))
    assert torch.equal(gen.get_state(), state)  # runs without --hold draw as before it existed


@pytest.mark.parametrize("warm,length,hold_steps", [(10, 50, 20), (0, 12, 30), (3, 2, 1)])
def test_window_frames_hold_one_trained_frame_and_go_on(warm, length, hold_steps):
    from reference.train import window_frames

    cfg = TrainConfig(hold=1.0, hold_steps=hold_steps)
    pauses = set()
    for seed in range(40):
        frames = window_frames(100, warm, length, cfg, torch.Generator().manual_seed(seed)).tolist()
        assert len(frames) == warm + length and frames[0] == 100 - warm
        steps = [b - a for a, b in zip(frames, frames[1:])]
        assert set(steps) <= {0, 1}, frames  # forwards one frame at a time, or standing still
        stays = [k for k, d in enumerate(steps) if d == 0]
        assert stays and stays == list(range(stays[0], stays[0] + len(stays))), frames  # one pause
        assert warm <= stays[0] < warm + length - 1  # it starts on a trained step that is not the last
        pauses.add(len(stays))
        assert len(stays) <= hold_steps
    assert max(pauses) > 1 or hold_steps == 1 or length == 2


def test_resting_steps_are_where_every_arm_joint_stands_and_the_fingers_do_not_count():
    from reference.train import REST_CHANGE, resting_steps

    joints = torch.zeros(1, 6, 3)
    joints[0, :, 0] = torch.tensor([0.0, 0.5, 0.5 + REST_CHANGE / 2, 0.6, 0.6, 0.6])
    joints[0, 4, 2] = 1.0  # the fingers jump at step 4: it rests all the same
    joints[0, 5, 1] = 2 * REST_CHANGE  # one arm joint moves at step 5: no rest
    assert resting_steps(joints)[0].tolist() == [False, False, True, False, True, False]


@pytest.mark.parametrize("warm,length", [(10, 50), (0, 12)])
def test_hold_at_rest_pauses_only_on_a_resting_step_and_not_without_one(warm, length):
    from reference.train import window_frames

    cfg = TrainConfig(hold=1.0, hold_steps=8, hold_at_rest=True)
    resting = torch.zeros(400, dtype=torch.bool)
    waypoints = {100 + 3, 100 + length - 4}  # two among the trained steps
    resting[list(waypoints)] = True
    resting[[99, 100 + length - 1]] = True  # in the burn-in, and the last trained step: never a pause's
    paused_at = set()
    for seed in range(40):
        frames = window_frames(100, warm, length, cfg, torch.Generator().manual_seed(seed), resting).tolist()
        assert len(frames) == warm + length
        stays = {a for a, b in zip(frames, frames[1:]) if a == b}
        assert len(stays) == 1 and stays <= waypoints, frames
        paused_at |= stays
    assert paused_at == waypoints  # either can be the pause's
    resting[:] = False
    assert window_frames(100, warm, length, cfg, torch.Generator().manual_seed(0), resting).tolist() == \
        list(range(100 - warm, 100 + length))
    with pytest.raises(ValueError, match="hold_at_rest"):
        TrainConfig(hold_at_rest=True)


def test_a_pause_teaches_no_command_and_the_rest_are_taught_as_before():
    from reference.model import DPLModel
    from reference.train import core_losses, taught_commands, window_frames

    frames = window_frames(40, 10, 12, TrainConfig(hold=1.0, hold_steps=5), torch.Generator().manual_seed(1))[None]
    commanded = taught_commands(frames, 10)
    pause = len(frames[0]) - len(set(frames[0].tolist()))
    assert commanded.shape == (1, 11) and int((~commanded).sum()) == pause > 0
    torch.manual_seed(0)
    model = DPLModel(_config("sarnn"))
    joint_out, joints = torch.rand(2, 12, 8), torch.rand(2, 12, 8)
    points = torch.rand(2, 12, 10)
    keep = torch.rand(2, 11) > 0.4
    losses = core_losses(model, joint_out, points, points.roll(1, 1), joints, keep)
    by_hand = ((joint_out[:, :-1] - joints[:, 1:]) ** 2)[keep].mean()  # MSE over the taught steps only
    assert torch.allclose(losses["joint_loss"], by_hand)
    everything = core_losses(model, joint_out, points, points.roll(1, 1), joints)
    assert torch.allclose(losses["point_loss"], everything["point_loss"])  # what it sees is taught throughout
    all_taught = torch.ones(2, 11, dtype=torch.bool)
    assert torch.allclose(core_losses(model, joint_out, points, points.roll(1, 1), joints, all_taught)["joint_loss"],
                          everything["joint_loss"])


def test_hold_is_a_share_and_its_pause_a_positive_count():
    with pytest.raises(ValueError, match="TrainConfig.hold"):
        TrainConfig(hold=1.5)
    with pytest.raises(ValueError, match="hold_steps"):
        TrainConfig(hold=0.5, hold_steps=0)


@pytest.mark.parametrize("name", ["sarnn", "hsarnnst"])
def test_warm_state_is_the_teacher_forced_state(name, tiny_data):
    from reference.model import DPLModel

    torch.manual_seed(0)
    model = DPLModel(_config(name)).eval()
    images, joints = tiny_data.image_tensor()[:2, :9], tiny_data.joint_tensor()[:2, :9]
    with torch.no_grad():
        state = model.warm_state(images[:, :5], joints[:, :5])
        whole = model(images, joints)
        rest = model(images[:, 5:], joints[:, 5:], state=state)
    torch.testing.assert_close(rest.joint_out, whole.joint_out[:, 5:], rtol=0, atol=1e-6)


def test_windowed_training_learns_and_resumes_exactly(tiny_data, tmp_path):
    windowed = TrainConfig(**{**OVERFIT.__dict__, "epochs": 60, "window": 6, "burn_in": 3, "batch_size": 3,
                              "checkpoint_every": 30})
    losses = []
    full = train(_config("sarnn"), tiny_data, tmp_path / "full", windowed, progress=False,
                 on_epoch_end=lambda epoch, l: losses.append(l["loss"]))
    assert losses[-1] < losses[0] / 5, f"loss {losses[0]:.4g} -> {losses[-1]:.4g}"

    def crash_at_40(epoch, losses):
        if epoch == 40:
            raise Crash

    with pytest.raises(Crash):
        train(_config("sarnn"), tiny_data, tmp_path / "run", windowed, progress=False, on_epoch_end=crash_at_40)
    resumed = train(_config("sarnn"), tiny_data, tmp_path / "run", windowed, resume=True, progress=False)
    assert resumed.epochs_run == 30
    _assert_same_weights(_weights(full.model), _weights(resumed.model))


@pytest.mark.parametrize("name", ["sarnn", "hsarnnst"])
def test_frozen_vision_trains_only_the_core_and_resumes_exactly(name, tiny_data, tmp_path):
    """After `freeze_vision_after` epochs the encoders and decoder keep their weights while the core and heads
    go on learning; a run that switches freezing on when resumed at that epoch equals one configured so from
    the start, bit for bit."""
    base = TrainConfig(**{**OVERFIT.__dict__, "epochs": 10, "window": 6, "burn_in": 3, "batch_size": 2,
                          "checkpoint_every": 5, "joint_noise_std": 0.02, "cache_copies": 2})
    frozen = TrainConfig(**{**base.__dict__, "epochs": 30, "freeze_vision_after": 10})
    losses = []
    full = train(_config(name), tiny_data, tmp_path / "full", frozen, progress=False,
                 on_epoch_end=lambda epoch, l: losses.append(l["joint_loss"]))
    at_freeze = train(_config(name), tiny_data, tmp_path / "run", base, progress=False)
    resumed = train(_config(name), tiny_data, tmp_path / "run", frozen, resume=True, progress=False)
    _assert_same_weights(_weights(full.model), _weights(resumed.model))
    before, after = _weights(at_freeze.model), _weights(full.model)
    vision = [k for k in before if k.startswith(("pos_encoder", "im_encoder", "decoder_image"))]
    assert vision and all(torch.equal(before[k], after[k]) for k in vision)
    assert not torch.equal(before["joint_head.0.weight"], after["joint_head.0.weight"])
    assert losses[-1] < losses[9], f"joint loss {losses[9]:.4g} at the freeze -> {losses[-1]:.4g}"
    rows = [json.loads(line) for line in (tmp_path / "full" / "metrics.jsonl").read_text().splitlines()]
    assert [r["vision_frozen"] for r in rows] == [False] * 10 + [True] * 20


def test_lessons_are_mixed_only_with_their_nearest():
    # three lessons holding every joint at 0, 1 and 3: mean distances 1 (0-1), 3 (0-2) and 2 (1-2)
    joints = torch.tensor([0.0, 1.0, 3.0])[:, None, None].expand(3, 5, 2)
    neighbours = nearest_lessons(joints)
    assert neighbours.tolist() == [[False, True, False], [True, False, False], [True, True, False]]
    gen = torch.Generator().manual_seed(0)
    partners = mix_partners(neighbours, torch.tensor([0, 1, 2] * 100), gen)
    assert set(partners[0::3].tolist()) == {1} and set(partners[1::3].tolist()) == {0}
    assert set(partners[2::3].tolist()) == {0, 1}


def test_lessons_at_one_position_are_mixed_with_the_other_positions_not_each_other():
    # two lessons at A (joints 0 and 0.1), two at C (1 and 1.2), one at E (3): by joints alone each A lesson's
    # nearest is the other at A; by position it is C's two (distances 0.9 to 1.2, within 1.5 x the nearest)
    joints = torch.tensor([0.0, 0.1, 1.0, 1.2, 3.0])[:, None, None].expand(5, 5, 2)
    assert nearest_lessons(joints)[0].tolist() == [False, True, False, False, False]
    neighbours = nearest_lessons(joints, positions=["A", "A", "C", "C", "E"])
    assert neighbours.tolist() == [[False, False, True, True, False], [False, False, True, True, False],
                                   [True, True, False, False, False], [True, True, False, False, False],
                                   [False, False, True, True, False]]
    with pytest.raises(ValueError, match="every lesson is at 'A'"):
        nearest_lessons(joints[:2], positions=["A", "A"])


def test_unsure_points_are_where_a_lesson_leaves_the_mean_of_its_neighbours():
    # three lessons on a line, one point (x, y): the middle one's x is its neighbours' mean except at step 2,
    # where it is 0.1 off; at step 3 its y is 0.03 off, within the tolerance
    points = torch.zeros(3, 4, 2)
    points[:, :, 0] = torch.tensor([0.2, 0.5, 0.8])[:, None]
    points[1, 2, 0] += 0.1
    points[1, 3, 1] += 0.03
    neighbours = torch.tensor([[False, True, False], [True, False, True], [False, True, False]])
    assert unsure_points(points, neighbours, 0.05).tolist() == [[False, False], [False, False], [True, True],
                                                                [False, False]]
    with pytest.raises(ValueError, match="two neighbours"):
        unsure_points(points[:2], neighbours[:2, :2], 0.05)


def test_the_drift_starts_at_its_step_of_the_lesson_and_after_the_burn_in():
    cfg = TrainConfig(**{**OVERFIT.__dict__, "window": 4, "burn_in": 2, "freeze_vision_after": 2, "mix": 1.0,
                         "mix_drift": 0.1, "mix_drift_from": 5})
    span = torch.tensor([[0, 1, 2, 3, 4, 5], [4, 5, 6, 7, 8, 9]])
    assert drift_steps(span, 2, cfg).int().tolist() == [[0, 0, 0, 0, 0, 1], [0, 0, 1, 1, 1, 1]]
    # a burn-in from the lesson's first step has seen the undrifted reach: it drifts from mix_drift_from on
    span = torch.tensor([[0, 1, 2, 3, 4, 5, 6, 7], [2, 3, 4, 5, 6, 7, 8, 9]])
    assert drift_steps(span, 7, cfg).int().tolist() == [[0, 0, 0, 0, 0, 1, 1, 1], [0, 0, 0, 0, 0, 0, 0, 1]]


def test_a_lesson_mix_trains_on_the_frozen_points_resumes_exactly_and_needs_two_lessons(tiny_data, tmp_path):
    mixing = TrainConfig(**{**OVERFIT.__dict__, "epochs": 8, "window": 6, "burn_in": 3, "batch_size": 2,
                            "checkpoint_every": 4, "cache_copies": 2, "freeze_vision_after": 2, "mix": 1.0})
    full = train(_config("hsarnn"), tiny_data, tmp_path / "full", mixing, progress=False)
    train(_config("hsarnn"), tiny_data, tmp_path / "run", dataclasses.replace(mixing, epochs=4), progress=False)
    resumed = train(_config("hsarnn"), tiny_data, tmp_path / "run", mixing, resume=True, progress=False)
    _assert_same_weights(_weights(full.model), _weights(resumed.model))
    unmixed = train(_config("hsarnn"), tiny_data, tmp_path / "plain", dataclasses.replace(mixing, mix=0.0), progress=False)
    assert not torch.equal(full.model.joint_head[0].weight, unmixed.model.joint_head[0].weight)
    drifting = dataclasses.replace(mixing, mix_drift=0.1, mix_drift_from=2)
    drifted = train(_config("hsarnn"), tiny_data, tmp_path / "drift", drifting, progress=False)
    assert not torch.equal(full.model.joint_head[0].weight, drifted.model.joint_head[0].weight)
    aligned = train(_config("hsarnn"), tiny_data, tmp_path / "aligned",
                    dataclasses.replace(drifting, aligned_windows=True, burn_in=tiny_data.shape[1]), progress=False)
    assert all(torch.isfinite(p).all() for p in aligned.model.parameters())
    with pytest.raises(ValueError, match="two lessons"):
        one = Dataset(tiny_data.images[:1], tiny_data.joints[:1], tiny_data.joint_bounds)
        train(_config("hsarnn"), one, tmp_path / "one", mixing, progress=False)


def test_a_hand_mix_on_a_linear_table_trains_as_the_joint_mix_and_checks_its_table(tiny_data, tmp_path):
    mixing = TrainConfig(**{**OVERFIT.__dict__, "epochs": 4, "window": 6, "burn_in": 3, "batch_size": 2,
                            "checkpoint_every": 4, "cache_copies": 2, "freeze_vision_after": 2, "mix": 1.0,
                            "mix_joint_spread": 0.2})
    hand = dataclasses.replace(mixing, mix_space="hand")
    raw = tiny_data.joints.astype(np.float64)
    shares = np.linspace(0.0, 1.0, 5)[None, None, :, None, None]
    linear = shares * raw[:, None, None] + (1 - shares) * raw[None, :, None]  # table[i, j, g]: share g of lesson i
    joint_mix = train(_config("hsarnn"), tiny_data, tmp_path / "joints", mixing, progress=False)
    hand_mix = train(_config("hsarnn"), tiny_data, tmp_path / "hand", hand, progress=False, mix_table=linear)
    for key, value in _weights(joint_mix.model).items():
        assert torch.allclose(value, _weights(hand_mix.model)[key], atol=1e-4), key
    bent = linear.copy()
    bent[:, :, 1:-1] += 0.05 * (tiny_data.joint_bounds[1] - tiny_data.joint_bounds[0])
    bent_mix = train(_config("hsarnn"), tiny_data, tmp_path / "bent", hand, progress=False, mix_table=bent)
    assert not torch.allclose(bent_mix.model.joint_head[0].weight, hand_mix.model.joint_head[0].weight, atol=1e-4)
    with pytest.raises(ValueError, match="no mix_table"):
        train(_config("hsarnn"), tiny_data, tmp_path / "none", hand, progress=False)
    with pytest.raises(ValueError, match="shape"):
        train(_config("hsarnn"), tiny_data, tmp_path / "shape", hand, progress=False, mix_table=linear[:, :, :, :-1])
    with pytest.raises(ValueError, match="mix_space is 'joints'"):
        train(_config("hsarnn"), tiny_data, tmp_path / "joints2", mixing, progress=False, mix_table=linear)
    with pytest.raises(ValueError, match="NaN"):
        train(_config("hsarnn"), tiny_data, tmp_path / "nan", hand, progress=False, mix_table=np.full_like(linear, np.nan))
    with pytest.raises(ValueError, match="mix_beyond"):
        dataclasses.replace(hand, mix_beyond=0.1)
    with pytest.raises(ValueError, match="two neighbours"):  # two lessons: neither lies between two others
        train(_config("hsarnn"), tiny_data, tmp_path / "unsure", dataclasses.replace(mixing, mix_unsure_points=0.05),
              progress=False)
    with pytest.raises(ValueError, match="mix_space hand: there is no mix"):
        dataclasses.replace(hand, mix=0.0, mix_joint_spread=0.0)
    with pytest.raises(ValueError, match="mix_unsure_points"):
        dataclasses.replace(mixing, mix=0.0, mix_joint_spread=0.0, mix_unsure_points=0.05)
    with pytest.raises(ValueError, match="mix_drift"):
        dataclasses.replace(mixing, mix=0.0, mix_joint_spread=0.0, mix_drift=0.1)


def test_freezing_cannot_be_moved_before_the_checkpoint(tiny_data, tmp_path):
    train(_config("sarnn"), tiny_data, tmp_path, SHORT, progress=False)
    with pytest.raises(CheckpointError, match="freeze_vision_after"):
        train(_config("sarnn"), tiny_data, tmp_path, TrainConfig(**{**SHORT.__dict__, "epochs": 8, "freeze_vision_after": 3}),
              resume=True, progress=False)


def test_feedback_share_ramps_in_from_its_start():
    cfg = TrainConfig(feedback=0.8, feedback_start=10, feedback_ramp_epochs=4)
    expected = {0: 0.0, 9: 0.0, 10: 0.2, 11: 0.4, 13: 0.8, 100: 0.8}
    assert {e: feedback_share(e, cfg) for e in expected} == pytest.approx(expected, rel=1e-12)
    assert feedback_share(3, TrainConfig(feedback=0.5)) == 0.5  # no ramp: at once
    assert feedback_share(3, TrainConfig()) == 0.0  # teacher forcing by default, as EIPL


def test_the_mixed_windows_follow_the_feedback_schedule_even_without_feedback_of_their_own():
    cfg = TrainConfig(feedback_start=10, feedback_ramp_epochs=4)  # the run feeds nothing back, its mixed windows may
    expected = {0: 0.0, 9: 0.0, 10: 0.25, 12: 0.75, 13: 1.0, 100: 1.0}
    assert {e: feedback_ramp(e, cfg) for e in expected} == pytest.approx(expected, rel=1e-12)
    assert feedback_ramp(0, TrainConfig()) == 1.0


def test_feedback_switched_on_at_resume_equals_one_set_from_the_start(tiny_data, tmp_path):
    base = TrainConfig(**{**SHORT.__dict__, "epochs": 4, "checkpoint_every": 2})
    fed = TrainConfig(**{**base.__dict__, "epochs": 7, "feedback": 1.0, "feedback_start": 4, "feedback_ramp_epochs": 2})
    full = train(_config("sarnnst"), tiny_data, tmp_path / "full", fed, progress=False)
    train(_config("sarnnst"), tiny_data, tmp_path / "run", base, progress=False)
    # checkpoint_every may change too: it decides when state is saved, not what is computed
    resumed = train(_config("sarnnst"), tiny_data, tmp_path / "run", TrainConfig(**{**fed.__dict__, "checkpoint_every": 3}),
                    resume=True, progress=False)
    _assert_same_weights(_weights(full.model), _weights(resumed.model))
    shares = [json.loads(line)["feedback"] for line in (tmp_path / "full" / "metrics.jsonl").read_text().splitlines()]
    assert shares == pytest.approx([0, 0, 0, 0, 0.5, 1.0, 1.0])
    with pytest.raises(CheckpointError, match="feedback"):  # feedback before the checkpoint would rewrite it
        train(_config("sarnnst"), tiny_data, tmp_path / "run",
              TrainConfig(**{**fed.__dict__, "epochs": 9, "feedback_start": 2}), resume=True, progress=False)


def test_feedback_of_named_joints_only_feeds_those(tiny_data, tmp_path):
    """feedback_joints=(7,): training's joint input is the gripper's own prediction and the recorded arm joints,
    which is forward() with a per-joint share; a joint index beyond the data is refused."""
    from reference.model import DPLModel

    torch.manual_seed(3)
    model = DPLModel(_config("sarnnst")).double().eval()
    images = torch.rand(1, 5, 3, 24, 24, dtype=torch.float64)
    joints = torch.rand(1, 5, 8, dtype=torch.float64)
    share = torch.zeros(8, dtype=torch.float64).index_fill_(0, torch.tensor([7]), 1.0)
    with torch.no_grad():
        fed = model(images, joints, feedback=share).joints
        by_hand = rollout(model, images, joints, with_image=False, fed_joints=[7]).joints
    torch.testing.assert_close(fed, by_hand, rtol=0, atol=1e-12)
    cfg = TrainConfig(**{**SHORT.__dict__, "epochs": 2, "feedback": 1.0, "feedback_joints": [7]})
    assert cfg.feedback_joints == (7,)
    train(_config("sarnnst"), tiny_data, tmp_path / "ok", cfg, progress=False)
    with pytest.raises(ValueError, match="feedback_joints"):
        train(_config("sarnnst"), tiny_data, tmp_path / "bad", TrainConfig(**{**cfg.__dict__, "feedback_joints": (8,)}),
              progress=False)


def test_cli_loss_weight_and_joint_shift_reach_the_run_record(tiny_data, tmp_path):
    from reference.data import save_dataset

    save_dataset(tiny_data, tmp_path / "data")
    assert main(["train", "--model", "sarnn", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                 "--epochs", "1", "--point-loss-weight", "0.01", "--joint-shift", "0.1", "--shift-joints", "7"]) == 0
    recorded = json.loads((tmp_path / "run" / "run.json").read_text())["train"]
    assert (recorded["point_loss_weight"], recorded["joint_shift"], recorded["joint_shift_joints"]) == (0.01, 0.1, [7])


def test_finger_st_sigma_widens_the_arm_s_targets_only_and_reaches_the_record(tiny_data, tmp_path):
    from reference.data import save_dataset

    save_dataset(tiny_data, tmp_path / "data")
    runs = {}
    for name, flags in (("one", ["--st-sigma", "0.05"]), ("two", ["--st-sigma", "0.05", "--finger-st-sigma", "0.01"])):
        assert main(["train", "--model", "sarnnst", "--data", str(tmp_path / "data"), "--out", str(tmp_path / name),
                     "--epochs", "1", *flags]) == 0
        runs[name] = json.loads((tmp_path / name / "run.json").read_text())
        runs[name]["joint_loss"] = json.loads((tmp_path / name / "metrics.jsonl").read_text().splitlines()[-1])["joint_loss"]
    assert runs["two"]["train"]["finger_st_sigma"] == 0.01 and runs["one"]["train"]["finger_st_sigma"] == 0.0
    assert runs["two"]["model"]["st_sigma"] == 0.05  # the artifact's width stays one number: the arm's
    assert runs["one"]["joint_loss"] != runs["two"]["joint_loss"]


@pytest.mark.parametrize("flags", [["--feedback", "1", "--feedback-joints", ""], ["--joint-shift", "0.1", "--shift-joints", ""]])
def test_cli_joint_lists_must_name_one(tiny_data, tmp_path, capsys, flags):
    from reference.data import save_dataset

    save_dataset(tiny_data, tmp_path / "data")
    assert main(["train", "--model", "sarnnst", "--data", str(tmp_path / "data"), "--out", str(tmp_path / "run"),
                 "--epochs", "1", *flags]) == 2
    assert f"{flags[2]}: names no joint" in capsys.readouterr().err


def test_a_joint_shift_trains_before_and_after_freezing_and_resumes_exactly(tiny_data, tmp_path):
    shifting = TrainConfig(**{**OVERFIT.__dict__, "epochs": 8, "window": 6, "burn_in": 3, "batch_size": 2,
                              "checkpoint_every": 4, "cache_copies": 2, "freeze_vision_after": 2, "joint_shift": 0.2,
                              "joint_shift_joints": [7]})
    assert shifting.joint_shift_joints == (7,)
    full = train(_config("hsarnn"), tiny_data, tmp_path / "full", shifting, progress=False)
    train(_config("hsarnn"), tiny_data, tmp_path / "run", dataclasses.replace(shifting, epochs=4), progress=False)
    resumed = train(_config("hsarnn"), tiny_data, tmp_path / "run", shifting, resume=True, progress=False)
    _assert_same_weights(_weights(full.model), _weights(resumed.model))
    plain = train(_config("hsarnn"), tiny_data, tmp_path / "plain", dataclasses.replace(shifting, joint_shift=0.0),
                  progress=False)
    assert not torch.equal(full.model.joint_head[0].weight, plain.model.joint_head[0].weight)
    with pytest.raises(ValueError, match="joint_shift_joints: joint 8 is not among the 8 joints"):
        train(_config("hsarnn"), tiny_data, tmp_path / "bad", dataclasses.replace(shifting, joint_shift_joints=(8,)),
              progress=False)


def test_learning_rate_schedule_is_a_cosine_fixed_in_epochs():
    cfg = TrainConfig(lr=2e-3, lr_decay_start=10, lr_decay_epochs=4, lr_final_factor=0.25)
    # cosine from 2e-3 to 5e-4: the midpoint is their mean, and it stays at the end after the decay
    expected = {0: 2e-3, 9: 2e-3, 10: 2e-3, 12: 1.25e-3, 14: 5e-4, 100: 5e-4}
    assert {e: learning_rate(e, cfg) for e in expected} == pytest.approx(expected, rel=1e-12)
    assert learning_rate(50, TrainConfig(lr=3e-3)) == 3e-3  # off by default, as EIPL


def test_a_decay_switched_on_at_resume_equals_one_set_from_the_start(tiny_data, tmp_path):
    base = TrainConfig(**{**SHORT.__dict__, "epochs": 4, "checkpoint_every": 2})
    decayed = TrainConfig(**{**base.__dict__, "epochs": 8, "lr_decay_start": 4, "lr_decay_epochs": 3})
    full = train(_config("sarnn"), tiny_data, tmp_path / "full", decayed, progress=False)
    train(_config("sarnn"), tiny_data, tmp_path / "run", base, progress=False)
    resumed = train(_config("sarnn"), tiny_data, tmp_path / "run", decayed, resume=True, progress=False)
    _assert_same_weights(_weights(full.model), _weights(resumed.model))
    rates = [json.loads(line)["lr"] for line in (tmp_path / "full" / "metrics.jsonl").read_text().splitlines()]
    assert rates == pytest.approx([learning_rate(e, decayed) for e in range(8)])
    assert rates[-1] == pytest.approx(decayed.lr * decayed.lr_final_factor)
    with pytest.raises(CheckpointError, match="lr_decay_start"):  # a decay before the checkpoint would rewrite it
        train(_config("sarnn"), tiny_data, tmp_path / "run",
              TrainConfig(**{**decayed.__dict__, "epochs": 10, "lr_decay_start": 2}), resume=True, progress=False)


def test_borrowed_vision_is_the_sources_and_stays_frozen(tiny_data, tmp_path):
    from reference.artifact import export_checkpoint
    from reference.train import VISION_PARTS

    donor = train(_config("sarnn"), tiny_data, tmp_path / "donor", SHORT, progress=False)
    export_checkpoint(load_checkpoint(tmp_path / "donor" / "checkpoint"), tmp_path / "donor.safetensors")
    cfg = TrainConfig(**{**SHORT.__dict__, "vision_from": str(tmp_path / "donor.safetensors")})
    borrower = train(_config("sarnnst"), tiny_data, tmp_path / "st", cfg, progress=False)
    fresh = train(_config("sarnnst"), tiny_data, tmp_path / "fresh", SHORT, progress=False)
    given, got, own = _weights(donor.model), _weights(borrower.model), _weights(fresh.model)
    vision = [k for k in got if k.startswith(VISION_PARTS)]
    assert len(vision) == 18  # weight and bias of 3 + 3 convs and 3 transposed convs
    for k in vision:
        assert torch.equal(got[k], given[k]), f"{k}: not the donor's, or trained"
    assert all(json.loads(line)["vision_frozen"] for line in (tmp_path / "st" / "metrics.jsonl").read_text().splitlines())
    assert not torch.equal(got["joint_head.0.weight"], own["joint_head.0.weight"])  # the core and heads trained
    donor_sha = hashlib.sha256((tmp_path / "donor.safetensors").read_bytes()).hexdigest()
    assert json.loads((tmp_path / "st" / "run.json").read_text())["vision_sha256"] == donor_sha
    (tmp_path / "donor.safetensors").unlink()  # a resume needs only the checkpoint, and keeps the donor's hash
    train(_config("sarnnst"), tiny_data, tmp_path / "st", TrainConfig(**{**cfg.__dict__, "epochs": 8}), resume=True,
          progress=False)
    assert json.loads((tmp_path / "st" / "run.json").read_text())["vision_sha256"] == donor_sha


def test_borrowed_vision_of_another_shape_is_refused(tiny_data, tmp_path):
    from reference.artifact import save_artifact
    from reference.model import DPLModel

    path = tmp_path / "three_points.safetensors"
    save_artifact(DPLModel(named_config("sarnn", image_size=(24, 24), k_points=3)), tiny_data.joint_bounds, path)
    with pytest.raises(ValueError, match="three_points.safetensors: k_points is 3"):
        train(_config("sarnnst"), tiny_data, tmp_path / "st",
              TrainConfig(**{**SHORT.__dict__, "vision_from": str(path)}), progress=False)


def test_a_fine_tune_starts_from_every_weight_of_the_artifact(tiny_data, tmp_path):
    from reference.artifact import export_checkpoint

    source = train(_config("hsarnn"), tiny_data, tmp_path / "source", SHORT, progress=False)
    export_checkpoint(load_checkpoint(tmp_path / "source" / "checkpoint"), tmp_path / "source.safetensors")
    # at lr 0 Adam moves nothing, so the run ends where it started: on the artifact's weights
    still = TrainConfig(**{**SHORT.__dict__, "epochs": 1, "lr": 0.0, "init_from": str(tmp_path / "source.safetensors")})
    tuned = train(_config("hsarnn"), tiny_data, tmp_path / "tuned", still, progress=False)
    _assert_same_weights(_weights(tuned.model), _weights(source.model))
    fresh = train(_config("hsarnn"), tiny_data, tmp_path / "fresh", TrainConfig(**{**still.__dict__, "init_from": ""}),
                  progress=False)
    assert not torch.equal(_weights(fresh.model)["joint_head.0.weight"], _weights(source.model)["joint_head.0.weight"])
    sha = hashlib.sha256((tmp_path / "source.safetensors").read_bytes()).hexdigest()
    assert json.loads((tmp_path / "tuned" / "run.json").read_text())["init_sha256"] == sha
    with pytest.raises(ValueError, match=r"source.safetensors: its model config differs in \[.*'core'"):
        train(_config("sarnn"), tiny_data, tmp_path / "other", still, progress=False)


def test_a_fine_tune_may_narrow_the_st_targets_and_trains_on_the_narrower_ones(tiny_data, tmp_path):
    from reference.artifact import export_checkpoint

    source = train(_config("hsarnnst"), tiny_data, tmp_path / "source", SHORT, progress=False)
    export_checkpoint(load_checkpoint(tmp_path / "source" / "checkpoint"), tmp_path / "source.safetensors")
    still = TrainConfig(**{**SHORT.__dict__, "epochs": 1, "lr": 0.0, "init_from": str(tmp_path / "source.safetensors")})
    same = train(_config("hsarnnst"), tiny_data, tmp_path / "same", still, progress=False)
    narrow = train(named_config("hsarnnst", image_size=(24, 24), st_sigma=0.005), tiny_data, tmp_path / "narrow", still,
                   progress=False)
    _assert_same_weights(_weights(narrow.model), _weights(source.model))
    assert narrow.model.config.st_sigma == 0.005 and narrow.model.softmax_transform.sigma == 0.005
    # the same weights, judged against targets half as wide: a barely trained model's wide predictions are further
    # from them
    assert narrow.final_losses["joint_loss"] > same.final_losses["joint_loss"]
    with pytest.raises(ValueError, match=r"its model config differs in \['st_bins'\]"):
        train(named_config("hsarnnst", image_size=(24, 24), st_bins=1000), tiny_data, tmp_path / "bins", still,
              progress=False)


@pytest.mark.parametrize("frozen", [False, True])
def test_stalled_fingers_reach_the_loss(tiny_data, tmp_path, monkeypatch, frozen):
    import reference.train as training

    moved = []  # per call: whether the targets differ from the lesson's joints

    def spy(joints, held, cfg, gen):
        inputs, targets = stalled_fingers(joints, held, cfg, gen)
        moved.append(not torch.equal(targets, joints))
        return inputs, targets

    monkeypatch.setattr(training, "stalled_fingers", spy)
    cfg = TrainConfig(**{**SHORT.__dict__, "epochs": 2, "finger_stall": 0.5, "freeze_vision_after": int(frozen)})
    plain = train(_config("sarnn"), tiny_data, tmp_path / "plain", TrainConfig(**{**cfg.__dict__, "finger_stall": 0.0}),
                  progress=False)
    calls = len(moved)
    stalled = train(_config("sarnn"), tiny_data, tmp_path / "stalled", cfg, progress=False)
    assert calls > 0 and not any(moved[:calls]) and any(moved[calls:])
    assert stalled.final_losses["joint_loss"] != plain.final_losses["joint_loss"]


def test_the_moving_average_is_the_weights_averaged_per_update(tiny_data, tmp_path):
    from torch.optim.optimizer import register_optimizer_step_post_hook

    from reference.artifact import export_checkpoint
    from reference.model import DPLModel, eipl_init

    decay = 0.8
    seen = []  # the parameters after each optimiser step, in model.parameters() order
    handle = register_optimizer_step_post_hook(
        lambda optimizer, args, kwargs: seen.append([p.detach().clone() for g in optimizer.param_groups for p in g["params"]]))
    try:
        result = train(_config("sarnn"), tiny_data, tmp_path, TrainConfig(**{**SHORT.__dict__, "ema": decay}), progress=False)
    finally:
        handle.remove()
    assert len(seen) == 6 * tiny_data.shape[0]  # 6 epochs of one update per sequence (batch 1)
    torch.manual_seed(SHORT.seed)  # the run's initial weights, built again: where the average starts
    initial = DPLModel(_config("sarnn"))
    eipl_init(initial)
    ckpt = load_checkpoint(tmp_path / "checkpoint")
    for k, (name, start) in enumerate(initial.named_parameters()):
        expected = start.detach().double()
        for step in seen:
            expected = decay * expected + (1 - decay) * step[k].double()
        assert torch.allclose(ckpt["ema"][name].double(), expected, atol=1e-6), name
        assert torch.equal(result.model.state_dict()[name], ckpt["ema"][name])  # the run hands out the average
    assert not torch.equal(ckpt["ema"]["joint_head.0.weight"], ckpt["model"]["joint_head.0.weight"])
    exported = export_checkpoint(ckpt, tmp_path / "model.safetensors")
    _assert_same_weights(_weights(exported), ckpt["ema"])


@pytest.mark.parametrize("native", [True, False])
def test_bf16_autocast_runs_only_where_the_cpu_has_native_bfloat16(native, tiny_data, tmp_path, monkeypatch):
    """On a CPU without native bfloat16 PyTorch emulates it, slower than float32: a bf16 run then computes in
    float32, and says so."""
    import reference.train as training

    monkeypatch.setattr(training, "native_cpu_bf16", lambda: native)
    enabled = []
    autocast = torch.autocast

    def spy(*args, **kwargs):
        if kwargs.get("dtype") is torch.bfloat16:  # training's autocast, not the model's float32 islands
            enabled.append(kwargs.get("enabled", True))
        return autocast(*args, **kwargs)

    monkeypatch.setattr(torch, "autocast", spy)
    cfg = TrainConfig(epochs=1, precision="bf16", checkpoint_every=1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train(_config("hsarnnst"), tiny_data, tmp_path / "run", cfg, progress=False)
    fell_back = [w for w in caught if "no native bfloat16" in str(w.message)]
    assert enabled and set(enabled) == {native}
    assert len(fell_back) == (0 if native else 1)


@pytest.mark.parametrize("frozen", [False, True])
def test_targets_replace_the_next_joints_and_untaught_steps_teach_nothing(tiny_data, tmp_path, frozen):
    """A dataset's own targets (Dataset.targets, a relabelled rollout's) are what the joint loss compares with:
    targets equal to the joints train bit for bit as no targets; other targets train otherwise; NaN steps are left
    out of the joint loss, so targets that are NaN wherever they differ from the joints train as the joints."""
    import numpy as np

    cfg = TrainConfig(**{**SHORT.__dict__, "epochs": 2, "window": 10, "burn_in": 2, "batch_size": 2,
                         "freeze_vision_after": int(frozen)})
    plain = train(_config("sarnn"), tiny_data, tmp_path / "plain", cfg, progress=False)
    same = train(_config("sarnn"), dataclasses.replace(tiny_data, targets=tiny_data.joints.copy()), tmp_path / "same", cfg,
                 progress=False)
    _assert_same_weights(_weights(plain.model), _weights(same.model))
    other = tiny_data.joints.copy()
    other[:, 8:12] = tiny_data.joints[:, 8:9]  # the hand told to hold still for four steps
    moved = train(_config("sarnn"), dataclasses.replace(tiny_data, targets=other), tmp_path / "moved", cfg, progress=False)
    assert moved.final_losses["joint_loss"] != plain.final_losses["joint_loss"]
    untaught = tiny_data.joints.copy()
    untaught[:, 9:12] = np.nan  # the steps where `other` differs from the joints, not taught
    masked = train(_config("sarnn"), dataclasses.replace(tiny_data, targets=untaught), tmp_path / "masked", cfg,
                   progress=False)
    nowhere = train(_config("sarnn"), dataclasses.replace(tiny_data, targets=np.full_like(other, np.nan)),
                    tmp_path / "nowhere", cfg, progress=False)
    assert nowhere.final_losses["joint_loss"] == 0.0 and math.isfinite(nowhere.final_losses["loss"])
    assert math.isfinite(masked.final_losses["joint_loss"]) and masked.final_losses["joint_loss"] > 0.0
    with pytest.raises(ValueError, match="targets.npy"):
        train(_config("sarnn"), dataclasses.replace(tiny_data, targets=other), tmp_path / "stall",
              TrainConfig(**{**cfg.__dict__, "finger_stall": 0.1}), progress=False)


@pytest.mark.parametrize("name", ["sarnn", "sarnnst"])
def test_action_weight_weighs_the_steps_where_a_joint_jumps_and_no_other(name):
    """TrainConfig.action_weight: the joint loss term of a target that moved more than ACTION_CHANGE from the step
    before counts W times (the MSE by hand; the ST KL against the same KL summed by hand term by term), a target
    that moved less counts once, and W = 1 is the unweighted loss."""
    from reference.model import DPLModel
    from reference.train import ACTION_CHANGE, action_weights, core_losses

    torch.manual_seed(0)
    model = DPLModel(_config(name))
    joints = torch.full((1, 6, 8), 0.5)
    joints[0, 3:, 7] = 0.5 - 0.4  # the fingers commanded at once: one step of 0.4 of their range
    joints[0, 2:, 0] = 0.5 + ACTION_CHANGE / 2  # an arm joint's step under the threshold
    weights = action_weights(joints, 5.0)
    expected = torch.ones(1, 5, 8)
    expected[0, 2, 7] = 5.0  # target index 3 moved from index 2
    torch.testing.assert_close(weights, expected)
    assert action_weights(joints, 1.0) is None
    head = 2000 if name.endswith("st") else None
    joint_out = torch.randn(1, 6, 8, head) if head else torch.rand(1, 6, 8)
    points = torch.rand(1, 6, 10)
    weighted = core_losses(model, joint_out, points, points, joints, action_weight=5.0)["joint_loss"]
    plain = core_losses(model, joint_out, points, points, joints)["joint_loss"]
    if head:
        terms = torch.stack([model.softmax_transform.loss(joint_out[:, t:t + 1, j:j + 1], joints[:, t + 1:t + 2, j:j + 1])
                             for t in range(5) for j in range(8)]).reshape(5, 8)
    else:
        terms = ((joint_out[0, :-1] - joints[0, 1:]) ** 2)
    torch.testing.assert_close(plain, terms.mean())
    torch.testing.assert_close(weighted, (terms * expected[0]).mean())
    with pytest.raises(ValueError, match="action_weight"):
        TrainConfig(action_weight=0.0)


@pytest.mark.parametrize("clip, moved", [(0.0, [3.0, 4.0, 0.0]), (10.0, [3.0, 4.0, 0.0]), (1.0, [0.6, 0.8, 0.0])])
def test_clipped_step_scales_the_gradient_to_the_clip(clip, moved):
    weight = torch.zeros(3, requires_grad=True)
    optimizer = torch.optim.SGD([weight], lr=1.0)
    (torch.tensor([3.0, 4.0, 0.0]) @ weight).backward()  # gradient (3, 4, 0): norm 5
    assert clipped_step(optimizer, clip) == pytest.approx(5.0)
    assert (-weight).detach().tolist() == pytest.approx(moved)


def test_grad_clip_is_logged_and_changes_the_run(tiny_data, tmp_path):
    free = train(_config("sarnn"), tiny_data, tmp_path / "free", SHORT, progress=False)
    clipped = train(_config("sarnn"), tiny_data, tmp_path / "clip", TrainConfig(**{**SHORT.__dict__, "grad_clip": 1e-3}),
                    progress=False)
    norms = [[json.loads(line)["grad_norm_max"] for line in (tmp_path / run / "metrics.jsonl").read_text().splitlines()]
             for run in ("free", "clip")]
    assert len(norms[0]) == len(norms[1]) == SHORT.epochs
    assert min(norms[1]) > 1e-3  # logged before clipping: a clipped norm would read 1e-3 at most
    assert not torch.equal(free.model.joint_head[0].weight, clipped.model.joint_head[0].weight)
    with pytest.raises(ValueError, match="grad_clip"):
        TrainConfig(grad_clip=-1.0)
