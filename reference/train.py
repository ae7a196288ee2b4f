"""Training: full BPTT with teacher forcing, EIPL's losses and augmentation.

The encoders and the image decoder do not depend on the recurrent state, so
`DPLModel.forward` runs them batched over all time steps; only the recurrent
core steps through time. Checkpoints are written atomically and hold the
optimiser state; augmentation noise is drawn from a generator seeded by
(seed, epoch), so a resumed run continues exactly where it stopped.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import math
import os
import re
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F
from tqdm import tqdm

from .augment import (augment, dropped_points, glitched_points, held_reading, mixed_lessons, noisy_joints,
                      shifted_joints, shifted_points, stalled_fingers)
from .config import ModelConfig, TrainConfig
from .data import Dataset, load_dataset, normalize_joints
from .durable import write_atomically
from .model import DPLModel, SequenceOutput, eipl_init, joint_mask
from .rebound import rebound

CHECKPOINT_FORMAT = "hsarnn-checkpoint-1"


class CheckpointError(ValueError):
    """A checkpoint is unreadable or does not fit the run it is resumed into."""


def learning_rate(epoch: int, cfg: TrainConfig) -> float:
    """The rate of an epoch: `cfg.lr`, or from `lr_decay_start` on its cosine decay to `lr * lr_final_factor`."""
    if not cfg.lr_decay_start or epoch < cfg.lr_decay_start:
        return cfg.lr
    progress = min(1.0, (epoch - cfg.lr_decay_start) / cfg.lr_decay_epochs)
    return cfg.lr * (cfg.lr_final_factor + (1.0 - cfg.lr_final_factor) * 0.5 * (1.0 + math.cos(math.pi * progress)))


def feedback_ramp(epoch: int, cfg: TrainConfig) -> float:
    """How far an epoch is into the feedback schedule: 0 before `feedback_start`, then linearly to 1 over
    `feedback_ramp_epochs` (at once without a ramp). The run's feedback and the mixed windows' (mix_feedback) follow it."""
    if epoch < cfg.feedback_start:
        return 0.0
    if not cfg.feedback_ramp_epochs:
        return 1.0
    return min(1.0, (epoch + 1 - cfg.feedback_start) / cfg.feedback_ramp_epochs)


def feedback_share(epoch: int, cfg: TrainConfig) -> float:
    """The share of the model's own prediction in an epoch's joint input: `feedback` along its schedule (feedback_ramp)."""
    return cfg.feedback * feedback_ramp(epoch, cfg)


def point_loss_ramp(epoch: int, ramp_epochs: int) -> float:
    """EIPL's "s" curve (eipl/utils/callback.py, LossScheduler): t - sin(2 pi t) / (2 pi) at t = epoch / (ramp_epochs - 1),
    from 0 to 1 over `ramp_epochs` epochs, then 1. EIPL counts calls (one per batch, training and test) where this
    counts epochs."""
    if epoch >= ramp_epochs:
        return 1.0
    if ramp_epochs == 1:
        return 0.0
    t = epoch / (ramp_epochs - 1)
    return t - math.sin(2.0 * math.pi * t) / (2.0 * math.pi)


def window_starts(steps: int, length: int, gen: torch.Generator) -> list[int]:
    """Starts of the windows of `length` steps one epoch trains on in a sequence of `steps`: one at step 0 (the
    closed loop starts there, from a zero state) and the rest tiling the sequence from a random offset, the last
    moved back to end with the sequence. `length == steps`: the whole sequence, once."""
    if length >= steps:
        return [0]
    offset = int(torch.randint(1, length + 1, (), generator=gen))
    return sorted({0, *(min(start, steps - length) for start in range(offset, steps, length))})


def epoch_batches(shard: torch.Tensor, steps: int, length: int, cfg: TrainConfig,
                  gen: torch.Generator) -> list[list[tuple[int, int]]]:
    """An epoch's batches of (sequence, window start): each sequence's `window_starts`, shuffled when windowed (with
    TrainConfig.aligned_windows one set of starts for every sequence, a batch per start), then
    (TrainConfig.start_windows) its extra windows at step 0 in batches of their own, so that a batch holding one does
    not cut the others' burn-in (a batch's burn-in is its earliest start's), all batches shuffled."""
    if cfg.aligned_windows:  # TrainConfig.aligned_windows: one set of starts, a batch per start
        starts = window_starts(steps, length, gen)
        batches = [[(int(i), start) for i in shard[k:k + cfg.batch_size]]
                   for start in starts for k in range(0, len(shard), cfg.batch_size)]
        batches = [batches[k] for k in torch.randperm(len(batches), generator=gen)]
    else:
        pieces = [(int(i), start) for i in shard for start in window_starts(steps, length, gen)]
        pieces = [pieces[k] for k in torch.randperm(len(pieces), generator=gen)] if cfg.window else pieces
        batches = [pieces[i:i + cfg.batch_size] for i in range(0, len(pieces), cfg.batch_size)]
    if cfg.start_windows > 1:
        starts = [(int(i), 0) for i in shard for _ in range(cfg.start_windows - 1)]
        starts = [starts[k] for k in torch.randperm(len(starts), generator=gen)]
        batches += [starts[i:i + cfg.batch_size] for i in range(0, len(starts), cfg.batch_size)]
        batches = [batches[k] for k in torch.randperm(len(batches), generator=gen)]
    return batches


# of a joint's range in one step: below it on every arm joint the lesson's arm stands at a waypoint (the lessons'
# arm passes its waypoints at under 0.001 and moves at up to 0.07 between them)
REST_CHANGE = 0.002


def resting_steps(joints: torch.Tensor) -> torch.Tensor:
    """(N, T) of lessons' joints (N, T, D) on the [0, 1] scale: the steps at which every arm joint (all but the
    fingers, the last) moved less than REST_CHANGE from the step before (step 0: never)."""
    moved = (joints[:, 1:, :-1] - joints[:, :-1, :-1]).abs().amax(-1)
    return torch.cat([torch.zeros_like(moved[:, :1], dtype=torch.bool), moved < REST_CHANGE], 1)


def window_frames(start: int, warm: int, length: int, cfg: TrainConfig, gen: torch.Generator,
                  resting: torch.Tensor | None = None) -> torch.Tensor:
    """The frame indices of a window: `warm` burn-in steps before `start`, then `length` trained steps; with
    probability cfg.hold one frame among the trained steps (not the last) repeats U(1, cfg.hold_steps) more times,
    the arm standing still, and the window is cut back to its length (the joint loss skips the repeats: core_losses).
    With cfg.hold_at_rest the frame is one of the lesson's `resting` steps (T,) (resting_steps), and a window
    without one has no pause. No draw is made without cfg.hold."""
    frames = torch.arange(start - warm, start + length)
    if cfg.hold and float(torch.rand((), generator=gen)) < cfg.hold:
        candidates = torch.arange(warm, warm + length - 1)
        if cfg.hold_at_rest:
            candidates = candidates[resting[frames[candidates]]]
            if not len(candidates):
                return frames
        at = int(candidates[torch.randint(len(candidates), (), generator=gen)])
        pause = int(torch.randint(1, cfg.hold_steps + 1, (), generator=gen))
        frames = torch.cat([frames[:at + 1], frames[at].repeat(pause), frames[at + 1:]])[:warm + length]
    return frames


def taught_commands(frames: torch.Tensor, warm: int) -> torch.Tensor:
    """(B, length - 1) of windows' (B, warm + length) frame indices: the trained output steps whose next frame is a
    new one. A pause's commands are not taught: the arm stands still there for a reason outside the lesson."""
    return frames[:, warm + 1:] != frames[:, warm:-1]


def labelled_steps(targets: torch.Tensor) -> torch.Tensor:
    """(B, T - 1) of targets (B, T, D): the output steps whose target is a label, not NaN (Dataset.targets)."""
    return ~targets[:, 1:].isnan().any(-1)


# of a joint's range in one step: the fingers commanded at once move 0.4 of theirs, the lessons' arm at most 0.07
ACTION_CHANGE = 0.1


def action_weights(joints: torch.Tensor, weight: float) -> torch.Tensor | None:
    """(B, T - 1, D) joint-loss weights of the targets joints[:, 1:] (B, T, D): `weight` where a joint moves more than
    ACTION_CHANGE from the step before (TrainConfig.action_weight), 1 elsewhere; None when `weight` is 1."""
    if weight == 1.0:
        return None
    moved = (joints[:, 1:] - joints[:, :-1]).abs() > ACTION_CHANGE
    return 1.0 + (weight - 1.0) * moved.to(joints.dtype)


def sequence_losses(model: DPLModel, out: SequenceOutput, images: torch.Tensor, joints: torch.Tensor,
                    commanded: torch.Tensor | None = None, action_weight: float = 1.0) -> dict[str, torch.Tensor]:
    """Output t predicts time t + 1: compare outputs [:-1] with clean targets [1:] (the image only at the output's
    `image_steps`, which never include the last step; the joints only at `commanded` and weighted, as in
    core_losses)."""
    if out.image_steps is None:
        image = F.mse_loss(out.images[:, :-1].float(), images[:, 1:])
    else:
        image = F.mse_loss(out.images.float(), images[:, out.image_steps + 1])
    return {"image_loss": image, **core_losses(model, out.joint_out, out.dec_points, out.enc_points, joints, commanded,
                                               action_weight)}


def core_losses(model: DPLModel, joint_out: torch.Tensor, dec_points: torch.Tensor, enc_points: torch.Tensor,
                joints: torch.Tensor, commanded: torch.Tensor | None = None,
                action_weight: float = 1.0) -> dict[str, torch.Tensor]:
    """The joint loss (MSE, or the ST KL) and the point loss of the core's outputs t against targets t + 1; the
    joint loss only at the output steps where `commanded` (B, T - 1) is true (None: all), the steps of a window's
    pause (TrainConfig.hold) left out, and weighted by action_weights (a mean of weighted terms)."""
    out, target, weight = joint_out[:, :-1], joints[:, 1:], action_weights(joints, action_weight)
    if commanded is not None:
        out, target = out[commanded], target[commanded]
        weight = weight[commanded] if weight is not None else None
    if not len(target):  # a batch with no taught step (all of a relabelled rollout's steps unlabelled) adds nothing
        joint = out.sum() * 0.0
    elif model.softmax_transform is not None:
        joint = model.softmax_transform.loss(out, target, weight)
    elif weight is None:
        joint = F.mse_loss(out.float(), target)
    else:
        joint = (weight * (out.float() - target) ** 2).mean()
    point = F.mse_loss(dec_points[:, :-1].float(), enc_points[:, 1:].float())
    return {"joint_loss": joint, "point_loss": point}


def point_cache(model: DPLModel, images: torch.Tensor, joints: torch.Tensor, cfg: TrainConfig, device: str) -> torch.Tensor:
    """(cache_copies, N, T, 2k): the attention points of augmented copies of every sequence, each copy's
    augmentation drawn from its own seeded generator, so a resumed run encodes the same copies."""
    copies = []
    with torch.no_grad():
        for copy in range(cfg.cache_copies):
            gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 - 1 - copy)
            augmented, _ = augment(images, joints, cfg, gen)
            n, t = augmented.shape[:2]
            frames = augmented.flatten(0, 1)
            points = torch.cat([model.encode_points(chunk.to(device)) for chunk in frames.split(400)])
            copies.append(points.reshape(n, t, -1))
    return torch.stack(copies)


def clipped_step(optimizer: torch.optim.Optimizer, clip: float) -> float:
    """One optimiser step on the gradients already computed, their global norm first scaled down to `clip` when it
    is above (TrainConfig.grad_clip; 0: never); returns the norm before any scaling."""
    params = [p for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
    norm = torch.nn.utils.get_total_norm([p.grad for p in params])
    if clip:  # without a clip the gradients are left untouched, not multiplied by 1
        torch.nn.utils.clip_grads_with_norm_(params, clip, norm)
    optimizer.step()
    return float(norm)


def ignore_points(model: DPLModel, optimizer: torch.optim.Adam, cache: torch.Tensor, points: tuple[int, ...],
                  average: dict[str, torch.Tensor] | None = None) -> torch.Tensor:
    """TrainConfig.ignored_points: the core's input weights from those attention points set to zero, their mean
    contribution over the cached copies folded into the input bias (in the weights' moving average too, where the
    run keeps one), and their Adam moments cleared (a run frozen late has them), so that reading zero they stay
    zero; returns the columns of the core's point input they take. A second call changes nothing (the weights are
    zero), so a resumed run folds nothing twice."""
    columns = torch.tensor([c for p in points for c in (2 * p, 2 * p + 1)], dtype=torch.long)
    if not points:
        return columns
    reader = model.core.points_reader
    names = {id(value): name for name, value in model.state_dict(keep_vars=True).items()}
    pairs = [(reader.weight_ih, reader.bias_ih)]
    if average is not None:
        pairs.append((average[names[id(reader.weight_ih)]], average[names[id(reader.bias_ih)]]))
    with torch.no_grad():
        mean = cache.flatten(0, 2).mean(0).to(reader.weight_ih.dtype)
        for weight, bias in pairs:
            bias += weight[:, columns] @ mean[columns]
            weight[:, columns] = 0.0
        for moment in optimizer.state.get(reader.weight_ih, {}).values():
            if moment.shape == reader.weight_ih.shape:
                moment[:, columns] = 0.0
    return columns


IDLE_SPREAD = 0.1


def idle_points(first_points: torch.Tensor, spread: float = IDLE_SPREAD) -> tuple[int, ...]:
    """`--ignore-points idle`: the attention points that idle, judged on each lesson's first frame (N, k, 2), where
    the arm stands at home in every lesson and only the cups' place differs. A point that follows the stack moves
    about 0.35 between A and E; one that idles on bare table stays within `spread` (the shipped vision's points 2
    and 4, within 0.07; the twentieth sitting). Needs lessons at different places."""
    if first_points.ndim != 3 or first_points.shape[-1] != 2:
        raise ValueError(f"idle_points: expected (lessons, points, 2), got {tuple(first_points.shape)}")
    extent = torch.cdist(first_points.transpose(0, 1), first_points.transpose(0, 1)).amax(dim=(1, 2))
    if float(extent.max()) < spread:
        raise ValueError(f"--ignore-points idle: every attention point stays within {spread} across the "
                         f"{first_points.shape[0]} lessons' first frames; the lessons must place the cups apart")
    return tuple(int(p) for p in (extent < spread).nonzero().flatten())


VISION_PARTS = ("pos_encoder.", "im_encoder.", "decoder_image.")


def borrow_vision(model: DPLModel, artifact_path: str | os.PathLike) -> str:
    """Copies the position encoder, image encoder and image decoder of the artifact into `model`
    (TrainConfig.vision_from) and returns the artifact's SHA-256, the record of where they came from. Their shapes
    and the attention's constants must be the model's."""
    from .artifact import load_artifact

    source = load_artifact(artifact_path).model
    for field in ("k_points", "image_size", "temperature", "heatmap_size", "leaky_slope"):
        if getattr(source.config, field) != getattr(model.config, field):
            raise ValueError(f"TrainConfig.vision_from: {artifact_path}: {field} is {getattr(source.config, field)!r}, "
                             f"the model's {getattr(model.config, field)!r}")
    borrowed = source.state_dict()
    with torch.no_grad():
        for name, tensor in model.state_dict().items():
            if name.startswith(VISION_PARTS):
                tensor.copy_(borrowed[name])
    return hashlib.sha256(Path(artifact_path).read_bytes()).hexdigest()


def start_from(model: DPLModel, artifact_path: str | os.PathLike, joint_bounds: np.ndarray) -> str:
    """Copies every weight of the artifact into `model` (TrainConfig.init_from) and returns the artifact's SHA-256.
    The artifact's model config must be the model's, but for the ST targets' width, which no weight depends on.
    Where the artifact's joint bounds are not the dataset's `joint_bounds`, its weights are re-expressed for the
    dataset's (reference.rebound), so that the fine-tune starts from the same motion in joint units."""
    from .artifact import load_artifact

    source = load_artifact(artifact_path)
    ours, theirs = dataclasses.asdict(model.config), dataclasses.asdict(source.model.config)
    differ = sorted(k for k in ours if ours[k] != theirs.get(k) and k != "st_sigma")
    if differ:
        raise ValueError(f"TrainConfig.init_from: {artifact_path}: its model config differs in {differ}")
    model.load_state_dict(source.model.state_dict())
    rebound(model, source.joint_bounds, joint_bounds)
    return hashlib.sha256(Path(artifact_path).read_bytes()).hexdigest()


def nearest_lessons(joints: torch.Tensor, within: float = 1.5, positions: list[str] | None = None) -> torch.Tensor:
    """(N, N) bool: the lessons each lesson may be mixed with (TrainConfig.mix), those whose mean joint distance from
    it is within `within` times its nearest's. A mix of neighbours stays near a motion the task allows (the hand
    of a joint-space midpoint of the lessons at A and C is 2 to 4 mm from the midpoint of their hands), where a mix
    of the lessons at A and E would stand in for C's own lesson with a hand some 10 mm off it. With `positions`
    (one per lesson, dataset.json's), lessons at one position are not each other's neighbours: a mix is between
    positions, and several lessons at a position give it several neighbours there."""
    distance = (joints[:, None] - joints[None]).abs().mean(dim=(2, 3))
    if positions is not None:
        same = torch.tensor([[a == b for b in positions] for a in positions])
        if same.all(dim=1).any():
            raise ValueError(f"TrainConfig.mix: every lesson is at {positions[0]!r}; a mix needs two positions")
        distance[same] = float("inf")
    distance.fill_diagonal_(float("inf"))
    return distance <= within * distance.min(dim=1, keepdim=True).values


def unsure_points(points: torch.Tensor, neighbours: torch.Tensor, within: float) -> torch.Tensor:
    """(T, 2k) bool: the steps and point coordinates at which some lesson's attention point (of `points` (N, T, 2k))
    lies more than `within` from the mean of its neighbours' (TrainConfig.mix_unsure_points): there the points do not
    move linearly with the stack, and a mix of the lessons' is not what the camera sees between them. Both
    coordinates of a point count as unsure where either is."""
    between = [i for i in range(len(points)) if neighbours[i].sum() >= 2]
    if not between:
        raise ValueError("TrainConfig.mix_unsure_points: no lesson has two neighbours to be compared with "
                         "(reference.train.nearest_lessons); it needs a lesson between two others")
    off = torch.stack([(points[i] - points[neighbours[i]].mean(dim=0)).abs() for i in between]).amax(dim=0)
    far = (off.unflatten(-1, (-1, 2)) > within).any(dim=-1)
    return far.repeat_interleave(2, dim=-1)


def drift_steps(span: torch.Tensor, warm: int, cfg: TrainConfig) -> torch.Tensor:
    """(B, T) bool: the steps of windows of frames `span` (B, T) at which TrainConfig.mix_drift moves the inputs:
    from the lesson's step mix_drift_from on, and after the window's `warm` burn-in steps, which show the core the
    undrifted lesson to hold on to; a burn-in from the lesson's first step shows it the undrifted reach, and drifts
    from mix_drift_from on as the closed loop does."""
    from_start = span[:, :1] == 0
    return (span >= cfg.mix_drift_from) & ((torch.arange(span.shape[1]) >= warm)[None] | from_start)


def hand_mix_grids(table: np.ndarray | None, neighbours: torch.Tensor | None, dataset: Dataset,
                   cfg: TrainConfig) -> torch.Tensor | None:
    """The (N, N, G, T, D) normalised mixes of TrainConfig.mix_space "hand" from their raw-unit table, checked
    against the dataset and the pairs the mix draws (None for a mix of joints)."""
    hand = cfg.mix_space == "hand"  # TrainConfig holds it to a mix
    if table is None:
        if hand:
            raise ValueError("TrainConfig.mix_space hand: train() was given no mix_table (the lessons' mixes where "
                             "the hand is; `hsarnn train` solves them with robot.mixes)")
        return None
    if not hand:
        raise ValueError(f"train: a mix_table was given, but TrainConfig.mix_space is {cfg.mix_space!r}")
    n, steps, d = dataset.shape
    if table.ndim != 5 or table.shape[:2] != (n, n) or table.shape[3:] != (steps, d) or table.shape[2] < 2:
        raise ValueError(f"train: mix_table has shape {table.shape}, expected ({n}, {n}, G >= 2, {steps}, {d})")
    pairs = neighbours.numpy()
    if np.isnan(table[pairs]).any():
        raise ValueError("train: mix_table holds no mix (NaN) for a pair of neighbouring lessons that the mix draws")
    return torch.from_numpy(normalize_joints(table, dataset.joint_bounds).astype(np.float32))


def mixed_window_feedback(feedback: float | torch.Tensor, mixed: torch.Tensor, share: float, dim: int) -> torch.Tensor:
    """(B, D) feedback shares: `share` for every joint of the mixed windows (TrainConfig.mix_feedback), the run's
    `feedback` (a share, or one per joint) for the others."""
    others = torch.as_tensor(feedback, dtype=torch.float32).cpu().expand(len(mixed), dim)
    return torch.where(mixed[:, None], torch.tensor(share), others)


def mix_partners(neighbours: torch.Tensor, sequences: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """One partner per window, drawn uniformly among its lesson's neighbours."""
    picks = []
    for s in sequences.tolist():
        choices = neighbours[s].nonzero().flatten()
        picks.append(choices[int(torch.randint(len(choices), (), generator=gen))])
    return torch.stack(picks)


def weighted_loss(parts: dict[str, torch.Tensor], cfg: TrainConfig, ramp: float) -> torch.Tensor:
    """EIPL's sum: image, joint and point losses by their weights, the point term ramped in."""
    return (cfg.image_loss_weight * parts["image_loss"] + cfg.joint_loss_weight * parts["joint_loss"]
            + cfg.point_loss_weight * ramp * parts["point_loss"])


@dataclass
class RunDir:
    root: Path

    @property
    def checkpoint(self) -> Path:
        return self.root / "checkpoint"

    @property
    def metrics(self) -> Path:
        return self.root / "metrics.jsonl"

    @property
    def loss_curve(self) -> Path:
        return self.root / "loss_curve.png"

    @property
    def best(self) -> Path:
        return self.root / "best.safetensors"

    @property
    def latest(self) -> Path:
        return self.root / "latest.safetensors"


@dataclass(frozen=True)
class ClosedLoopCheck:
    """Every `every` epochs the current weights are written as an artifact and `run(artifact)` judges them in closed
    loop; it returns flat metrics with at least `success` (0..1) and `cups_grasped` (mean per trial). The training
    loop logs them and keeps the best weights by (success, cups grasped) as best.safetensors."""

    every: int
    run: Callable[[Path], dict[str, float]]


def _score(metrics: dict[str, float]) -> tuple[float, float]:
    return (metrics["success"], metrics["cups_grasped"])


# A checkpoint file is this line, the SHA-256 of the payload in hex and a newline, then torch.save's bytes; the
# digest catches a torn or flipped file that torch.load would read without a word. Files without the line
# (written before it existed) are read as plain torch.save files.
_CHECKSUM_LINE = b"hsarnn-checkpoint-sha256\n"


def _save_checkpoint(obj: dict, path: Path) -> None:
    """Writes durably (fsync, rename) and keeps the one before as `checkpoint.prev`, the fallback for a corrupt one."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    payload = buffer.getvalue()

    def write(tmp: Path) -> None:
        tmp.write_bytes(_CHECKSUM_LINE + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)

    if path.exists():
        os.replace(path, _previous(path))
    write_atomically(path, write)


def _previous(path: Path) -> Path:
    return path.with_name(path.name + ".prev")


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Reads a checkpoint file, or RUN_DIR/checkpoint when given a run directory."""
    path = Path(path)
    if path.is_dir():
        path = RunDir(path).checkpoint
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    data = path.read_bytes()
    if data.startswith(_CHECKSUM_LINE):
        digest, _, data = data[len(_CHECKSUM_LINE):].partition(b"\n")
        if hashlib.sha256(data).hexdigest().encode() != digest:
            raise CheckpointError(f"{path}: corrupt checkpoint (its SHA-256 does not match its contents)")
    try:
        ckpt = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as err:
        raise CheckpointError(f"{path}: unreadable checkpoint ({err})") from err
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not an hsarnn checkpoint (format {ckpt.get('format') if isinstance(ckpt, dict) else None!r})")
    return ckpt


def _load_latest_good(path: Path) -> dict:
    """The checkpoint, or with a warning the one before it when the latest is missing or corrupt (a kill between
    keeping the previous and writing the new, a torn disk write)."""
    try:
        return load_checkpoint(path)
    except CheckpointError as err:
        previous = _previous(path)
        if not previous.exists():
            raise
        warnings.warn(f"{err}; resuming from the previous checkpoint {previous}", stacklevel=3)
        return load_checkpoint(previous)


def plot_loss_curve(metrics_path: Path, png_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in metrics_path.read_text().splitlines() if line.strip()]
    if not rows:
        return
    epochs = [r["epoch"] for r in rows]
    checks = [r for r in rows if "closed_loop_success" in r]
    fig, axes = plt.subplots(1, 2 if checks else 1, figsize=(11 if checks else 6, 4), squeeze=False, sharex=True)
    ax = axes[0, 0]
    for key in ("loss", "image_loss", "joint_loss", "point_loss"):
        line, = ax.plot(epochs, [r[key] for r in rows], label=key)
        if f"val_{key}" in rows[-1]:
            ax.plot(epochs, [r.get(f"val_{key}", float("nan")) for r in rows], "--", color=line.get_color(), label=f"val_{key}")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss")
    ax.legend()
    ax.grid(True, alpha=0.3)
    if checks:  # the measure that matters: success in the task, beside the losses
        ax = axes[0, 1]
        at = [r["epoch"] for r in checks]
        for key, label in ((k, k.removeprefix("closed_loop_")) for k in checks[-1] if k.startswith("closed_loop_success")):
            per_position = re.fullmatch(r"success_[\d.]+x_\w+", label) is not None  # thin: the totals lead
            ax.plot(at, [100 * r.get(key, float("nan")) for r in checks], ".:" if per_position else "o-",
                    alpha=0.6 if per_position else 1.0, label=f"{label} (%)")
        ax.set_ylim(-5, 105)
        ax.set_xlabel("epoch")
        ax.set_ylabel("closed-loop success (%)")
        cups = ax.twinx()
        cups.plot(at, [r["closed_loop_cups_grasped"] for r in checks], "s--", color="grey", label="cups grasped (mean)")
        cups.set_ylim(-0.1, 3.1)
        cups.set_ylabel("cups grasped per trial")
        ax.legend(loc="upper left")
        cups.legend(loc="lower right")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    tmp = png_path.with_name(png_path.name + ".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, png_path)


@dataclass
class TrainResult:
    model: DPLModel
    run_dir: RunDir
    epochs_run: int
    seconds_per_epoch: float | None  # None when a resumed run had no epoch left
    frames_per_second: float | None
    final_losses: dict[str, float]


def native_cpu_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX512-BF16 or AMX)."""
    return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())


def bf16_autocast(cfg: TrainConfig, device: str) -> bool:
    """Whether training runs under bf16 autocast: as configured, except on a CPU without native bfloat16, where
    PyTorch emulates it, slower than float32 (measured on a 2-core AVX2 EPYC: the quick preset's HSARNNST epoch
    95 s in bf16, 33 s in fp32)."""
    return cfg.precision == "bf16" and (torch.device(device).type != "cpu" or native_cpu_bf16())


@contextlib.contextmanager
def flush_denormals(enabled: bool):
    """Flushes subnormal floats to zero while training.

    The heatmaps exp(-d^2 / 0.1) and the temperature-1e-4 softmax produce
    subnormals, on which x86 arithmetic is slow: flushing them halves a
    training epoch on 2 CPU cores and changes no value above 1.2e-38.
    """
    torch.set_flush_denormal(enabled)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def _distributed() -> tuple[int, int]:
    """(rank, world size) under torchrun; (0, 1) otherwise."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return 0, 1
    if not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), world


def train(model_config: ModelConfig, data: Dataset | str | os.PathLike, out_dir: str | os.PathLike, cfg: TrainConfig,
          resume: bool = False, device: str = "cpu", progress: bool = True,
          on_epoch_end: Callable[[int, dict[str, float]], None] | None = None,
          closed_loop: ClosedLoopCheck | None = None, validation: Dataset | None = None,
          mix_table: np.ndarray | None = None) -> TrainResult:
    """Trains one model; writes RUN_DIR/{checkpoint, metrics.jsonl, loss_curve.png, run.json}, and with a
    closed-loop check also latest.safetensors and best.safetensors. With `validation` data (EIPL's test split),
    its losses (teacher forced, no augmentation) are logged each epoch as val_*. With TrainConfig.mix_space "hand",
    `mix_table` (N, N, G, T, D), raw joint units, holds the lessons' mixes where the hand is (robot.mixes)."""
    with flush_denormals(cfg.flush_denormals):
        return _train(model_config, data, out_dir, cfg, resume, device, progress, on_epoch_end, closed_loop, validation,
                      mix_table)


def _train(model_config: ModelConfig, data: Dataset | str | os.PathLike, out_dir: str | os.PathLike, cfg: TrainConfig,
           resume: bool, device: str, progress: bool,
           on_epoch_end: Callable[[int, dict[str, float]], None] | None,
           closed_loop: ClosedLoopCheck | None, validation: Dataset | None,
           mix_table: np.ndarray | None) -> TrainResult:
    dataset = data if isinstance(data, Dataset) else load_dataset(data)
    n, steps, d = dataset.shape
    fed = joint_mask(cfg.feedback_joints or None, d, "TrainConfig.feedback_joints: joint")  # () feeds back all
    shift_mask = joint_mask(cfg.joint_shift_joints or None, d, "TrainConfig.joint_shift_joints: joint")  # (): all
    if any(i >= model_config.k_points for i in cfg.ignored_points):
        raise ValueError(f"TrainConfig.ignored_points: {cfg.ignored_points} names a point past the model's "
                         f"{model_config.k_points}")
    for name, part in (("dataset", dataset), ("validation data", validation)):
        if part is None:
            continue
        if part.shape[2] != model_config.joint_dim:
            raise ValueError(f"model has joint_dim {model_config.joint_dim} but the {name} has {part.shape[2]} joints")
        if part.image_size != model_config.image_size:
            raise ValueError(f"model expects {model_config.image_size} images but the {name} has {part.image_size}")
    rank, world = _distributed()
    if world > 1 and device == "cuda":
        device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
        torch.cuda.set_device(device)
    run = RunDir(Path(out_dir))
    run.root.mkdir(parents=True, exist_ok=True)

    torch.manual_seed(cfg.seed)
    model = DPLModel(model_config)
    if cfg.finger_st_sigma:
        if model.softmax_transform is None:
            raise ValueError(f"TrainConfig.finger_st_sigma: {model_config.name} has no Softmax Transformation")
        widths = torch.full((model_config.joint_dim,), model_config.st_sigma)
        widths[-1] = cfg.finger_st_sigma
        model.softmax_transform.widen(widths)
    if cfg.init == "eipl":
        eipl_init(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr, eps=cfg.adam_eps)
    start_epoch = 0
    best: dict | None = None  # the closed-loop metrics of best.safetensors
    vision_sha256 = None  # of the artifact the vision was borrowed from, when it was
    init_sha256 = None  # of the artifact the weights started from, when they did
    average = None  # the weights' moving average (TrainConfig.ema), when kept
    if resume and (run.checkpoint.exists() or _previous(run.checkpoint).exists()):
        ckpt = _load_latest_good(run.checkpoint)
        if ckpt["model_config"] != dataclasses.asdict(model_config):
            raise CheckpointError(f"{run.checkpoint}: model config differs from the one requested; refusing to resume")
        # a field added to TrainConfig after the checkpoint was written counts as its default there
        defaults = dataclasses.asdict(TrainConfig())
        free = ("epochs", "checkpoint_every")  # neither changes what the epochs so far computed
        saved = {k: ckpt["train_config"].get(k, defaults[k]) for k in defaults if k not in free}
        wanted = {k: v for k, v in dataclasses.asdict(cfg).items() if k not in free}
        # freezing, a decay or feedback that starts at or after the checkpoint's epoch (or never) left the run so
        # far the same, so it may be switched on, off or moved there
        for start, off, keys in (("freeze_vision_after", "freeze_vision_after", ("freeze_vision_after", "cache_copies")),
                                 ("lr_decay_start", "lr_decay_start", ("lr_decay_start", "lr_decay_epochs", "lr_final_factor")),
                                 ("feedback_start", "feedback", ("feedback_start", "feedback", "feedback_ramp_epochs", "feedback_joints"))):
            if all(c[off] == 0 or c[start] >= ckpt["epoch"] for c in (saved, wanted)):
                for key in keys:
                    saved[key] = wanted[key]
        if saved != wanted:
            diff = sorted(k for k in wanted if saved.get(k) != wanted[k])
            raise CheckpointError(f"{run.checkpoint}: training config differs in {diff}; refusing to resume")
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        start_epoch = ckpt["epoch"]
        best = ckpt.get("best")
        vision_sha256 = ckpt.get("vision_sha256")
        init_sha256 = ckpt.get("init_sha256")
        average = ckpt.get("ema")
    else:
        if cfg.init_from:
            init_sha256 = start_from(model, cfg.init_from, dataset.joint_bounds)
        if cfg.vision_from:
            vision_sha256 = borrow_vision(model, cfg.vision_from)
    if rank == 0:
        (run.root / "run.json").write_text(json.dumps({"model": dataclasses.asdict(model_config), "train": dataclasses.asdict(cfg),
                                                      "data": dataset.meta, "shape": [n, steps, d],
                                                      **({"vision_sha256": vision_sha256} if vision_sha256 else {}),
                                                      **({"init_sha256": init_sha256} if init_sha256 else {})},
                                                     indent=2) + "\n")
        _truncate_metrics(run.metrics, start_epoch)

    memory_format = torch.channels_last if cfg.channels_last else torch.contiguous_format
    model.to(device=device, memory_format=memory_format)
    use_bf16 = bf16_autocast(cfg, device)
    if cfg.precision == "bf16" and not use_bf16:
        warnings.warn("TrainConfig.precision bf16: this CPU has no native bfloat16 (AVX512-BF16 or AMX), on which "
                      "autocast is slower than float32; this run computes in float32", stacklevel=2)
    averaged = []  # (average, live weight) pairs, on the weights' device, so an update copies nothing across
    if cfg.ema:
        live = model.state_dict()  # views of the parameters and buffers, which the optimiser updates in place
        average = {k: v.detach().clone() for k, v in live.items()} if average is None \
            else {k: v.to(live[k].device) for k, v in average.items()}
        averaged = [(average[k], v) for k, v in live.items() if v.is_floating_point()]
    images_all = dataset.image_tensor()  # a channels-last view of the uint8 (N, T, H, W, 3) array
    if not cfg.channels_last:
        images_all = images_all.contiguous()
    joints_all = dataset.joint_tensor()
    # relabelled rollouts (Dataset.targets) learn their lesson's next joints from their own inputs; the augmentations
    # that rewrite targets from the inputs would overwrite those labels
    targets_all = dataset.target_tensor() if dataset.targets is not None else None
    if targets_all is not None and (cfg.finger_stall or cfg.mix):
        raise ValueError("TrainConfig.finger_stall, mix: they derive targets from the inputs; this dataset has its own "
                         "targets (targets.npy)")
    held = held_reading(joints_all)
    resting = resting_steps(joints_all) if cfg.hold_at_rest else None
    train_model: torch.nn.Module = model
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        train_model = DistributedDataParallel(model)
    device_type = torch.device(device).type

    def save(epoch: int) -> None:
        if rank != 0:
            return
        _save_checkpoint({"format": CHECKPOINT_FORMAT, "epoch": epoch, "model_config": dataclasses.asdict(model_config),
                      "train_config": dataclasses.asdict(cfg), "joint_bounds": dataset.joint_bounds.tolist(),
                      "model": model.state_dict(), "optimizer": optimizer.state_dict(), "best": best,
                      "vision_sha256": vision_sha256, "init_sha256": init_sha256, "ema": average}, run.checkpoint)
        plot_loss_curve(run.metrics, run.loss_curve)

    if cfg.mix and n < 2:
        raise ValueError(f"TrainConfig.mix: the dataset holds {n} sequence; a mix needs two lessons or more")
    if (cfg.freeze_vision_after or cfg.vision_from) and world > 1:
        raise ValueError("TrainConfig.freeze_vision_after, vision_from: not supported with several processes")
    cache = None  # the frozen encoder's points (point_cache), made when freezing starts
    neighbours = nearest_lessons(joints_all, positions=dataset.meta.get("positions")) if cfg.mix else None
    grids = hand_mix_grids(mix_table, neighbours, dataset, cfg)
    bar = tqdm(range(start_epoch, cfg.epochs), initial=start_epoch, total=cfg.epochs, desc=model_config.name,
               disable=not progress or rank != 0, unit="epoch", dynamic_ncols=True)
    losses: dict[str, float] = {}
    seconds = []
    for epoch in bar:
        tic = time.perf_counter()
        gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + epoch)
        order = torch.randperm(n, generator=gen)
        shard = order[rank * (n // world):(rank + 1) * (n // world)] if world > 1 else order
        ramp = point_loss_ramp(epoch, cfg.point_loss_ramp_epochs)
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(epoch, cfg)
        share = feedback_share(epoch, cfg)
        feedback = (share * fed).to(device) if cfg.feedback_joints else share
        sums = {"image_loss": 0.0, "joint_loss": 0.0, "point_loss": 0.0, "loss": 0.0}
        length = min(cfg.window, steps) if cfg.window else steps
        batches = epoch_batches(shard, steps, length, cfg, gen)
        frozen = bool(cfg.vision_from) or 0 < cfg.freeze_vision_after <= epoch
        if frozen and cache is None:
            cache = point_cache(model, images_all, joints_all, cfg, device)
            ignored = ignore_points(model, optimizer, cache, cfg.ignored_points, average).to(device)
            unsure = unsure_points(cache.mean(dim=0), neighbours, cfg.mix_unsure_points) \
                if cfg.mix_unsure_points else None
        frames, grad_norm = 0, 0.0
        for batch in batches:
            warm = min(min(start for _, start in batch), cfg.burn_in)
            sequences = torch.tensor([i for i, _ in batch])
            span = torch.stack([window_frames(start, warm, length, cfg, gen, None if resting is None else resting[i])
                                for i, start in batch])
            commanded = taught_commands(span, warm) if cfg.hold else None
            window_targets = None
            if targets_all is not None:  # a relabelled rollout's steps without a label (NaN) are not taught
                window_targets = targets_all[sequences[:, None], span]
                labelled = labelled_steps(window_targets[:, warm:])
                commanded = labelled if commanded is None else commanded & labelled
            commanded = commanded.to(device) if commanded is not None else None
            if frozen:
                copy = int(torch.randint(cfg.cache_copies, (), generator=gen))
                points, joints = cache[copy][sequences[:, None], span], joints_all[sequences[:, None], span]
                window_feedback, offset = feedback, 0.0
                if cfg.mix:
                    partners = mix_partners(neighbours, sequences, gen)
                    grid = None if grids is None else grids[sequences[:, None], partners[:, None], :, span]
                    points, joints, mixed, offset = mixed_lessons(points, joints, cache[copy][partners[:, None], span],
                                                                  joints_all[partners[:, None], span], cfg.mix, gen,
                                                                  cfg.mix_joint_spread, cfg.mix_beyond, grid,
                                                                  None if unsure is None else unsure[span],
                                                                  cfg.mix_drift,
                                                                  drift_steps(span, warm, cfg) if cfg.mix_drift else None,
                                                                  cfg.mix_unsure_rule)
                    if cfg.mix_feedback is not None:
                        window_feedback = mixed_window_feedback(feedback, mixed, cfg.mix_feedback * feedback_ramp(epoch, cfg),
                                                                 d).to(device)
                points = shifted_points(points, cfg, gen)
                x_joints, joints = stalled_fingers(joints, held, cfg, gen)
                x_joints = x_joints + offset
                if window_targets is not None:
                    joints = window_targets
                x_joints = shifted_joints(noisy_joints(x_joints, cfg, gen), shift_mask, cfg, gen).to(device)
                x_points = dropped_points(glitched_points(points, cfg, gen), cfg, gen).to(device)
                x_points = x_points.index_fill(-1, ignored, 0.0) if len(ignored) else x_points
                points, joints = points.to(device), joints[:, warm:].to(device)
                state = None
                if warm:
                    with torch.no_grad():
                        state = model.run_core(x_points[:, :warm], x_joints[:, :warm], heads=False)[2]
                joint_out, dec_points, _ = model.run_core(x_points[:, warm:], x_joints[:, warm:], state, window_feedback)
                parts = {"image_loss": torch.zeros(()),
                         **core_losses(model, joint_out, dec_points, points[:, warm:], joints, commanded,
                                       cfg.action_weight)}
            else:
                images, joints = images_all[sequences[:, None], span], joints_all[sequences[:, None], span]
                x_joints, joints = stalled_fingers(joints, held, cfg, gen)
                if window_targets is not None:
                    joints = window_targets
                x_images, x_joints = augment(images, x_joints, cfg, gen)
                x_images, x_joints = x_images.to(device), shifted_joints(x_joints, shift_mask, cfg, gen).to(device)
                images, joints = images[:, warm:].to(device), joints[:, warm:].to(device)
                image_steps = None
                if cfg.image_loss_share < 1.0:  # the steps whose next image enters the loss, drawn afresh per batch
                    count = max(1, round(cfg.image_loss_share * (length - 1)))
                    image_steps = torch.randperm(length - 1, generator=gen)[:count].sort().values.to(device)
                with torch.autocast(device_type, dtype=torch.bfloat16, enabled=use_bf16):
                    state = None
                    if warm:
                        with torch.no_grad():
                            state = model.warm_state(x_images[:, :warm], x_joints[:, :warm])
                    out = train_model(x_images[:, warm:], x_joints[:, warm:], state=state, image_steps=image_steps,
                                      feedback=feedback)
                parts = sequence_losses(model, out, images, joints, commanded, cfg.action_weight)
            frames += len(batch) * length
            loss = weighted_loss(parts, cfg, ramp)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = max(grad_norm, clipped_step(optimizer, cfg.grad_clip))
            with torch.no_grad():
                for mean, value in averaged:
                    mean.lerp_(value, 1.0 - cfg.ema)
            for key, value in parts.items():
                sums[key] += value.item() / len(batches)
            sums["loss"] += loss.item() / len(batches)
        if validation is not None:
            sums.update(_validation_losses(model, validation, cfg, ramp, device))
        if world > 1:  # log the mean over all ranks' shards
            totals = torch.tensor(list(sums.values()), dtype=torch.float64)
            dist.all_reduce(totals)
            sums = dict(zip(sums, (totals / world).tolist()))
        elapsed = time.perf_counter() - tic
        seconds.append(elapsed)
        losses = sums
        frames *= world
        evaluated = {}
        if closed_loop is not None and rank == 0 and ((epoch + 1) % closed_loop.every == 0 or epoch + 1 == cfg.epochs):
            evaluated = _check_closed_loop(closed_loop, model, dataset.joint_bounds, run, average)
            if best is None or _score(evaluated) > _score(best):
                best = {**evaluated, "epoch": epoch + 1}
                os.replace(run.latest, run.best)
        if rank == 0:
            with run.metrics.open("a") as fh:
                fh.write(json.dumps({"epoch": epoch + 1, **sums, "grad_norm_max": grad_norm, "point_weight": ramp,
                                     "feedback": share, "lr": optimizer.param_groups[0]["lr"],
                                     "vision_frozen": frozen, "seconds": elapsed,
                                     "frames_per_second": frames / elapsed,
                                     **{f"closed_loop_{k}": v for k, v in evaluated.items()}}) + "\n")
        bar.set_postfix(loss=f"{sums['loss']:.4g}", joint=f"{sums['joint_loss']:.3g}", img=f"{sums['image_loss']:.3g}",
                        pt=f"{sums['point_loss']:.3g}", fps=f"{frames / elapsed:.0f}")
        if on_epoch_end is not None:
            on_epoch_end(epoch + 1, sums)
        if (epoch + 1) % cfg.checkpoint_every == 0 or epoch + 1 == cfg.epochs:
            save(epoch + 1)
    bar.close()
    if world > 1:
        dist.destroy_process_group()
    mean_seconds = float(np.mean(seconds)) if seconds else None
    if average is not None:  # what leaves the run is the average
        model.load_state_dict(average)
    return TrainResult(model.cpu(), run, len(seconds), mean_seconds, n * steps / mean_seconds if seconds else None, losses)


def _validation_losses(model: DPLModel, validation: Dataset, cfg: TrainConfig, ramp: float, device: str) -> dict[str, float]:
    """Teacher-forced losses on held-out sequences, clean inputs, the training loss's weights."""
    images, joints = validation.image_tensor().to(device), validation.joint_tensor().to(device)
    with torch.no_grad(), torch.autocast(torch.device(device).type, dtype=torch.bfloat16, enabled=bf16_autocast(cfg, device)):
        out = model(images, joints)
    with torch.no_grad():
        targets, labelled = joints, None
        if validation.targets is not None:
            targets = validation.target_tensor().to(device)
            labelled = labelled_steps(targets)
        parts = sequence_losses(model, out, images, targets, labelled)
    return {"val_loss": weighted_loss(parts, cfg, ramp).item(), **{f"val_{k}": v.item() for k, v in parts.items()}}


def _check_closed_loop(check: ClosedLoopCheck, model: DPLModel, joint_bounds: np.ndarray, run: RunDir,
                       average: dict[str, torch.Tensor] | None = None) -> dict[str, float]:
    """The current weights (or their moving average) as latest.safetensors (float32, whatever the training device),
    judged by the check."""
    from .artifact import save_artifact

    if average is not None:
        model = DPLModel(model.config)
        model.load_state_dict(average)
    save_artifact(model, joint_bounds, run.latest)
    metrics = check.run(run.latest)
    missing = {"success", "cups_grasped"} - set(metrics)
    if missing:
        raise ValueError(f"closed-loop check returned {sorted(metrics)}, without {sorted(missing)}")
    return {k: float(v) for k, v in metrics.items()}


def _truncate_metrics(path: Path, last_epoch: int) -> None:
    """Drops metric rows past the checkpoint, written by a run that crashed before its next checkpoint."""
    if not path.exists():
        return
    def kept(line: str) -> bool:
        try:
            return json.loads(line)["epoch"] <= last_epoch
        except json.JSONDecodeError:  # the torn last line of a killed run
            return False

    rows = [line for line in path.read_text().splitlines() if line.strip() and kept(line)]
    write_atomically(path, lambda tmp: tmp.write_text("".join(row + "\n" for row in rows)))
