"""The corpus of broken artifacts (tests/corpus) through the Python bindings and the reference loader:
each is refused with an error naming the file, and nothing asks for the memory the file asks for."""

from __future__ import annotations

import json
from pathlib import Path

import hsarnn
import numpy as np
import pytest

from reference.artifact import ArtifactError, load_artifact

CORPUS = Path(__file__).resolve().parents[1] / "tests" / "corpus"
CASES = json.loads((CORPUS / "cases.json").read_text())

# the reference's own words where they differ from the Rust engine's (safetensors' Python reader and
# the dataclass checks phrase them differently); the rest match the Rust message
REFERENCE_MESSAGES = {
    "huge_image": "image_size: (100000, 100000) is above the bound 512",
    "huge_hidden_dim": "modality_dim: 1000000000000 is above the bound 4096",
    "huge_joint_head": "joint_head.0.weight would hold 26214400000 values, above the bound",
    "zero_bins": "st_bins must be a positive integer, got 0",
    "negative_temperature": "temperature must be finite and positive, got -1.0",
    "temperature_out_of_range": "temperature must be finite and positive, got inf",
    "wrong_shape": "tensor point_head.0.bias has shape (2, 2), config implies (4,)",
    "bad_joint_bounds": "joint_bounds must be finite with max > min",
    "newer_format_version": "format_version 99 is newer",
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_bindings_refuse_each_broken_artifact(name):
    path = CORPUS / "artifacts" / f"{name}.safetensors"
    for dtype in ("float32", "float64"):
        with pytest.raises(ValueError) as err:
            hsarnn.Model(str(path), dtype)
        assert str(err.value).startswith(str(path)) and CASES[name]["rust_message"] in str(err.value)


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_reference_refuses_each_broken_artifact(name):
    path = CORPUS / "artifacts" / f"{name}.safetensors"
    with pytest.raises(ArtifactError) as err:
        load_artifact(path)
    message = str(err.value)
    assert message.startswith(str(path)), message
    expected = REFERENCE_MESSAGES.get(name, CASES[name]["rust_message"])
    if expected.startswith("not a readable safetensors file"):
        assert "not a readable safetensors file" in message or "tensor data unreadable" in message, message
    else:
        assert expected in message, message


def test_the_corpus_valid_artifact_loads_in_both_engines_alike():
    path = CORPUS / "artifacts" / "valid_tiny_hsarnnst.safetensors"
    reference = load_artifact(path).model
    rust = hsarnn.Model(str(path), "float64")
    import torch

    image = np.full((3, 8, 8), 0.5)
    with torch.no_grad():
        expected = reference.double().step(torch.from_numpy(image)[None], torch.tensor([[0.25, 0.75]], dtype=torch.float64))
    out = rust.step(image, np.array([0.25, 0.75]), normalized=True)
    assert np.abs(out["joints_normalized"] - expected.joints[0].numpy()).max() <= 1e-12
