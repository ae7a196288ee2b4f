"""The scripted teacher: slow, smooth demonstrations of the whole task, as a
person with a joystick would give them (about 40 s at 10 Hz).

For each cup in turn, when its turn comes, it reads where the cups are from
the simulator, plans hand keyframes (above the stack, down around the top cup,
close, straight up, carry, lower, open, rise), turns them into joint keyframes
by IK, and joins those with minimum-jerk segments whose durations follow the
largest joint move, with pauses before and while the gripper moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ik import ArmIK
from .task import Outcome, StackingTask

# hand pointing down 35 cm above (0.35, 0) (IK, rounded; robot/tests checks it), gripper open
HOME = np.array([-0.0021, -0.6433, 0.0019, -2.6177, 0.0012, 1.9744, -0.7865, 0.04])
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


@dataclass
class Demonstration:
    position: str
    images: np.ndarray  # (T, H, W, 3) uint8, what the camera saw before each command
    joints: np.ndarray  # (T, 8) measured joints at the same instants
    commands: np.ndarray  # (T, 8) the joint command sent after each observation
    outcome: Outcome


class Teacher:
    def __init__(self, config: TeacherConfig = TeacherConfig()):
        self.config = config
        self.ik = ArmIK()

    def cup_keyframes(self, task: StackingTask, goal: np.ndarray, mouth: np.ndarray) -> list[Keyframe]:
        """Take the cup whose mouth is at `mouth` and set it down with its mouth at `goal`."""
        cfg, cup = self.config, task.layout.cup
        grasp = mouth + [0.0, 0.0, cup.height - cfg.grasp_depth]
        closed = cup.radius_at(cup.height - cfg.grasp_depth) - cfg.squeeze
        above = grasp + [0.0, 0.0, 0.06]
        place = goal + [0.0, 0.0, cup.height - cfg.grasp_depth + 0.003]
        # carried with its mouth above every cup still standing, nested or placed
        carry_height = max(grasp[2], place[2]) + cup.height + cfg.clearance
        lifted, over_goal = np.r_[grasp[:2], carry_height], np.r_[place[:2], carry_height]
        return [Keyframe(above, OPEN), *_straight(above, grasp, OPEN),
                Keyframe(grasp, OPEN, hold=cfg.settle_seconds),  # arrive before closing
                Keyframe(grasp, closed, hold=cfg.gripper_seconds),
                # straight up first: a nested cup moved sideways drags the ones inside it along
                *_straight(grasp, lifted, closed), Keyframe(over_goal, closed), *_straight(over_goal, place, closed),
                Keyframe(place, closed, hold=cfg.settle_seconds),
                Keyframe(place, OPEN, hold=cfg.gripper_seconds), *_straight(place, over_goal, OPEN)]

    def run(self, task: StackingTask, position: str, image_noise: float = 0.0,
            rng: np.random.Generator | None = None) -> Demonstration:
        """The whole task in closed loop with the simulator, one command every 1/rate_hz s.

        Each cup's moves are planned when its turn comes, from where the cups are then (a nudged cup is
        still found), within an equal share of the time; the rest of the time returns the arm home.
        """
        cfg = self.config
        shift = min((task.cup_pose(i)[0] for i in range(task.cups)), key=lambda p: p[2]) - task.layout.start(position)
        goals = [g + [shift[0], shift[1], 0.0] for g in task.layout.pyramid(position)]
        home_steps = int(4.0 * cfg.rate_hz)
        per_cup = (cfg.steps - home_steps) // task.cups
        images, joints, commands = [], [], []
        last = task.servo.measured()
        placed: list[int] = []
        for level in range(task.cups + 1):
            if level < task.cups:
                remaining = [i for i in range(task.cups) if i not in placed]
                cup = max(remaining, key=lambda i: task.cup_pose(i)[0][2])  # the top of the stack
                frames, steps = self.cup_keyframes(task, goals[level], task.cup_pose(cup)[0]), per_cup
                placed.append(cup)
            else:
                frames, steps = [], cfg.steps - len(commands)
            for command in self.timed(last, frames, steps):
                image, measured = task.observe(image_noise, rng)
                images.append(image)
                joints.append(measured)
                commands.append(command)
                task.command(command)
                task.advance(1.0 / cfg.rate_hz)
                last = command
        return Demonstration(position, np.array(images), np.array(joints), np.array(commands), task.outcome())

    def timed(self, start: np.ndarray, frames: list[Keyframe], steps: int) -> np.ndarray:
        """`steps` joint commands from `start` through the keyframes (then home when there are none):
        minimum-jerk segments, each lasting in proportion to its largest joint move, plus its pause."""
        cfg = self.config
        joints, seed = [start], start[:7]
        for frame in frames:
            seed = self.ik.solve(frame.position, seed=seed)
            joints.append(np.r_[seed, frame.gripper])
        if not frames:
            joints.append(HOME)
        joints = np.array(joints)
        holds = np.array([f.hold for f in frames] or [0.0])
        moves = np.abs(np.diff(joints[:, :7], axis=0)).max(axis=1)
        weights = np.maximum(moves / 0.25, 0.05) + holds
        durations = weights / weights.sum() * steps / cfg.rate_hz
        ends = np.cumsum(durations)
        out = np.empty((steps, 8))
        for k in range(steps):
            time = (k + 1) / cfg.rate_hz  # the command reached at the end of this step
            seg = min(int(np.searchsorted(ends, time - 1e-9)), len(durations) - 1)
            moving = max(durations[seg] - holds[seg], 1e-9)
            s = minimum_jerk(np.clip((time - (ends[seg] - durations[seg])) / moving, 0.0, 1.0))
            out[k] = joints[seg] + s * (joints[seg + 1] - joints[seg])
        return out
