"""The hand-spread analysis against hand-computed values and against joint noise
of known size propagated through Pinocchio's Jacobian."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robot.analyze import analyze
from robot.fk_pinocchio import PinocchioFK
from robot.spread import propagated_spread, yz_spread
from robot.synthetic import nominal_path, noisy_trials
from robot.trajectories import TrajectoryError, TrialSet, read_trials, write_trials
from robot.urdf import ARM_URDF, HAND_FRAME

hsarnn = pytest.importorskip("hsarnn")


def test_spread_of_two_points_by_hand():
    # two trials 2d apart in Y, same Z: mean between them, unbiased variance d^2 + d^2 = 2 d^2
    d = 0.004
    hand = np.zeros((2, 3, 3))
    hand[0, :, 1], hand[1, :, 1] = d, -d
    hand[:, :, 0] = [[5.0, 1.0, 2.0], [-3.0, 0.0, 7.0]]  # X must not count
    spread = yz_spread(hand)
    np.testing.assert_allclose(spread.per_step_m, np.sqrt(2) * d)
    np.testing.assert_allclose(spread.std_z_m, 0.0)
    assert spread.summary_mm == pytest.approx(np.sqrt(2) * 4.0)


def test_measured_spread_matches_propagated_joint_noise():
    rng = np.random.default_rng(7)
    path, std = nominal_path(80), 2e-3
    joints = noisy_trials(path, std, trials=40, rng=rng)
    kinematics = hsarnn.Kinematics(str(ARM_URDF))
    hand, _ = kinematics.fk(joints.reshape(-1, 8), HAND_FRAME)
    measured = yz_spread(hand.reshape(40, 80, 3))
    pin_fk = PinocchioFK(ARM_URDF)
    jac = np.stack([pin_fk.position_jacobian(q, HAND_FRAME) for q in path])
    expected = propagated_spread(jac, np.array([std] * 7 + [0.0]))
    assert measured.summary_mm == pytest.approx(expected.mean() * 1e3, rel=0.10)


def test_analyze_writes_numbers_and_figures(tmp_path):
    rng = np.random.default_rng(3)
    path = nominal_path(60)
    names = tuple(PinocchioFK(ARM_URDF).joint_names)
    for model, std in (("sarnn", 6e-3), ("sarnnst", 2e-3)):
        for position in ("A", "C"):
            commanded = noisy_trials(path, std, trials=30, rng=rng)
            measured = noisy_trials(path, std / 2, trials=30, rng=rng)
            offsets = rng.uniform(-0.003, 0.003, (30, 2)) if model == "sarnn" else None  # only sarnn's files say
            write_trials(tmp_path / "traj", TrialSet(model, position, commanded, measured, names,
                                                    np.arange(30) % 3 > 0, 30.0, stack_offset=offsets))
    summary = analyze(tmp_path / "traj", tmp_path / "out", progress=False)
    on_disk = json.loads((tmp_path / "out" / "spread.json").read_text())
    assert on_disk["table_mm"] == summary["table_mm"]
    for position in ("A", "C"):
        ratio = summary["table_mm"]["sarnn"][position] / summary["table_mm"]["sarnnst"][position]
        assert ratio == pytest.approx(3.0, rel=0.10)  # spread scales with the joint noise
        measured_ratio = (summary["models"]["sarnn"][position]["commanded"]["spread_mm"]
                          / summary["models"]["sarnn"][position]["measured"]["spread_mm"])
        assert measured_ratio == pytest.approx(2.0, rel=0.15)
        assert (tmp_path / "out" / f"hand_yz_{position}.png").stat().st_size > 10_000
    assert summary["models"]["sarnn"]["A"]["success_rate"] == pytest.approx(20 / 30)
    assert len(summary["models"]["sarnnst"]["C"]["commanded"]["per_step_spread_mm"]) == 60
    assert "| sarnnst |" in (tmp_path / "out" / "spread.md").read_text()
    closes = json.loads((tmp_path / "out" / "closes.json").read_text())  # every trial of the measured joints
    assert {m: {p: len(t) for p, t in by.items()} for m, by in closes.items()} == {m: {"A": 30, "C": 30} for m in closes}
    assert sorted(closes) == ["sarnn", "sarnnst"] and "**sarnn at A**" in (tmp_path / "out" / "closes.md").read_text()
    assert all(len(t["stack_offset_mm"]) == 2 and max(map(abs, t["stack_offset_mm"])) <= 3 for t in closes["sarnn"]["A"])
    assert all(t["stack_offset_mm"] is None for t in closes["sarnnst"]["C"])
    assert "stack_offsets.png" in summary["figures"] and (tmp_path / "out" / "stack_offsets.png").stat().st_size > 10_000


def test_bad_trajectory_files_are_refused_naming_the_file(tmp_path):
    path = tmp_path / "m" / "A.npz"
    path.parent.mkdir()
    np.savez(path, commanded=np.zeros((3, 5, 2)), joint_names=np.array(["a", "b", "c"]), rate_hz=10.0)
    with pytest.raises(TrajectoryError, match="A.npz: 3 joint_names for 2 joint columns"):
        read_trials(path)
    np.savez(path, commanded=np.full((3, 5, 2), np.nan), joint_names=np.array(["a", "b"]), rate_hz=10.0)
    with pytest.raises(TrajectoryError, match="NaN"):
        read_trials(path)
    np.savez(path, commanded=np.zeros((3, 5, 2)), joint_names=np.array(["a", "b"]), rate_hz=10.0,
             points=np.zeros((3, 4, 8)))
    with pytest.raises(TrajectoryError, match=r"A.npz: points must be \(trials, T, 2k\)"):
        read_trials(path)
    np.savez(path, commanded=np.zeros((3, 5, 2)), joint_names=np.array(["a", "b"]), rate_hz=10.0,
             stack_offset=np.zeros((2, 2)))
    with pytest.raises(TrajectoryError, match=r"A.npz: stack_offset has shape \(2, 2\), expected \(3, 2\)"):
        read_trials(path)
    np.savez(path, joint_names=np.array(["a", "b"]), rate_hz=10.0)
    with pytest.raises(TrajectoryError, match="commanded is missing"):
        read_trials(path)
    with pytest.raises(TrajectoryError, match="no trajectory files"):
        analyze(tmp_path / "empty", tmp_path / "out", progress=False)
