"""`hsarnn sweep`: models in closed loop at several speeds (the paper's claim is about 3x; this shows the
whole curve), one `hsarnn eval` directory per speed, then success against speed as a table and one figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .analyze import _model_order
from .evaluate import EvalConfig, evaluate, recorded_blend, recorded_smooth
from .scene import TAUGHT


def sweep(models: list[Path], speeds: list[float], out: Path, trials: int, positions: tuple[str, ...],
          backend: str = "rust", progress: bool = True, steps: int = EvalConfig.steps) -> dict:
    """Evaluates every model at every speed, each as its record deploys it (`recorded_blend`, `recorded_smooth`),
    into OUT/<k>x/, then writes OUT/sweep.json, sweep.md and success_vs_speed.png from what is there."""
    deployments = {model: (*recorded_blend(model), *recorded_smooth(model)) for model in models}
    for speed in speeds:
        for model in models:
            feedback, joints, smooth, time_smooth = deployments[model]
            config = EvalConfig(speed=speed, trials=trials, positions=positions, steps=steps, feedback=feedback,
                                feedback_joints=joints, smooth=smooth, time_smooth=time_smooth)
            evaluate(model, backend, out / f"{speed:g}x", config, progress=progress)
    return summarise(out)


def summarise(out: Path) -> dict:
    """{model: {speed: {"all": rate, "taught": rate, "untaught": rate}}} from OUT/<k>x/<model>.json."""
    table: dict[str, dict[float, dict[str, float]]] = {}
    for result_path in sorted(out.glob("*x/*.json")):
        result = json.loads(result_path.read_text())
        rates = {p: v["success_rate"] for p, v in result["positions"].items()}
        taught = [r for p, r in rates.items() if p in TAUGHT]
        untaught = [r for p, r in rates.items() if p not in TAUGHT]
        table.setdefault(result["model"], {})[float(result["speed"])] = {
            "all": float(np.mean(list(rates.values()))), "trials": result["trials"],
            "taught": float(np.mean(taught)) if taught else float("nan"),
            "untaught": float(np.mean(untaught)) if untaught else float("nan")}
    ordered = {m: dict(sorted(table[m].items())) for m in _model_order(table)}
    (out / "sweep.json").write_text(json.dumps({m: {f"{k:g}": v for k, v in s.items()} for m, s in ordered.items()},
                                               indent=1) + "\n")
    (out / "sweep.md").write_text(markdown(ordered))
    plot(ordered, out / "success_vs_speed.png")
    return ordered


def markdown(table: dict) -> str:
    speeds = sorted({k for s in table.values() for k in s})
    lines = ["Success rate (%) at each speed, all evaluated positions (taught / untaught in brackets)\n",
             "| model | " + " | ".join(f"{k:g}x" for k in speeds) + " |", "|---" * (len(speeds) + 1) + "|"]
    for model, by_speed in table.items():
        cells = []
        for k in speeds:
            cell = by_speed.get(k)
            cells.append("-" if cell is None else
                         f"{100 * cell['all']:.0f} ({100 * cell['taught']:.0f} / {100 * cell['untaught']:.0f})")
        lines.append(f"| {model} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(table: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for model, by_speed in table.items():
        speeds = list(by_speed)
        ax.plot(speeds, [100 * by_speed[k]["all"] for k in speeds], marker="o", label=model)
    ax.set_xlabel("speed (x the teaching rate of 10 Hz)")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-5, 105)
    ax.axvline(3, color="grey", lw=0.8, ls=":")
    ax.legend()
    ax.set_title("closed-loop success against speed")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
