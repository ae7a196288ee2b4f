"""The scripted teacher: slow, smooth demonstrations of the whole task, as a
person with a joystick would give them (about 40 s at 10 Hz).

For each cup in turn, when its turn comes, it reads where the cups are from
the simulator, plans hand keyframes (above the stack, down around the top cup,
close, straight up, carry, lower, open, rise), turns them into joint keyframes
by IK, and times the moves between stops by the arm's joint speed and
acceleration limits (`Teacher.timed`), with pauses where the gripper acts.
Run at 10k Hz for the same 400 steps, it does the task k times faster.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .ik import DOWN, ArmIK
from .servo import ServoConfig, speed_limits
from .task import Outcome, StackingTask

# hand pointing down 35 cm above (0.35, 0) (IK, rounded; robot/tests checks it), gripper open
HOME = np.array([-0.0021, -0.6433, 0.0019, -2.6177, 0.0012, 1.9744, -0.7865, 0.04])
OPEN = 0.04
TEACHING_RATE_HZ = 10.0  # the rate of the demonstrations; a teacher run at k times this rate is k times faster
# the turns of the first, second and third carry, in units of TeacherConfig.wrist_turn: the second and third, the
# carries a model mixes up, turn the farthest apart
WRIST_PATTERN = (0.0, 1.0, -1.0)
MAX_WRIST_TURN = 1.0  # rad: the lessons were measured at 0.5 (every position, 1x and 3x); beyond 1, untried


@dataclass(frozen=True)
class TeacherConfig:
    steps: int = 400
    rate_hz: float = 10.0
    clearance: float = 0.03  # between a carried cup's mouth and the cups below it
    grasp_depth: float = 0.015  # hand frame this far below the top cup's top
    squeeze: float = 0.004  # the closed command is this far inside the cup wall
    gripper_seconds: float = 0.5  # pause after the fingers have moved, before the arm does
    settle_seconds: float = 0.3  # pause at a grasp or place pose, so the arm arrives before the gripper moves
    # each grasp aims off the cup's axis along the fingers (world X) by U(-aim_error, aim_error) m, as a person's
    # would: the far finger then stalls on the wall wider than the closed command, and the lesson shows the lift and
    # the release from such a grasp, which a model that replays its lesson meets whenever the cups stand elsewhere
    aim_error: float = 0.0
    # plans every grasp and place as if the stack stood at the taught position, wherever it stands: the hand replays
    # the taught plan, as a model blind to millimetres does, and the lesson shows the stalls that replay meets
    blind: bool = False
    # each cup's share of the time is scaled by U(1 - tempo, 1 + tempo) (one draw per cup; the shares are then
    # rescaled to the same total): the phases of a lesson do not keep time, so a model taught several such lessons
    # must read from the scene, not from the clock, which cup comes next
    tempo: float = 0.0
    # the hand turns about the vertical by WRIST_PATTERN * wrist_turn rad for the first, second and third cup (the cups
    # are round, so any turn grasps): the arm's pose then tells which carry it is in, for longer than a model's
    # memory lasts, where otherwise the second and third carries differ by 12 mm of stack height
    wrist_turn: float = 0.0
    # the fingers are commanded to their new opening at once, as a gripper's button does, and move at the hand's speed
    # (5 mm per step at 1x), the moves' timing unchanged; otherwise they follow the move's minimum-jerk time law, whose
    # first step (0.13 mm at 1x, 0.011 of the range) is about one ST target width: starting barely differs from staying
    gripper_step: bool = False
    # the hand rises this far (m) while the fingers close on a cup, instead of standing still: a model whose hand
    # still sinks a millimetre after the fingers take the cup wedges it into the one nested below (the eighth
    # sitting's press); taught to rise there, its error is about a rising target. At most half the grasp depth, so that
    # the fingers stay on the wall whenever they take it
    close_lift: float = 0.0

    def __post_init__(self):
        if not 0.0 <= self.tempo < 1.0:
            raise ValueError(f"TeacherConfig.tempo: {self.tempo} is outside [0, 1)")
        if not abs(self.wrist_turn) <= MAX_WRIST_TURN:
            raise ValueError(f"TeacherConfig.wrist_turn: {self.wrist_turn} rad is outside [-{MAX_WRIST_TURN}, {MAX_WRIST_TURN}]")
        if not 0.0 <= self.close_lift <= self.grasp_depth / 2:
            raise ValueError(f"TeacherConfig.close_lift: {self.close_lift} m is outside [0, grasp_depth / 2 = "
                             f"{self.grasp_depth / 2}]")


@dataclass(frozen=True)
class Keyframe:
    position: np.ndarray  # hand frame target
    gripper: float
    hold: float = 0.0  # seconds to stay after arriving
    via: bool = False  # passed through without stopping (a point on a straight line)
    yaw: float = 0.0  # hand turned about the vertical from pointing down with the fingers along X (rad)


def turned(yaw: float) -> np.ndarray:
    """The hand's rotation pointing down, turned by `yaw` rad about the world's vertical."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ DOWN


def _straight(start: np.ndarray, end: np.ndarray, gripper: float, hold: float = 0.0, stop: bool = True,
              step: float = 0.015) -> list[Keyframe]:
    """Keyframes every `step` metres from start (excluded) to end, so the joint-space path stays near the line;
    the arm passes through them, and stops at `end` (for `hold` seconds) or, without `stop`, goes on."""
    count = max(int(np.ceil(np.linalg.norm(end - start) / step)), 1)
    return [Keyframe(start + (end - start) * k / count, gripper, hold if k == count else 0.0, via=k < count or not stop)
            for k in range(1, count + 1)]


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
    def __init__(self, config: TeacherConfig = TeacherConfig(), servo: ServoConfig = ServoConfig()):
        self.config = config
        self.ik = ArmIK()
        self.speed, self.acceleration = speed_limits(servo), np.array(servo.acceleration_limit)

    def cup_keyframes(self, task: StackingTask, goal: np.ndarray, mouth: np.ndarray, aim: float = 0.0,
                      yaw: float = 0.0) -> list[Keyframe]:
        """Take the cup whose mouth is at `mouth`, the hand `aim` m off its axis along the fingers and turned `yaw`
        rad about the vertical, and set it down with its mouth at `goal`."""
        cfg, cup = self.config, task.layout.cup
        grasp = mouth + aim * turned(yaw)[:, 1] + [0.0, 0.0, cup.height - cfg.grasp_depth]  # column 1: the fingers' line
        closed = cup.radius_at(cup.height - cfg.grasp_depth) - cfg.squeeze
        above = grasp + [0.0, 0.0, 0.06]
        taken = grasp + [0.0, 0.0, cfg.close_lift]  # where the hand is once the fingers have closed
        place = goal + [0.0, 0.0, cup.height - cfg.grasp_depth + 0.003]
        # carried with its mouth above every cup still standing, nested or placed
        carry_height = max(grasp[2], place[2]) + cup.height + cfg.clearance
        lifted, over_goal = np.r_[grasp[:2], carry_height], np.r_[place[:2], carry_height]
        # the arm stops where the gripper acts and at the corners of the carry (a corner taken at speed needs
        # more acceleration than stopping there), and passes through the approach's start
        frames = [Keyframe(above, OPEN, via=True), *_straight(above, grasp, OPEN, hold=cfg.settle_seconds),
                  Keyframe(taken, closed, hold=cfg.gripper_seconds),
                  # straight up first: a nested cup moved sideways drags the ones inside it along
                  *_straight(taken, lifted, closed), *_straight(lifted, over_goal, closed),
                  *_straight(over_goal, place, closed, hold=cfg.settle_seconds),
                  Keyframe(place, OPEN, hold=cfg.gripper_seconds), *_straight(place, over_goal, OPEN)]
        return [dataclasses.replace(frame, yaw=yaw) for frame in frames]  # the whole carry keeps the hand's turn

    def run(self, task: StackingTask, position: str, image_noise: float = 0.0,
            rng: np.random.Generator | None = None) -> Demonstration:
        """The whole task in closed loop with the simulator, one command every 1/rate_hz s.

        Each cup's moves are planned when its turn comes, from where the cups are then (a nudged cup is
        still found), within an equal share of the time (unequal with `tempo`); the rest returns the arm home.
        """
        cfg = self.config
        shift = min((task.cup_pose(i)[0] for i in range(task.cups)), key=lambda p: p[2]) - task.layout.start(position)
        moved = np.r_[shift[:2], 0.0]
        seen = np.zeros(3) if cfg.blind else moved  # where the teacher believes the stack moved
        unseen = moved - seen
        goals = [g + seen for g in task.layout.pyramid(position)]
        home_steps = cfg.steps // 20  # 2 s at the teaching rate: the way home is one short move
        shares = self.shares((cfg.steps - home_steps) // task.cups, task.cups, rng)
        images, joints, commands = [], [], []
        last = task.servo.measured()
        placed: list[int] = []
        for level in range(task.cups + 1):
            if level < task.cups:
                remaining = [i for i in range(task.cups) if i not in placed]
                cup = max(remaining, key=lambda i: task.cup_pose(i)[0][2])  # the top of the stack
                aim = (rng or np.random.default_rng()).uniform(-cfg.aim_error, cfg.aim_error) if cfg.aim_error else 0.0
                yaw = cfg.wrist_turn * WRIST_PATTERN[level % len(WRIST_PATTERN)]
                frames = self.cup_keyframes(task, goals[level], task.cup_pose(cup)[0] - unseen, aim, yaw)
                steps = shares[level]
                placed.append(cup)
            else:
                frames, steps = [], cfg.steps - len(commands)
            for command in self.timed(last, frames, steps):
                image, measured = task.observe(image_noise, rng)
                images.append(image)
                joints.append(measured)
                commands.append(command)
                task.command(command, 1.0 / cfg.rate_hz)
                task.advance(1.0 / cfg.rate_hz)
                last = command
        return Demonstration(position, np.array(images), np.array(joints), np.array(commands), task.outcome())

    def shares(self, per_cup: int, cups: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """Steps given to each cup, `per_cup * cups` in all: equal, or with `tempo` each scaled by a draw from `rng`."""
        if not self.config.tempo:
            return np.full(cups, per_cup)
        scale = (rng or np.random.default_rng()).uniform(1 - self.config.tempo, 1 + self.config.tempo, cups)
        return np.diff(np.round(np.r_[0.0, np.cumsum(scale)] / scale.sum() * per_cup * cups).astype(int))

    def timed(self, start: np.ndarray, frames: list[Keyframe], steps: int) -> np.ndarray:
        """`steps` joint commands from `start` through the keyframes (then home when there are none).

        The arm stops only at keyframes that are not via points: each move between two stops follows a smooth
        joint path through its via points with one minimum-jerk time law. Every move lasts the same multiple of
        the shortest time in which the arm could make it within its joint speed and acceleration limits, so
        that no move is rushed more than another; with the pauses (seconds at the teaching rate, shorter in
        proportion when the teacher runs faster) the whole fills `steps`."""
        cfg = self.config
        joints, seed = [start], start[:7]
        for frame in frames:
            seed = self.ik.solve(frame.position, turned(frame.yaw), seed=seed)
            joints.append(np.r_[seed, frame.gripper])
        if not frames:
            joints.append(HOME)
            frames = [Keyframe(np.zeros(3), HOME[7])]
        paths, holds, path = [], [], [joints[0]]
        for frame, q in zip(frames, joints[1:]):
            path.append(q)
            if not frame.via:
                paths.append(np.array(path))
                holds.append(frame.hold * TEACHING_RATE_HZ / cfg.rate_hz)
                path = [q]
        fastest = np.array([self.fastest(p) for p in paths])
        holds = np.array(holds)
        headroom = (steps / cfg.rate_hz - holds.sum()) / fastest.sum()  # < 1: the arm cannot keep this pace
        moving = fastest * headroom
        ends = np.cumsum(moving + holds)
        out = np.empty((steps, 8))
        for k in range(steps):
            time = (k + 1) / cfg.rate_hz  # the command reached at the end of this step
            seg = min(int(np.searchsorted(ends, time - 1e-9)), len(paths) - 1)
            s = minimum_jerk(np.clip((time - (ends[seg] - moving[seg] - holds[seg])) / moving[seg], 0.0, 1.0))
            out[k] = _along(paths[seg], s)
            if cfg.gripper_step:
                out[k, 7] = paths[seg][-1, 7]
        return out

    def fastest(self, path: np.ndarray) -> float:
        """Shortest duration (s) of a minimum-jerk move along `path` within the joint speed and acceleration
        limits of the arm, from the move sampled at unit duration (speed scales as 1/T, acceleration as 1/T^2),
        and at least the time the fingers take at their speed."""
        t = np.linspace(0.0, 1.0, 401)
        q = np.array([_along(path, s) for s in minimum_jerk(t)])
        velocity = np.gradient(q, t, axis=0)
        acceleration = np.gradient(velocity, t, axis=0)
        needed = np.maximum(np.abs(velocity[:, :7]).max(axis=0) / self.speed[:7],
                            np.sqrt(np.abs(acceleration[:, :7]).max(axis=0) / self.acceleration[:7]))
        # the hand moves its fingers at a constant speed to the commanded opening, whatever the time law
        gripper = np.abs(path[-1, 7] - path[0, 7]) / self.speed[7]
        return max(float(needed.max()), gripper, 1e-3)


def _along(path: np.ndarray, s: float) -> np.ndarray:
    """The point a share s in [0, 1] of the way along a joint-space path through the rows of `path`: a cubic
    Hermite curve (Catmull-Rom tangents) over the max-norm arc length, so velocity is continuous at via points."""
    pieces = np.abs(np.diff(path[:, :7], axis=0)).max(axis=1)
    if len(pieces) == 1 or pieces.sum() == 0:
        return path[0] + s * (path[-1] - path[0])
    knots = np.r_[0.0, np.cumsum(pieces)] / pieces.sum()
    i = min(int(np.searchsorted(knots, s, side="right")) - 1, len(pieces) - 1)
    width = knots[i + 1] - knots[i]
    tangents = np.gradient(path, knots, axis=0, edge_order=1)  # d path / d s at each knot
    u = (s - knots[i]) / width
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    return h00 * path[i] + h10 * width * tangents[i] + h01 * path[i + 1] + h11 * width * tangents[i + 1]
