"""`hsarnn-rt run`, the control process: the simulator driven through it gives the in-process engine's trial
exactly; bad readings hold the last command; a broken link ends it with a message, not a hang."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from robot.evaluate import EvalConfig, RustPolicy, run_trial
from robot.rt_client import RtPolicy, rt_binary
from robot.task import StackingTask

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models" / "hsarnn.safetensors"
CORPUS_MODEL = ROOT / "tests" / "corpus" / "artifacts" / "valid_tiny_hsarnnst.safetensors"


def test_a_trial_through_the_control_process_is_the_in_process_engine_s_trial():
    config = EvalConfig(speed=3.0, steps=400)
    task = StackingTask()
    try:
        rt = RtPolicy(MODEL)
        through_rt = run_trial(task, rt, "E", 0, config)
        summary = rt.close()
        in_process = run_trial(task, RustPolicy(MODEL), "E", 0, config)
    finally:
        task.close()
    np.testing.assert_array_equal(through_rt.commanded, in_process.commanded)
    np.testing.assert_array_equal(through_rt.points, in_process.points)
    assert (through_rt.success, through_rt.cups_grasped) == (in_process.success, in_process.cups_grasped)
    assert summary["steps"] == 400 and summary["held_steps"] == 0


def test_non_finite_readings_hold_the_last_command_and_are_counted():
    rt = RtPolicy(CORPUS_MODEL)
    frame = np.full((8, 8, 3), 100, np.uint8)
    with pytest.raises(RuntimeError, match="no command yet"):
        rt.act(frame, np.array([np.nan, 0.5]))
    assert rt.last_status == 2
    good, points = rt.act(frame, np.array([0.0, 1.0]))
    assert rt.last_status == 0 and np.isfinite(good).all() and points.shape == (4,)
    lo, hi = np.array([-1.0, 0.0]), np.array([1.0, 2.0])  # the corpus artifact's joint bounds
    assert ((good >= lo) & (good <= hi)).all()
    held, held_points = rt.act(frame, np.array([0.0, np.inf]))
    assert rt.last_status == 1
    np.testing.assert_array_equal(held, good)
    np.testing.assert_array_equal(held_points, points)
    rt.reset()
    with pytest.raises(RuntimeError, match="no command yet"):  # a new episode has nothing to hold
        rt.act(frame, np.array([np.nan, np.nan]))
    summary = rt.close()
    assert (summary["steps"], summary["held_steps"]) == (4, 3)


@pytest.mark.parametrize("frame, message", [
    (b"\x05\x00\x00\x00Zabcd", "unknown message kind 'Z'"),
    (b"\x03\x00\x00\x00Oab", "observation of 2 bytes, expected 200"),
    (b"\xff\xff\xff\x7fO", "frame of 2147483647 bytes, above the largest valid one (201)"),
])
def test_a_broken_link_ends_the_process_with_a_message(frame, message):
    proc = subprocess.run([str(rt_binary()), "run", "--model", str(CORPUS_MODEL)], input=frame, capture_output=True,
                          timeout=30)
    assert proc.returncode == 2
    assert message in proc.stderr.decode()


def test_run_refuses_a_bad_rate_and_a_bad_artifact():
    proc = subprocess.run([str(rt_binary()), "run", "--model", str(CORPUS_MODEL), "--rate", "-3"], capture_output=True)
    assert proc.returncode == 2 and "--rate" in proc.stderr.decode()
    bad = ROOT / "tests" / "corpus" / "artifacts" / "huge_image.safetensors"
    proc = subprocess.run([str(rt_binary()), "run", "--model", str(bad)], capture_output=True)
    assert proc.returncode == 2 and "image_size (100000, 100000) is above the bound" in proc.stderr.decode()
