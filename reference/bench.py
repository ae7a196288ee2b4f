"""Per-step latency of one artifact on every runtime, in one run: `hsarnn bench`.

PyTorch eager, TorchScript (traced) and ONNX Runtime run the reference step
graph; the Rust engine is timed inside Rust (`hsarnn.Model.time_steps`), so
no Python sits in its loop. All run on the same frame and joints with the
same thread count, in full mode (joints, points, next image) and control-only
mode (joints and points).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from .artifact import load_artifact
from .onnx_export import StepGraph, export_onnx


def _time(fn, steps: int, warmup: int) -> np.ndarray:
    for _ in range(warmup):
        fn()
    out = np.empty(steps)
    for i in range(steps):
        tic = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - tic
    return out


def run_bench(artifact_path: str | os.PathLike, threads: int = 1, steps: int = 300, warmup: int = 30) -> dict:
    import onnxruntime as ort

    import hsarnn

    torch.set_num_threads(threads)
    model = load_artifact(artifact_path).model.eval()
    h, w = model.config.image_size
    gen = torch.Generator().manual_seed(0)
    image, joints = torch.rand(1, 3, h, w, generator=gen), torch.rand(1, model.config.joint_dim, generator=gen)
    state = model.initial_state(1)
    rust = hsarnn.Model(str(artifact_path))
    results = {"model": model.config.name, "threads": threads, "steps": steps, "torch": torch.__version__,
               "onnxruntime": ort.__version__, "modes": {}}
    for mode, with_image in (("full", True), ("control", False)):
        graph = StepGraph(model, with_image).eval()
        with torch.no_grad():
            traced = torch.jit.trace(graph, (image, joints, *state), check_trace=False)
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        with tempfile.TemporaryDirectory() as tmp:
            export_onnx(model, Path(tmp) / "step.onnx", with_image=with_image)
            session = ort.InferenceSession(str(Path(tmp) / "step.onnx"), options, providers=["CPUExecutionProvider"])
        feeds = {"image": image.numpy(), "joints": joints.numpy(), **{f"state{i}": s.numpy() for i, s in enumerate(state)}}

        def eager():
            with torch.no_grad():
                model.step(image, joints, state, with_image=with_image)

        def script():
            with torch.no_grad():
                traced(image, joints, *state)

        timings = {
            "PyTorch eager": _time(eager, steps, warmup),
            "TorchScript": _time(script, steps, warmup),
            "ONNX Runtime": _time(lambda: session.run(None, feeds), steps, warmup),
            "Rust engine": rust.time_steps(image[0].numpy(), joints[0].numpy(), steps, mode, warmup),
        }
        rust_p50 = float(np.median(timings["Rust engine"]))
        results["modes"][mode] = {
            name: {"p50_ms": float(np.median(t)) * 1e3, "p99_ms": float(np.percentile(t, 99)) * 1e3,
                   "rust_speedup": float(np.median(t)) / rust_p50}
            for name, t in timings.items()
        }
    return results


def markdown(results: dict) -> str:
    lines = [f"{results['model']}, {results['threads']} thread(s), {results['steps']} steps, torch {results['torch']}, "
             f"onnxruntime {results['onnxruntime']}", "",
             "| mode | runtime | p50 (ms) | p99 (ms) | Rust speed-up (p50 ratio) |", "|---|---|---|---|---|"]
    for mode, rows in results["modes"].items():
        for name, r in rows.items():
            lines.append(f"| {mode} | {name} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['rust_speedup']:.2f}x |")
    return "\n".join(lines) + "\n"


def write(results: dict, out_dir: str | os.PathLike) -> None:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(results, indent=2) + "\n")
    (out / "bench.md").write_text(markdown(results))
