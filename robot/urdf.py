"""What the kinematics backends need to know about a URDF's joints, read once.

Every backend (Pinocchio, pytorch-kinematics, the Rust FK) takes joint values by
name in the order of `JointTable.names`: the URDF's independent movable joints
(revolute, continuous, prismatic; not fixed, not mimic) in document order.
Mimic joints are set from their leader as `multiplier * q + offset`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ARM_URDF = Path(__file__).resolve().parent / "urdf" / "hsarnn_arm.urdf"
HAND_FRAME = "tcp"  # between the fingertips; see the URDF's header

MOVABLE = ("revolute", "continuous", "prismatic")


class UrdfError(ValueError):
    """A URDF that cannot be read, or a joint or frame it does not have."""


@dataclass(frozen=True)
class Mimic:
    leader: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str
    lower: float
    upper: float
    mimic: Mimic | None
    effort: float = math.inf  # torque (N m) or force (N) limit
    velocity: float = math.inf  # speed limit (rad/s or m/s)


@dataclass(frozen=True)
class JointTable:
    path: Path
    joints: tuple[Joint, ...]  # every movable joint, in document order
    links: tuple[str, ...]

    @property
    def independent(self) -> tuple[Joint, ...]:
        return tuple(j for j in self.joints if j.mimic is None)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.independent)

    def columns(self, joint_names) -> np.ndarray:
        """Column of each independent joint in a trajectory whose columns are `joint_names`."""
        joint_names = list(joint_names)
        unknown = [n for n in joint_names if n not in self.names]
        if unknown:
            raise UrdfError(f"{self.path}: no independent joint named {', '.join(unknown)} (it has {', '.join(self.names)})")
        missing = [n for n in self.names if n not in joint_names]
        if missing:
            raise UrdfError(f"{self.path}: joint values missing for {', '.join(missing)}")
        return np.array([joint_names.index(n) for n in self.names])

    def full(self, q):
        """Values (...) of every movable joint from independent values q (..., len(names)), mimics included.

        Works on numpy arrays and torch tensors alike (it only indexes and scales).
        """
        if q.shape[-1] != len(self.names):
            raise UrdfError(f"{self.path}: {q.shape[-1]} joint values for {len(self.names)} independent joints")
        values = {n: q[..., i] for i, n in enumerate(self.names)}
        for j in self.joints:
            if j.mimic is not None:
                values[j.name] = j.mimic.multiplier * values[j.mimic.leader] + j.mimic.offset
        return values

    def ordered(self, q, joint_names=None) -> np.ndarray:
        """q (T, len(joint_names)) float64 with its columns put in the order of `names`."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        if joint_names is None:
            if q.shape[1] != len(self.names):
                raise UrdfError(f"{self.path}: {q.shape[1]} joint values for {len(self.names)} independent joints")
            return q
        if len(joint_names) != q.shape[1]:
            raise UrdfError(f"{self.path}: {len(joint_names)} joint names for {q.shape[1]} columns")
        return q[:, self.columns(joint_names)]

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper values of the independent joints (continuous joints over [-pi, pi])."""
        lower = np.array([-math.pi if j.kind == "continuous" else j.lower for j in self.independent])
        upper = np.array([math.pi if j.kind == "continuous" else j.upper for j in self.independent])
        return lower, upper

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform configurations within the limits."""
        lower, upper = self.limits()
        return rng.uniform(lower, upper, size=(count, len(lower)))


def read_joints(path: str | Path) -> JointTable:
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as err:
        raise UrdfError(f"{path}: cannot read URDF: {err}") from err
    if root.tag != "robot":
        raise UrdfError(f"{path}: root element is <{root.tag}>, not <robot>")
    links = tuple(link.get("name") for link in root.findall("link"))
    joints = []
    for el in root.findall("joint"):
        name, kind = el.get("name"), el.get("type")
        if kind not in MOVABLE:
            continue
        limit = el.find("limit")
        lower = float(limit.get("lower", 0.0)) if limit is not None else 0.0
        upper = float(limit.get("upper", 0.0)) if limit is not None else 0.0
        if kind != "continuous" and not lower < upper:
            raise UrdfError(f"{path}: joint {name} has limits [{lower}, {upper}]")
        mimic_el = el.find("mimic")
        mimic = None
        if mimic_el is not None:
            mimic = Mimic(mimic_el.get("joint"), float(mimic_el.get("multiplier", 1.0)), float(mimic_el.get("offset", 0.0)))
        effort = float(limit.get("effort", math.inf)) if limit is not None else math.inf
        velocity = float(limit.get("velocity", math.inf)) if limit is not None else math.inf
        joints.append(Joint(name, kind, lower, upper, mimic, effort, velocity))
    names = {j.name for j in joints}
    for j in joints:
        if j.mimic is not None and (j.mimic.leader not in names or j.mimic.leader == j.name):
            raise UrdfError(f"{path}: joint {j.name} mimics {j.mimic.leader}, which is not a movable joint")
    table = JointTable(path, tuple(joints), links)
    leaders = {j.mimic.leader for j in joints if j.mimic is not None}
    chained = leaders - set(table.names)
    if chained:
        raise UrdfError(f"{path}: mimic of a mimic joint ({', '.join(sorted(chained))}) is not supported")
    return table
