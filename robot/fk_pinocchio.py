"""Forward kinematics with Pinocchio, the reference the other two implementations
are checked against.

Pinocchio stores a continuous joint as (cos q, sin q) and, built without its
mimic option, a mimic joint as an ordinary joint; `PinocchioFK` takes one angle
per continuous joint and sets mimic joints from their leaders (robot.urdf), so
its input is the same as the Rust and pytorch-kinematics FK.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from .urdf import JointTable, UrdfError, read_joints


class PinocchioFK:
    def __init__(self, urdf: str | Path):
        self.table: JointTable = read_joints(urdf)
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.data = self.model.createData()
        # (idx_q, nq, idx_v) of every movable joint, by name
        self._slots = {}
        for j in self.table.joints:
            jid = self.model.getJointId(j.name)
            if jid >= self.model.njoints:
                raise UrdfError(f"{urdf}: Pinocchio has no joint {j.name}")
            joint = self.model.joints[jid]
            self._slots[j.name] = (joint.idx_q, joint.nq, joint.idx_v)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.table.names

    def frame_id(self, frame: str) -> int:
        # frames are links (BODY frames): a URDF may give a joint the same name as a link
        if not self.model.existFrame(frame, pin.FrameType.BODY):
            raise UrdfError(f"{self.table.path}: no frame named {frame}")
        return self.model.getFrameId(frame, pin.FrameType.BODY)

    def configuration(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration vector for one row of independent joint values."""
        out = pin.neutral(self.model)
        for name, value in self.table.full(np.asarray(q, dtype=np.float64)).items():
            idx, nq, _ = self._slots[name]
            if nq == 2:  # continuous: (cos, sin)
                out[idx], out[idx + 1] = np.cos(value), np.sin(value)
            else:
                out[idx] = value
        return out

    def forward(self, q: np.ndarray, frame: str, joint_names=None) -> tuple[np.ndarray, np.ndarray]:
        """Positions (T, 3) and rotations (T, 3, 3) of `frame` for q (T, n) in the order of `joint_names`."""
        q = self.table.ordered(q, joint_names)
        fid = self.frame_id(frame)
        positions, rotations = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
        for t, row in enumerate(q):
            pin.framesForwardKinematics(self.model, self.data, self.configuration(row))
            placement = self.data.oMf[fid]
            positions[t], rotations[t] = placement.translation, placement.rotation
        return positions, rotations

    def position_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """d(position of frame)/d(independent joints), (3, n), mimic joints folded into their leaders."""
        fid = self.frame_id(frame)
        full = pin.computeFrameJacobian(self.model, self.data, self.configuration(q), fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        out = np.zeros((3, len(self.table.names)))
        for j in self.table.joints:
            _, _, idx_v = self._slots[j.name]
            if j.mimic is None:
                out[:, self.table.names.index(j.name)] += full[:, idx_v]
            else:
                out[:, self.table.names.index(j.mimic.leader)] += j.mimic.multiplier * full[:, idx_v]
        return out

