"""Trajectory files: what the evaluator writes and `hsarnn analyze` reads.

One file per model and start position, `DIR/<model>/<position>.npz`, holding
    commanded    float (trials, T, D)  joint commands the model sent, raw units
    measured     float (trials, T, D)  joints the robot reached (optional)
    joint_names  str (D,)              URDF joint name of each column
    success      bool (trials,)        task outcome per trial (optional)
    points       float (trials, T, 2k) the model's attention points, [x, y] in [0, 1] (optional)
    stack_offset float (trials, 2)     where the trial's jitter put the stack, X and Y from its position, m (optional)
    rate_hz      float                 model steps per second
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


class TrajectoryError(ValueError):
    """A trajectory file that cannot be analysed; the message names the file."""


@dataclass(frozen=True)
class TrialSet:
    model: str
    position: str
    commanded: np.ndarray
    measured: np.ndarray | None
    joint_names: tuple[str, ...]
    success: np.ndarray | None
    rate_hz: float
    points: np.ndarray | None = None
    stack_offset: np.ndarray | None = None


def write_trials(root: str | Path, trials: TrialSet) -> Path:
    path = Path(root) / trials.model / f"{trials.position}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"commanded": trials.commanded, "joint_names": np.array(trials.joint_names), "rate_hz": np.float64(trials.rate_hz)}
    if trials.measured is not None:
        arrays["measured"] = trials.measured
    if trials.success is not None:
        arrays["success"] = trials.success
    if trials.points is not None:
        arrays["points"] = trials.points
    if trials.stack_offset is not None:
        arrays["stack_offset"] = trials.stack_offset
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)  # never leave half a file behind
    return path


def read_trials(path: str | Path) -> TrialSet:
    path = Path(path)

    def fail(reason: str):
        raise TrajectoryError(f"{path}: {reason}")

    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError) as err:
        fail(f"cannot read: {err}")
    for key in ("commanded", "joint_names", "rate_hz"):
        if key not in arrays:
            fail(f"{key} is missing")
    commanded = arrays["commanded"]
    if commanded.ndim != 3 or commanded.shape[0] < 2 or commanded.shape[1] < 1:
        fail(f"commanded must be (trials >= 2, T, D), got shape {commanded.shape}")
    names = tuple(str(n) for n in arrays["joint_names"])
    if len(names) != commanded.shape[2]:
        fail(f"{len(names)} joint_names for {commanded.shape[2]} joint columns")
    measured = arrays.get("measured")
    if measured is not None and measured.shape != commanded.shape:
        fail(f"measured has shape {measured.shape}, commanded {commanded.shape}")
    points = arrays.get("points")
    if points is not None and (points.ndim != 3 or points.shape[:2] != commanded.shape[:2] or points.shape[2] % 2):
        fail(f"points must be (trials, T, 2k) beside commanded {commanded.shape}, got shape {points.shape}")
    stack_offset = arrays.get("stack_offset")
    if stack_offset is not None and stack_offset.shape != (commanded.shape[0], 2):
        fail(f"stack_offset has shape {stack_offset.shape}, expected ({commanded.shape[0]}, 2)")
    for key, a in (("commanded", commanded), ("measured", measured), ("points", points), ("stack_offset", stack_offset)):
        if a is not None and not np.isfinite(a).all():
            fail(f"{key} holds NaN or infinite values")
    success = arrays.get("success")
    if success is not None and success.shape != (commanded.shape[0],):
        fail(f"success has shape {success.shape}, expected ({commanded.shape[0]},)")
    return TrialSet(path.parent.name, path.stem, commanded.astype(np.float64),
                    None if measured is None else measured.astype(np.float64), names,
                    None if success is None else success.astype(bool), float(arrays["rate_hz"]),
                    None if points is None else points.astype(np.float64),
                    None if stack_offset is None else stack_offset.astype(np.float64))


def find_trials(root: str | Path) -> list[Path]:
    root = Path(root)
    paths = sorted(p for p in root.glob("*/*.npz") if not p.name.endswith(".tmp.npz"))
    if not paths:
        raise TrajectoryError(f"{root}: no trajectory files (<model>/<position>.npz)")
    return paths
