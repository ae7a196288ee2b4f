"""Building blocks of the model family: attention, encoders, image decoder."""

from __future__ import annotations

import torch
from torch import nn


def at_least_float32(x: torch.Tensor) -> torch.Tensor:
    """Promotes half precision to float32 and keeps float64, for steps that amplify rounding."""
    return x if x.dtype == torch.float64 else x.float()


def pixel_grid(height: int, width: int, like: torch.Tensor) -> torch.Tensor:
    """(H*W, 2) [0,1] pixel coordinates [x, y], x along columns, y along rows, row-major.

    Built as i / (n - 1) in the working dtype (not a float32 buffer cast up) so
    that an f64 engine can reproduce it to the last bit.
    """
    ys = torch.arange(height, dtype=like.dtype, device=like.device) / (height - 1)
    xs = torch.arange(width, dtype=like.dtype, device=like.device) / (width - 1)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1)


class SpatialSoftmax(nn.Module):
    """Feature maps (N, C, H, W) -> expected pixel coordinates (N, C, 2) as [x, y].

    A softmax over each map at `temperature`, then the expectation of the grid.
    The logits are promoted to float32: at temperature 1e-4 rounding of the
    input is amplified 1e4-fold. `torch.softmax` subtracts the max, so the
    exponentials cannot overflow.
    """

    def __init__(self, temperature: float) -> None:
        super().__init__()
        self.temperature = temperature

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        n, c, h, w = features.shape
        features = at_least_float32(features)
        attention = torch.softmax(features.reshape(n, c, h * w) / self.temperature, dim=-1)
        return attention @ pixel_grid(h, w, attention)


class InverseSpatialSoftmax(nn.Module):
    """Points (N, C, 2) -> Gaussian heatmaps (N, C, H, W): exp(-|g - p|^2 / heatmap_size)."""

    def __init__(self, height: int, width: int, heatmap_size: float) -> None:
        super().__init__()
        self.height, self.width = height, width
        self.heatmap_size = heatmap_size

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        grid = pixel_grid(self.height, self.width, points)
        squared = ((grid - points.unsqueeze(2)) ** 2).sum(-1)  # (N, C, H*W)
        heatmap = torch.exp(-squared / self.heatmap_size)
        return heatmap.reshape(points.shape[0], points.shape[1], self.height, self.width)


def conv_encoder(out_channels: int, slope: float) -> nn.Sequential:
    """EIPL's encoder: three unpadded stride-1 3x3 convs 3->16->32->out, LeakyReLU after each.

    In-place activations: on 2 CPU cores they cut a training epoch by about a third.
    """
    return nn.Sequential(
        nn.Conv2d(3, 16, 3),
        nn.LeakyReLU(slope, inplace=True),
        nn.Conv2d(16, 32, 3),
        nn.LeakyReLU(slope, inplace=True),
        nn.Conv2d(32, out_channels, 3),
        nn.LeakyReLU(slope, inplace=True),
    )


def image_decoder(in_channels: int, slope: float) -> nn.Sequential:
    """EIPL's decoder: three transposed 3x3 convs in->32->16->3, LeakyReLU after each."""
    return nn.Sequential(
        nn.ConvTranspose2d(in_channels, 32, 3),
        nn.LeakyReLU(slope, inplace=True),
        nn.ConvTranspose2d(32, 16, 3),
        nn.LeakyReLU(slope, inplace=True),
        nn.ConvTranspose2d(16, 3, 3),
        nn.LeakyReLU(slope, inplace=True),
    )
