"""The Sport Stacking scene in MuJoCo: the project's arm (robot/urdf) on a
table, three cups that start nested at one of five start positions, and one
fixed camera rendering 64x64 RGB offscreen.

Cups are modelled as they are: upside-down truncated cones (a top disc and
twelve thin wall panels), so a nested stack rests wall on wall and the top cup
of a pyramid rests on the two below by real contacts. The start positions A..E
lie on a line along Y: A, C, E 10 cm apart (taught), B and D halfway (untaught).
"""

from __future__ import annotations

import math
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from .servo import ServoConfig, add_servos, mujoco
from .urdf import ARM_URDF, read_joints

POSITIONS = {"A": -0.10, "B": -0.05, "C": 0.0, "D": 0.05, "E": 0.10}  # Y of the start, m
TAUGHT = ("A", "C", "E")
CAMERA = "front"


@dataclass(frozen=True)
class Cup:
    """A sport-stacking cup, mouth down: wide at the table, narrow on top."""

    height: float = 0.095
    mouth_radius: float = 0.0395
    top_radius: float = 0.0275
    wall: float = 0.0015
    mass: float = 0.03
    panels: int = 12

    @property
    def taper(self) -> float:
        """Wall angle from the vertical."""
        return math.atan((self.mouth_radius - self.top_radius) / self.height)

    @property
    def panel_half_width(self) -> float:
        # panels overlap at their edges when seen from the axis, so the wall has no gaps
        return 1.1 * math.pi * self.radius_at(self.height / 2) / self.panels

    @property
    def nest_step(self) -> float:
        """Height by which a nested cup sits above the one below: its wall rests on the lower cup's top rim."""
        return self.wall / math.tan(self.taper) + 0.0005

    def radius_at(self, z: float) -> float:
        """Outer radius at height z above the cup's mouth."""
        return self.mouth_radius - z * math.tan(self.taper)


@dataclass(frozen=True)
class Layout:
    start_x: float = 0.50  # the line of start positions, m in front of the arm's base
    place_dx: float = -0.12  # the pyramid is built this far closer to the robot than the start
    bottom_gap: float = 0.004  # between the two bottom cups' mouths
    cup: Cup = field(default_factory=Cup)

    def start(self, position: str) -> np.ndarray:
        if position not in POSITIONS:
            raise ValueError(f"position {position!r}: not one of {', '.join(POSITIONS)}")
        return np.array([self.start_x, POSITIONS[position], 0.0])

    def pyramid(self, position: str) -> list[np.ndarray]:
        """Mouth centres of the two bottom cups and of the top cup, for the start `position`."""
        base = self.start(position) + np.array([self.place_dx, 0.0, 0.0])
        half = self.cup.mouth_radius + self.bottom_gap / 2
        left, right = base + [0.0, -half, 0.0], base + [0.0, half, 0.0]
        # the top cup's mouth rim (wider than the gap between the tops) rests on the two tops
        top = base + [0.0, 0.0, self.cup.height]
        return [left, right, top]


def _cup_body(spec: mujoco.MjSpec, name: str, cup: Cup, rgba) -> None:
    body = spec.worldbody.add_body(name=name)
    body.add_freejoint(name=f"{name}_free")
    panel_mass = cup.mass * 0.8 / cup.panels
    top = body.add_geom(name=f"{name}_top", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                        size=[cup.top_radius, cup.wall, 0], pos=[0, 0, cup.height - cup.wall], rgba=rgba)
    top.mass = cup.mass * 0.2
    top.contype, top.conaffinity = TOP, WALL | TOP
    top.friction = [CUP_FRICTION, 0.005, 0.0001]
    mid = cup.radius_at(cup.height / 2) - cup.wall / 2
    slant = cup.height / math.cos(cup.taper)
    width = cup.panel_half_width
    for k in range(cup.panels):
        angle = 2 * math.pi * k / cup.panels
        # panel k: a thin box, its normal radial, tilted in at the top by the taper
        quat = np.zeros(4)
        mujoco.mju_euler2Quat(quat, [angle, -cup.taper, 0.0], "zyx")  # yaw about z, then tilt about the new y
        geom = body.add_geom(name=f"{name}_wall{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                             size=[cup.wall / 2, width, slant / 2],
                             pos=[mid * math.cos(angle), mid * math.sin(angle), cup.height / 2], quat=quat, rgba=rgba)
        geom.mass = panel_mass
        geom.contype, geom.conaffinity = WALL, TOP
        geom.friction = [CUP_FRICTION, 0.005, 0.0001]


SCENE_XML = """
<mujoco model="sport_stacking">
  <option timestep="0.002" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <visual>
    <global offwidth="64" offheight="64"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <default>
    <geom friction="1.0 0.01 0.001" solref="0.004 1" condim="4"/>
  </default>
  <worldbody>
    <light pos="0.4 0 1.5" dir="0 0 -1" castshadow="false" diffuse="0.8 0.8 0.8"/>
    <light pos="1.2 0.6 1.0" dir="-1 -0.5 -0.6" castshadow="false" diffuse="0.4 0.4 0.4"/>
    <geom name="table" type="box" size="0.7 0.6 0.02" pos="0.35 0 -0.02" rgba="0.55 0.45 0.35 1"/>
    <geom name="floor" type="plane" size="2 2 0.1" pos="0 0 -0.75" rgba="0.3 0.3 0.3 1"/>
    <camera name="front" pos="0.95 0 0.62" xyaxes="0 1 0 -0.72 0 0.69" fovy="50"/>
  </worldbody>
</mujoco>
"""

EMPTY_PREFIX = "Attaching a spec with an empty prefix"
CUP_FRICTION = 0.35  # smooth plastic
# Collision groups: walls of two cups never touch (nested walls would jam in soft contacts); a wall meets
# another cup's top (nesting, the pyramid's top cup on the two below), and everything meets the table and arm.
SOLID, WALL, TOP = 1, 2, 4

CUP_COLOURS = [(0.85, 0.15, 0.1, 1), (0.1, 0.35, 0.85, 1), (0.1, 0.7, 0.2, 1)]


@contextmanager
def _names_kept():
    """Joint and body names stay the URDF's (an empty attach prefix). MuJoCo warns that such a model may not
    save as XML, which it never is here: that warning is dropped, from its log file too; others reach Python."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None if EMPTY_PREFIX in message else warnings.warn(message))
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=EMPTY_PREFIX)
            yield
    finally:
        mujoco.set_mju_user_warning(previous)


def build_model(layout: Layout = Layout(), servo: ServoConfig = ServoConfig()) -> mujoco.MjModel:
    """The scene with the arm's servo actuators, compiled; cups are placed by `reset`, not here."""
    spec = mujoco.MjSpec.from_string(SCENE_XML)
    arm = mujoco.MjSpec.from_file(str(ARM_URDF))
    arm.compiler.fusestatic = False  # keep `hand` and `tcp` as bodies
    with _names_kept():
        spec.attach(arm, frame=spec.worldbody.add_frame(pos=[0, 0, 0]), prefix="")
    add_servos(spec, servo)
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = SOLID, SOLID | WALL | TOP
    for i, colour in enumerate(CUP_COLOURS):
        _cup_body(spec, f"cup{i}", layout.cup, colour)
    # the second finger mirrors the first, as the URDF's mimic tag says
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="finger_joint2", name2="finger_joint1",
                      data=[0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    # grasp attachments, one per cup, switched on by the gripper rule (robot.task)
    for i in range(len(CUP_COLOURS)):
        spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, name=f"grasp{i}", name1="hand", name2=f"cup{i}", active=False,
                          objtype=mujoco.mjtObj.mjOBJ_BODY)
    with _names_kept():
        return spec.compile()


def arm_joint_names() -> tuple[str, ...]:
    """The dataset's joints: the URDF's independent joints (7 arm joints and the gripper)."""
    return read_joints(ARM_URDF).names


def cup_qpos(model: mujoco.MjModel, index: int) -> slice:
    start = model.joint(f"cup{index}_free").qposadr[0]
    return slice(start, start + 7)


def reset(model: mujoco.MjModel, data: mujoco.MjData, position: str, arm_q: np.ndarray, layout: Layout = Layout(),
          jitter: float = 0.0, rng: np.random.Generator | None = None, offset: np.ndarray | None = None) -> np.ndarray:
    """Arm at `arm_q` (8 values, the dataset's joints), the three cups nested at `position` (cup0 at the bottom),
    the stack moved by `offset` (X, Y in metres) and by up to `jitter` metres in X and Y, then settled for 0.2 s
    with the arm held. Returns the stack's displacement from `position` (X, Y in metres), offset and jitter."""
    mujoco.mj_resetData(model, data)
    for name, value in zip(arm_joint_names(), arm_q):
        joint = model.joint(name)
        data.qpos[joint.qposadr[0]] = value
    data.qpos[model.joint("finger_joint2").qposadr[0]] = arm_q[7]
    moved = np.zeros(3)
    if offset is not None:
        moved[:2] = offset
    if jitter:
        moved[:2] += (rng or np.random.default_rng()).uniform(-jitter, jitter, size=2)
    base = layout.start(position) + moved
    for i in range(len(CUP_COLOURS)):
        data.qpos[cup_qpos(model, i)] = [*(base + [0.0, 0.0, i * layout.cup.nest_step]), 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(model, data)
    return moved[:2].copy()
