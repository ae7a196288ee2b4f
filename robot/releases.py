"""Where the hand lets go: each release of a trial (the measured fingers opening from a grasp) against the
lesson's releases at the same start position, in mm at the hand frame. A cup set down beside its place, one
carried to the place of the cup before it, a late release, a release at a grasp: what a success rate hides.

`hsarnn analyze --lesson DATA` writes the table as releases.md and releases.json beside the spread."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .trajectories import TrialSet

FINGER = 7  # the finger column of the project's arm
# m, a hysteresis band: a grasp holds the fingers at 30 to 36 mm (wider where the hand met the cup off its
# axis), open is 40 mm; a grasp that hovers near one threshold does not count as releases
CLOSED, OPENED = 0.036, 0.038


def release_steps(fingers: np.ndarray, closed: float = CLOSED, opened: float = OPENED) -> list[int]:
    """The steps at which the finger opening reaches `opened` after having been below `closed`."""
    steps, holding = [], False
    for t, opening in enumerate(fingers):
        if opening < closed:
            holding = True
        elif holding and opening >= opened:
            steps.append(t)
            holding = False
    return steps


def trial_releases(hand: np.ndarray, fingers: np.ndarray, lesson_hand: np.ndarray, lesson_fingers: np.ndarray) -> dict:
    """One trial's releases: steps, and each hand position minus the lesson's release of the same rank (mm)."""
    steps, lesson = release_steps(fingers), release_steps(lesson_fingers)
    offsets = [np.round((hand[s] - lesson_hand[lesson[k]]) * 1000, 1).tolist()
               for k, s in enumerate(steps) if k < len(lesson)]
    return {"steps": steps, "lesson_steps": lesson, "offsets_mm": offsets}


def position_releases(trials: TrialSet, hands: np.ndarray, lesson: np.ndarray, lesson_hand: np.ndarray) -> list[dict]:
    """Every trial of one model at one position against the lesson (T, D) measured joints of that position;
    `hands` (trials, T, 3) and `lesson_hand` (T, 3) are the FK of the trials' measured joints and of the lesson's."""
    success = trials.success if trials.success is not None else [None] * len(hands)
    return [{"success": None if ok is None else bool(ok),
             **trial_releases(hand, joints[:, FINGER], lesson_hand, lesson[:, FINGER])}
            for hand, joints, ok in zip(hands, trials.measured, success)]


def markdown(report: dict[str, dict[str, list[dict]]]) -> str:
    """One row per trial: success, release steps (the lesson's in the heading), offsets (x, y, z) in mm."""
    lines = ["Releases (the measured fingers opening from below 36 mm to 38 mm): the hand against the lesson's release of the same",
             "rank, mm (x, y, z); a release beyond the lesson's count has no offset.", ""]
    for model, positions in report.items():
        for position, trials in positions.items():
            lesson = trials[0]["lesson_steps"] if trials else []
            lines += [f"**{model} at {position}** (the lesson releases at steps {', '.join(map(str, lesson))})", "",
                      "| trial | stacked | release steps | offsets (mm) |", "|---|---|---|---|"]
            for k, t in enumerate(trials):
                offsets = "; ".join(", ".join(f"{round(v):+d}" for v in o) for o in t["offsets_mm"])
                stacked = "" if t["success"] is None else ("yes" if t["success"] else "no")
                lines.append(f"| {k} | {stacked} | {', '.join(map(str, t['steps']))} | {offsets} |")
            lines.append("")
    return "\n".join(lines)


def lessons_by_position(data_dir: str | Path) -> dict[str, np.ndarray]:
    """The first demonstration at each position of a dataset (its measured joints, float64)."""
    from reference.data import load_dataset

    data = load_dataset(data_dir)
    positions = data.meta.get("positions")
    if not positions:
        raise ValueError(f"{data_dir}: dataset.json names no positions, so no trial can be matched to a lesson")
    lessons: dict[str, np.ndarray] = {}
    for position, joints in zip(positions, data.joints):
        lessons.setdefault(position, joints.astype(np.float64))
    return lessons
