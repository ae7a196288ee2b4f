"""Writes the corpus of broken artifacts in `tests/corpus/artifacts/` and `cases.json`.

Each case is a small, valid artifact of the reference (a tiny HSARNNST) broken in one way. Every engine must
refuse each with an error, never panic, abort or allocate what the file asks for: Rust
(`tests/artifact_corpus.rs`), the Python bindings and the reference loader (`parity_tests/test_corpus.py`).
Cases the fuzzer found are added to `cases.json` by hand, with the file it wrote.

    .venv/bin/python tests/corpus/generate.py
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import torch

from reference.artifact import save_artifact
from reference.config import named_config
from reference.model import DPLModel

HERE = Path(__file__).resolve().parent
OUT = HERE / "artifacts"

# what the Rust engine's message contains for each case (the reference words some differently)
CASES: dict[str, str] = {}


def tiny_artifact() -> bytes:
    torch.manual_seed(0)
    config = named_config("hsarnnst", joint_dim=2, k_points=2, image_size=(8, 8), modality_dim=4, union_dim=3,
                          st_bins=16)
    path = OUT / "_valid.tmp"
    save_artifact(DPLModel(config).eval(), np.array([[-1.0, 0.0], [1.0, 2.0]], np.float32), path)
    data = path.read_bytes()
    path.unlink()
    return data


def split(data: bytes) -> tuple[dict, bytes]:
    n = struct.unpack("<Q", data[:8])[0]
    return json.loads(data[8:8 + n]), data[8 + n:]


def join(header: dict, body: bytes) -> bytes:
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + body


def with_config(data: bytes, **changes) -> bytes:
    header, body = split(data)
    config = json.loads(header["__metadata__"]["config"])
    config.update(changes)
    header["__metadata__"]["config"] = json.dumps(config)
    return join(header, body)


def with_weight(data: bytes, tensor: str, value: float) -> bytes:
    header, body = split(data)
    start = header[tensor]["data_offsets"][0]
    body = body[:start] + struct.pack("<f", value) + body[start + 4:]
    return join(header, body)


def with_header(data: bytes, edit) -> bytes:
    header, body = split(data)
    edit(header)
    return join(header, body)


def add(name: str, data: bytes, rust_message: str) -> None:
    (OUT / f"{name}.safetensors").write_bytes(data)
    CASES[name] = rust_message


def main() -> None:
    OUT.mkdir(exist_ok=True)
    good = tiny_artifact()
    header, body = split(good)
    add("empty", b"", "not a readable safetensors file")
    add("truncated_header", good[:20], "not a readable safetensors file")
    add("truncated_data", good[:-100], "not a readable safetensors file")
    add("header_length_past_end", struct.pack("<Q", 1 << 40) + good[8:], "not a readable safetensors file")
    add("header_not_json", struct.pack("<Q", 8) + b"{not js}" + body, "not a readable safetensors file")
    add("offsets_past_end", with_header(good, lambda h: h["joint_head.0.bias"].update(data_offsets=[0, 1 << 30])),
        "not a readable safetensors file")
    add("newer_format_version", with_header(good, lambda h: h["__metadata__"].update(format_version="99")),
        "format_version 99 is newer")
    add("bad_joint_bounds", with_header(good, lambda h: h["__metadata__"].update(joint_bounds="[[1, 0], [0, 1]]")),
        "metadata field joint_bounds is invalid")
    add("wrong_shape", with_header(good, lambda h: h["point_head.0.bias"].update(shape=[2, 2])),
        "tensor point_head.0.bias has shape [2, 2], config implies [4]")
    add("huge_image", with_config(good, image_size=[100000, 100000]), "image_size (100000, 100000) is above the bound")
    add("huge_hidden_dim", with_config(good, modality_dim=10**12), "modality_dim 1000000000000 is above the bound")
    add("huge_joint_head", with_config(good, joint_dim=64, st_bins=100000, modality_dim=4096),
        "joint_head.0.weight would hold more than the bound")
    add("zero_bins", with_config(good, st_bins=0), "st_bins must be positive")
    add("temperature_out_of_range", with_header(good, lambda h: h["__metadata__"].update(
        config=h["__metadata__"]["config"].replace('"temperature": 0.0001', '"temperature": 1e999'))),
        "metadata field config is invalid: number out of range")
    add("negative_temperature", with_config(good, temperature=-1.0), "temperature -1 must be finite and positive")
    add("nan_weight", with_weight(good, "core.union_lstm.weight_hh", math.nan),
        "tensor core.union_lstm.weight_hh holds a non-finite value")
    add("infinite_weight", with_weight(good, "joint_head.0.bias", -math.inf),
        "tensor joint_head.0.bias holds a non-finite value")
    (OUT / "valid_tiny_hsarnnst.safetensors").write_bytes(good)
    cases = {name: {"rust_message": message} for name, message in sorted(CASES.items())}
    (HERE / "cases.json").write_text(json.dumps(cases, indent=1) + "\n")
    print(f"wrote {len(cases)} broken artifacts and one valid one to {OUT}")


if __name__ == "__main__":
    main()
