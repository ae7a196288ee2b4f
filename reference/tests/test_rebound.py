"""A model re-expressed for other joint bounds (reference.rebound) computes the same thing in joint units: the same
attention points and, in radians, the same joints (MSE) or the same argmax to within a bin of each (ST)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reference.artifact import save_artifact
from reference.config import MODEL_NAMES, named_config
from reference.model import DPLModel
from reference.rebound import rebound
from reference.train import start_from


def _models(name: str, tiny_data) -> tuple[DPLModel, DPLModel, np.ndarray, np.ndarray]:
    torch.manual_seed(0)
    model = DPLModel(named_config(name, image_size=(24, 24))).eval()
    head, st = model.joint_head[0], model.softmax_transform
    with torch.no_grad():
        if st is None:
            # normalised joints lie above the new low bound, where the head's LeakyReLU passes its input (the exact case)
            head.bias.add_(1.0)
        else:
            # a trained head's peaked logits, not an untrained one's flat ones: logits -(c - v)^2 / (2 sigma^2) over
            # the centres c for a value v = w . h + 0.5 (linear in h, so a linear head computes them exactly)
            centres = st.centres(head.bias)
            w = 0.02 * torch.randn(model.config.joint_dim, head.in_features)
            head.weight.copy_((centres[None, :, None] * w[:, None, :] / st.sigma**2).flatten(0, 1))
            head.bias.copy_(((0.5 * centres - centres**2 / 2) / st.sigma**2).repeat(model.config.joint_dim))
    old = tiny_data.joint_bounds.astype(np.float64)
    span = old[1] - old[0]
    new = old.copy()
    new[0, 6] -= 0.6 * span[6]  # the wrist turn's wider last joint
    new[1, 6] += 0.4 * span[6]
    new[:, 0] += 0.1 * span[0]  # a shifted one
    moved = DPLModel(model.config).eval()
    moved.load_state_dict(model.state_dict())
    rebound(moved, old, new)
    return model, moved, old, new


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_a_rebound_model_predicts_the_same_joints_in_radians(name, tiny_data):
    model, moved, old, new = _models(name, tiny_data)
    gen = torch.Generator().manual_seed(1)
    images = torch.rand(2, 6, 3, 24, 24, generator=gen)
    x_old = 0.1 + 0.8 * torch.rand(2, 6, 8, generator=gen, dtype=torch.float64)
    radians = old[0] + x_old.numpy() * (old[1] - old[0])
    x_new = torch.from_numpy((radians - new[0]) / (new[1] - new[0]))
    with torch.no_grad():
        a, b = model(images, x_old.float()), moved(images, x_new.float())
    np.testing.assert_allclose(b.dec_points.numpy(), a.dec_points.numpy(), atol=2e-5)
    out_a = old[0] + a.joints.double().numpy() * (old[1] - old[0])
    out_b = new[0] + b.joints.double().numpy() * (new[1] - new[0])
    if model.softmax_transform is None:
        np.testing.assert_allclose(out_b, out_a, atol=2e-5 * (old[1] - old[0]).max())
    else:
        width = model.softmax_transform.bin_width
        within = width * ((old[1] - old[0]) + (new[1] - new[0]))  # a bin of each, in radians
        assert np.all(np.abs(out_b - out_a) <= within + 1e-9), np.abs(out_b - out_a).max(axis=(0, 1)) / within
        untouched = [1, 2, 3, 4, 5, 7]  # joints whose bounds stay: their head rows are copied as they were
        rows = [m.joint_head[0].weight.view(8, model.config.st_bins, -1)[untouched] for m in (moved, model)]
        assert torch.equal(*rows)


def test_a_fine_tune_from_an_artifact_with_other_bounds_starts_from_the_rebound_weights(tiny_data, tmp_path):
    model, moved, old, new = _models("hsarnnst", tiny_data)
    save_artifact(model, old.astype(np.float32), tmp_path / "source.safetensors")
    started = DPLModel(model.config)
    start_from(started, tmp_path / "source.safetensors", new.astype(np.float32))
    expected = DPLModel(model.config)
    expected.load_state_dict(model.state_dict())
    rebound(expected, old.astype(np.float32), new.astype(np.float32))
    for key, value in expected.state_dict().items():
        torch.testing.assert_close(started.state_dict()[key], value, rtol=0, atol=0, msg=key)
    with pytest.raises(ValueError, match=r"joint bounds must be \(2, 8\)"):
        rebound(started, old[:, :7], new)
