"""Training throughput on this machine: `python -m reference.throughput`.

Trains each model for a few epochs on an EIPL-shaped synthetic dataset (3
sequences of 400 frames at 64x64, D=8) under a ladder of settings, from plain
float32 to the `paper` preset, and prints a Markdown table of seconds per
epoch and frames per second (the mean over epochs after the first, which
includes warm-up). Each case runs in a fresh process: run one after another
in one process, later cases came out up to 2.5x slower than alone.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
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
    frames = 3 * 400
    cases = [(args.ladder_model, label) for label in LADDER] + [(m, "paper preset (+ batch 1)") for m in MODEL_NAMES if m != args.ladder_model]
    print(f"torch {torch.__version__}, {args.threads} threads, {args.epochs} epochs each\n")
    print("| model | settings | s / epoch | frames / s |\n|---|---|---|---|")
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"), max_tasks_per_child=1) as pool:
        for model, label in cases:
            mean = pool.submit(seconds_per_epoch, model, label, args.epochs, args.threads).result()
            print(f"| {model} | {label} | {mean:.2f} | {frames / mean:.0f} |", flush=True)


def seconds_per_epoch(model: str, label: str, epochs: int, threads: int) -> float:
    torch.set_num_threads(threads)
    cfg = preset("paper", epochs=epochs, checkpoint_every=10_000, **LADDER[label])
    with tempfile.TemporaryDirectory() as tmp:
        train(named_config(model), synthetic_dataset(3, 400), tmp, cfg, progress=False)
        rows = [json.loads(line) for line in (Path(tmp) / "metrics.jsonl").read_text().splitlines()]
    seconds = [r["seconds"] for r in rows[1:]] or [rows[0]["seconds"]]
    return sum(seconds) / len(seconds)


if __name__ == "__main__":
    main()
