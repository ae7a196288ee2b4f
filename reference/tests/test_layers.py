import math

import pytest
import torch

from reference.layers import InverseSpatialSoftmax, SpatialSoftmax
from reference.softmax_transform import SoftmaxTransform


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("row,col", [(0, 0), (3, 7), (9, 0), (5, 11)])
def test_spatial_softmax_single_hot_pixel_gives_its_grid_coordinate(dtype, row, col):
    h, w = 10, 12
    features = torch.zeros(1, 1, h, w, dtype=dtype)
    features[0, 0, row, col] = 0.01  # 100 in softmax units at temperature 1e-4: exp(-100) elsewhere
    points = SpatialSoftmax(temperature=1e-4)(features)
    assert points.shape == (1, 1, 2)
    torch.testing.assert_close(points[0, 0], torch.tensor([col / (w - 1), row / (h - 1)], dtype=dtype), atol=1e-12, rtol=0)


def test_spatial_softmax_uniform_input_gives_centre():
    points = SpatialSoftmax(temperature=1e-4)(torch.full((2, 3, 7, 9), 0.37, dtype=torch.float64))
    torch.testing.assert_close(points, torch.full((2, 3, 2), 0.5, dtype=torch.float64), atol=1e-12, rtol=0)


def test_spatial_softmax_is_stable_for_large_logits():
    # 50 / 1e-4 = 5e5: a naive exp overflows; max subtraction must keep it finite.
    features = torch.full((1, 1, 4, 4), 50.0)
    features[0, 0, 1, 2] = 50.002  # 20 softmax units above the rest: weight exp(-20) elsewhere
    points = SpatialSoftmax(temperature=1e-4)(features)
    assert torch.isfinite(points).all()
    torch.testing.assert_close(points[0, 0], torch.tensor([2 / 3, 1 / 3]), atol=1e-4, rtol=0)


def test_inverse_spatial_softmax_hand_computed():
    h, w = 5, 5
    heatmap = InverseSpatialSoftmax(h, w, heatmap_size=0.1)(torch.tensor([[[0.5, 0.25]]], dtype=torch.float64))
    assert heatmap.shape == (1, 1, h, w)
    # pixel (row 1, col 2) sits at (0.5, 0.25): peak 1; pixel (row 0, col 0) at (0, 0): exp(-(0.25 + 0.0625) / 0.1)
    assert heatmap[0, 0, 1, 2].item() == pytest.approx(1.0, abs=1e-15)
    assert heatmap[0, 0, 0, 0].item() == pytest.approx(math.exp(-(0.25 + 0.0625) / 0.1), rel=1e-14)


@pytest.fixture
def transform():
    return SoftmaxTransform(bins=2000, margin=0.05, sigma=0.01)


def test_softmax_transform_round_trip_within_half_a_bin(transform):
    values = torch.linspace(-0.05, 1.05, 10_001, dtype=torch.float64).reshape(-1, 1)
    decoded = transform.decode(transform.target_logits(values))
    assert (decoded - values).abs().max().item() <= transform.bin_width / 2 + 1e-12
    # the same through the distributions themselves
    decoded32 = transform.decode(transform.encode(values.float()))
    assert (decoded32.double() - values).abs().max().item() <= transform.bin_width / 2 + 1e-6


def test_softmax_transform_targets_sum_to_one_and_peak_at_value(transform):
    values = torch.rand(64, 8, dtype=torch.float64)
    target = transform.encode(values)
    assert target.shape == (64, 8, 2000)
    torch.testing.assert_close(target.sum(-1), torch.ones(64, 8, dtype=torch.float64), atol=1e-12, rtol=0)
    # Gaussian shape: one bin-width sigma away the density falls by exp(-1/2)
    v = torch.tensor([[0.5 + transform.bin_width / 2]], dtype=torch.float64)  # exactly a bin centre
    t = transform.encode(v)[0, 0]
    i = int(t.argmax())
    steps = round(transform.sigma / transform.bin_width)
    assert (t[i + steps] / t[i]).item() == pytest.approx(math.exp(-0.5 * (steps * transform.bin_width / transform.sigma) ** 2), rel=1e-9)


def test_softmax_transform_loss_has_zero_gradient_at_target(transform):
    values = torch.rand(4, 8, dtype=torch.float64)
    logits = (transform.target_logits(values) + 3.0).requires_grad_(True)  # a shift leaves the softmax unchanged
    loss = transform.loss(logits, values)
    loss.backward()
    assert loss.item() == pytest.approx(0.0, abs=1e-12)
    assert logits.grad.abs().max().item() < 1e-12
    other = transform.target_logits(torch.rand(4, 8, dtype=torch.float64)).requires_grad_(True)
    loss = transform.loss(other, values)
    loss.backward()
    assert loss.item() > 0.1 and other.grad.abs().max().item() > 1e-6


def test_softmax_transform_expectation_decode(transform):
    values = torch.linspace(0.1, 0.9, 33, dtype=torch.float64).reshape(-1, 1)
    decoded = transform.decode(transform.target_logits(values), mode="expectation")
    # far from the edges the Gaussian is symmetric, so its mean is the value itself
    torch.testing.assert_close(decoded, values, atol=1e-9, rtol=0)
    with pytest.raises(ValueError, match="unknown mode"):
        transform.decode(transform.target_logits(values), mode="median")


@pytest.mark.parametrize("bins, sigma", [(2000, 0.01), (2000, 0.002), (50, 0.05), (10, 0.1)])
def test_softmax_transform_loss_is_the_dense_kl(bins, sigma):
    """The banded loss equals KL(target || softmax(logits)) over every bin, values and gradients, also at the
    grid's edges and where the band would cover every bin."""
    transform = SoftmaxTransform(bins=bins, margin=0.05, sigma=sigma)
    torch.manual_seed(0)
    values = torch.cat([torch.rand(6, 8, dtype=torch.float64),
                        torch.tensor([[-0.05, 0.0, 1e-3, 0.5, 0.999, 1.0, 1.05, 1.05 - 1e-9]], dtype=torch.float64)])
    logits = (3.0 * torch.randn(7, 8, bins, dtype=torch.float64)).requires_grad_(True)
    log_target = torch.log_softmax(transform.target_logits(values), dim=-1)
    dense = (log_target.exp() * (log_target - torch.log_softmax(logits, dim=-1))).sum(-1).mean()
    (dense_grad,) = torch.autograd.grad(dense, logits)
    banded = transform.loss(logits, values)
    (banded_grad,) = torch.autograd.grad(banded, logits)
    assert banded.item() == pytest.approx(dense.item(), rel=1e-12, abs=1e-12)
    torch.testing.assert_close(banded_grad, dense_grad, rtol=0, atol=1e-13)


def test_softmax_transform_widened_per_joint_is_each_joint_s_own_gaussian_kl():
    """TrainConfig.finger_st_sigma: a width per joint; the banded loss is then, joint by joint, the dense KL against
    a Gaussian of that joint's width (written out here, not through target_logits)."""
    transform = SoftmaxTransform(bins=2000, margin=0.05, sigma=0.01)
    widths = torch.tensor([0.05] * 7 + [0.01], dtype=torch.float64)
    transform.widen(widths)
    assert transform.band == 2 * math.ceil(8 * 0.05 / transform.bin_width) + 1
    torch.manual_seed(1)
    values = torch.rand(5, 8, dtype=torch.float64)
    logits = (3.0 * torch.randn(5, 8, 2000, dtype=torch.float64)).requires_grad_(True)
    centres = -0.05 + (torch.arange(2000, dtype=torch.float64) + 0.5) * (1.1 / 2000)
    log_target = torch.log_softmax(-((centres - values[..., None]) / widths[:, None]) ** 2 / 2, dim=-1)
    dense = (log_target.exp() * (log_target - torch.log_softmax(logits, dim=-1))).sum(-1).mean()
    banded = transform.loss(logits, values)
    assert banded.item() == pytest.approx(dense.item(), rel=1e-10)
    (dense_grad,) = torch.autograd.grad(dense, logits)
    (banded_grad,) = torch.autograd.grad(transform.loss(logits, values), logits)
    torch.testing.assert_close(banded_grad, dense_grad, rtol=0, atol=1e-12)
