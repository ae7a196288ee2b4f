"""`hsarnn analyze`: trajectories -> hand positions (Rust FK) -> spread across
trials in the YZ plane, as JSON, a Markdown table and figures in the style of
the paper's Fig. 2 b-d."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .spread import yz_spread
from .trajectories import TrialSet, find_trials, read_trials
from .urdf import ARM_URDF, HAND_FRAME

PAPER_ORDER = ("sarnn", "hsarnn", "sarnnst", "hsarnnst")
SOURCES = ("commanded", "measured")


def hand_positions(kinematics, trials: TrialSet, joints: np.ndarray, frame: str) -> np.ndarray:
    """(trials, T, D) joints -> (trials, T, 3) positions of `frame`."""
    n, t, d = joints.shape
    positions, _ = kinematics.fk(np.ascontiguousarray(joints.reshape(n * t, d)), frame, list(trials.joint_names))
    return positions.reshape(n, t, 3)


def _model_order(models) -> list[str]:
    return sorted(models, key=lambda m: (PAPER_ORDER.index(m) if m in PAPER_ORDER else len(PAPER_ORDER), m))


def analyze(trajectories: str | Path, out: str | Path, urdf: str | Path = ARM_URDF, frame: str = HAND_FRAME,
            source: str = "commanded", progress: bool = True, lesson: str | Path | None = None) -> dict:
    """Each trial's closes (robot.closes) as closes.json and closes.md; with `lesson` (the dataset the models
    learned), also each trial's releases against the lesson's (robot.releases) as releases.json and releases.md;
    where the files record where the stack stood, stack_offsets.png: each trial's outcome at its stack's offset."""
    import hsarnn

    from . import closes as closing
    from .releases import lessons_by_position, markdown, position_releases

    if source not in SOURCES:
        raise ValueError(f"source: {source!r} is neither of {SOURCES}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kinematics = hsarnn.Kinematics(str(urdf))
    results: dict[str, dict[str, dict]] = defaultdict(dict)
    hands: dict[str, dict[str, np.ndarray]] = defaultdict(dict)  # position -> model -> (trials, T, 3) of `source`
    lessons = lessons_by_position(lesson) if lesson is not None else None
    releases: dict[str, dict[str, list[dict]]] = defaultdict(dict)
    grasps: dict[str, dict[str, list[dict]]] = defaultdict(dict)
    lesson_hands: dict[str, np.ndarray] = {}  # position -> (T, 3), computed once per position
    outcomes: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = defaultdict(dict)  # model -> position -> offsets, success
    for path in tqdm(find_trials(trajectories), desc="analyze", unit="file", disable=not progress):
        trials = read_trials(path)
        entry = {"trials": int(trials.commanded.shape[0]), "steps": int(trials.commanded.shape[1]), "rate_hz": trials.rate_hz}
        if trials.success is not None:
            entry["success_rate"] = float(trials.success.mean())
        hand_of = {}  # source -> (trials, T, 3)
        for name in SOURCES:
            joints = getattr(trials, name)
            if joints is None:
                continue
            hand_of[name] = hand_positions(kinematics, trials, joints, frame)
            entry[name] = yz_spread(hand_of[name]).to_json()
        if source not in entry:
            raise ValueError(f"{path}: has no {source} joints to plot (--source)")
        hands[trials.position][trials.model] = hand_of[source]
        if trials.stack_offset is not None and trials.success is not None:
            outcomes[trials.model][trials.position] = (trials.stack_offset, trials.success)
        results[trials.model][trials.position] = entry
        measured = hand_of.get("measured")
        if measured is not None:
            grasps[trials.model][trials.position] = closing.position_closes(trials, measured)
        if measured is not None and lessons is not None and trials.position in lessons:
            lesson = lessons[trials.position]
            if trials.position not in lesson_hands:
                lesson_hands[trials.position] = hand_positions(kinematics, trials, lesson[None], frame)[0]
            releases[trials.model][trials.position] = position_releases(trials, measured, lesson,
                                                                        lesson_hands[trials.position])
    models = _model_order(results)
    positions = sorted({p for m in results.values() for p in m})
    summary = {
        "urdf": str(urdf), "frame": frame, "plane": "yz", "source": source,
        "definition": "spread s(t) = RMS distance of the trials' hand points from their mean in the YZ plane "
                      "(unbiased variance); spread_mm = mean of s(t) over time, in mm",
        "models": {m: results[m] for m in models},
        "table_mm": {m: {p: results[m][p][source]["spread_mm"] for p in positions if p in results[m]} for m in models},
    }
    summary["figures"] = [_plot_position(p, hands[p], out) for p in positions]
    if outcomes:
        summary["figures"].append(_plot_stack_offsets(outcomes, out))
    (out / "spread.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "spread.md").write_text(markdown_table(summary["table_mm"], positions))
    by_model = {m: dict(sorted(grasps[m].items())) for m in _model_order(grasps)}
    (out / "closes.json").write_text(json.dumps(by_model, indent=1) + "\n")
    (out / "closes.md").write_text(closing.markdown(by_model))
    if lessons is not None:
        ordered = {m: dict(sorted(releases[m].items())) for m in _model_order(releases)}
        (out / "releases.json").write_text(json.dumps(ordered, indent=1) + "\n")
        (out / "releases.md").write_text(markdown(ordered))
    return summary


def markdown_table(table_mm: dict[str, dict[str, float]], positions: list[str]) -> str:
    lines = ["| model | " + " | ".join(positions) + " | mean |", "|---" * (len(positions) + 2) + "|"]
    for model, row in table_mm.items():
        cells = [f"{row[p]:.2f}" if p in row else "-" for p in positions]
        lines.append(f"| {model} | " + " | ".join(cells) + f" | {np.mean(list(row.values())):.2f} |")
    return "hand spread across trials in the YZ plane, mean over time (mm)\n\n" + "\n".join(lines) + "\n"


def _plot_stack_offsets(outcomes: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]], out: Path) -> str:
    """One panel per model and position: each trial at its stack's offset (X, Y, mm), stacked or not, so that an
    outcome that follows the jitter shows as a boundary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = _model_order(outcomes)
    positions = sorted({p for m in outcomes.values() for p in m})
    reach = max(float(np.abs(o).max()) for m in outcomes.values() for o, _ in m.values()) * 1e3 + 0.5
    fig, axes = plt.subplots(len(models), len(positions), figsize=(2.6 * len(positions), 2.7 * len(models)),
                             sharex=True, sharey=True, squeeze=False, layout="constrained")
    for row, model in zip(axes, models):
        for ax, position in zip(row, positions):
            ax.set_box_aspect(1)
            if position not in outcomes[model]:
                ax.set_axis_off()
                continue
            offsets, success = outcomes[model][position]
            mm = offsets * 1e3
            ax.scatter(*mm[success].T, marker="o", s=22, color="tab:green", label="stacked")
            ax.scatter(*mm[~success].T, marker="x", s=22, color="tab:red", label="failed")
            ax.set_title(f"{model} at {position}: {100 * success.mean():.0f}% of {len(success)}", fontsize=9)
            ax.set_xlim(-reach, reach)
            ax.set_ylim(-reach, reach)
    for ax in axes[-1]:
        ax.set_xlabel("stack dX (mm)")
    for ax in axes[:, 0]:
        ax.set_ylabel("stack dY (mm)")
    next(ax for ax in axes.flat if ax.axison).legend(loc="best", fontsize=7)
    path = out / "stack_offsets.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path.name


def _plot_position(position: str, hands: dict[str, np.ndarray], out: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = _model_order(hands)
    yz = {m: hands[m][..., 1:] * 1e3 for m in models}  # mm
    everything = np.concatenate([a.reshape(-1, 2) for a in yz.values()])
    # one square window for every panel, so spreads compare by eye
    centre = (everything.min(axis=0) + everything.max(axis=0)) / 2
    half = 0.55 * (everything.max(axis=0) - everything.min(axis=0)).max() + 1.0
    fig, axes = plt.subplots(1, len(models), figsize=(3.6 * len(models), 4.0), sharex=True, sharey=True, squeeze=False,
                             layout="constrained")
    for ax, model in zip(axes[0], models):
        for trial in yz[model]:
            ax.plot(trial[:, 0], trial[:, 1], ":", lw=0.9, alpha=0.8)
        ax.plot(*yz[model].mean(axis=0).T, "-", color="k", lw=1.6, label="mean")
        spread = yz_spread(hands[model]).summary_mm
        ax.set_title(f"{model}: spread {spread:.1f} mm", fontsize=10)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_xlabel("Y (mm)")
        ax.set_box_aspect(1)  # square panel over a square window: equal scales
    axes[0][0].set_ylabel("Z (mm)")
    axes[0][0].legend(loc="best", fontsize=8)
    fig.suptitle(f"hand trajectories at position {position} (dotted: trials, solid: mean)", fontsize=11, y=1.04)
    path = out / f"hand_yz_{position}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path.name
