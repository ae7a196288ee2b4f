"""EIPL's input augmentation (eipl.data.MultimodalDataset), without torchvision.

Per sequence, one draw of each transform, applied to all of its frames (as
torchvision's v2 transforms treat a (T, C, H, W) sequence): random erasing,
then brightness, contrast, hue and saturation jitter in that order (EIPL's
`nn.Sequential` of four ColorJitters), then Gaussian pixel noise without a
clamp; Gaussian noise on the joints. Targets stay clean.
"""

from __future__ import annotations

import math

import torch

from .config import TrainConfig

LUMA = (0.299, 0.587, 0.114)  # torchvision's rgb_to_grayscale weights
ERASE_SCALE = (0.02, 0.33)  # torchvision RandomErasing defaults: share of the image area
ERASE_RATIO = (0.3, 3.3)  # and aspect ratio (h / w) range
ERASE_TRIES = 10


def grayscale(images: torch.Tensor) -> torch.Tensor:
    """(..., 3, H, W) -> (..., 1, H, W)."""
    luma = torch.tensor(LUMA, dtype=images.dtype, device=images.device).reshape(3, 1, 1)
    return (images * luma).sum(-3, keepdim=True)


def shift_hue(images: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """Rotates the hue of RGB images (..., 3, H, W) in [0, 1] by `shift` turns (broadcast over (..., 1, 1, 1)),
    through HSV as torchvision's adjust_hue does; value and saturation are kept."""
    maxc, _ = images.max(-3, keepdim=True)
    minc, _ = images.min(-3, keepdim=True)
    delta = maxc - minc
    safe = torch.where(delta > 0, delta, torch.ones_like(delta))
    r, g, b = images.split(1, dim=-3)
    hue = torch.where(maxc == r, (g - b) / safe, torch.where(maxc == g, 2.0 + (b - r) / safe, 4.0 + (r - g) / safe))
    hue = torch.where(delta > 0, hue / 6.0, torch.zeros_like(hue))
    hue = torch.remainder(hue + shift, 1.0)
    # back to RGB: each channel n in (5, 3, 1) is v - delta * clamp(min(k, 4 - k), 0, 1), k = (n + 6 hue) mod 6
    channels = [maxc - delta * torch.clamp(torch.minimum(k, 4.0 - k), 0.0, 1.0)
                for k in (torch.remainder(n + 6.0 * hue, 6.0) for n in (5.0, 3.0, 1.0))]
    return torch.cat(channels, dim=-3)


def random_erasing(images: torch.Tensor, p: float, gen: torch.Generator) -> torch.Tensor:
    """torchvision's RandomErasing (value 0) with one rectangle per sequence: images (N, T, C, H, W)."""
    n, _, _, height, width = images.shape
    out = images.clone()
    for i in range(n):
        if torch.rand((), generator=gen).item() >= p:
            continue
        for _ in range(ERASE_TRIES):
            area = height * width * torch.empty(()).uniform_(*ERASE_SCALE, generator=gen).item()
            aspect = math.exp(torch.empty(()).uniform_(*(math.log(r) for r in ERASE_RATIO), generator=gen).item())
            h, w = round(math.sqrt(area * aspect)), round(math.sqrt(area / aspect))
            if h < height and w < width:
                top = int(torch.randint(0, height - h + 1, (), generator=gen))
                left = int(torch.randint(0, width - w + 1, (), generator=gen))
                out[i, :, :, top:top + h, left:left + w] = 0.0
                break
    return out


def augment(images: torch.Tensor, joints: torch.Tensor, cfg: TrainConfig,
            gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Augmented inputs for images (N, T, 3, H, W) in [0, 1] and joints (N, T, D)."""
    n = images.shape[0]

    def factor(spread: float) -> torch.Tensor:  # one per sequence, ColorJitter's [1 - s, 1 + s]
        return torch.empty(n, 1, 1, 1, 1).uniform_(max(0.0, 1 - spread), 1 + spread, generator=gen)

    out = random_erasing(images, cfg.erasing_p, gen) if cfg.erasing_p > 0 else images
    out = (out * factor(cfg.brightness)).clamp(0.0, 1.0)
    mean = grayscale(out).mean(dim=(-3, -2, -1), keepdim=True)  # per frame, as torchvision's adjust_contrast
    out = (mean + (out - mean) * factor(cfg.contrast)).clamp(0.0, 1.0)
    if cfg.hue > 0:
        out = shift_hue(out, torch.empty(n, 1, 1, 1, 1).uniform_(0.0, cfg.hue, generator=gen))
    gray = grayscale(out)
    out = (gray + (out - gray) * factor(cfg.saturation)).clamp(0.0, 1.0)
    out = out + cfg.image_noise_std * torch.randn(out.shape, generator=gen)
    return out, noisy_joints(joints, cfg, gen)


def noisy_joints(joints: torch.Tensor, cfg: TrainConfig, gen: torch.Generator) -> torch.Tensor:
    """The joint input's Gaussian noise, one draw per element, on the [0, 1] scale."""
    return joints + cfg.joint_noise_std * torch.randn(joints.shape, generator=gen)


def shifted_joints(joints: torch.Tensor, mask: torch.Tensor, cfg: TrainConfig, gen: torch.Generator) -> torch.Tensor:
    """(B, T, D) joint inputs, each masked joint of each window moved by one Gaussian draw of std
    `cfg.joint_shift` for all its steps (`mask`: (D,) ones at the joints shifted, TrainConfig.joint_shift_joints)."""
    if not cfg.joint_shift:
        return joints
    return joints + cfg.joint_shift * mask * torch.randn((joints.shape[0], 1, joints.shape[2]), generator=gen)


def held_reading(joints: torch.Tensor) -> torch.Tensor:
    """The fingers' (last joint's) reading on a held cup in lessons (N, T, D) that hold cups for much of their
    time: its 10th percentile (the lowest readings are the fingers' overshoot as they open)."""
    return torch.quantile(joints[..., -1].flatten(), 0.1)


def stalled_fingers(joints: torch.Tensor, held: torch.Tensor, cfg: TrainConfig,
                    gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs and targets for (B, T, D) joints whose fingers (the last joint) stall at `held` plus one draw of
    U(0, cfg.finger_stall) per window (TrainConfig.finger_stall): the input reads no lower than that level, and a
    target after a stalled step is held there too, as the next reading would be, so the model learns to command
    the stalled opening while it holds and an opening wider than it to let go. The closing's targets stay the
    lesson's, below the level, so that the fingers go on closing until they stall."""
    if not cfg.finger_stall:
        return joints, joints
    floor = held + cfg.finger_stall * torch.rand((joints.shape[0], 1), generator=gen)
    fingers = joints[..., -1]
    inputs, targets = joints.clone(), joints.clone()
    inputs[..., -1] = torch.maximum(fingers, floor)
    stalled = fingers[:, :-1] <= floor
    targets[:, 1:, -1] = torch.where(stalled, torch.maximum(fingers[:, 1:], floor), fingers[:, 1:])
    return inputs, targets


def shifted_points(points: torch.Tensor, cfg: TrainConfig, gen: torch.Generator) -> torch.Tensor:
    """(B, T, 2k) attention points, each coordinate of each window moved by one Gaussian draw of std
    `cfg.point_shift` for all its steps: the scene's objects a little elsewhere, and the lesson's joints the same."""
    if not cfg.point_shift:
        return points
    return points + cfg.point_shift * torch.randn((points.shape[0], 1, points.shape[2]), generator=gen)


def glitched_points(points: torch.Tensor, cfg: TrainConfig, gen: torch.Generator) -> torch.Tensor:
    """(B, T, 2k) attention points as the core reads them: each point (its x and y together) of each step is, with
    probability `cfg.point_glitch`, the same point at a uniformly drawn step of its window, as a keypoint whose
    softmax ties between two places of the scene jumps to where it sits at another time. Inputs only: the point
    targets stay the lesson's."""
    if not cfg.point_glitch:
        return points
    b, t, c = points.shape
    pairs = points.reshape(b, t, c // 2, 2)
    hit = torch.rand((b, t, c // 2), generator=gen) < cfg.point_glitch
    source = torch.randint(t, (b, t, c // 2), generator=gen)
    elsewhen = torch.gather(pairs, 1, source[..., None].expand(b, t, c // 2, 2))
    return torch.where(hit[..., None], elsewhen, pairs).reshape(b, t, c)


def dropped_points(points: torch.Tensor, cfg: TrainConfig, gen: torch.Generator) -> torch.Tensor:
    """(B, T, 2k) attention points as the core reads them: each point (its x and y together) of each window is, with
    probability `cfg.point_drop`, uniform noise on [0, 1] drawn afresh at every step, a point that says nothing.
    Inputs only: the point targets stay the lesson's."""
    if not cfg.point_drop:
        return points
    b, t, c = points.shape
    hit = (torch.rand((b, 1, c // 2, 1), generator=gen) < cfg.point_drop).expand(b, t, c // 2, 2)
    noise = torch.rand((b, t, c // 2, 2), generator=gen, dtype=points.dtype)
    return torch.where(hit, noise, points.reshape(b, t, c // 2, 2)).reshape(b, t, c)


def on_grid(grid: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """(B, T, D): each window's mix at its share `weight` (B,) in [0, 1], linear between the two nearest of its
    grid's G mixes (B, T, G, D), solved at shares 0, 1 / (G - 1), ..., 1 (robot.mixes)."""
    b, t, g, d = grid.shape
    place = weight.clamp(0.0, 1.0) * (g - 1)
    low = place.floor().long().clamp(max=g - 2)
    index = low[:, None, None, None].expand(b, t, 1, d)
    below, above = grid.gather(2, index).squeeze(2), grid.gather(2, index + 1).squeeze(2)
    return below + (place - low)[:, None, None] * (above - below)


def mixed_lessons(points: torch.Tensor, joints: torch.Tensor, partner_points: torch.Tensor, partner_joints: torch.Tensor,
                  share: float, gen: torch.Generator, joint_spread: float = 0.0, beyond: float = 0.0,
                  grid: torch.Tensor | None = None, unsure: torch.Tensor | None = None, drift: float = 0.0,
                  drift_steps: torch.Tensor | None = None, unsure_rule: str = "share"
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(B, T, 2k) points and (B, T, D) joints of B windows, each with probability `share` replaced by
    lambda * itself + (1 - lambda) * its partner window (the same steps of another lesson), lambda ~ U(0, 1) per
    window (TrainConfig.mix), or lambda ~ U(-beyond, 1 + beyond) to go past the two lessons on their line
    (TrainConfig.mix_beyond); with the (B,) bool of the windows mixed, and the (B, T, D) offset to add to the input
    joints so that they lie at lambda + N(0, joint_spread) (clamped to [-beyond, 1 + beyond]) while the points and
    targets stay at lambda (TrainConfig.mix_joint_spread; zero without). With `grid` (B, T, G, D), each window's
    mixes with its partner where the hand is (TrainConfig.mix_space "hand"), the joints at lambda are read from it
    (on_grid) instead of mixed linearly. With `unsure` (B, T, 2k) bool, the point coordinates it marks in a mixed
    window are mixed at a share of their own, U(0, 1) per window (TrainConfig.mix_unsure_points), or with `unsure_rule`
    "pick" are its own lesson's with probability lambda, else its partner's (TrainConfig.mix_unsure_rule). With `drift` and
    `drift_steps` (B, T) bool, a mixed window's input points and joints at the steps marked lie at lambda + delta,
    delta ~ N(0, drift) per window (added to the joints' spread share), while its targets stay at lambda: a hand
    drifted along the stack's line, to be brought back (TrainConfig.mix_drift). Without them no draw is made."""
    b = points.shape[0]
    if not share:
        return points, joints, torch.zeros(b, dtype=torch.bool), torch.zeros_like(joints)
    weight = torch.rand(b, generator=gen) * (1 + 2 * beyond) - beyond
    mixed = torch.rand(b, generator=gen) < share
    weight = torch.where(mixed, weight, torch.ones(b))

    def joints_at(w: torch.Tensor) -> torch.Tensor:
        if grid is not None:
            return on_grid(grid, w)
        return w[:, None, None] * joints + (1 - w[:, None, None]) * partner_joints

    at_weight = joints_at(weight)
    offset = torch.zeros_like(joints)
    input_weight = weight
    if joint_spread:
        input_weight = (weight + joint_spread * torch.randn(weight.shape, generator=gen)).clamp(-beyond, 1.0 + beyond)
        offset = joints_at(input_weight) - at_weight
    w = weight[:, None, None]
    if drift and drift_steps is not None:
        delta = torch.where(mixed, drift * torch.randn(b, generator=gen), torch.zeros(b))
        marked = drift_steps[..., None]
        offset = torch.where(marked, joints_at((input_weight + delta).clamp(-beyond, 1.0 + beyond)) - at_weight, offset)
        w = torch.where(marked, (weight + delta).clamp(-beyond, 1.0 + beyond)[:, None, None], w)
    if unsure is not None:
        draw = torch.rand(b, generator=gen)
        own = torch.where(mixed, (draw < weight).to(weight.dtype) if unsure_rule == "pick" else draw, weight)[:, None, None]
        w = torch.where(unsure, own, w)
    return w * points + (1 - w) * partner_points, at_weight, mixed, offset
