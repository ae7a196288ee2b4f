"""Trajectories of known spread, to exercise `hsarnn analyze` until the
simulator's evaluator writes real ones: one smooth reach of the project's arm,
repeated with independent Gaussian joint noise of a chosen size per model."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .trajectories import TrialSet, write_trials
from .urdf import ARM_URDF, read_joints

# joint noise (rad) per made-up model: larger for the plain heads, as the paper reports
DEFAULT_NOISE = {"sarnn": 6e-3, "hsarnn": 4e-3, "sarnnst": 2e-3, "hsarnnst": 1.5e-3}
GRIPPER = 7  # the finger column of the project's arm: it does not move the hand frame


def nominal_path(steps: int) -> np.ndarray:
    """A smooth reach between two arm poses of the project's arm, gripper closing on the way (T, 8)."""
    start = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8, 0.04])
    end = np.array([0.6, 0.3, -0.2, -1.6, 0.3, 2.4, 0.5, 0.0])
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, steps))[:, None]
    return start + s * (end - start)


def noisy_trials(path: np.ndarray, arm_std: float, trials: int, rng: np.random.Generator) -> np.ndarray:
    """(trials, T, 8): the path plus independent N(0, arm_std^2) noise on every arm joint and step."""
    noise = rng.normal(0.0, arm_std, size=(trials, *path.shape))
    noise[..., GRIPPER] = 0.0
    return path + noise


def write_synthetic_trials(root: str | Path, noise: dict[str, float] = DEFAULT_NOISE, positions=("A", "C", "E"),
                           trials: int = 10, steps: int = 120, seed: int = 0) -> list[Path]:
    rng = np.random.default_rng(seed)
    names = read_joints(ARM_URDF).names
    path = nominal_path(steps)
    written = []
    for model, std in noise.items():
        for offset, position in zip(np.linspace(-0.2, 0.2, len(positions)), positions):
            shifted = path.copy()
            shifted[:, 0] += offset  # each start position turns the base a little
            commanded = noisy_trials(shifted, std, trials, rng)
            measured = noisy_trials(shifted, std, trials, rng)
            written.append(write_trials(root, TrialSet(model, position, commanded, measured, names, None, 30.0)))
    return written
