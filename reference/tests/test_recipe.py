"""EIPL's training recipe, item by item: initialisation, optimiser, and the
augmentation's ranges and semantics (one draw per sequence, targets clean)."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from reference.augment import (augment, dropped_points, glitched_points, grayscale, held_reading, mixed_lessons, on_grid,
                               random_erasing, shift_hue, shifted_joints, shifted_points, stalled_fingers)
from reference.config import MODEL_NAMES, TrainConfig, named_config
from reference.model import DPLModel, eipl_init, joint_mask
from reference.train import idle_points, ignore_points, load_checkpoint, mixed_window_feedback, train

NONE = dict(erasing_p=0.0, brightness=0.0, contrast=0.0, saturation=0.0, hue=0.0, image_noise_std=0.0, joint_noise_std=0.0)


def test_eipl_defaults():
    cfg = TrainConfig()
    assert (cfg.lr, cfg.adam_eps, cfg.joint_noise_std, cfg.image_noise_std) == (1e-3, 1e-7, 0.1, 0.02)
    assert (cfg.erasing_p, cfg.brightness, cfg.contrast, cfg.saturation, cfg.hue, cfg.init) == (0.5, 0.4, 0.4, 0.4, 0.04, "eipl")


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_eipl_initialisation_statistics(name):
    torch.manual_seed(0)
    model = DPLModel(named_config(name))
    eipl_init(model)
    for module in model.modules():
        if isinstance(module, nn.LSTMCell):
            hh = module.weight_hh.detach().double()
            torch.testing.assert_close(hh.T @ hh, torch.eye(hh.shape[1], dtype=torch.float64), atol=1e-5, rtol=0)
            assert not module.bias_ih.any() and not module.bias_hh.any()
            weights = [module.weight_ih]
        elif isinstance(module, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
            assert not module.bias.any()
            weights = [module.weight]
        else:
            continue
        for w in weights:
            fan_in, fan_out = nn.init._calculate_fan_in_and_fan_out(w)
            bound = math.sqrt(6.0 / (fan_in + fan_out))  # xavier-uniform: U(-bound, bound), std bound / sqrt(3)
            assert w.abs().max() <= bound
            if w.numel() >= 400:  # enough samples for the std to be within 15%
                assert w.std().item() == pytest.approx(bound / math.sqrt(3), rel=0.15)


def test_adam_epsilon_reaches_the_optimiser(tiny_data, tmp_path):
    cfg = TrainConfig(epochs=1, batch_size=2, checkpoint_every=1)
    train(named_config("sarnn", image_size=(24, 24)), tiny_data, tmp_path, cfg, progress=False)
    assert load_checkpoint(tmp_path)["optimizer"]["param_groups"][0]["eps"] == 1e-7


def test_hue_shift_rotates_primaries_and_keeps_grey():
    red = torch.tensor([1.0, 0.0, 0.0]).reshape(3, 1, 1)
    torch.testing.assert_close(shift_hue(red, torch.tensor(1 / 3)), torch.tensor([0.0, 1.0, 0.0]).reshape(3, 1, 1))
    torch.testing.assert_close(shift_hue(red, torch.tensor(2 / 3)), torch.tensor([0.0, 0.0, 1.0]).reshape(3, 1, 1))
    grey = torch.full((3, 4, 4), 0.4)
    torch.testing.assert_close(shift_hue(grey, torch.tensor(0.3)), grey)
    image = torch.rand(3, 8, 8)
    torch.testing.assert_close(shift_hue(image, torch.tensor(0.0)), image, atol=1e-6, rtol=0)


def test_random_erasing_one_rectangle_per_sequence_in_torchvisions_ranges():
    gen = torch.Generator().manual_seed(0)
    images = torch.ones(400, 3, 1, 20, 20)
    erased = random_erasing(images, 0.5, gen) == 0
    per_frame = erased.flatten(2).sum(-1).float()  # (N, T) erased pixels
    assert torch.all(per_frame == per_frame[:, :1]), "one rectangle for all frames of a sequence"
    assert torch.all(erased[:, 0] == erased[:, 1])
    share = per_frame[:, 0] / 400
    hit = share > 0
    assert 0.4 < hit.float().mean() < 0.6  # p = 0.5
    assert share[hit].min() >= 0.02 * 0.5 and share[hit].max() <= 0.33 * 1.2  # scale (0.02, 0.33), rounding of h, w


def test_colour_jitter_ranges_and_one_draw_per_sequence():
    gen = torch.Generator().manual_seed(1)
    cfg = TrainConfig(**{**NONE, "brightness": 0.4})
    images = torch.full((500, 2, 3, 4, 4), 0.5)
    out, _ = augment(images, torch.zeros(500, 2, 8), cfg, gen)
    factors = out[:, :, 0, 0, 0] / 0.5
    assert torch.all(factors[:, 0] == factors[:, 1])
    assert 0.6 <= factors.min() < 0.65 and 1.35 < factors.max() <= 1.4
    # contrast and saturation scale the distance from the frame's grey mean / the pixel's grey by [0.6, 1.4]
    for field in ("contrast", "saturation"):
        base = torch.rand(1, 1, 3, 4, 4).mul(0.5).add(0.25).expand(300, 1, 3, 4, 4)
        out, _ = augment(base, torch.zeros(300, 1, 8), TrainConfig(**{**NONE, field: 0.4}), gen)
        centre = grayscale(base).mean(dim=(-3, -2, -1), keepdim=True) if field == "contrast" else grayscale(base)
        ratio = ((out - centre) / (base - centre)).flatten(1).median(dim=1).values
        assert 0.6 <= ratio.min() < 0.65 and 1.35 < ratio.max() <= 1.4 + 1e-5, field


def test_noise_levels_and_clean_targets():
    gen = torch.Generator().manual_seed(2)
    images, joints = torch.full((4, 50, 3, 8, 8), 0.5), torch.full((4, 50, 8), 0.5)
    before = images.clone(), joints.clone()
    x_images, x_joints = augment(images, joints, TrainConfig(**{**NONE, "image_noise_std": 0.02, "joint_noise_std": 0.1}), gen)
    assert (x_images - 0.5).std().item() == pytest.approx(0.02, rel=0.05)
    assert (x_joints - 0.5).std().item() == pytest.approx(0.1, rel=0.05)
    assert torch.equal(images, before[0]) and torch.equal(joints, before[1]), "augment must not touch its inputs"


def test_a_lesson_mix_is_one_convex_combination_per_window_of_points_and_joints_alike():
    data = torch.Generator().manual_seed(1)
    points, joints = torch.rand(400, 50, 10, generator=data), torch.rand(400, 50, 8, generator=data)
    partner_points, partner_joints = torch.rand(400, 50, 10, generator=data), torch.rand(400, 50, 8, generator=data)
    gen = torch.Generator().manual_seed(0)
    mixed_points, mixed_joints, mixed, offset = mixed_lessons(points, joints, partner_points, partner_joints, 0.5, gen)
    # each window's weight, solved by least squares from its points, must explain every value of the window
    apart = points - partner_points
    weight = (((mixed_points - partner_points) * apart).sum(dim=(1, 2)) / (apart ** 2).sum(dim=(1, 2)))[:, None, None]
    assert torch.allclose(mixed_points, weight * points + (1 - weight) * partner_points, atol=1e-4)
    assert torch.allclose(mixed_joints, weight * joints + (1 - weight) * partner_joints, atol=1e-4)
    kept = torch.isclose(weight.flatten(), torch.ones(400), atol=1e-5)
    assert torch.equal(mixed, ~kept)  # the windows it says it mixed are those that changed
    assert not offset.any()  # no spread asked for
    assert 0.4 < kept.float().mean().item() < 0.6  # about half the windows are left alone
    assert weight[~kept].min().item() >= -1e-4 and weight[~kept].max().item() <= 1 + 1e-4
    assert weight[~kept].std().item() == pytest.approx((1 / 12) ** 0.5, rel=0.15)  # lambda ~ U(0, 1)
    # without a mix nothing changes and the generator is not drawn from, so earlier runs stay bit-identical
    before = gen.get_state()
    same_points, same_joints, none, offset = mixed_lessons(points, joints, partner_points, partner_joints, 0.0, gen)
    assert same_points is points and same_joints is joints and not none.any() and not offset.any()
    assert torch.equal(gen.get_state(), before)


def test_a_joint_spread_moves_the_input_joints_along_their_two_lessons_and_keeps_them_between():
    data = torch.Generator().manual_seed(3)
    points, joints = torch.rand(2000, 20, 10, generator=data), torch.rand(2000, 20, 8, generator=data)
    partner_points, partner_joints = torch.rand(2000, 20, 10, generator=data), torch.rand(2000, 20, 8, generator=data)
    _, mixed_joints, _, offset = mixed_lessons(points, joints, partner_points, partner_joints, 1.0,
                                               torch.Generator().manual_seed(0), joint_spread=0.2)
    # the input joints' own share, solved per window, is the target's share plus the spread, within [0, 1]
    apart = joints - partner_joints
    solve = lambda x: (((x - partner_joints) * apart).sum(dim=(1, 2)) / (apart ** 2).sum(dim=(1, 2)))
    target, spread = solve(mixed_joints), solve(mixed_joints + offset)
    assert torch.allclose(mixed_joints + offset, spread[:, None, None] * joints + (1 - spread[:, None, None]) * partner_joints, atol=1e-4)
    assert spread.min().item() >= -1e-4 and spread.max().item() <= 1 + 1e-4
    inside = (spread > 1e-3) & (spread < 1 - 1e-3)  # not clamped
    assert (spread - target)[inside].std().item() == pytest.approx(0.2, rel=0.1)
    assert abs((spread - target)[inside].mean().item()) < 0.02


def test_a_mix_beyond_draws_lambda_past_both_lessons_and_spreads_within_that():
    data = torch.Generator().manual_seed(4)
    points, joints = torch.rand(4000, 5, 4, generator=data), torch.rand(4000, 5, 3, generator=data)
    partner_points, partner_joints = torch.rand(4000, 5, 4, generator=data), torch.rand(4000, 5, 3, generator=data)
    mixed_points, mixed_joints, _, offset = mixed_lessons(points, joints, partner_points, partner_joints, 1.0,
                                                          torch.Generator().manual_seed(0), 0.1, beyond=0.25)
    apart = points - partner_points
    weight = ((mixed_points - partner_points) * apart).sum(dim=(1, 2)) / (apart ** 2).sum(dim=(1, 2))
    assert weight.min().item() == pytest.approx(-0.25, abs=0.01) and weight.max().item() == pytest.approx(1.25, abs=0.01)
    assert weight.std().item() == pytest.approx(1.5 / 12 ** 0.5, rel=0.05)  # U(-0.25, 1.25)
    japart = joints - partner_joints
    spread = ((mixed_joints + offset - partner_joints) * japart).sum(dim=(1, 2)) / (japart ** 2).sum(dim=(1, 2))
    assert spread.min().item() >= -0.25 - 1e-4 and spread.max().item() <= 1.25 + 1e-4


def test_a_grid_of_mixes_is_read_linearly_between_its_two_nearest_shares():
    # three shares 0, 0.5, 1 of a window whose joints are 0, 4 and 6 there: piecewise linear between them
    grid = torch.tensor([0.0, 4.0, 6.0])[None, None, :, None].expand(4, 2, 3, 1)
    read = on_grid(grid, torch.tensor([0.0, 0.25, 0.75, 1.0]))
    assert read[:, 0, 0].tolist() == [0.0, 2.0, 5.0, 6.0]


def test_a_hand_mix_takes_its_joints_from_the_grid_and_its_points_linearly():
    data = torch.Generator().manual_seed(5)
    points, joints = torch.rand(300, 6, 4, generator=data), torch.rand(300, 6, 3, generator=data)
    partner_points, partner_joints = torch.rand(300, 6, 4, generator=data), torch.rand(300, 6, 3, generator=data)
    bend = torch.rand(300, 6, 3, generator=data)  # the grid's midpoint, off the line between the two lessons
    grid = torch.stack([partner_joints, bend, joints], dim=2)
    mixed_points, mixed_joints, mixed, offset = mixed_lessons(points, joints, partner_points, partner_joints, 1.0,
                                                              torch.Generator().manual_seed(0), 0.2, grid=grid)
    apart = points - partner_points
    weight = ((mixed_points - partner_points) * apart).sum(dim=(1, 2)) / (apart ** 2).sum(dim=(1, 2))
    w = weight[:, None, None]
    low = torch.where(w < 0.5, partner_joints, bend)
    high = torch.where(w < 0.5, bend, joints)
    expected = low + (2 * w - torch.where(w < 0.5, 0.0, 1.0)) * (high - low)
    assert mixed.all() and torch.allclose(mixed_joints, expected, atol=1e-4)
    # the spread's input joints lie on the grid's path too: at each window's spread share, piecewise linear
    inputs = mixed_joints + offset
    assert offset.abs().max() > 0.01
    for k in range(3):
        s = torch.linspace(0, 1, 2001)
        path = on_grid(grid[k:k + 1].expand(2001, -1, -1, -1), s)
        assert (path - inputs[k]).abs().amax(dim=(1, 2)).min().item() < 2e-3


def _lessons_with_unsure_steps(n: int):
    """n random windows of 4 steps and their partners; steps 1 and 3 of the points are unsure."""
    data = torch.Generator().manual_seed(6)
    points, joints = torch.rand(n, 4, 2, generator=data), torch.rand(n, 4, 3, generator=data)
    partner_points, partner_joints = torch.rand(n, 4, 2, generator=data), torch.rand(n, 4, 3, generator=data)
    unsure = torch.tensor([[False, False], [True, True], [False, False], [True, True]]).expand(n, -1, -1)
    return points, joints, partner_points, partner_joints, unsure


def test_unsure_point_steps_read_a_share_of_their_own_and_the_rest_stay_at_lambda():
    points, joints, partner_points, partner_joints, unsure = _lessons_with_unsure_steps(500)
    mixed_points, mixed_joints, mixed, _ = mixed_lessons(points, joints, partner_points, partner_joints, 1.0,
                                                         torch.Generator().manual_seed(0), unsure=unsure)
    share = lambda x, steps: ((x - partner_points) * (points - partner_points))[:, steps].sum(dim=(1, 2)) / \
        ((points - partner_points) ** 2)[:, steps].sum(dim=(1, 2))
    weight, own = share(mixed_points, [0, 2]), share(mixed_points, [1, 3])
    japart = joints - partner_joints
    joint_share = ((mixed_joints - partner_joints) * japart).sum(dim=(1, 2)) / (japart ** 2).sum(dim=(1, 2))
    assert torch.allclose(weight, joint_share, atol=1e-4)  # sure steps: the joints' lambda
    assert torch.allclose(mixed_points[:, [1, 3]], own[:, None, None] * points[:, [1, 3]]
                          + (1 - own[:, None, None]) * partner_points[:, [1, 3]], atol=1e-4)
    assert torch.corrcoef(torch.stack([weight, own]))[0, 1].abs() < 0.15  # drawn apart from lambda
    assert own.min() >= -1e-4 and own.max() <= 1 + 1e-4


def test_unsure_points_picked_are_one_lessons_with_the_probability_of_its_share():
    points, joints, partner_points, partner_joints, unsure = _lessons_with_unsure_steps(4000)
    mixed_points, mixed_joints, mixed, _ = mixed_lessons(points, joints, partner_points, partner_joints, 1.0,
                                                         torch.Generator().manual_seed(0), beyond=0.25, unsure=unsure,
                                                         unsure_rule="pick")
    apart = joints - partner_joints
    weight = ((mixed_joints - partner_joints) * apart).sum(dim=(1, 2)) / (apart ** 2).sum(dim=(1, 2))
    own = (mixed_points[:, [1, 3]] == points[:, [1, 3]]).all(dim=(1, 2))
    partner = (mixed_points[:, [1, 3]] == partner_points[:, [1, 3]]).all(dim=(1, 2))
    assert bool((own ^ partner).all())  # each window's unsure steps are one lesson's points, not a blend
    assert torch.allclose(mixed_points[:, [0, 2]], weight[:, None, None] * points[:, [0, 2]]
                          + (1 - weight[:, None, None]) * partner_points[:, [0, 2]], atol=1e-4)  # sure: at lambda
    for low, high in ((-0.25, 0.0), (0.2, 0.4), (0.6, 0.8), (1.0, 1.25)):  # own lesson's with probability lambda
        band = (weight > low) & (weight < high)
        assert abs(own[band].float().mean().item() - min(max((low + high) / 2, 0.0), 1.0)) < 0.06


def test_the_pick_rule_needs_unsure_points():
    with pytest.raises(ValueError, match="mix_unsure_rule"):
        TrainConfig(mix=0.5, mix_unsure_rule="pick")
    with pytest.raises(ValueError, match="mix_unsure_rule"):
        TrainConfig(mix=0.5, mix_unsure_points=0.1, mix_unsure_rule="nearest")


def test_a_drift_moves_the_inputs_of_mixed_windows_at_its_steps_and_leaves_their_targets_at_lambda():
    data = torch.Generator().manual_seed(7)
    points, joints = torch.rand(2000, 4, 2, generator=data), torch.rand(2000, 4, 3, generator=data)
    partner_points, partner_joints = torch.rand(2000, 4, 2, generator=data), torch.rand(2000, 4, 3, generator=data)
    steps = torch.tensor([False, False, True, True]).expand(2000, -1)
    mixed_points, mixed_joints, mixed, offset = mixed_lessons(points, joints, partner_points, partner_joints, 0.75,
                                                              torch.Generator().manual_seed(0), beyond=1.0,
                                                              drift=0.1, drift_steps=steps)
    share = lambda x, y, py, at: ((x - py) * (y - py))[:, at].sum(dim=(1, 2)) / ((y - py) ** 2)[:, at].sum(dim=(1, 2))
    weight = share(mixed_joints, joints, partner_joints, [0, 1, 2, 3])  # the targets: lambda at every step
    assert torch.allclose(share(mixed_points, points, partner_points, [0, 1]), weight, atol=1e-4)
    assert offset[:, :2].abs().max() == 0  # before the drift's first step, inputs at lambda
    drifted_points = share(mixed_points, points, partner_points, [2, 3])
    drifted_joints = share(mixed_joints + offset, joints, partner_joints, [2, 3])
    assert torch.allclose(drifted_points, drifted_joints, atol=1e-4)  # points and joints drift together
    delta = drifted_points - weight
    assert delta[~mixed].abs().max() < 1e-5 and (~mixed).sum() > 300  # the lessons themselves never drift
    assert delta[mixed].std().item() == pytest.approx(0.1, rel=0.1) and delta[mixed].mean().abs() < 0.01
    # without the drift nothing is drawn: the same windows as a call that never heard of it
    plain = mixed_lessons(points, joints, partner_points, partner_joints, 0.75, torch.Generator().manual_seed(0),
                          beyond=1.0, drift_steps=steps)
    assert torch.equal(plain[1], mixed_joints) and torch.equal(plain[2], mixed)


def test_mixed_windows_get_their_own_feedback_share_and_the_others_keep_the_runs():
    mixed = torch.tensor([True, False, True])
    shares = mixed_window_feedback(0.5, mixed, 1.0, 4)
    assert torch.equal(shares, torch.tensor([[1.0] * 4, [0.5] * 4, [1.0] * 4]))
    per_joint = mixed_window_feedback(torch.tensor([0.0, 0.0, 0.0, 0.5]), mixed, 0.75, 4)  # --feedback-joints
    assert torch.equal(per_joint[1], torch.tensor([0.0, 0.0, 0.0, 0.5]))
    assert torch.equal(per_joint[0], torch.full((4,), 0.75))


@pytest.mark.parametrize("fields, message", [({"mix": 1.5}, "share"), ({"mix": 0.5}, "frozen vision"),
                                             ({"mix_feedback": 1.0}, "no mix"), ({"mix_joint_spread": 0.1}, "no mix"),
                                             ({"mix_beyond": 0.2}, "no mix"),
                                             ({"mix": 0.5, "mix_feedback": 1.5, "freeze_vision_after": 1}, "share")])
def test_a_lesson_mix_must_be_a_share_and_needs_frozen_vision(fields, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**fields)


def test_point_shift_moves_each_windows_points_by_one_draw_per_coordinate():
    points = torch.rand(64, 50, 10)
    gen = torch.Generator().manual_seed(0)
    moved = shifted_points(points, TrainConfig(point_shift=0.01), gen)
    offset = moved - points
    assert torch.allclose(offset, offset[:, :1].expand_as(offset), atol=1e-6)  # the same for every step of a window
    assert offset[:, 0].std().item() == pytest.approx(0.01, rel=0.1)  # 640 draws
    assert offset[:, 0].abs().min().item() > 0  # every coordinate of every window moves
    # without a shift nothing moves and the generator is not drawn from, so earlier runs stay bit-identical
    before = gen.get_state()
    assert torch.equal(shifted_points(points, TrainConfig(), gen), points)
    assert torch.equal(gen.get_state(), before)


def test_point_glitch_takes_a_share_of_the_points_from_another_step_of_the_same_window():
    points = torch.rand(32, 50, 10)
    gen = torch.Generator().manual_seed(0)
    read = glitched_points(points, TrainConfig(point_glitch=0.2), gen)
    pairs, read_pairs = points.reshape(32, 50, 5, 2), read.reshape(32, 50, 5, 2)
    changed = (read_pairs != pairs).any(-1)
    assert torch.equal(changed, (read_pairs != pairs).all(-1))  # x and y jump together
    # 8,000 draws at 0.2, of which 1 in 50 lands on its own step and changes nothing
    assert changed.float().mean().item() == pytest.approx(0.2 * 49 / 50, abs=0.015)
    # every changed point is that point at some step of its own window
    b, t, k = torch.nonzero(changed, as_tuple=True)
    same_point = (pairs[b, :, k] == read_pairs[b, t, k][:, None]).all(-1)
    assert same_point.any(1).all()
    before = gen.get_state()
    assert torch.equal(glitched_points(points, TrainConfig(), gen), points)
    assert torch.equal(gen.get_state(), before)
    with pytest.raises(ValueError, match="point_glitch"):
        TrainConfig(point_glitch=1.5)


def test_point_drop_makes_a_share_of_the_points_noise_for_a_whole_window():
    points = torch.full((400, 50, 10), 2.0)  # outside [0, 1], so that every replaced coordinate shows
    gen = torch.Generator().manual_seed(0)
    read = dropped_points(points, TrainConfig(point_drop=0.2), gen)
    pairs = read.reshape(400, 50, 5, 2)
    dropped = pairs < 1.5
    assert torch.equal(dropped, dropped[:, :1, :, :1].expand_as(dropped))  # x and y, every step of the window
    assert dropped[:, 0, :, 0].float().mean().item() == pytest.approx(0.2, abs=0.02)  # 2,000 draws
    noise = pairs[dropped]
    assert noise.min().item() >= 0.0 and noise.max().item() <= 1.0
    assert noise.std().item() == pytest.approx(12 ** -0.5, rel=0.05)  # uniform on [0, 1], drawn per step
    assert torch.equal(read[~dropped.reshape(400, 50, 10)], points[~dropped.reshape(400, 50, 10)])
    before = gen.get_state()
    assert torch.equal(dropped_points(points, TrainConfig(), gen), points)
    assert torch.equal(gen.get_state(), before)
    with pytest.raises(ValueError, match="point_drop"):
        TrainConfig(point_drop=-0.1)


@pytest.mark.parametrize("name", ["sarnn", "hsarnn"])
def test_ignored_points_no_longer_move_the_core(name):
    torch.manual_seed(0)
    model = DPLModel(named_config(name))
    dims = 2 * model.config.k_points
    cache, joints = torch.rand(3, 2, 20, dims), torch.rand(2, 20, model.config.joint_dim)
    points = torch.rand(2, 20, dims)
    at_mean = points.clone()
    at_mean[..., [4, 5, 8, 9]] = cache.flatten(0, 2).mean(0)[[4, 5, 8, 9]]
    with torch.no_grad():
        before = model.run_core(at_mean, joints)[0]
        columns = ignore_points(model, torch.optim.Adam(model.parameters()), cache, (2, 4))
        assert columns.tolist() == [4, 5, 8, 9]
        # whatever the ignored points read, the core answers as it did with them at their mean
        torch.testing.assert_close(model.run_core(points, joints)[0], before, atol=1e-6, rtol=0)
        torch.testing.assert_close(model.run_core(points.index_fill(-1, columns, 0.0), joints)[0], before,
                                   atol=1e-6, rtol=0)
    bias = model.core.points_reader.bias_ih.clone()
    ignore_points(model, torch.optim.Adam(model.parameters()), cache, (2, 4))
    assert torch.equal(model.core.points_reader.bias_ih, bias)  # a resumed run folds nothing twice


def test_idle_points_are_those_that_stay_put_across_the_lessons_first_frames():
    # three lessons, four points: one follows the stack along x, one along y, one idles within 0.06, one within 0.12
    first = torch.tensor([[[0.2, 0.5], [0.5, 0.2], [0.50, 0.50], [0.30, 0.30]],
                          [[0.4, 0.5], [0.5, 0.4], [0.53, 0.52], [0.38, 0.38]],
                          [[0.6, 0.5], [0.5, 0.6], [0.48, 0.54], [0.30, 0.42]]])
    assert idle_points(first) == (2,)
    assert idle_points(first, spread=0.13) == (2, 3)
    with pytest.raises(ValueError, match="must place the cups apart"):
        idle_points(first[:, 2:3])
    with pytest.raises(ValueError, match="expected"):
        idle_points(first[0])


def test_ignored_points_stay_unread_through_training_frozen_late(tiny_data, tmp_path):
    cfg = TrainConfig(epochs=3, batch_size=2, checkpoint_every=1, freeze_vision_after=1, cache_copies=2,
                      ignored_points=(1,), ema=0.9)
    train(named_config("hsarnn", image_size=(24, 24)), tiny_data, tmp_path, cfg, progress=False)
    ckpt = load_checkpoint(tmp_path)
    for weights in (ckpt["model"]["core.points_lstm.weight_ih"], ckpt["ema"]["core.points_lstm.weight_ih"]):
        # Adam's moments from epoch 0 cleared too, and the moving average (the exported weights) folded alike
        assert not weights[:, 2:4].any() and weights[:, :2].abs().min() > 0
    with pytest.raises(ValueError, match="ignored_points"):
        TrainConfig(ignored_points=(1,))  # needs a frozen vision
    with pytest.raises(ValueError, match="ignored_points"):
        train(named_config("hsarnn", image_size=(24, 24)), tiny_data, tmp_path / "past",
              TrainConfig(epochs=1, freeze_vision_after=1, ignored_points=(5,)), progress=False)


def test_joint_shift_moves_only_the_named_joints_by_one_draw_per_window():
    joints = torch.rand(400, 50, 8)
    gen = torch.Generator().manual_seed(0)
    mask = joint_mask((7,), 8, "joint")
    offset = shifted_joints(joints, mask, TrainConfig(joint_shift=0.15), gen) - joints
    assert torch.allclose(offset, offset[:, :1].expand_as(offset), atol=1e-6)  # the same for every step of a window
    assert torch.equal(offset[..., :7], torch.zeros_like(offset[..., :7]))  # the arm's joints untouched
    assert offset[:, 0, 7].std().item() == pytest.approx(0.15, rel=0.1)  # 400 draws
    assert offset[:, 0, 7].abs().min().item() > 0
    before = gen.get_state()  # no shift: nothing moves, nothing drawn, so earlier runs stay bit-identical
    assert torch.equal(shifted_joints(joints, mask, TrainConfig(), gen), joints)
    assert torch.equal(gen.get_state(), before)


def _lessons_that_hold_cups(windows: int) -> torch.Tensor:
    """Joints whose fingers (the last) read 0.1 while they hold a cup (steps 10 to 39 of 50), 0.9 open, with a
    dip to 0.05 as they open (the overshoot) and rising steps between."""
    joints = torch.rand(windows, 50, 8)
    fingers = torch.full((50,), 0.9)
    fingers[6:10] = torch.tensor([0.7, 0.5, 0.3, 0.15])
    fingers[10:40] = 0.1
    fingers[40:44] = torch.tensor([0.05, 0.3, 0.6, 0.8])
    joints[..., 7] = fingers
    return joints


def test_the_held_reading_is_the_fingers_level_on_a_held_cup():
    assert held_reading(_lessons_that_hold_cups(3)).item() == pytest.approx(0.1)


def test_stalled_fingers_read_and_are_told_to_stay_at_one_level_per_window_until_they_open():
    joints = _lessons_that_hold_cups(400)
    gen = torch.Generator().manual_seed(0)
    inputs, targets = stalled_fingers(joints, torch.tensor(0.1), TrainConfig(finger_stall=0.5), gen)
    assert torch.equal(inputs[..., :7], joints[..., :7]) and torch.equal(targets[..., :7], joints[..., :7])
    floors = inputs[:, 20, 7]  # mid-hold: the stalled reading itself
    assert floors.min().item() >= 0.1 and floors.max().item() <= 0.6
    assert floors.mean().item() == pytest.approx(0.35, abs=0.02)  # U(0.1, 0.6) over 400 windows
    assert torch.equal(inputs[..., 7], torch.maximum(joints[..., 7], floors[:, None]))
    # the targets: the lesson's while the fingers are open or closing, down to the last step above the level (the
    # command that closes them onto the cup); the level while they are stalled, as the next reading would be;
    # the lesson's again once its opening passes the level
    stalled = joints[:, :-1, 7] <= floors[:, None]
    expected = torch.where(stalled, torch.maximum(joints[:, 1:, 7], floors[:, None]), joints[:, 1:, 7])
    assert torch.equal(targets[:, 1:, 7], expected)
    assert torch.equal(targets[:, :7, 7], joints[:, :7, 7])  # open, and closing from 0.9 to 0.5
    assert torch.equal(targets[:, 12:40, 7], floors[:, None].expand(-1, 28))  # the hold
    assert torch.equal(targets[:, 44:, 7], joints[:, 44:, 7])  # open again
    before = gen.get_state()  # none: nothing moves, nothing drawn, so earlier runs stay bit-identical
    none = stalled_fingers(joints, torch.tensor(0.1), TrainConfig(), gen)
    assert none[0] is joints and none[1] is joints and torch.equal(gen.get_state(), before)
    with pytest.raises(ValueError, match="finger_stall: -0.1 is negative"):
        TrainConfig(finger_stall=-0.1)


def test_a_negative_joint_shift_is_refused():
    with pytest.raises(ValueError, match="joint_shift: -0.1 is negative"):
        TrainConfig(joint_shift=-0.1)
