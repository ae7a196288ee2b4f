"""`hsarnn between`: teacher forced on two lessons mixed, which share of each a model's predictions follow."""

from __future__ import annotations

import json

import pytest
import torch

from reference.artifact import load_artifact, save_artifact
from reference.config import named_config
from reference.data import save_dataset, synthetic_dataset
from reference.model import DPLModel
from reference.rollout import between_lessons, followed_share, lesson_mass
from reference.softmax_transform import SoftmaxTransform
from robot.cli import main

FIRST, SECOND = torch.tensor([[0.0, 1.0], [2.0, 1.0], [4.0, 1.0]]), torch.tensor([[0.0, 1.0], [0.0, 1.0], [0.0, 3.0]])


@pytest.mark.parametrize("share", [0.0, 0.3, 1.0, 1.5])
def test_followed_share_of_an_exact_mix_is_its_share(share):
    assert followed_share(share * FIRST + (1 - share) * SECOND, FIRST, SECOND) == pytest.approx(share)


def test_followed_share_is_the_least_squares_share():
    # first - second = (0, 0), (2, 0), (4, -2): s = <(1, 0), (2, 0)> + <(0, 1), (4, -2)> over |gap|^2 = (2 - 2) / 24
    predicted = SECOND + torch.tensor([[5.0, 5.0], [1.0, 0.0], [0.0, 1.0]])
    assert followed_share(predicted, FIRST, SECOND) == pytest.approx(0.0)
    predicted = SECOND + torch.tensor([[0.0, 0.0], [2.0, 0.0], [0.0, 0.0]])
    assert followed_share(predicted, FIRST, SECOND) == pytest.approx(4 / 24)


class Oracle:
    """A stand-in model of two lessons that reads the first's share of its input from its points (each lesson's
    images have their own brightness) and predicts the next joints of that mix, exactly (interpolating) or of the
    lesson it is nearer (snapping)."""

    def __init__(self, brightness: tuple[float, float], joints: torch.Tensor, snap: bool):
        self.brightness, self.joints, self.snap = brightness, joints, snap

    def encode_points(self, frames: torch.Tensor) -> torch.Tensor:
        return frames.mean(dim=(1, 2, 3))[:, None]

    def run_core(self, points: torch.Tensor, joints: torch.Tensor, feedback: float = 0.0):
        first, second = self.brightness
        share = (points[0, 0, 0] - second) / (first - second)
        share = share.round() if self.snap else share
        upcoming = torch.lerp(self.joints[1, 1:joints.shape[1]], self.joints[0, 1:joints.shape[1]], share)
        return torch.cat([upcoming, upcoming[-1:]])[None], None, None

    def decode_joints(self, out: torch.Tensor) -> torch.Tensor:
        return out


class StOracle(Oracle):
    """The Oracle with an ST head: its logits are the target's at the mixed next joints (a head that interpolates),
    or the log of its two lessons' target distributions mixed by the share (one that blends them)."""

    def __init__(self, brightness: tuple[float, float], joints: torch.Tensor, blend: bool):
        super().__init__(brightness, joints, snap=False)
        self.blend, self.softmax_transform = blend, SoftmaxTransform(2000, 0.05, 0.01)
        self.config = type("Config", (), {"name": "oracle", "st_sigma": 0.01})

    def run_core(self, points: torch.Tensor, joints: torch.Tensor, feedback: float = 0.0):
        if not self.blend:
            return self.softmax_transform.target_logits(super().run_core(points, joints)[0]), None, None
        first, second = self.brightness
        share = (points[0, 0, 0] - second) / (first - second)
        upcoming = [self.softmax_transform.encode(self.joints[k, 1:joints.shape[1]]) for k in (0, 1)]
        mixed = share * upcoming[0] + (1 - share) * upcoming[1]
        return torch.cat([mixed, mixed[-1:]]).log()[None], None, None


@pytest.mark.parametrize("blend", [False, True])
def test_lesson_mass_tells_a_head_that_interpolates_from_one_that_blends_its_lessons(blend):
    images = torch.tensor([0.8, 0.2])[:, None, None, None, None].expand(2, 12, 3, 8, 8)
    joints = torch.stack([torch.linspace(0.2, 0.4, 12), torch.linspace(0.6, 0.7, 12)])[:, :, None].expand(2, 12, 2)
    joints = torch.cat([joints, torch.full((2, 12, 1), 0.5)], dim=-1)  # a third joint the same in both: not counted
    (mass,) = lesson_mass(StOracle((0.8, 0.2), joints, blend), images, joints, [(0, 1)], share=0.5, steps=10)
    assert (mass.first, mass.second) == (0, 1)
    expected = (0.5, 0.5, 0.0) if blend else (0.0, 0.0, 1.0)  # the interpolating peak is half the gap from each
    assert (mass.near_first, mass.near_second, mass.elsewhere) == pytest.approx(expected, abs=1e-6)
    (lesson,) = lesson_mass(StOracle((0.8, 0.2), joints, blend), images, joints, [(0, 1)], share=1.0, steps=10)
    assert lesson.near_first == pytest.approx(1.0, abs=1e-6)


def test_lesson_mass_needs_an_st_head_and_lessons_apart():
    images = torch.tensor([0.8, 0.2])[:, None, None, None, None].expand(2, 12, 3, 8, 8)
    joints = torch.full((2, 12, 2), 0.5)
    with pytest.raises(ValueError, match="four target widths"):
        lesson_mass(StOracle((0.8, 0.2), joints, False), images, joints, [(0, 1)])
    with pytest.raises(ValueError, match="no Softmax Transformation"):
        lesson_mass(DPLModel(named_config("sarnn", image_size=(8, 8))).eval(), images, joints, [(0, 1)])


@pytest.mark.parametrize("snap", [False, True])
def test_between_lessons_mixes_the_first_lesson_by_its_share(snap):
    data = synthetic_dataset(sequences=2, steps=12, image_size=8, joint_dim=3, seed=2)
    images = torch.tensor([0.8, 0.2])[:, None, None, None, None].expand(2, 12, 3, 8, 8)
    joints = data.joint_tensor()
    found = between_lessons(Oracle((0.8, 0.2), joints, snap), images, joints, [(0, 1)], (0.0, 0.3, 0.5, 0.8, 1.0), 10)
    assert [(b.first, b.second, b.share) for b in found] == [(0, 1, s) for s in (0.0, 0.3, 0.5, 0.8, 1.0)]
    expected = [0.0, 0.0, 0.0, 1.0, 1.0] if snap else [0.0, 0.3, 0.5, 0.8, 1.0]
    assert [b.followed for b in found] == pytest.approx(expected, abs=1e-5)


def test_between_writes_what_between_lessons_finds_for_the_pairs_named(tmp_path, capsys):
    data = synthetic_dataset(sequences=3, steps=16, image_size=24, joint_dim=8, seed=5)
    data.meta["positions"] = ["A", "C", "E"]
    save_dataset(data, tmp_path / "data")
    torch.manual_seed(0)
    save_artifact(DPLModel(named_config("sarnnst", image_size=(24, 24))), data.joint_bounds, tmp_path / "m.safetensors")
    assert main(["between", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"),
                 "--pairs", "A:C,E:C", "--shares", "0,0.5,1", "--steps", "12", "--out", str(tmp_path / "b.json")]) == 0
    written = json.loads((tmp_path / "b.json").read_text())
    model = load_artifact(tmp_path / "m.safetensors").model.eval()
    expected = between_lessons(model, data.image_tensor(), data.joint_tensor(), [(0, 1), (2, 1)], (0.0, 0.5, 1.0), 12,
                               feedback=1.0)  # the command's default: its own joints after step 0
    assert written["feedback"] == 1.0
    assert [(b["first"], b["second"], b["share"]) for b in written["between"]] == \
        [(f, s, share) for f, s in (("A", "C"), ("E", "C")) for share in (0.0, 0.5, 1.0)]
    assert [b["followed"] for b in written["between"]] == pytest.approx([b.followed for b in expected])
    assert written["gap"] == pytest.approx((abs(expected[1].followed - 0.5) + abs(expected[4].followed - 0.5)) / 2)
    ends = [abs(b.followed - b.share) for b in expected if b.share in (0.0, 1.0)]
    assert written["gap_ends"] == pytest.approx(sum(ends) / 4)
    assert "| A:C |" in capsys.readouterr().out
    mass = lesson_mass(model, data.image_tensor(), data.joint_tensor(), [(0, 1), (2, 1)], 0.5, 12)
    assert [(m["first"], m["second"]) for m in written["mass"]] == [("A", "C"), ("E", "C")]
    assert [m["near_first"] for m in written["mass"]] == pytest.approx([m.near_first for m in mass])
    assert [m["elsewhere"] for m in written["mass"]] == pytest.approx([m.elsewhere for m in mass])
    assert main(["between", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"),
                 "--pairs", "A:C", "--shares", "0.5", "--steps", "12", "--feedback", "0", "--out", str(tmp_path / "t.json")]) == 0
    forced = between_lessons(model, data.image_tensor(), data.joint_tensor(), [(0, 1)], (0.5,), 12)
    assert json.loads((tmp_path / "t.json").read_text())["between"][0]["followed"] == pytest.approx(forced[0].followed)
    assert forced[0].followed != pytest.approx(expected[1].followed)  # the feedback reaches the core

    assert main(["between", "--model", str(tmp_path / "m.safetensors"), "--data", str(tmp_path / "data"),
                 "--pairs", "A:B"]) == 2
    assert "--pairs: 'A:B' is not two of the lessons A, C, E as X:Y" in capsys.readouterr().err
