"""Where the hand closes: at each grasp of a trial (the measured fingers closing from open) the hand's Y against
the stack's and its height, and how far it goes on down before it rises; and where it lets go, against the place
of the pyramid's cup of that rank. Between the taught positions a model may take its first cup where the stack
stands and seek the next at its nearest lesson's place; at a grasp, a hand that sinks a millimetre or two after
closing lifts the nested cup below with the one it takes; a first cup set down off its place takes the return
for the second with it. A success rate shows none of these.

`hsarnn analyze` writes the table as closes.md and closes.json beside the spread."""

from __future__ import annotations

import numpy as np

from .releases import CLOSED, FINGER, OPENED, release_steps
from .scene import POSITIONS, Layout
from .trajectories import TrialSet

# seconds after a close over which the hand's lowest point is looked for: the lessons' hands rise within it
SINK_WINDOW_S = 1.0


def close_steps(fingers: np.ndarray, closed: float = CLOSED, opened: float = OPENED) -> list[int]:
    """The steps at which the finger opening falls below `closed` after having been at `opened` or wider (the
    fingers start open)."""
    steps, open_ = [], True
    for t, opening in enumerate(fingers):
        if opening >= opened:
            open_ = True
        elif open_ and opening < closed:
            steps.append(t)
            open_ = False
    return steps


def trial_closes(hand: np.ndarray, fingers: np.ndarray, stack_y: float, window: int) -> list[dict]:
    """One trial's closes: step, the hand's Y minus the stack's, its height, and its sink (the lowest height within
    `window` steps after the close, minus the height at the close; negative: it went on down), all mm."""
    rows = []
    for s in close_steps(fingers):
        z = hand[s, 2]
        lowest = hand[s:s + window + 1, 2].min()
        rows.append({"step": s, "dy_mm": round(float(hand[s, 1] - stack_y) * 1000, 1),
                     "z_mm": round(float(z) * 1000, 1), "sink_mm": round(float(lowest - z) * 1000, 1)})
    return rows


def trial_places(hand: np.ndarray, fingers: np.ndarray, places_y: list[float]) -> list[dict]:
    """One trial's releases (robot.releases.release_steps), the k-th against the k-th of `places_y`: step and the
    hand's Y minus the place's, mm; releases past the last place are left out."""
    return [{"step": s, "dy_mm": round(float(hand[s, 1] - places_y[k]) * 1000, 1)}
            for k, s in enumerate(release_steps(fingers)) if k < len(places_y)]


def position_closes(trials: TrialSet, hands: np.ndarray) -> list[dict]:
    """Every trial of one model at one position, `hands` (trials, T, 3) being the FK of its measured joints; the
    stack's Y is the position's and the places' are its pyramid's (robot.scene.Layout), the jitter left out: where
    the file records it, each trial's stack offset (mm) comes beside them."""
    if trials.position not in POSITIONS:
        raise ValueError(f"trials of {trials.model}: position {trials.position!r} is none of {sorted(POSITIONS)}")
    window = max(1, int(round(SINK_WINDOW_S * trials.rate_hz)))
    success = trials.success if trials.success is not None else [None] * len(hands)
    offsets = trials.stack_offset if trials.stack_offset is not None else [None] * len(hands)
    places_y = [float(place[1]) for place in Layout().pyramid(trials.position)]
    return [{"success": None if ok is None else bool(ok),
             "closes": trial_closes(hand, joints[:, FINGER], POSITIONS[trials.position], window),
             "releases": trial_places(hand, joints[:, FINGER], places_y),
             "stack_offset_mm": None if offset is None else [round(float(v) * 1000, 1) for v in offset]}
            for hand, joints, ok, offset in zip(hands, trials.measured, success, offsets)]


def _mean_sd(values: list[float]) -> str:
    return f"{np.mean(values):+.0f} ± {np.std(values):.0f}" if values else ""


# the summary's columns: the task's three grasps, and the releases onto the table (the top cup's goes on the two)
SUMMARY = (("closes", "close", 3), ("releases", "release", 2))


def summary(trials: list[dict]) -> list[str]:
    """Cells for one position: stacked %, then the mean ± SD over its trials of dY at each close and release."""
    stacked = [t["success"] for t in trials if t["success"] is not None]
    cells = [f"{100 * np.mean(stacked):.0f}" if stacked else ""]
    for kind, _, count in SUMMARY:
        cells += [_mean_sd([t[kind][k]["dy_mm"] for t in trials if len(t[kind]) > k]) for k in range(count)]
    return cells


def markdown(report: dict[str, dict[str, list[dict]]]) -> str:
    """One row per trial: stacked, then each close as dY / Z / sink in mm."""
    lines = ["Closes (the measured fingers falling below 36 mm from 38 mm or wider): the hand's Y minus the stack's "
             "position (its jitter left out), its height, and how far it went on down within "
             f"{SINK_WINDOW_S:g} s, mm (dY / Z / sink). Releases (the fingers opening to 38 mm from a grasp): the "
             "hand's Y minus that of the pyramid's place of the same rank (the two bottom cups', then the top's), mm. "
             "Stack: where the trial's jitter put the stack, X and Y from its position, mm (where the file says).",
             ""]
    for model, positions in report.items():
        columns = [f"{name} {k + 1} dY" for _, name, count in SUMMARY for k in range(count)]
        lines += [f"**{model}**: mean ± SD over the trials, mm", "",
                  "| position | stacked % | " + " | ".join(columns) + " |", "|---|---" + "|---" * len(columns) + "|"]
        lines += [f"| {position} | " + " | ".join(summary(trials)) + " |" for position, trials in positions.items()]
        lines.append("")
        for position, trials in positions.items():
            lines += [f"**{model} at {position}**", "",
                      "| trial | stacked | closes: dY / Z / sink (mm) | releases: dY (mm) | stack: dX, dY (mm) |",
                      "|---|---|---|---|---|"]
            for k, t in enumerate(trials):
                cells = "; ".join(f"{c['dy_mm']:+.0f} / {c['z_mm']:.0f} / {c['sink_mm']:.1f}" for c in t["closes"])
                lets_go = "; ".join(f"{r['dy_mm']:+.0f}" for r in t["releases"])
                stacked = "" if t["success"] is None else ("yes" if t["success"] else "no")
                offset = t.get("stack_offset_mm")
                stack = "" if offset is None else f"{offset[0]:+.1f}, {offset[1]:+.1f}"
                lines.append(f"| {k} | {stacked} | {cells} | {lets_go} | {stack} |")
            lines.append("")
    return "\n".join(lines)
