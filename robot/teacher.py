"""The scripted teacher: slow, smooth demonstrations of the whole task, as a
person with a joystick would give them (about 40 s at 10 Hz).

It reads the cups' true positions from the simulator, plans hand keyframes
(above the stack, down around the top cup, close, lift, carry, lower, open,
rise) for the three cups in turn, turns them into joint keyframes by IK, and
joins those with minimum-jerk segments whose durations follow the distance
moved, with pauses where the gripper opens or closes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ik import ArmIK
from .task import StackingTask

HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8, 0.04])
OPEN = 0.04


@dataclass(frozen=True)
class TeacherConfig:
    steps: int = 400
    rate_hz: float = 10.0
    clearance: float = 0.03  # between a carried cup's mouth and the cups below it
    grasp_depth: float = 0.015  # hand frame this far below the top cup's top
    squeeze: float = 0.004  # the closed command is this far inside the cup wall
    gripper_seconds: float = 1.0
    settle_seconds: float = 0.6  # pause at a grasp or place pose, so the arm arrives before the gripper moves


@dataclass(frozen=True)
class Keyframe:
    position: np.ndarray  # hand frame target
    gripper: float
    hold: float = 0.0  # seconds to stay after arriving


def _straight(start: np.ndarray, end: np.ndarray, gripper: float, step: float = 0.015) -> list[Keyframe]:
    """Keyframes every `step` metres from start (excluded) to end, so the joint-space path stays near the line."""
    count = max(int(np.ceil(np.linalg.norm(end - start) / step)), 1)
    return [Keyframe(start + (end - start) * k / count, gripper) for k in range(1, count + 1)]


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    return s**3 * (10 - 15 * s + 6 * s**2)


class Teacher:
    def __init__(self, config: TeacherConfig = TeacherConfig()):
        self.config = config
        self.ik = ArmIK()

    def keyframes(self, task: StackingTask, position: str) -> list[Keyframe]:
        cfg, cup = self.config, task.layout.cup
        stack = sorted((task.cup_pose(i)[0] for i in range(task.cups)), key=lambda p: -p[2])  # top cup first
        start = stack[-1]
        targets = task.layout.pyramid(position)
        shift = start - task.layout.start(position)  # the stack's perturbation moves the pyramid with it
        frames = []
        for level, (mouth, goal) in enumerate(zip(stack, targets)):
            goal = goal + [shift[0], shift[1], 0.0]
            grasp = mouth + [0.0, 0.0, cup.height - cfg.grasp_depth]
            closed = cup.radius_at(cup.height - cfg.grasp_depth) - cfg.squeeze
            above = grasp + [0.0, 0.0, 0.06]
            place = goal + [0.0, 0.0, cup.height - cfg.grasp_depth + 0.003]
            # carried with its mouth above every cup still standing, nested or placed
            carry_height = grasp[2] + cup.height + cfg.clearance
            lifted, over_goal = np.r_[grasp[:2], carry_height], np.r_[place[:2], carry_height]
            frames += [Keyframe(above, OPEN), *_straight(above, grasp, OPEN),
                       Keyframe(grasp, OPEN, hold=cfg.settle_seconds),  # arrive before closing
                       Keyframe(grasp, closed, hold=cfg.gripper_seconds),
                       # straight up first: a nested cup moved sideways drags the ones inside it along
                       *_straight(grasp, lifted, closed), Keyframe(over_goal, closed), *_straight(over_goal, place, closed),
                       Keyframe(place, closed, hold=cfg.settle_seconds),
                       Keyframe(place, OPEN, hold=cfg.gripper_seconds), *_straight(place, over_goal, OPEN)]
        return frames

    def demonstrate(self, task: StackingTask, position: str) -> np.ndarray:
        """Joint commands (steps, 8) for the task as it stands now."""
        cfg = self.config
        frames = self.keyframes(task, position)
        joints = [task.servo.measured()]
        seed = joints[0][:7]
        for frame in frames:
            seed = self.ik.solve(frame.position, seed=seed)
            joints.append(np.r_[seed, frame.gripper])
        joints.append(HOME)
        joints = np.array(joints)
        holds = np.array([0.0] + [f.hold for f in frames] + [0.0])
        # segment durations: the largest joint move at 0.25 rad per unit, a floor, and the pauses
        moves = np.abs(np.diff(joints[:, :7], axis=0)).max(axis=1)
        weights = np.maximum(moves / 0.25, 0.05) + holds[1:]
        seconds = cfg.steps / cfg.rate_hz
        durations = weights / weights.sum() * seconds
        t = np.arange(cfg.steps) / cfg.rate_hz
        ends = np.cumsum(durations)
        out = np.empty((cfg.steps, 8))
        for k, time in enumerate(t):
            seg = min(int(np.searchsorted(ends, time, side="right")), len(durations) - 1)
            begin = ends[seg] - durations[seg]
            moving = max(durations[seg] - holds[seg + 1], 1e-9)
            s = minimum_jerk(np.clip((time - begin) / moving, 0.0, 1.0))
            out[k] = joints[seg] + s * (joints[seg + 1] - joints[seg])
        return out
