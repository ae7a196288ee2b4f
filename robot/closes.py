"""Where the hand closes: at each grasp of a trial (the measured fingers closing from open) the hand's Y against
the stack's and its height, and how far it goes on down before it rises. Between the taught positions a model
may take its first cup where the stack stands and seek the next at its nearest lesson's place; at a grasp, a
hand that sinks a millimetre or two after closing lifts the nested cup below with the one it takes. A success
rate shows neither.

`hsarnn analyze` writes the table as closes.md and closes.json beside the spread."""

from __future__ import annotations

import numpy as np

from .releases import CLOSED, FINGER, OPENED
from .scene import POSITIONS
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


def position_closes(trials: TrialSet, hands: np.ndarray) -> list[dict]:
    """Every trial of one model at one position, `hands` (trials, T, 3) being the FK of its measured joints; the
    stack's Y is the position's (its jitter is not recorded)."""
    if trials.position not in POSITIONS:
        raise ValueError(f"trials of {trials.model}: position {trials.position!r} is none of {sorted(POSITIONS)}")
    window = max(1, int(round(SINK_WINDOW_S * trials.rate_hz)))
    success = trials.success if trials.success is not None else [None] * len(hands)
    return [{"success": None if ok is None else bool(ok),
             "closes": trial_closes(hand, joints[:, FINGER], POSITIONS[trials.position], window)}
            for hand, joints, ok in zip(hands, trials.measured, success)]


def markdown(report: dict[str, dict[str, list[dict]]]) -> str:
    """One row per trial: stacked, then each close as dY / Z / sink in mm."""
    lines = ["Closes (the measured fingers falling below 36 mm from 38 mm or wider): the hand's Y minus the stack's "
             "position (its 3 mm jitter not known here), its height, and how far it went on down within "
             f"{SINK_WINDOW_S:g} s, mm (dY / Z / sink).", ""]
    for model, positions in report.items():
        for position, trials in positions.items():
            lines += [f"**{model} at {position}**", "", "| trial | stacked | closes: dY / Z / sink (mm) |", "|---|---|---|"]
            for k, t in enumerate(trials):
                cells = "; ".join(f"{c['dy_mm']:+.0f} / {c['z_mm']:.0f} / {c['sink_mm']:.1f}" for c in t["closes"])
                stacked = "" if t["success"] is None else ("yes" if t["success"] else "no")
                lines.append(f"| {k} | {stacked} | {cells} |")
            lines.append("")
    return "\n".join(lines)
