"""How much hand trajectories differ across trials, in the YZ plane (the paper's
Fig. 2 b-d looks at the robot from the front: Y sideways, Z up).

Spread at a time step t is the root-mean-square distance of the trials' hand
points p_i(t) from their mean m(t), with the unbiased (N - 1) variance:

    s(t) = sqrt( sum_i |p_i(t) - m(t)|^2 / (N - 1) ) = sqrt(var_y(t) + var_z(t))

and the summary is its mean over time, in millimetres. Why this one: it is in
units of hand displacement a person can picture, it does not depend on how the
YZ axes are turned, and it is what joint noise of covariance S propagates to,
s(t)^2 = trace(J_yz S J_yz^T) for small noise (J_yz the YZ rows of the hand's
position Jacobian), which makes it testable against a known answer. Averaging
over time weighs every part of the motion equally, as the paper's figures do;
the peak over time is reported beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

YZ = (1, 2)


@dataclass(frozen=True)
class Spread:
    per_step_m: np.ndarray  # (T,) s(t)
    mean_path_m: np.ndarray  # (T, 2) m(t) in the YZ plane
    std_y_m: np.ndarray  # (T,)
    std_z_m: np.ndarray  # (T,)

    @property
    def summary_mm(self) -> float:
        return float(self.per_step_m.mean() * 1e3)

    @property
    def peak_mm(self) -> float:
        return float(self.per_step_m.max() * 1e3)

    def to_json(self) -> dict:
        return {
            "spread_mm": self.summary_mm,
            "peak_spread_mm": self.peak_mm,
            "mean_std_y_mm": float(self.std_y_m.mean() * 1e3),
            "mean_std_z_mm": float(self.std_z_m.mean() * 1e3),
            "per_step_spread_mm": (self.per_step_m * 1e3).round(6).tolist(),
            "mean_path_yz_m": self.mean_path_m.round(9).tolist(),
        }


def yz_spread(hand: np.ndarray) -> Spread:
    """hand: (trials >= 2, T, 3) hand positions in metres."""
    if hand.ndim != 3 or hand.shape[0] < 2 or hand.shape[2] != 3:
        raise ValueError(f"hand positions must be (trials >= 2, T, 3), got {hand.shape}")
    yz = hand[..., YZ]
    var = yz.var(axis=0, ddof=1)  # (T, 2)
    return Spread(np.sqrt(var.sum(axis=1)), yz.mean(axis=0), np.sqrt(var[:, 0]), np.sqrt(var[:, 1]))


def propagated_spread(jacobians: np.ndarray, joint_std: np.ndarray) -> np.ndarray:
    """s(t) that independent joint noise of standard deviations joint_std (n,) gives, to first order.

    jacobians: (T, 3, n) position Jacobians of the hand along the nominal path.
    """
    j_yz = jacobians[:, YZ, :]
    return np.sqrt(np.einsum("tkn,n,tkn->t", j_yz, joint_std**2, j_yz))
