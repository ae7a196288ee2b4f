"""Training throughput on this machine: `python -m reference.throughput`.

Trains each model for a few epochs on an EIPL-shaped synthetic dataset (3
sequences of 400 frames at 64x64, D=8) under a ladder of settings, from plain
float32 to the `paper` preset, and prints a Markdown table of seconds per
epoch and frames per second (the mean over epochs after the first, which
includes warm-up).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch

from .config import MODEL_NAMES, named_config, preset
from .data import synthetic_dataset
from .train import train

LADDER = {
    "fp32": dict(precision="fp32", channels_last=False, flush_denormals=False, batch_size=3),
    "+ flush subnormals": dict(precision="fp32", channels_last=False, flush_denormals=True, batch_size=3),
    "+ bf16 autocast": dict(precision="bf16", channels_last=False, flush_denormals=True, batch_size=3),
    "+ channels-last": dict(precision="bf16", channels_last=True, flush_denormals=True, batch_size=3),
    "paper preset (+ batch 1)": {},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--ladder-model", default="sarnn", choices=MODEL_NAMES, help="model that climbs the whole ladder")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    data = synthetic_dataset(3, 400)
    frames = 3 * 400
    cases = [(args.ladder_model, label) for label in LADDER] + [(m, "paper preset (+ batch 1)") for m in MODEL_NAMES if m != args.ladder_model]
    print(f"torch {torch.__version__}, {args.threads} threads, {args.epochs} epochs each\n")
    print("| model | settings | s / epoch | frames / s |\n|---|---|---|---|")
    for model, label in cases:
        cfg = preset("paper", epochs=args.epochs, checkpoint_every=10_000, **LADDER[label])
        with tempfile.TemporaryDirectory() as tmp:
            train(named_config(model), data, tmp, cfg, progress=False)
            rows = [json.loads(line) for line in (Path(tmp) / "metrics.jsonl").read_text().splitlines()]
        seconds = [r["seconds"] for r in rows[1:]] or [rows[0]["seconds"]]
        mean = sum(seconds) / len(seconds)
        print(f"| {model} | {label} | {mean:.2f} | {frames / mean:.0f} |", flush=True)


if __name__ == "__main__":
    main()
