"""Inverse kinematics of the project's arm for the scripted teacher: damped
least squares on Pinocchio's frame Jacobian (the arm's 7 joints; the gripper
is held), from a seed, within the joint limits."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .fk_pinocchio import PinocchioFK
from .urdf import ARM_URDF, HAND_FRAME

ARM_JOINTS = 7

# hand pointing down, fingers closing along world X
DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


class ArmIK:
    def __init__(self, fk: PinocchioFK | None = None):
        self.fk = fk or PinocchioFK(ARM_URDF)
        self.frame = self.fk.frame_id(HAND_FRAME)
        lower, upper = self.fk.table.limits()
        self.lower, self.upper = lower[:ARM_JOINTS], upper[:ARM_JOINTS]

    def solve(self, position, rotation=DOWN, seed=None, tol: float = 1e-6, iterations: int = 300) -> np.ndarray:
        """Arm joints (7,) putting the hand frame at (position, rotation); raises if it cannot get within tol."""
        model, data = self.fk.model, self.fk.data
        target = pin.SE3(np.asarray(rotation, dtype=np.float64), np.asarray(position, dtype=np.float64))
        q = np.array(seed if seed is not None else (self.lower + self.upper) / 2, dtype=np.float64)[:ARM_JOINTS]
        full = np.zeros(len(self.fk.table.names))
        for _ in range(iterations):
            full[:ARM_JOINTS] = q
            config = self.fk.configuration(full)
            pin.framesForwardKinematics(model, data, config)
            current_to_target = data.oMf[self.frame].actInv(target)
            err = pin.log(current_to_target).vector
            if np.linalg.norm(err) < tol:
                return q
            jac = pin.computeFrameJacobian(model, data, config, self.frame, pin.LOCAL)[:, :ARM_JOINTS]
            jac = pin.Jlog6(current_to_target.inverse()) @ jac
            step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
            q = np.clip(q + 0.5 * step, self.lower, self.upper)
        raise ValueError(f"IK: no solution within {tol} for hand at {np.round(position, 4)} (residual {np.linalg.norm(err):.2g})")
