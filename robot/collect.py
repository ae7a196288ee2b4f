"""`hsarnn collect`: slow scripted demonstrations in the simulator, written as
an EIPL-layout dataset (reference.data). Only successful demonstrations are
kept; a failed one is retried with the next seed, up to a limit."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .scene import TAUGHT
from .servo import ServoConfig
from .task import StackingTask
from .teacher import HOME, Demonstration, Teacher, TeacherConfig

BOUNDS_MARGIN = 0.1  # joint bounds widen the demonstrated range by this share of it on each side


@dataclass(frozen=True)
class CollectConfig:
    positions: tuple[str, ...] = TAUGHT
    per_position: int = 1
    seed: int = 0
    jitter: float = 0.0  # cup placement perturbation (m); 0 for the nominal demonstration
    image_noise: float = 0.0
    attempts: int = 5


def collect(config: CollectConfig = CollectConfig(), teacher: TeacherConfig = TeacherConfig(),
            progress: bool = True, servo: ServoConfig = ServoConfig()) -> tuple[list[Demonstration], list[int]]:
    """Successful demonstrations, in position order, and the seed each came from."""
    task, guide = StackingTask(servo=servo), Teacher(teacher, servo)
    demos, seeds = [], []
    jobs = [(p, k) for p in config.positions for k in range(config.per_position)]
    try:
        for position, k in tqdm(jobs, desc="collect", unit="demo", disable=not progress):
            for attempt in range(config.attempts):
                seed = config.seed + 1000 * attempt + k
                rng = np.random.default_rng([seed, ord(position)])
                task.reset(position, HOME, config.jitter, rng)
                demo = guide.run(task, position, config.image_noise, rng)
                # a lesson that lifted a nested cup with the held one teaches the wedge, even where it stacked
                if demo.outcome.success and not task.carried:
                    demos.append(demo)
                    seeds.append(seed)
                    break
            else:
                last = demo.outcome.reason if not demo.outcome.success else f"carried {sorted(task.carried)}"
                raise RuntimeError(f"the teacher failed {config.attempts} times at position {position} (last: {last})")
    finally:
        task.close()
    return demos, seeds


def to_dataset(demos: list[Demonstration], seeds: list[int], config: CollectConfig, teacher: TeacherConfig,
               servo: ServoConfig = ServoConfig()):
    from reference.data import Dataset

    from .scene import arm_joint_names

    joints = np.stack([d.joints for d in demos]).astype(np.float32)
    low, high = joints.min(axis=(0, 1)), joints.max(axis=(0, 1))
    span = np.maximum(high - low, 1e-3)
    bounds = np.stack([low - BOUNDS_MARGIN * span, high + BOUNDS_MARGIN * span]).astype(np.float32)
    meta = {"rate_hz": teacher.rate_hz, "positions": [d.position for d in demos], "seeds": seeds,
            "joint_names": list(arm_joint_names()), "jitter_m": config.jitter, "aim_error_m": teacher.aim_error,
            "blind_teacher": teacher.blind, "tempo": teacher.tempo, "wrist_turn_rad": teacher.wrist_turn,
            "gripper_step": teacher.gripper_step, "settle_s": teacher.settle_seconds,
            "gripper_pause_s": teacher.gripper_seconds, "close_lift_m": teacher.close_lift,
            "image_noise": config.image_noise,
            "servo": servo.to_dict(),  # the arm the demonstrations were recorded on (robot.servo)
            "provenance": f"robot.collect (scripted teacher in MuJoCo), seed {config.seed}"}
    return Dataset(np.stack([d.images for d in demos]), joints, bounds, meta)


def write_gif(demo: Demonstration, path: str | Path, every: int = 4, scale: int = 3) -> Path:
    """Camera frames of one demonstration with the time step written on each."""
    from PIL import Image, ImageDraw

    frames = []
    for t in range(0, len(demo.images), every):
        frame = Image.fromarray(demo.images[t]).resize((64 * scale, 64 * scale), Image.NEAREST)
        ImageDraw.Draw(frame).text((4, 2), f"{demo.position} t={t}", fill=(255, 255, 255))
        frames.append(frame)
    path = Path(path)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=every * 100, loop=0)
    return path
