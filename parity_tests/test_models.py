"""The Rust engine against the PyTorch reference, model by model: one step,
and a 400-step closed-loop rollout in which each side feeds back its own predictions."""

from pathlib import Path

import numpy as np
import pytest
import torch

import hsarnn
from parity_tests.tolerance import assert_close, max_error
from reference.artifact import load_artifact, save_artifact
from reference.config import MODEL_NAMES, TrainConfig, named_config
from reference.data import synthetic_dataset
from reference.model import DPLModel
from reference.rollout import rollout
from reference.train import train

STEPS = 400


@pytest.fixture(scope="module")
def data():
    return synthetic_dataset(sequences=2, steps=STEPS, image_size=64, joint_dim=8, seed=11)


SHIPPED = Path(__file__).resolve().parents[1] / "models"  # the trained models in the repository (models/README.md)


@pytest.fixture(scope="module", params=[(n, w) for n in MODEL_NAMES for w in ("random", "trained", "shipped")],
                ids=lambda p: f"{p[0]}-{p[1]}")
def artifact(request, data, tmp_path_factory):
    name, weights = request.param
    if weights == "shipped":
        path = SHIPPED / f"{name}.safetensors"
        assert path.is_file(), f"{path}: the shipped {name} is missing"
        return name, weights, path
    tmp = tmp_path_factory.mktemp(f"{name}-{weights}")
    if weights == "random":
        torch.manual_seed(MODEL_NAMES.index(name))
        model = DPLModel(named_config(name))
    else:  # a short real training run: weights and activations no longer look like initialisation
        short = synthetic_dataset(sequences=2, steps=40, image_size=64, joint_dim=8, seed=5)
        model = train(named_config(name), short, tmp / "run", TrainConfig(epochs=4, batch_size=1, checkpoint_every=4), progress=False).model
    path = tmp / "model.safetensors"
    save_artifact(model, data.joint_bounds, path)
    return name, weights, path


def _pair(path, dtype):
    """The reference model and the Rust engine of one artifact, both in `dtype`, and the torch dtype."""
    model = load_artifact(path).model
    rust = hsarnn.Model(str(path), "float64" if dtype == "f64" else "float32")
    if dtype == "f64":
        return model.double(), rust, torch.float64
    return model, rust, torch.float32


@pytest.mark.parametrize("dtype", ["f32", "f64"])
def test_steps_match(artifact, data, dtype, record):
    name, weights, path = artifact
    ref, rust, tdtype = _pair(path, dtype)
    images, joints = data.image_tensor()[0].to(tdtype), data.joint_tensor()[0].to(tdtype)
    state = None
    for t in range(3):  # three steps, so the recurrent state is exercised too
        with torch.no_grad():
            expected = ref.step(images[t:t + 1], joints[t:t + 1], state)
        state = expected.state
        actual = rust.step(images[t].numpy(), joints[t].numpy(), "full", normalized=True)
    for quantity, exp, f32_tol in [
        ("joints", expected.joints[0], 1e-5),
        # the predicted points and image come from the state, which integrates the encoded points' f32 error (below):
        # a near-tie in a feature map moves an encoded point by 1e-4 in torch's f32 as in ours, and the shipped
        # SARNNST's predicted points then differ from f64 by 4e-6 in torch's own f32 on the test images
        ("points", expected.points[0], 1e-4),
        ("enc_points", expected.enc_points[0], 1e-4),  # keypoints: the 1e-4 softmax amplifies f32 rounding
        ("image", expected.image[0], 1e-4),
    ]:
        exp = exp.numpy()
        # f64: any difference beyond rounding is a bug; f32: relative to the output's scale
        tol = 1e-10 if dtype == "f64" else f32_tol * max(1.0, float(np.abs(exp).max()))
        key = "joints_normalized" if quantity == "joints" else quantity
        record("model step", f"{name} ({weights})", dtype, quantity, assert_close(actual[key], exp, tol, f"{name} {quantity}"), tol)
    for i, (a, e) in enumerate(zip(rust.state, state)):
        # f32: the state integrates the encoded points, which the 1e-4 softmax leaves within 1e-4; a trained
        # cell state grows past 1, so the bound is relative to its scale (f64 still proves the arithmetic equal)
        tol = 1e-10 if dtype == "f64" else 1e-4 * max(1.0, float(np.abs(e[0].numpy()).max()))
        assert_close(a, e[0].numpy(), tol, f"{name} state[{i}]")
    if name.endswith("st"):
        logits = expected.joint_distribution[0].log().numpy()  # compare as log-probabilities: logits up to a constant
        actual_logits = actual["logits"] - actual["logits"].max(-1, keepdims=True)
        logits = logits - logits.max(-1, keepdims=True)
        # f32: relative to their scale, like the other outputs; a trained head's log-probabilities reach -20 and
        # more, sums over the hidden vector whose f32 error follows the state's (bounded above)
        tol = 1e-9 if dtype == "f64" else 1e-5 * max(1.0, float(np.abs(logits).max()))
        record("model step", f"{name} ({weights})", dtype, "log-probabilities", assert_close(actual_logits, logits, tol, "logits"), tol)


@pytest.mark.parametrize("dtype", ["f32", "f64"])
def test_closed_loop_rollout_matches(artifact, data, dtype, record):
    name, weights, path = artifact
    ref, rust, tdtype = _pair(path, dtype)
    images, joints = data.image_tensor()[1:2].to(tdtype), data.joint_tensor()[1:2].to(tdtype)
    expected = rollout(ref, images, joints, feedback=1.0, with_image=False).joints[0].numpy()
    actual = rust.rollout(images[0].numpy(), joints[0].numpy(), 1.0, "control")["joints"]
    assert actual.shape == (STEPS, 8)
    if name.endswith("st"):
        # The decoded value is a bin centre: the same bin gives the same value to the bit.
        same = float(np.mean(actual == expected))
        if dtype == "f64" or same == 1.0:
            record("rollout 400", f"{name} ({weights})", dtype, "same argmax bin (fraction)", same, 1.0)
            assert same == 1.0, f"{name}: the same bin in only {same:.4%} of (step, joint) pairs"
        else:
            # f32: where two bins' probabilities lie within rounding of each other, either side may pick either,
            # and from there the two closed loops feed back different bins and part. So the first step at which
            # they differ must be such a tie, found in f64 on the history both sides fed back until then.
            gap = _first_split_gap(path, images, joints, expected, actual)
            record("rollout 400", f"{name} ({weights})", dtype, "parted at a tie: the bins' probability gap", gap, 1e-4)
            assert gap < 1e-4, f"{name}: the rollouts part where f64 tells the two bins apart by {gap:.2e}"
    else:
        # f32: rounding compounds through 400 fed-back steps; 1e-3 normalised joint units is the floor.
        tol = 1e-9 if dtype == "f64" else 1e-3
        record("rollout 400", f"{name} ({weights})", dtype, "joints", assert_close(actual, expected, tol, f"{name} rollout"), tol)


def _first_split_gap(path, images, joints, expected, actual) -> float:
    """At the first (step, joint) where two ST rollouts decoded different bins, how far apart f64 puts the two bins'
    probabilities (relative to the larger), the reference run in f64 on the joints both fed back before that step."""
    step, joint = np.argwhere(actual != expected)[0]
    model = load_artifact(path).model.double()
    fed = torch.from_numpy(expected).double()
    state = None
    with torch.no_grad():
        for t in range(step + 1):
            x = fed[t - 1][None] if t else joints[:, 0].double()
            out = model.step(images[:, t].double(), x, state, with_image=False)
            state = out.state
    centres = model.softmax_transform.centres(fed)
    chosen = [int(torch.argmin((centres - float(v)).abs())) for v in (expected[step, joint], actual[step, joint])]
    p = out.joint_distribution[0, joint, chosen]
    return float((p[0] - p[1]).abs() / p.max())


def test_engine_refuses_bad_artifacts_and_inputs(tmp_path):
    model = DPLModel(named_config("sarnn"))
    bounds = np.stack([np.zeros(8), np.ones(8)]).astype(np.float32)
    save_artifact(model, bounds, tmp_path / "m.safetensors")
    data = (tmp_path / "m.safetensors").read_bytes()
    (tmp_path / "cut.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="cut.safetensors: not a readable safetensors file"):
        hsarnn.Model(str(tmp_path / "cut.safetensors"))
    with pytest.raises(ValueError, match="cannot read file"):
        hsarnn.Model(str(tmp_path / "absent.safetensors"))
    rust = hsarnn.Model(str(tmp_path / "m.safetensors"))
    with pytest.raises(ValueError, match="joints: expected 8 values, got 3"):
        rust.step(np.zeros((64, 64, 3), np.uint8), np.zeros(3, np.float32))
    with pytest.raises(ValueError, match=r"image \(float\): shape \[64, 64, 3\], expected \[3, 64, 64\]"):
        rust.step(np.zeros((64, 64, 3), np.float32), np.zeros(8, np.float32))
    with pytest.raises(ValueError, match="neither 'full' nor 'control'"):
        rust.step(np.zeros((64, 64, 3), np.uint8), np.zeros(8, np.float32), "fast")


def test_raw_units_and_uint8_frames_match_the_reference(data, tmp_path, record):
    """step() de-normalises with the artifact's bounds and accepts camera bytes (H, W, 3)."""
    torch.manual_seed(3)
    model = DPLModel(named_config("hsarnnst")).eval()
    save_artifact(model, data.joint_bounds, tmp_path / "m.safetensors")
    rust = hsarnn.Model(str(tmp_path / "m.safetensors"))
    frame, raw = data.images[0, 7], data.joints[0, 7]
    out = rust.step(frame, raw, "control")
    assert out["image"] is None
    with torch.no_grad():
        expected = model.step(data.image_tensor()[0, 7:8], data.joint_tensor()[0, 7:8], with_image=False)
    lo, hi = data.joint_bounds
    # the engine clamps commands into the bounds (the live-input rule); the reference's prediction is unclamped
    expected_raw = np.clip(expected.joints[0].numpy() * (hi - lo) + lo, lo, hi)
    err = assert_close(out["joints"], expected_raw, 1e-5 * float(np.abs(expected_raw).max()), "raw joints")
    record("model step", "hsarnnst (uint8, raw units)", "f32", "joints", err, 1e-5)
    assert max_error(out["enc_points"], expected.enc_points[0].numpy()) <= 1e-4


def test_bad_live_values_are_refused_and_the_next_step_matches_the_reference(data, tmp_path):
    """A NaN or infinite joint or pixel raises and leaves the state as it was; the reference, which never saw
    the refused steps, then agrees with the engine; the refusals and clamps are counted."""
    torch.manual_seed(5)
    model = DPLModel(named_config("hsarnn")).eval()
    save_artifact(model, data.joint_bounds, tmp_path / "m.safetensors")
    rust = hsarnn.Model(str(tmp_path / "m.safetensors"))
    images, joints = data.image_tensor()[0], data.joint_tensor()[0]
    state, outside = None, 0
    for t in range(4):
        if t == 2:
            bad_joints = joints[t].numpy().copy()
            bad_joints[3] = np.nan
            with pytest.raises(ValueError, match="joints: value 3 is not finite"):
                rust.step(images[t].numpy(), bad_joints, normalized=True)
            bad_image = images[t].numpy().copy()
            bad_image[1, 5, 5] = np.inf
            with pytest.raises(ValueError, match=f"image: value {64 * 64 + 5 * 64 + 5} is not finite"):
                rust.step(bad_image, joints[t].numpy(), normalized=True)
        out = rust.step(images[t].numpy(), joints[t].numpy(), normalized=True)
        with torch.no_grad():
            expected = model.step(images[t:t + 1], joints[t:t + 1], state)
        state = expected.state
        predicted = expected.joints[0].numpy()
        assert max_error(out["joints_normalized"], predicted) <= 1e-5
        outside += int(((predicted < 0) | (predicted > 1)).sum())
    assert rust.counts == {"refused_steps": 2, "clamped_joints": outside}
