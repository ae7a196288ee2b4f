"""`hsarnn relabel`: a model's own closed-loop trials at the taught positions, each step labelled with the joints
its lesson reaches next from the same point of the task (DAgger with the lesson as the expert).

A model trained on its lessons alone never sees the states its own closed loop reaches (a grasp that came late, a
hand a millimetre low, fingers that stalled wider), and from there it follows the clock or its own error. Here
each trial is aligned to its lesson by dynamic time warping over the normalised joints, constrained to the same
phase of the task (how many times the hand has taken or let go of a cup: in the trial the simulator's grasp
state, in the lesson its fingers' reading). The trial's step t is then taught the lesson's joints one step after
the lesson step it aligns with (at the first of the trial's steps that align with it): a grasp that waits is
taught to close, a hand that pressed to rise back, a second cup taken late to go to the second cup's place.
Steps in a phase that the lesson never reaches are not taught (NaN targets). No demonstration is added: the
labels are the lessons' own joints.

At a position between the lessons' (`RelabelConfig.positions`, e.g. B and D between A, C and E) the expert is the
lessons' mix where the hand is (robot.mixes.hand_mix) of the two lessons on either side, at the position's share:
the plan a teacher there would give if it moved as the lessons do. The trials' images are the model's own at that
position, not borrowed from the lessons as a mixed training window's are; no lesson is taught there.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .ik import ArmIK
from .mixes import hand_mix


def lesson_phases(fingers: np.ndarray) -> np.ndarray:
    """(T,) phase of each step of a lesson from its fingers' reading: the number of times so far the fingers have
    crossed halfway between their widest and narrowest reading (closing on a cup, then opening to let it go)."""
    closed = fingers < 0.5 * (fingers.max() + fingers.min())
    return np.concatenate([[0], np.cumsum(closed[1:] != closed[:-1])])


def trial_phases(held: np.ndarray) -> np.ndarray:
    """(T,) phase of each observation of a trial from the cup in the hand after each step (-1: none): the number of
    changes of the held cup before the observation."""
    before = np.concatenate([[-1], held[:-1]])
    return np.concatenate([[0], np.cumsum(before[1:] != before[:-1])])


def align(trial: np.ndarray, lesson: np.ndarray, trial_phase: np.ndarray, lesson_phase: np.ndarray) -> np.ndarray:
    """(T,) the lesson step each trial step aligns with, -1 where its phase lies beyond the lesson's.

    Dynamic time warping of `trial` (T, D) to `lesson` (S, D) (normalised joints) under the squared distance, steps
    matched only within the same phase, from both first steps to the trial's last matched step and whichever lesson
    step fits it best, the later of equals (the trial may stop anywhere in the lesson). A trial step matched with
    several lesson steps takes the last of them."""
    usable = int(np.searchsorted(trial_phase, lesson_phase.max(), side="right"))
    index = np.full(len(trial), -1)
    if usable == 0:
        return index
    cost = ((trial[:usable, None, :] - lesson[None, :, :]) ** 2).sum(-1)
    cost[trial_phase[:usable, None] != lesson_phase[None, :]] = np.inf
    total = np.full((usable + 1, len(lesson) + 1), np.inf)
    total[0, 0] = 0.0
    for i in range(1, usable + 1):
        row, above = total[i], total[i - 1]
        diagonal_or_up = np.minimum(above[:-1], above[1:]) + cost[i - 1]
        for j in range(1, len(lesson) + 1):  # the left neighbour is this row's own: sequential
            row[j] = min(diagonal_or_up[j - 1], row[j - 1] + cost[i - 1, j - 1])
    last = total[usable, 1:]
    i, j = usable, len(last) - int(np.argmin(last[::-1]))  # of equal fits, the later lesson step
    if not np.isfinite(total[i, j]):
        return index
    while i > 0:
        index[i - 1] = max(index[i - 1], j - 1)
        moves = ((total[i - 1, j - 1], i - 1, j - 1), (total[i - 1, j], i - 1, j), (total[i, j - 1], i, j - 1))
        _, i, j = min(moves)
    return index


def relabelled_targets(trial: np.ndarray, lesson: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(T, D) targets of a trial in the joints' units: step t + 1 is the lesson's joints one step after the lesson
    step that trial step t aligns with; NaN at the first step, after unaligned steps, and after trial steps that
    align with the same lesson step as the one before them. The lesson's next joints are a reading one step on,
    not where the step was going: the fingers, which move at their own speed, read 34 mm one step into opening
    to 40. Taught at every step of a trial that dwells there, that reading becomes a command to hold the fingers
    at 34 mm, where the grasp rule still holds the cup, and the dwell feeds itself."""
    targets = np.full(trial.shape, np.nan, dtype=np.float32)
    first = np.concatenate([[True], index[1:] != index[:-1]])
    aligned = np.flatnonzero((index[:-1] >= 0) & first[:-1])
    targets[aligned + 1] = lesson[np.minimum(index[aligned] + 1, len(lesson) - 1)]
    return targets


@dataclass(frozen=True)
class RelabelConfig:
    trials: int = 5  # per taught position
    seed: int = 100  # the trials' seeds; keep them apart from the evaluation's (0 and up)
    feedback: float = 0.0  # the blend the model is deployed with (robot.evaluate.Feedback)
    # where the trials run; None: the lessons' positions. One between two lessons' is labelled from their mix
    positions: tuple[str, ...] | None = None


def experts(joints: np.ndarray, positions: list[str], position: str,
            names) -> list[tuple[str, int | None, np.ndarray]]:
    """(name, lesson index or None for a mix, (T, D) joints) of each expert a trial at `position` may be labelled
    from: the lessons taught there, or else the hand mix of every lesson at the nearest taught position on one side
    with every lesson at the nearest on the other, at `position`'s share (robot.scene.POSITIONS)."""
    from .scene import POSITIONS

    taught = [n for n, p in enumerate(positions) if p == position]
    if taught:
        return [(f"lesson {n}", n, joints[n]) for n in taught]
    unknown = sorted({position, *positions} - set(POSITIONS))
    if unknown:
        raise ValueError(f"relabel: position {unknown[0]!r} is not one of {sorted(POSITIONS)}; a mix needs to know "
                         f"where the lessons' stacks stood")
    y = POSITIONS[position]
    below = [p for p in set(positions) if POSITIONS[p] < y]
    above = [p for p in set(positions) if POSITIONS[p] > y]
    if not below or not above:
        raise ValueError(f"relabel: position {position} is not between two of the lessons' positions "
                         f"({sorted(set(positions))}); a mix does not reach past its lessons")
    low, high = max(below, key=POSITIONS.get), min(above, key=POSITIONS.get)
    share = (POSITIONS[high] - y) / (POSITIONS[high] - POSITIONS[low])  # of the lesson at `low`
    ik = ArmIK()
    return [(f"lesson {i} x {share:.3g} + lesson {j} x {1 - share:.3g}", None,
             hand_mix(joints[i].astype(np.float64), joints[j].astype(np.float64), np.array([share]), names, ik)[0])
            for i in (n for n, p in enumerate(positions) if p == low)
            for j in (n for n, p in enumerate(positions) if p == high)]


def relabel(model_path: str | Path, lessons_path: str | Path, out: str | Path, config: RelabelConfig = RelabelConfig(),
            progress: bool = True) -> dict:
    """The lessons and the model's relabelled 1x trials at `config.positions` (the lessons' by default), as one
    dataset at `out`."""
    from reference.data import Dataset, load_dataset, normalize_joints, save_dataset

    from .evaluate import EvalConfig, RustPolicy, deployed, run_trial
    from .task import StackingTask

    lessons = load_dataset(lessons_path)
    positions = lessons.meta.get("positions")
    if not positions:
        raise ValueError(f"{lessons_path}: dataset.json names no positions; the trials need each lesson's")
    low, high = lessons.joint_bounds
    names = lessons.meta.get("joint_names")
    where = tuple(dict.fromkeys(config.positions or positions))
    if any(p not in positions for p in where) and not names:
        raise ValueError(f"{lessons_path}: dataset.json names no joint_names; a mix of lessons needs them")
    experts_at = {p: [(name, n, j, normalize_joints(j, lessons.joint_bounds), lesson_phases(j[:, -1]))
                      for name, n, j in experts(lessons.joints, list(positions), p, names)] for p in where}
    eval_config = EvalConfig(speed=1.0, steps=lessons.shape[1], rate_hz=lessons.meta["rate_hz"], seed=config.seed,
                             feedback=config.feedback)
    agent = deployed(RustPolicy(model_path), eval_config)
    images, joints, targets, record = [lessons.images], [lessons.joints], [lessons.joints], []
    task = StackingTask()
    jobs = [(p, k) for p in where for k in range(config.trials)]
    try:
        for position, k in tqdm(jobs, desc="relabel", unit="trial", disable=not progress):
            trial = run_trial(task, agent, position, k, eval_config, keep_frames=True)
            measured = np.clip(trial.measured, low, high).astype(np.float32)
            trial_normal, phase = normalize_joints(measured, lessons.joint_bounds), trial_phases(trial.held)
            # the expert at this position that the trial fits best
            fits = []
            for name, n, expert, expert_normal, expert_phase in experts_at[position]:
                index = align(trial_normal, expert_normal, phase, expert_phase)
                matched = index >= 0
                error = (float(np.mean(((trial_normal[matched] - expert_normal[index[matched]]) ** 2).sum(-1)))
                         if matched.any() else np.inf)
                fits.append((error, name, n, expert, index))
            error, name, n, expert, index = min(fits, key=lambda f: f[0])
            images.append(np.stack(trial.frames)[None])
            joints.append(measured[None])
            targets.append(relabelled_targets(measured, expert.astype(np.float32), index)[None])
            record.append({"position": position, "trial": k, "success": bool(trial.success), "reason": trial.reason,
                           "cups_grasped": trial.cups_grasped, "lesson": n, "expert": name,
                           "steps_taught": int((~np.isnan(targets[-1][0]).all(-1)).sum()),
                           "alignment_error": error})
    finally:
        task.close()
    meta = {**lessons.meta, "positions": list(positions) + [r["position"] for r in record],
            "relabelled": {"model": str(model_path), "lessons": str(lessons_path), "trials": config.trials,
                           "positions": list(where), "seed": config.seed, "feedback": config.feedback, "rollouts": record},
            "provenance": f"robot.relabel: {lessons_path} and {len(record)} closed-loop trials of {model_path}"}
    dataset = Dataset(np.concatenate(images), np.concatenate(joints), lessons.joint_bounds, meta, np.concatenate(targets))
    save_dataset(dataset, out)
    return meta["relabelled"]
