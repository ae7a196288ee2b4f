"""Datasets in EIPL's layout, validated on load, and a synthetic generator.

A dataset is a directory with
    images.npy        uint8   (N, T, H, W, 3)
    joints.npy        float32 (N, T, D)   raw joint units
    joint_bounds.npy  float32 (2, D)      row 0 minimum, row 1 maximum per joint
    dataset.json      {"rate_hz": float, "positions": [str] * N, "provenance": str, ...}  (optional)
    targets.npy       float32 (N, T, D)   raw joint units (optional): what each step's next command should
                      reach, where it is not the sequence's own next joints (a closed-loop rollout relabelled
                      from its lesson, robot.relabel); a step of NaN is not taught; without the file the
                      targets are joints.npy
or, as EIPL's tutorials lay their data out, a directory with `train/` and
`test/` subfolders of images.npy and joints.npy, and joint_bounds.npy (and an
optional dataset.json) beside them: the train split is the dataset, the test
split its validation data. Without dataset.json a rate of 10 Hz (the paper's
teaching rate) is assumed, and `meta["assumed"]` says so.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .durable import replace_directory

META_FILE = "dataset.json"
SPLITS = ("train", "test")  # EIPL's tutorial layout
ASSUMED_RATE_HZ = 10.0


class DatasetError(ValueError):
    """A dataset file is missing or malformed; the message names the file and the problem."""


def normalize_joints(raw: torch.Tensor | np.ndarray, bounds: torch.Tensor | np.ndarray):
    """Raw joints -> [0, 1] per joint, min-max with `bounds` (2, D)."""
    return (raw - bounds[0]) / (bounds[1] - bounds[0])


def denormalize_joints(normalized: torch.Tensor | np.ndarray, bounds: torch.Tensor | np.ndarray):
    return normalized * (bounds[1] - bounds[0]) + bounds[0]


@dataclass
class Dataset:
    images: np.ndarray  # uint8 (N, T, H, W, 3)
    joints: np.ndarray  # float32 (N, T, D), raw
    joint_bounds: np.ndarray  # float32 (2, D)
    meta: dict[str, Any] = field(default_factory=dict)
    targets: np.ndarray | None = None  # float32 (N, T, D), raw; None: the joints are their own targets

    @property
    def shape(self) -> tuple[int, int, int]:
        """(sequences N, steps T, joints D)."""
        n, t, d = self.joints.shape
        return n, t, d

    @property
    def image_size(self) -> tuple[int, int]:
        return self.images.shape[2], self.images.shape[3]

    def image_tensor(self, steps: slice = slice(None)) -> torch.Tensor:
        """(N, T, 3, H, W) float32 in [0, 1], of the steps named (all by default)."""
        return torch.from_numpy(self.images[:, steps]).permute(0, 1, 4, 2, 3).float().div_(255.0)

    def joint_tensor(self) -> torch.Tensor:
        """(N, T, D) float32 normalised to [0, 1]."""
        return torch.from_numpy(normalize_joints(self.joints, self.joint_bounds)).float()

    def target_tensor(self) -> torch.Tensor:
        """(N, T, D) float32 normalised: the targets (index t + 1 is what output t predicts; NaN where not taught),
        the joints without them."""
        if self.targets is None:
            return self.joint_tensor()
        return torch.from_numpy(normalize_joints(self.targets, self.joint_bounds)).float()


def _load_array(path: Path) -> np.ndarray:
    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as err:  # numpy raises ValueError, OSError, EOFError... on corrupt files
        raise DatasetError(f"{path}: not a readable .npy array ({err})") from err


def _require(condition: bool, path: Path, problem: str) -> None:
    if not condition:
        raise DatasetError(f"{path}: {problem}")


def validate(data: Dataset, root: Path, bounds_path: Path | None = None, meta_path: Path | None = None) -> None:
    """Refuses data the models cannot train on; each error names the file and the problem."""
    images_path, joints_path = root / "images.npy", root / "joints.npy"
    bounds_path = bounds_path or root / "joint_bounds.npy"
    meta_path = meta_path or root / META_FILE
    images, joints, bounds = data.images, data.joints, data.joint_bounds
    _require(images.dtype == np.uint8, images_path, f"dtype {images.dtype}, expected uint8")
    _require(images.ndim == 5 and images.shape[-1] == 3, images_path, f"shape {images.shape}, expected (N, T, H, W, 3)")
    _require(joints.dtype == np.float32, joints_path, f"dtype {joints.dtype}, expected float32")
    _require(joints.ndim == 3, joints_path, f"shape {joints.shape}, expected (N, T, D)")
    _require(bounds.dtype == np.float32, bounds_path, f"dtype {bounds.dtype}, expected float32")
    _require(bounds.shape == (2, joints.shape[2]), bounds_path, f"shape {bounds.shape}, expected (2, {joints.shape[2]}) to match joints.npy")
    _require(images.shape[:2] == joints.shape[:2], joints_path,
             f"(N, T) = {joints.shape[:2]} does not match images.npy's {images.shape[:2]}")
    _require(joints.shape[0] >= 1 and joints.shape[1] >= 2, joints_path, f"shape {joints.shape}: need at least 1 sequence of 2 steps")
    _require(images.shape[2] >= 7 and images.shape[3] >= 7, images_path, f"images of {images.shape[2]}x{images.shape[3]} are below 7x7")
    _require(bool(np.isfinite(bounds).all()), bounds_path, "contains NaN or infinite values")
    bad = np.flatnonzero(bounds[1] <= bounds[0])
    _require(bad.size == 0, bounds_path, f"max <= min for joint(s) {bad.tolist()}")
    _check_joint_values(joints, joints_path, bounds)
    if data.targets is not None:
        targets_path = root / "targets.npy"
        _require(data.targets.dtype == np.float32, targets_path, f"dtype {data.targets.dtype}, expected float32")
        _require(data.targets.shape == joints.shape, targets_path,
                 f"shape {data.targets.shape} does not match joints.npy's {joints.shape}")
        untaught = np.isnan(data.targets).all(axis=-1)
        _check_joint_values(np.where(untaught[..., None], joints, data.targets), targets_path, bounds)
    rate = data.meta.get("rate_hz")
    _require(isinstance(rate, (int, float)) and rate > 0, meta_path, f"rate_hz must be a positive number, got {rate!r}")
    positions = data.meta.get("positions")
    if positions is not None:
        _require(isinstance(positions, list) and len(positions) == joints.shape[0], meta_path,
                 f"positions must list one entry per sequence ({joints.shape[0]}), got {positions!r}")


def _check_joint_values(values: np.ndarray, path: Path, bounds: np.ndarray) -> None:
    """Every value finite and within the bounds; the first offender named."""
    finite = np.isfinite(values)
    if not finite.all():
        n, t, d = np.argwhere(~finite)[0]
        raise DatasetError(f"{path}: NaN or infinite value at sequence {n}, step {t}, joint {d}")
    outside = (values < bounds[0]) | (values > bounds[1])
    if outside.any():
        n, t, d = np.argwhere(outside)[0]
        raise DatasetError(f"{path}: sequence {n}, step {t}, joint {d} = {values[n, t, d]} lies outside "
                           f"joint_bounds [{bounds[0, d]}, {bounds[1, d]}]")


def is_eipl_layout(root: str | os.PathLike) -> bool:
    """True for EIPL's tutorial layout: train/ and test/ subfolders, joint_bounds.npy beside them."""
    root = Path(root)
    return not (root / "images.npy").exists() and all((root / split).is_dir() for split in SPLITS)


def _load_meta(candidates: list[Path], root: Path) -> tuple[dict, Path]:
    """The first dataset.json found, else what is assumed without one."""
    for path in candidates:
        if path.is_file():
            try:
                meta = json.loads(path.read_text())
            except json.JSONDecodeError as err:
                raise DatasetError(f"{path}: not valid JSON ({err})") from err
            _require(isinstance(meta, dict), path, "must hold a JSON object")
            return meta, path
    return ({"rate_hz": ASSUMED_RATE_HZ, "provenance": f"{root} (no {META_FILE})",
             "assumed": {"rate_hz": f"no {META_FILE}: {ASSUMED_RATE_HZ:g} Hz, the paper's teaching rate, is assumed"}},
            candidates[0])


def load_dataset(root: str | os.PathLike, split: str = "train") -> Dataset:
    """The dataset at `root` in either layout (module docstring); in EIPL's layout, the `split` (train or test)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a dataset directory")
    if is_eipl_layout(root):
        if split not in SPLITS:
            raise DatasetError(f"{root}: split {split!r} is neither of {', '.join(SPLITS)}")
        arrays, bounds_path = root / split, root / "joint_bounds.npy"
        meta, meta_path = _load_meta([arrays / META_FILE, root / META_FILE], root)
    else:
        arrays, bounds_path = root, root / "joint_bounds.npy"
        meta, meta_path = _load_meta([root / META_FILE], root)
    data = Dataset(
        images=_load_array(arrays / "images.npy"),
        joints=_load_array(arrays / "joints.npy"),
        joint_bounds=_load_array(bounds_path),
        meta=meta,
        targets=_load_array(arrays / "targets.npy") if (arrays / "targets.npy").exists() else None,
    )
    validate(data, arrays, bounds_path, meta_path)
    return data


def load_validation(root: str | os.PathLike) -> Dataset | None:
    """The test split of a dataset in EIPL's layout, None for the flat layout (which has none)."""
    return load_dataset(root, "test") if is_eipl_layout(root) else None


def save_dataset(data: Dataset, root: str | os.PathLike) -> None:
    """Writes the EIPL layout; validates first so no bad dataset is ever written."""
    root = Path(root)
    validate(data, root)

    def fill(tmp: Path) -> None:
        np.save(tmp / "images.npy", data.images)
        np.save(tmp / "joints.npy", data.joints)
        np.save(tmp / "joint_bounds.npy", data.joint_bounds)
        if data.targets is not None:
            np.save(tmp / "targets.npy", data.targets)
        (tmp / META_FILE).write_text(json.dumps(data.meta, indent=2) + "\n")
        # whatever else the directory holds (a figure, the user's notes) stays
        for item in root.iterdir() if root.is_dir() else ():
            # an old targets.npy would relabel data written without one
            if not (tmp / item.name).exists() and item.name != "targets.npy":
                (shutil.copytree if item.is_dir() else shutil.copy2)(item, tmp / item.name)

    # a kill while writing leaves the old dataset or the complete new one, never a mix
    replace_directory(root, fill)


def synthetic_dataset(sequences: int = 3, steps: int = 400, image_size: int = 64, joint_dim: int = 8,
                      seed: int = 0, rate_hz: float = 10.0) -> Dataset:
    """A learnable stand-in for robot data until the simulator exists.

    Each sequence is a smooth joint trajectory (a sum of slow sinusoids whose
    phase depends on the sequence's start position); its image shows a red
    "hand" blob placed by the first two joints and a blue "object" blob at the
    start position, on a grey table. Vision and motion are thus coupled the way
    the models expect.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(steps) / steps
    positions = [chr(ord("A") + 2 * i) for i in range(sequences)]  # A, C, E, ... as taught
    joints = np.empty((sequences, steps, joint_dim), np.float32)
    images = np.empty((sequences, steps, image_size, image_size, 3), np.uint8)
    ys, xs = np.mgrid[0:image_size, 0:image_size] / (image_size - 1)
    for n in range(sequences):
        offset = n / max(sequences - 1, 1)
        freq = 1.0 + rng.integers(0, 2, joint_dim)
        phase = rng.uniform(0, 2 * math.pi, joint_dim) + 2.0 * offset
        joints[n] = 0.5 + 0.4 * np.sin(2 * math.pi * freq * t[:, None] + phase)
        hand = 0.15 + 0.7 * joints[n, :, :2]
        obj = (0.2 + 0.6 * offset, 0.7)
        for i in range(steps):
            img = np.full((image_size, image_size, 3), 0.5)
            blob = np.exp(-((xs - hand[i, 0]) ** 2 + (ys - hand[i, 1]) ** 2) / 0.005)
            target = np.exp(-((xs - obj[0]) ** 2 + (ys - obj[1]) ** 2) / 0.004)
            img[..., 0] += 0.5 * blob
            img[..., 2] += 0.5 * target
            img[..., 1] -= 0.3 * (blob + target)
            images[n, i] = np.clip(img * 255.0 + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
    bounds = np.stack([joints.min(axis=(0, 1)), joints.max(axis=(0, 1))]).astype(np.float32)
    meta = {"rate_hz": rate_hz, "positions": positions, "provenance": f"reference.data.synthetic_dataset(seed={seed})"}
    return Dataset(images, joints, bounds, meta)
