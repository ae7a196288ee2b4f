"""Joint position servos with finite gains, torque limits and speed limits.

Each physics step the servo moves its setpoint toward the last command no
faster than the joint's speed limit, then applies
    tau = kp (setpoint - q) + bias(q, qdot)   (clamped to the joint's torque limit)
with the damping -kd qdot in the model's joint damping, which MuJoCo's implicit
integrator applies stably (`bias` is MuJoCo's gravity and Coriolis
term: the arm's controller compensates gravity, as Franka's does). Gains are
set so that the slow demonstrations (10 Hz commands) are tracked closely and
commands three times faster visibly lag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import arm_joint_names, mujoco
from .urdf import ARM_URDF, read_joints


@dataclass(frozen=True)
class ServoConfig:
    kp: tuple[float, ...] = (120.0, 120.0, 120.0, 120.0, 40.0, 40.0, 20.0, 400.0)
    damping_ratio: float = 1.0
    speed_limit: tuple[float, ...] = (0.9, 0.9, 0.9, 0.9, 1.2, 1.2, 1.2, 0.1)  # rad/s, m/s for the gripper
    torque_scale: float = 1.0  # times the URDF's effort limits


class Servo:
    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, config: ServoConfig = ServoConfig()):
        self.model, self.data, self.config = model, data, config
        names = arm_joint_names()
        self.qpos = np.array([model.joint(n).qposadr[0] for n in names])
        self.dofs = np.array([model.joint(n).dofadr[0] for n in names])
        table = read_joints(ARM_URDF)
        self.torque_limit = config.torque_scale * np.array([j.effort for j in table.independent])
        self.lower, self.upper = table.limits()
        self.kp = np.array(config.kp)
        # critical damping for the joint's own inertia in the current pose (diagonal of the mass matrix)
        mass = np.zeros((model.nv, model.nv))
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, mass)
        self.kd = 2 * config.damping_ratio * np.sqrt(self.kp * np.diag(mass)[self.dofs])
        # damping goes into the model, where the implicit integrator applies it stably: explicit
        # damping of this size is unstable for the light mode of joints 1 and 3 turning against each other
        model.dof_damping[self.dofs] = self.kd
        self.speed = np.array(config.speed_limit)
        self.setpoint = self.measured()
        self.target = self.setpoint.copy()

    def measured(self) -> np.ndarray:
        return self.data.qpos[self.qpos].copy()

    def command(self, target: np.ndarray) -> None:
        self.target = np.clip(np.asarray(target, dtype=np.float64), self.lower, self.upper)

    def reset(self) -> None:
        self.setpoint = self.measured()
        self.target = self.setpoint.copy()

    def physics_step(self) -> None:
        dt = self.model.opt.timestep
        self.setpoint += np.clip(self.target - self.setpoint, -self.speed * dt, self.speed * dt)
        q = self.data.qpos[self.qpos]
        tau = self.kp * (self.setpoint - q) + self.data.qfrc_bias[self.dofs]
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self.dofs] = np.clip(tau, -self.torque_limit, self.torque_limit)
        mujoco.mj_step(self.model, self.data)
