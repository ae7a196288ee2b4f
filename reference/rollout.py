"""Closed-loop rollouts of a model over recorded sequences (no simulator needed)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from .model import DPLModel, joint_mask


@dataclass
class Rollout:
    joints: torch.Tensor  # (N, T, D) joints predicted for steps 1..T, normalised
    points: torch.Tensor  # (N, T, 2k) predicted attention points
    enc_points: torch.Tensor  # (N, T, 2k) attention points of the input images
    images: torch.Tensor | None  # (N, T, 3, H, W) predicted images, full mode only


@torch.no_grad()
def rollout(model: DPLModel, images: torch.Tensor, joints: torch.Tensor, feedback: float = 1.0,
            with_image: bool = True, fed_joints: Sequence[int] | None = None) -> Rollout:
    """Steps the model through recorded images (N, T, 3, H, W) in [0,1].

    At step 0 the joint input is the recorded joints[:, 0]; afterwards it is
    feedback * previous prediction + (1 - feedback) * recorded joints, so
    feedback=1 is the closed loop in which the model feeds back its own output.
    `fed_joints` limits the feedback to those joint indices (None: all); the
    others get the recorded joints, which shows which joint's own errors make a
    closed loop drift.
    """
    state = None
    previous = joints[:, 0]
    share = feedback * joint_mask(fed_joints, joints.shape[-1], "rollout: fed joint", joints.dtype)
    outs = []
    for t in range(joints.shape[1]):
        x = joints[:, t] if t == 0 else share * previous + (1.0 - share) * joints[:, t]
        out = model.step(images[:, t], x, state, with_image=with_image)
        state, previous = out.state, out.joints
        outs.append(out)
    return Rollout(
        joints=torch.stack([o.joints for o in outs], 1),
        points=torch.stack([o.points for o in outs], 1),
        enc_points=torch.stack([o.enc_points for o in outs], 1),
        images=torch.stack([o.image for o in outs], 1) if with_image else None,
    )


# of a joint's range: a command this far from the frame the arm stands at, on any joint (the fingers acting, too),
# has left it
LEAVE_DISTANCE = 0.02


@dataclass
class Standstill:
    sequence: int
    step: int  # the first step of one of the lesson's waypoints (reference.train.resting_steps)
    departure: int | None  # steps the model took to command a joint LEAVE_DISTANCE away; None: it stayed


@torch.no_grad()
def standstills(model: DPLModel, images: torch.Tensor, joints: torch.Tensor, steps: int = 60, feedback: float = 0.0,
                leave: float = LEAVE_DISTANCE, fed_joints: Sequence[int] | None = None) -> list[Standstill]:
    """Whether the model starts the arm again where its lessons (images (N, T, 3, H, W), joints (N, T, D)) stand
    still: rolled out over each lesson to a waypoint's first step (`feedback`, `fed_joints` as in `rollout`), then that frame
    repeated `steps` more times (its image, and its joints blended with the model's own previous command), as in
    a closed loop that has come to rest there and sees nothing move. Leaving is commanding any joint away, the
    fingers acting included. A model that relies on its input moving to go on stays for good (README, "The
    ladder", twenty-fifth sitting). The lesson's last rest, which lasts to its end, is not a waypoint."""
    from .train import resting_steps

    rest = resting_steps(joints)
    found = []
    for n in range(joints.shape[0]):
        for w in range(1, joints.shape[1]):
            if not rest[n, w] or rest[n, w - 1] or rest[n, w:].all():
                continue
            frames = torch.cat([torch.arange(w + 1), torch.full((steps,), w)])
            out = rollout(model, images[n:n + 1, frames], joints[n:n + 1, frames], feedback, with_image=False,
                          fed_joints=fed_joints)
            away = (out.joints[0, w:] - joints[n, w]).abs().amax(-1) > leave
            found.append(Standstill(n, w, int(away.nonzero()[0]) if away.any() else None))
    return found


@dataclass
class Between:
    first: int  # lesson index
    second: int  # lesson index
    share: float  # of the first lesson in the input: share * first + (1 - share) * second
    followed: float  # the share of the first lesson that the model's predictions follow (`followed_share`)


def followed_share(predicted: torch.Tensor, first: torch.Tensor, second: torch.Tensor) -> float:
    """The s for which s * first + (1 - s) * second is nearest `predicted` (least squares over every step and joint,
    (T, D) each): 1 follows the first, 0 the second, in between a mix; steps where the two agree weigh nothing."""
    gap = first - second
    return float(((predicted - second) * gap).sum() / (gap * gap).sum())


@torch.no_grad()
def between_lessons(model: DPLModel, images: torch.Tensor, joints: torch.Tensor, pairs: Sequence[tuple[int, int]],
                    shares: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0), steps: int = 60,
                    feedback: float = 0.0) -> list[Between]:
    """What the core makes of inputs between two lessons (images (N, T, 3, H, W), joints (N, T, D)): run from step 0
    (teacher forced unless `feedback`) over their first `steps` steps mixed, share * one + (1 - share) * the other, attention points and
    joints alike (as `hsarnn train --mix` trains), which share of the first lesson its predicted next joints follow.
    A core that interpolates follows the share it is given; one that snaps to the nearest lesson follows 0 or 1,
    which is what its closed loop at an untaught position does (`hsarnn reach`). `feedback` blends the model's own
    previous prediction into the joint input, as `run_core` does; at 1 the joints are its own after step 0 and the
    points alone steer it, nearer a closed loop than teacher forcing, in which following the joint input
    interpolates by itself."""
    steps = min(steps, joints.shape[1])
    points = _lesson_points(model, images, steps, joints.dtype)
    found = []
    for i, j in pairs:
        for share in shares:
            out = _on_mixed(model, points, joints, i, j, share, steps, feedback)
            predicted = model.decode_joints(out)[0, :-1]
            found.append(Between(i, j, float(share), followed_share(predicted, joints[i, 1:steps], joints[j, 1:steps])))
    return found


def _lesson_points(model: DPLModel, images: torch.Tensor, steps: int, dtype: torch.dtype) -> torch.Tensor:
    n = images.shape[0]
    return model.encode_points(images[:, :steps].flatten(0, 1)).reshape(n, steps, -1).to(dtype)


def _on_mixed(model: DPLModel, points: torch.Tensor, joints: torch.Tensor, i: int, j: int, share: float, steps: int,
              feedback: float) -> torch.Tensor:
    """The joint head's output over the first `steps` steps of lessons i and j mixed, share * i + (1 - share) * j."""
    mixed_points = torch.lerp(points[j], points[i], share)
    mixed_joints = torch.lerp(joints[j, :steps], joints[i, :steps], share)
    return model.run_core(mixed_points[None], mixed_joints[None], feedback=feedback)[0]


@dataclass(frozen=True)
class LessonMass:
    first: int  # lesson index
    second: int  # lesson index
    near_first: float  # mean probability mass near the first lesson's next joint
    near_second: float
    elsewhere: float  # the rest: between the two, or off both


@torch.no_grad()
def lesson_mass(model: DPLModel, images: torch.Tensor, joints: torch.Tensor, pairs: Sequence[tuple[int, int]],
                share: float = 0.5, steps: int = 60) -> list[LessonMass]:
    """Where an ST head puts its mass on two lessons mixed at `share`, teacher forced (as `between_lessons`): the
    mean over the steps and the joints whose next values in the two lessons lie more than four target widths apart
    of its mass within a quarter of that gap of the first lesson's value, of the second's, and elsewhere. Its
    logits are a linear map of the core's state, so a state between two lessons' gives logits between theirs: a
    head whose logits fall off as the target's (a parabola) then peaks between the lessons and its mass lies
    elsewhere, one that keeps a shoulder at the other lessons' values splits its mass between the two."""
    transform = model.softmax_transform
    if transform is None:
        raise ValueError(f"lesson_mass: {model.config.name} has no Softmax Transformation")
    steps = min(steps, joints.shape[1])
    points = _lesson_points(model, images, steps, joints.dtype)
    centres = transform.centres(joints)
    found = []
    for i, j in pairs:
        probs = torch.softmax(_on_mixed(model, points, joints, i, j, share, steps, 0.0)[0, :-1].double(), dim=-1)
        first, second = joints[i, 1:steps, :, None].double(), joints[j, 1:steps, :, None].double()
        gap = (first - second).abs()
        apart = (gap > 4 * model.config.st_sigma)[..., 0]
        if not apart.any():
            raise ValueError(f"lesson_mass: lessons {i} and {j} lie within four target widths of each other throughout")
        near_first = (probs * ((centres - first).abs() < gap / 4)).sum(-1)[apart].mean()
        near_second = (probs * ((centres - second).abs() < gap / 4)).sum(-1)[apart].mean()
        found.append(LessonMass(i, j, float(near_first), float(near_second), float(1 - near_first - near_second)))
    return found
