"""Forward kinematics with pytorch-kinematics: batched and differentiable, in
float64 or float32.

pytorch-kinematics parses URDF offsets as float32 even for a float64 chain, so
against Pinocchio it agrees to about 1e-7 m, not to rounding; the parity tests
state that tolerance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytorch_kinematics as pk
import torch

from .urdf import JointTable, UrdfError, read_joints


class TorchFK:
    def __init__(self, urdf: str | Path, dtype: torch.dtype = torch.float64):
        self.table: JointTable = read_joints(urdf)
        self.dtype = dtype
        self.chain = pk.build_chain_from_urdf(Path(urdf).read_bytes()).to(dtype=dtype)
        self._chain_joints = list(self.chain.get_joint_parameter_names())
        unknown = [n for n in self._chain_joints if n not in {j.name for j in self.table.joints}]
        if unknown:
            raise UrdfError(f"{urdf}: pytorch-kinematics reads joints {unknown} that robot.urdf does not")

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.table.names

    def chain_values(self, q: torch.Tensor) -> torch.Tensor:
        """(T, n) independent values -> (T, chain joints) in the chain's order, mimics set from their leaders."""
        values = self.table.full(q)
        return torch.stack([values[n] for n in self._chain_joints], dim=-1)

    def forward_torch(self, q: torch.Tensor, frame: str) -> torch.Tensor:
        """Homogeneous transforms (T, 4, 4) of `frame`; differentiable in q."""
        if frame not in self.chain.get_frame_names(exclude_fixed=False):
            raise UrdfError(f"{self.table.path}: no frame named {frame}")
        # frame_indices restricts the work to the one frame asked for
        index = self.chain.get_frame_indices(frame)
        return self.chain.forward_kinematics(self.chain_values(q), frame_indices=index)[frame].get_matrix()

    def forward(self, q: np.ndarray, frame: str, joint_names=None) -> tuple[np.ndarray, np.ndarray]:
        """Positions (T, 3) and rotations (T, 3, 3), like PinocchioFK.forward."""
        q = self.table.ordered(q, joint_names)
        with torch.no_grad():
            m = self.forward_torch(torch.as_tensor(q, dtype=self.dtype), frame)
        m = m.to(torch.float64).numpy()
        return m[:, :3, 3], m[:, :3, :3]
