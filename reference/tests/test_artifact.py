import json
import struct

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file
from safetensors import safe_open

from reference.artifact import FORMAT_VERSION, ArtifactError, load_artifact, save_artifact
from reference.config import MODEL_NAMES, named_config
from reference.model import DPLModel
from reference.train import TrainConfig, train

BOUNDS = np.stack([np.full(8, -1.0), np.linspace(1.0, 2.0, 8)]).astype(np.float32)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_export_then_load_gives_identical_outputs(name, tiny_data, tmp_path):
    trained = train(named_config(name, image_size=(24, 24)), tiny_data, tmp_path / "run",
                    TrainConfig(epochs=2, batch_size=1, checkpoint_every=2), progress=False).model.eval()
    save_artifact(trained, tiny_data.joint_bounds, tmp_path / "m.safetensors")
    loaded = load_artifact(tmp_path / "m.safetensors")
    assert loaded.format_version == FORMAT_VERSION and loaded.model.config == trained.config
    np.testing.assert_array_equal(loaded.joint_bounds, tiny_data.joint_bounds)
    images, joints = tiny_data.image_tensor(), tiny_data.joint_tensor()
    with torch.no_grad():
        a, b = trained(images, joints), loaded.model(images, joints)
    for field in ("joint_out", "joints", "enc_points", "dec_points", "images"):
        assert torch.equal(getattr(a, field), getattr(b, field)), field


def _write(tmp_path, tensors, metadata):
    path = tmp_path / "bad.safetensors"
    save_file(tensors, str(path), metadata=metadata)
    return path


@pytest.fixture
def good(tmp_path):
    torch.manual_seed(0)
    path = tmp_path / "good.safetensors"
    save_artifact(DPLModel(named_config("hsarnnst")), BOUNDS, path)
    with safe_open(str(path), framework="pt") as f:
        metadata = f.metadata()
    return path, load_file(str(path)), metadata


def test_header_matches_design(good):
    path, tensors, metadata = good
    assert metadata["format_version"] == "1"
    assert json.loads(metadata["config"])["name"] == "hsarnnst"
    np.testing.assert_array_equal(np.array(json.loads(metadata["joint_bounds"]), dtype=np.float32), BOUNDS)
    assert set(tensors) == set(DPLModel(named_config("hsarnnst")).state_dict())
    assert all(t.dtype == torch.float32 for t in tensors.values())


def _case(name):
    def edit(tensors, metadata):
        tensors, metadata = dict(tensors), dict(metadata)
        if name == "newer version":
            metadata["format_version"] = str(FORMAT_VERSION + 1)
        elif name == "missing tensor":
            del tensors["core.union_lstm.weight_hh"]
        elif name == "wrong shape":
            tensors["joint_head.0.weight"] = tensors["joint_head.0.weight"][:100]
        elif name == "wrong dtype":
            tensors["point_head.0.bias"] = tensors["point_head.0.bias"].double()
        elif name == "extra tensor":
            tensors["spatial_softmax.grid"] = torch.zeros(3)
        elif name == "bad config":
            metadata["config"] = "{\"name\": \"hsarnnst\", \"core\": \"gru\"}"
        elif name == "missing bounds":
            del metadata["joint_bounds"]
        elif name == "bounds shape":
            metadata["joint_bounds"] = json.dumps(BOUNDS[:, :3].tolist())
        return tensors, metadata
    return edit


EXPECTED = {
    "newer version": "format_version 2 is newer than this reader's 1",
    "missing tensor": "tensor core.union_lstm.weight_hh is missing",
    "wrong shape": "tensor joint_head.0.weight has shape (100, 50), config implies (16000, 50)",
    "wrong dtype": "tensor point_head.0.bias has dtype F64, expected F32",
    "extra tensor": "tensor spatial_softmax.grid is not part of a hsarnnst model",
    "bad config": "metadata field config is invalid",
    "missing bounds": "metadata field joint_bounds is missing",
    "bounds shape": "joint_bounds has shape (2, 3), config says (2, 8)",
}


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_bad_artifacts_are_refused_naming_tensor_or_field(good, tmp_path, case):
    _, tensors, metadata = good
    path = _write(tmp_path, *_case(case)(tensors, metadata))
    with pytest.raises(ArtifactError) as err:
        load_artifact(path)
    assert EXPECTED[case] in str(err.value) and str(path) in str(err.value)


def test_truncated_and_garbage_files_are_errors_not_crashes(good, tmp_path):
    path, _, _ = good
    data = path.read_bytes()
    header_len = struct.unpack("<Q", data[:8])[0]
    for cut in (4, 8 + header_len // 2, 8 + header_len + 100, len(data) - 1):
        bad = tmp_path / f"cut{cut}.safetensors"
        bad.write_bytes(data[:cut])
        with pytest.raises(ArtifactError, match="cut"):
            load_artifact(bad)
    (tmp_path / "noise.safetensors").write_bytes(b"\xff" * 64)
    with pytest.raises(ArtifactError, match="not a readable safetensors file"):
        load_artifact(tmp_path / "noise.safetensors")
    with pytest.raises(ArtifactError, match="no such file"):
        load_artifact(tmp_path / "absent.safetensors")
