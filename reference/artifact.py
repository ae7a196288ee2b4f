"""The single-file model artifact (`.safetensors`) and its loader.

Tensors are the PyTorch `state_dict` of `DPLModel`, float32. `__metadata__`
holds `format_version`, `config` (the full `ModelConfig` as JSON) and
`joint_bounds` (JSON [[min] * D, [max] * D]). Nothing else is needed to
rebuild the model, in Python or in the Rust engine.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from .config import ModelConfig
from .durable import write_atomically
from .model import DPLModel

FORMAT_VERSION = 1


class ArtifactError(ValueError):
    """A model artifact is unreadable or disagrees with its config; the message names the file and tensor or field."""


@dataclass
class Artifact:
    model: DPLModel
    joint_bounds: np.ndarray  # float32 (2, D)
    format_version: int


def export_checkpoint(ckpt: dict, path: str | os.PathLike) -> DPLModel:
    """Writes the artifact of a training checkpoint (reference.train.load_checkpoint) and returns its model: the
    weights' moving average where the run kept one (TrainConfig.ema), else the weights."""
    model = DPLModel(ModelConfig.from_dict(ckpt["model_config"]))
    model.load_state_dict(ckpt.get("ema") or ckpt["model"])
    save_artifact(model, np.asarray(ckpt["joint_bounds"], dtype=np.float32), path)
    return model


def save_artifact(model: DPLModel, joint_bounds: np.ndarray, path: str | os.PathLike) -> None:
    bounds = np.asarray(joint_bounds, dtype=np.float32)
    if bounds.shape != (2, model.config.joint_dim):
        raise ArtifactError(f"joint_bounds: shape {bounds.shape}, expected (2, {model.config.joint_dim})")
    tensors = {name: t.detach().to("cpu", torch.float32).contiguous() for name, t in model.state_dict().items()}
    metadata = {
        "format_version": str(FORMAT_VERSION),
        "config": model.config.to_json(),
        "joint_bounds": json.dumps(bounds.tolist()),
    }
    write_atomically(path, lambda tmp: save_file(tensors, str(tmp), metadata=metadata))


def _parse_bounds(text: str, joint_dim: int, path: Path) -> np.ndarray:
    try:
        bounds = np.asarray(json.loads(text), dtype=np.float32)
    except (json.JSONDecodeError, TypeError, ValueError) as err:
        raise ArtifactError(f"{path}: metadata field joint_bounds is not a numeric JSON array ({err})") from err
    if bounds.shape != (2, joint_dim):
        raise ArtifactError(f"{path}: metadata field joint_bounds has shape {bounds.shape}, config says (2, {joint_dim})")
    if not np.isfinite(bounds).all() or (bounds[1] <= bounds[0]).any():
        raise ArtifactError(f"{path}: metadata field joint_bounds must be finite with max > min per joint")
    return bounds


def load_artifact(path: str | os.PathLike) -> Artifact:
    """Rebuilds the exact model from the artifact alone; refuses anything that does not match."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path}: no such file")
    try:
        handle = safe_open(str(path), framework="pt")
    except Exception as err:  # safetensors raises its own SafetensorError for corrupt headers
        raise ArtifactError(f"{path}: not a readable safetensors file ({err})") from err
    with handle as f:
        meta = f.metadata() or {}
        for key in ("format_version", "config", "joint_bounds"):
            if key not in meta:
                raise ArtifactError(f"{path}: metadata field {key} is missing")
        try:
            version = int(meta["format_version"])
        except ValueError as err:
            raise ArtifactError(f"{path}: metadata field format_version is not an integer: {meta['format_version']!r}") from err
        if version > FORMAT_VERSION:
            raise ArtifactError(f"{path}: format_version {version} is newer than this reader's {FORMAT_VERSION}")
        try:
            config = ModelConfig.from_json(meta["config"])
        except (json.JSONDecodeError, TypeError, ValueError) as err:
            raise ArtifactError(f"{path}: metadata field config is invalid ({err})") from err
        bounds = _parse_bounds(meta["joint_bounds"], config.joint_dim, path)
        # shapes first, on the meta device: nothing is allocated until the file is known to hold every tensor
        with torch.device("meta"):
            expected = DPLModel(config).state_dict()
        present = set(f.keys())
        for name, ref in expected.items():
            if name not in present:
                raise ArtifactError(f"{path}: tensor {name} is missing")
            view = f.get_slice(name)
            if view.get_dtype() != "F32":
                raise ArtifactError(f"{path}: tensor {name} has dtype {view.get_dtype()}, expected F32")
            shape = tuple(view.get_shape())
            if shape != tuple(ref.shape):
                raise ArtifactError(f"{path}: tensor {name} has shape {shape}, config implies {tuple(ref.shape)}")
        extra = sorted(present - set(expected))
        if extra:
            raise ArtifactError(f"{path}: tensor {extra[0]} is not part of a {config.name} model")
        try:
            state = {name: f.get_tensor(name) for name in expected}
        except Exception as err:  # a truncated data section surfaces only when reading
            raise ArtifactError(f"{path}: tensor data unreadable ({err})") from err
    for name, tensor in state.items():
        bad = (~torch.isfinite(tensor)).flatten().nonzero()
        if len(bad):
            index = int(bad[0])
            raise ArtifactError(f"{path}: tensor {name} holds a non-finite value ({tensor.flatten()[index].item()}) "
                                f"at flat index {index}")
    model = DPLModel(config)
    model.load_state_dict(state)
    model.eval()
    return Artifact(model, bounds, version)
