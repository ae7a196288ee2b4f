"""The Sport Stacking task: the scene, the servos, the grasp rule and the
success rule behind one small interface (reset, observe, command, advance).

Grasping uses an attachment rule, not friction alone: when the gripper,
commanded to close (its command narrower than its opening and at least 1 mm
narrower than fully open), has closed to within 3 mm of a cup's wall with the
hand frame inside that cup's top band and on its axis (within 12 mm), the cup
is welded to the hand; it is let go when the fingers open 4 mm beyond the
wall. Without the command's condition (until 2026-12-16) an open hand took a
cup whenever its offset put the wall within 3 mm of a finger: after a
release, while the fingers were still opening and the hand rose off the axis,
the rule took the cup back (at 3x, where the fingers open in 6 control
periods instead of 2, 59 of 106 attachments of the shipped models were
such). "The wall" is the one the fingers meet: with the hand off the axis by d along the fingers' line, the
far finger touches the wall at radius + d and the fingers stall there (the
nested cup cannot slide to centre itself), so the rule measures the opening
against radius + d. Measured against the radius alone, an offset above 3 mm
along the fingers could never grasp, and an open-loop replay of a
demonstration failed in 4 of 15 trials at the evaluation's 3 mm cup jitter. Why: a two-finger grip on
a light tapered cup held by soft contacts slips in MuJoCo unless the contact
model is tuned far from its defaults, and the task is about where the arm
goes, not about friction. The rule cannot grasp a cup the fingers are not
around, so a model that misses still fails.

A cup not held that rises 2 cm above where it stood when the held one was taken, and stays upright (tilted
by less than 30 degrees), is recorded in `carried`: the nested cup below, wedged in the held one when the hand
went on down after taking it (1 mm is enough). `sunk` is how far each cup went below where it settled at reset
before the first lift (until a cup rises 5 mm above it): a hand that comes down on the stack on its way to the
top cup pushes the cups into each other, and they can wedge before any cup is held. (Not "before the first
grasp": a hand that dips past the top cup's wall takes and drops it within a period.) Both are records for the
evaluation, not rules: the trial goes on and is judged as before.

Success (judged from the cup poses, once the gripper has let go): two cups
stand on the table (mouth below 5 mm, tilt below 10 degrees) with their centres
6.5 to 11 cm apart, and the third stands upright on them (mouth at least 8 cm
up, its centre within 2.5 cm of the middle of the two).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import CAMERA, CUP_COLOURS, Layout, build_model, mujoco, reset
from .servo import ARM, Servo, ServoConfig

GRASP_MARGIN = 0.003
RELEASE_MARGIN = 0.004
AXIS_TOLERANCE = 0.012
CLOSING = 0.001  # a gripper command this close to fully open is an open hand's (a finger pressed out reads wider)
# m: a cup not held that rises this far above where it stood when the held cup was taken went up with it (the
# nested cup below, wedged in the held one when the hand pressed down after taking it; a lift jostles it by 3 to 8 mm)
CARRIED_RISE = 0.02
CARRIED_UPRIGHT = np.cos(np.radians(30))  # and it stays upright (tilted by less than 30 degrees)
FIRST_LIFT = 0.005  # m: a cup this far above its settled height ends the record of how far the stack sank


@dataclass
class Outcome:
    success: bool
    reason: str


class StackingTask:
    def __init__(self, layout: Layout = Layout(), servo: ServoConfig = ServoConfig(), image_size: int = 64):
        self.layout = layout
        self.model = build_model(layout, servo)
        self.data = mujoco.MjData(self.model)
        self.servo_config = servo
        self.servo = Servo(self.model, self.data, servo)
        self.renderer = mujoco.Renderer(self.model, image_size, image_size)
        self.cups = len(CUP_COLOURS)
        self.welds = [self.model.equality(f"grasp{i}").id for i in range(self.cups)]
        self.hand = self.model.body("hand").id
        self.tcp = self.model.body("tcp").id
        self.finger = self.model.joint("finger_joint1").qposadr[0]
        self.held: int | None = None
        self.carried: set[tuple[int, int]] = set()  # (cup, held cup): a cup that went up with the held one
        self._rest = np.zeros(self.cups)  # every cup's mouth height when the held cup was taken
        self.sunk = np.zeros(self.cups)  # metres each cup went below its settled height before the first lift
        # every cup's mouth height once the stack settled at reset; None while settling and after the first lift
        self._settled: np.ndarray | None = None

    def close(self) -> None:
        self.renderer.close()

    def reset(self, position: str, arm_q: np.ndarray, jitter: float = 0.0, rng: np.random.Generator | None = None,
              offset: np.ndarray | None = None) -> None:
        self.stack_offset = reset(self.model, self.data, position, arm_q, self.layout, jitter, rng, offset)
        self.data.eq_active[self.welds] = 0
        self.held = None
        self.grasped: set[int] = set()  # every cup attached since reset: how far a failed trial got
        self.carried = set()
        self.sunk = np.zeros(self.cups)
        self._settled = None
        self.servo.reset()
        self.advance(0.3)  # let the stack settle with the arm held still
        self._settled = self._mouth_heights()

    @property
    def time(self) -> float:
        return float(self.data.time)

    def cup_pose(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Mouth centre (3,) and axis (3,) of cup i."""
        body = self.data.body(f"cup{i}")
        return body.xpos.copy(), body.xmat.reshape(3, 3)[:, 2].copy()

    def _mouth_heights(self) -> np.ndarray:
        return np.array([self.cup_pose(i)[0][2] for i in range(self.cups)])

    def observe(self, noise: float = 0.0, rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Camera image (64, 64, 3) uint8 and measured joints (8,)."""
        self.renderer.update_scene(self.data, camera=CAMERA)
        image = self.renderer.render()
        if noise:
            image = np.clip(image + (rng or np.random.default_rng()).normal(0, noise * 255, image.shape), 0, 255).astype(np.uint8)
        return image.copy(), self.servo.measured()

    def command(self, joints: np.ndarray, period: float) -> None:
        """The joint command of one control period: the servos reach it at the period's end."""
        self.servo.command(joints, period)

    def advance(self, seconds: float) -> None:
        for _ in range(int(round(seconds / self.model.opt.timestep))):
            self.servo.physics_step()
            self._grasp_rule()
        if self._settled is not None:
            heights = self._mouth_heights()
            if (heights - self._settled).max() > FIRST_LIFT:
                self._settled = None
            else:
                self.sunk = np.maximum(self.sunk, self._settled - heights)
        if self.held is None:
            return
        for i in set(range(self.cups)) - {self.held}:
            mouth, axis = self.cup_pose(i)
            # upright: a cup knocked over raises its mouth's centre too, by up to its radius
            if mouth[2] - self._rest[i] > CARRIED_RISE and axis[2] > CARRIED_UPRIGHT:
                self.carried.add((i, self.held))

    def play(self, commands: np.ndarray, period: float) -> np.ndarray:
        """Sends the commands open loop, one every `period` seconds; the measured joints just before each."""
        measured = np.empty_like(commands)
        for k, command in enumerate(commands):
            measured[k] = self.servo.measured()
            self.command(command, period)
            self.advance(period)
        return measured

    def _grasp_rule(self) -> None:
        opening = self.data.qpos[self.finger]
        tcp = self.data.xpos[self.tcp]
        fingers = self.data.xmat[self.hand].reshape(3, 3)[:, 1]  # the line the fingers move along
        if self.held is not None:
            mouth, axis = self.cup_pose(self.held)
            if opening > self._wall_distance(mouth, axis, tcp, fingers) + RELEASE_MARGIN:
                self.data.eq_active[self.welds[self.held]] = 0
                self.held = None
            return
        command = self.servo.target[ARM]
        if not (command < opening and command < self.servo.upper[ARM] - CLOSING):  # held open, or opening
            return
        for i in range(self.cups):
            if self._within_grasp(i):
                self._attach(i)
                return

    def _within_grasp(self, i: int) -> bool:
        """Where the fingers are, cup i could be taken: the hand frame inside its top band, on its axis, and the
        fingers within GRASP_MARGIN of its wall (the rule's geometry; whether they close is the command's part)."""
        opening = self.data.qpos[self.finger]
        tcp = self.data.xpos[self.tcp]
        fingers = self.data.xmat[self.hand].reshape(3, 3)[:, 1]
        mouth, axis = self.cup_pose(i)
        height = float(np.dot(tcp - mouth, axis))
        off_axis = np.linalg.norm((tcp - mouth) - height * axis)
        in_band = self.layout.cup.height - 0.035 < height < self.layout.cup.height
        return bool(in_band and off_axis < AXIS_TOLERANCE and opening < self._wall_distance(mouth, axis, tcp, fingers) + GRASP_MARGIN)

    def _wall_distance(self, mouth: np.ndarray, axis: np.ndarray, tcp: np.ndarray, fingers: np.ndarray) -> float:
        """How far from the hand's centre the fingers meet the cup's wall: its radius at the hand's height plus
        the hand's offset from the cup's axis along the fingers' line."""
        relative = tcp - mouth
        height = float(np.dot(relative, axis))
        radial = relative - height * axis
        return self.layout.cup.radius_at(float(np.clip(height, 0.0, self.layout.cup.height))) + abs(float(np.dot(radial, fingers)))

    def _attach(self, i: int) -> None:
        """Weld cup i to the hand where it is now (relative pose of the cup in the hand's frame)."""
        hand_pos, hand_quat = self.data.xpos[self.hand], self.data.xquat[self.hand]
        cup = self.data.body(f"cup{i}")
        inverse = np.zeros(4)
        mujoco.mju_negQuat(inverse, hand_quat)
        rel_pos, rel_quat = np.zeros(3), np.zeros(4)
        mujoco.mju_rotVecQuat(rel_pos, cup.xpos - hand_pos, inverse)
        mujoco.mju_mulQuat(rel_quat, inverse, cup.xquat)
        eq = self.welds[i]
        self.model.eq_data[eq, 0:3] = 0.0  # anchor at the cup's origin
        self.model.eq_data[eq, 3:6] = rel_pos
        self.model.eq_data[eq, 6:10] = rel_quat
        self.model.eq_data[eq, 10] = 1.0  # torque scale
        self.data.eq_active[eq] = 1
        self.held = i
        self.grasped.add(i)
        self._rest = self._mouth_heights()

    def outcome(self) -> Outcome:
        if self.held is not None:
            return Outcome(False, f"cup{self.held} is still in the gripper")
        poses = [self.cup_pose(i) for i in range(self.cups)]
        upright = [axis[2] > np.cos(np.radians(10)) for _, axis in poses]
        on_table = [i for i, (mouth, _) in enumerate(poses) if mouth[2] < 0.005 and upright[i]]
        if len(on_table) != 2:
            return Outcome(False, f"{len(on_table)} cups stand on the table, not 2")
        (a, _), (b, _) = poses[on_table[0]], poses[on_table[1]]
        gap = np.linalg.norm(a[:2] - b[:2])
        if not 0.065 <= gap <= 0.11:
            return Outcome(False, f"the bottom cups are {gap * 100:.1f} cm apart")
        (top_index,) = set(range(self.cups)) - set(on_table)
        top, _ = poses[top_index]
        middle = (a + b) / 2
        if not upright[top_index] or top[2] < 0.08 or np.linalg.norm(top[:2] - middle[:2]) > 0.025:
            return Outcome(False, f"cup{top_index} is not on top of the two (mouth at {np.round(top, 3)})")
        return Outcome(True, "stacked")
