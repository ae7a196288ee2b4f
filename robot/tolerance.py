"""`hsarnn tolerance`: which hand errors at a grasp the task forgives, measured with the scripted teacher alone.

The teacher of a set of lessons (its settings read back from their dataset.json) does the whole task at one
position and speed, with every grasp after the first moved `dy` m along world Y (across the stack's line, where
a model's hand drifts between its lessons) and the hand, while the fingers close, moved `close_z` m up (the
lessons' close lift) or down (a model's hand that sinks after closing). Each run is judged by the simulator's
rule (robot.task), with the cups that came up with a held one. It tells how precise a policy's grasps must be,
so that a model's measured hand error reads as a cause of its failures or not.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .servo import ServoConfig
from .task import StackingTask
from .teacher import HOME, OPEN, TEACHING_RATE_HZ, Teacher, TeacherConfig


@dataclass(frozen=True)
class ToleranceConfig:
    position: str = "D"
    speed: float = 1.0
    dy: tuple[float, ...] = (0.0, 0.006, 0.010, 0.014)  # m along world Y, every grasp after the first
    close_z: tuple[float, ...] = (0.007, 0.0, -0.002, -0.004)  # m up while the fingers close
    seed: int = 0
    jitter: float = 0.003  # the cups' placement perturbation, as the evaluation's trials (m)


class OffsetTeacher(Teacher):
    """The teacher with every grasp after the first moved `dy` along world Y and its hand moved `close_z` up while
    the fingers close (instead of the config's close_lift)."""

    def __init__(self, config: TeacherConfig, dy: float, close_z: float, servo: ServoConfig = ServoConfig()):
        super().__init__(config, servo)
        self.dy, self.close_z, self._cup = dy, close_z, 0

    def run(self, task, position, image_noise=0.0, rng=None):
        self._cup = 0
        return super().run(task, position, image_noise, rng)

    def cup_keyframes(self, task, goal, mouth, aim=0.0, yaw=0.0):
        cup, self._cup = self._cup, self._cup + 1
        if cup == 0:
            return super().cup_keyframes(task, goal, mouth, aim, yaw)
        frames = super().cup_keyframes(task, goal, mouth + [0.0, self.dy, 0.0], aim, yaw)
        close = next(k for k, frame in enumerate(frames) if frame.gripper < OPEN)  # the fingers' close on the cup
        lift = np.array([0.0, 0.0, self.close_z - self.config.close_lift])
        frames[close] = dataclasses.replace(frames[close], position=frames[close].position + lift)
        return frames


def lessons_teacher(lessons: str | Path) -> TeacherConfig:
    """The TeacherConfig that collected a dataset (its dataset.json, robot.collect's keys; its lessons' length)."""
    path = Path(lessons) / "dataset.json"
    meta = json.loads(path.read_text())
    keys = {"aim_error": "aim_error_m", "blind": "blind_teacher", "tempo": "tempo", "wrist_turn": "wrist_turn_rad",
            "gripper_step": "gripper_step", "settle_seconds": "settle_s", "gripper_seconds": "gripper_pause_s",
            "close_lift": "close_lift_m"}
    missing = [key for key in keys.values() if key not in meta]
    if missing:
        raise ValueError(f"{path}: no {', '.join(missing)}; not a dataset of robot.collect's scripted teacher")
    steps = np.load(Path(lessons) / "joints.npy", mmap_mode="r").shape[1]
    return TeacherConfig(steps=steps, **{field: meta[key] for field, key in keys.items()})


def measure(teacher: TeacherConfig, config: ToleranceConfig = ToleranceConfig(), progress: bool = True) -> list[dict]:
    """One run per (dy, close_z): its outcome, the cups it took and the cups that came up with a held one."""
    teacher = dataclasses.replace(teacher, rate_hz=TEACHING_RATE_HZ * config.speed)
    task, rows = StackingTask(), []
    jobs = [(dy, z) for dy in config.dy for z in config.close_z]
    try:
        for dy, close_z in tqdm(jobs, desc="tolerance", unit="run", disable=not progress):
            rng = np.random.default_rng([config.seed, ord(config.position)])
            task.reset(config.position, HOME, config.jitter, rng)
            demo = OffsetTeacher(teacher, dy, close_z).run(task, config.position, 0.0, rng)
            rows.append({"dy_m": dy, "close_z_m": close_z, "success": demo.outcome.success,
                         "reason": demo.outcome.reason, "cups_grasped": len(task.grasped),
                         "carried": [f"cup{a} with cup{b}" for a, b in sorted(task.carried)]})
    finally:
        task.close()
    return rows


def table(rows: list[dict], config: ToleranceConfig) -> str:
    """Markdown: one row per dy, one column per close_z; each cell the outcome (stacked, or what failed) and, in
    brackets, how many cups came up with a held one."""
    heads = [f"{z * 1000:+.0f} mm" for z in config.close_z]
    lines = [f"Teacher at {config.position}, {config.speed:g}x, seed {config.seed}: grasps 2 and 3 moved dy along Y; "
             f"the hand's move while the fingers close in the columns (+: up)", "",
             "| dy | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads)]
    for dy in config.dy:
        cells = []
        for z in config.close_z:
            row = next(r for r in rows if r["dy_m"] == dy and r["close_z_m"] == z)
            outcome = "stacked" if row["success"] else row["reason"]
            cells.append(f"{outcome} ({len(row['carried'])})" if row["carried"] else outcome)
        lines.append(f"| {dy * 1000:.0f} mm | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write(rows: list[dict], teacher: TeacherConfig, config: ToleranceConfig, out: str | Path) -> Path:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tolerance.json").write_text(json.dumps({"config": dataclasses.asdict(config),
                                                    "teacher": dataclasses.asdict(teacher), "runs": rows}, indent=1))
    (out / "table.md").write_text(table(rows, config))
    return out / "table.md"
