"""Lessons mixed where the hand is (TrainConfig.mix_space "hand"): at each step, the arm joints that put the hand
at the mix of two lessons' hand poses, instead of the mix of their joints.

A joint-space midpoint of two lessons puts the hand 2 to 4 mm off the midpoint of their hands (reference.train.
nearest_lessons), and at a grasp that error is depth: a hand 1 mm low wedges the nested cup below into the one it
takes and lifts both (README, "The ladder", eighth sitting). Mixed here, the hand's height at a grasp is the
lessons' own wherever both grasp at that step, and only its place along the line between them is mixed."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from .ik import ARM_JOINTS, ArmIK
from .urdf import HAND_FRAME


def mix_weights(count: int) -> np.ndarray:
    """The grid of shares lambda (of the first lesson) at which the mixes are solved, 0 and 1 included."""
    if count < 2:
        raise ValueError(f"mix grid: {count} points; it needs 2 or more (0 and 1)")
    return np.linspace(0.0, 1.0, count)


def hand_mix(first: np.ndarray, second: np.ndarray, weights: np.ndarray, names, ik: ArmIK) -> np.ndarray:
    """(G, T, D) joints of lambda * `first` + (1 - lambda) * `second` (each (T, D), raw units, joints named
    `names`) mixed where the hand is, for each lambda of `weights`: the hand's position mixed linearly, its
    rotation along the geodesic, the arm's joints solved from the joint-space mix as the seed; the fingers (the
    joints after the arm's) mixed as they are."""
    fk = ik.fk
    p1, r1 = fk.forward(first, HAND_FRAME, names)
    p2, r2 = fk.forward(second, HAND_FRAME, names)
    arm = [list(fk.joint_names).index(n) for n in names][:ARM_JOINTS]
    if sorted(arm) != list(range(ARM_JOINTS)):
        raise ValueError(f"mix: the first {ARM_JOINTS} joints of {list(names)} are not the arm's")
    out = np.empty((len(weights), *first.shape))
    for g, lam in enumerate(weights):
        out[g] = lam * first + (1 - lam) * second
        if lam in (0.0, 1.0):
            continue
        for t in range(len(first)):
            position = lam * p1[t] + (1 - lam) * p2[t]
            rotation = r2[t] @ pin.exp3(lam * pin.log3(r2[t].T @ r1[t]))
            out[g, t, arm] = ik.solve(position, rotation, seed=out[g, t, arm])
    return out


def hand_mix_table(joints: np.ndarray, pairs: np.ndarray, names, count: int = 11,
                   progress: bool = True) -> np.ndarray:
    """(N, N, G, T, D) float32: for each pair (i, j) that `pairs` (N, N bool) allows, `hand_mix` of lesson i with
    lesson j at the grid's shares of i (mix_weights(count)); NaN where a pair is not mixed."""
    n = len(joints)
    weights = mix_weights(count)
    table = np.full((n, n, count, *joints.shape[1:]), np.nan, dtype=np.float32)
    ik = ArmIK()
    todo = [(i, j) for i in range(n) for j in range(i + 1, n) if pairs[i, j] or pairs[j, i]]
    for i, j in tqdm(todo, desc="hand mixes", unit="pair", disable=not progress):
        mixed = hand_mix(joints[i].astype(np.float64), joints[j].astype(np.float64), weights, names, ik)
        table[i, j], table[j, i] = mixed, mixed[::-1]
    return table
