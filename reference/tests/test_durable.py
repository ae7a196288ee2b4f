"""Nothing is lost on a kill: a real `hsarnn train` process killed mid-run resumes to the uninterrupted run's
weights bit for bit; a corrupt latest checkpoint falls back to the previous one; a dataset written over an old
one is the old one or the complete new one."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from reference.data import load_dataset, save_dataset, synthetic_dataset
from reference.train import CheckpointError, load_checkpoint

ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def train(data: Path, out: Path, epochs: int, *extra: str, wait: bool = True):
    """`hsarnn train` in its own process, checkpointing every 4 epochs."""
    argv = [sys.executable, "-m", "robot.cli", "train", "--model", "hsarnn", "--data", str(data), "--out", str(out),
            "--epochs", str(epochs), "--checkpoint-every", "4", "--threads", "1", "--seed", "2", *extra]
    if not wait:
        return subprocess.Popen(argv, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return subprocess.run(argv, check=True, env=ENV, capture_output=True, text=True)


def _metric_rows(run: Path) -> int:
    path = run / "metrics.jsonl"
    return len(path.read_text().splitlines()) if path.exists() else 0


def _same_training_state(a: dict, b: dict) -> None:
    assert a["epoch"] == b["epoch"]
    for name in a["model"]:
        assert torch.equal(a["model"][name], b["model"][name]), name
    for key, state in a["optimizer"]["state"].items():
        for field, value in state.items():
            assert torch.equal(torch.as_tensor(value), torch.as_tensor(b["optimizer"]["state"][key][field])), (key, field)


def test_sigkill_mid_run_then_resume_gives_the_uninterrupted_weights_bit_for_bit(tiny_data, tmp_path):
    data = tmp_path / "data"
    save_dataset(tiny_data, data)
    train(data, tmp_path / "whole", 60)

    run = tmp_path / "killed"
    proc = train(data, run, 60, wait=False)
    deadline = time.monotonic() + 120
    while _metric_rows(run) < 14 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run ended before it could be killed"
    killed_at = load_checkpoint(run)["epoch"]
    assert 12 <= killed_at < 60, killed_at
    train(data, run, 60, "--resume")

    _same_training_state(load_checkpoint(tmp_path / "whole"), load_checkpoint(run))
    epochs = [json.loads(line)["epoch"] for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert epochs == list(range(1, 61)), "metric rows past the checkpoint must be dropped on resume, none missing"


def test_a_corrupt_latest_checkpoint_is_detected_and_the_previous_one_used(tiny_data, tmp_path):
    data = tmp_path / "data"
    save_dataset(tiny_data, data)
    train(data, tmp_path / "whole", 12)
    run = tmp_path / "run"
    train(data, run, 8)
    assert load_checkpoint(run / "checkpoint.prev")["epoch"] == 4
    damaged = bytearray((run / "checkpoint").read_bytes())
    damaged[len(damaged) // 2] ^= 0x10  # one flipped bit, which torch.load alone would not notice
    (run / "checkpoint").write_bytes(bytes(damaged))
    with pytest.raises(CheckpointError, match="corrupt checkpoint"):
        load_checkpoint(run)
    resumed = train(data, run, 12, "--resume")
    assert "resuming from the previous checkpoint" in resumed.stderr and "checkpoint.prev" in resumed.stderr
    _same_training_state(load_checkpoint(tmp_path / "whole"), load_checkpoint(run))


def _digest(root: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.iterdir())}


# Kills the writer the moment its first array is on disk: the worst time, half a dataset written.
KILL_AFTER_FIRST_FILE = """
import os, signal, sys
import numpy as np
from reference.data import save_dataset, synthetic_dataset
real_save = np.save
def save_then_die(*args, **kwargs):
    real_save(*args, **kwargs)
    os.kill(os.getpid(), signal.SIGKILL)
np.save = save_then_die
save_dataset(synthetic_dataset(sequences=2, steps=12, image_size=16, seed=9), sys.argv[1])
"""


def test_a_dataset_write_killed_midway_leaves_the_old_dataset(tmp_path):
    root = tmp_path / "data"
    save_dataset(synthetic_dataset(sequences=2, steps=10, image_size=16, seed=1), root)
    (root / "notes.txt").write_text("kept")
    before = _digest(root)
    proc = subprocess.run([sys.executable, "-c", KILL_AFTER_FIRST_FILE, str(root)], env=ENV)
    assert proc.returncode == -signal.SIGKILL
    assert _digest(root) == before
    # the next write clears the killed one's leftovers and replaces the whole dataset, keeping other files
    new = synthetic_dataset(sequences=2, steps=12, image_size=16, seed=9)
    save_dataset(new, root)
    assert [p.name for p in tmp_path.iterdir()] == ["data"]
    np.testing.assert_array_equal(load_dataset(root).joints, new.joints)
    assert (root / "notes.txt").read_text() == "kept"


def test_hsarnn_collect_killed_midway_leaves_the_old_dataset(tmp_path):
    """The real command, killed once it is simulating: the old dataset stays whole."""
    root = tmp_path / "data"
    save_dataset(synthetic_dataset(sequences=1, steps=10, image_size=64, seed=1), root)
    before = _digest(root)
    proc = subprocess.Popen([sys.executable, "-m", "robot.cli", "collect", "--out", str(root)], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seen = b""
    while b"collect:" not in seen and proc.poll() is None:  # its progress bar: the imports are done
        seen += proc.stderr.read(1)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, seen.decode(errors="replace")
    assert _digest(root) == before
