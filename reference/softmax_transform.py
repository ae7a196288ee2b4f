"""The Softmax Transformation: each joint as a distribution over bins."""

from __future__ import annotations

import math

import torch
from torch import nn

from .layers import at_least_float32


class SoftmaxTransform(nn.Module):
    """Encodes normalised joints into soft one-hot targets and decodes logits back.

    `bins` bins of equal width span [-margin, 1 + margin] of the normalised
    joint range. The target of a value v is a softmax of
    -(centre - v)^2 / (2 sigma^2) over the bin centres: Gaussian-shaped, sums to
    one exactly, and is reached exactly by logits equal to that exponent, so the
    loss has zero gradient at the target.
    """

    def __init__(self, bins: int, margin: float, sigma: float) -> None:
        super().__init__()
        self.bins = bins
        self.sigma = sigma
        self.low, self.high = -margin, 1.0 + margin
        self.bin_width = (self.high - self.low) / bins
        # the target falls below exp(-32) of its peak (1e-14) beyond 8 sigma: the loss's target terms need only the
        # bins within that band of the value, which is a seventh of the bins at the defaults
        self.band = min(bins, 2 * math.ceil(8.0 * sigma / self.bin_width) + 1)

    def widen(self, widths: torch.Tensor) -> None:
        """A target width per joint, (D,), in place of the one sigma (training only: no weight depends on it)."""
        self.sigma = widths[:, None]
        self.band = min(self.bins, 2 * math.ceil(8.0 * float(widths.max()) / self.bin_width) + 1)

    def centres(self, like: torch.Tensor, index: torch.Tensor | None = None) -> torch.Tensor:
        """Bin centres low + (i + 0.5) * width, of every bin or of the bins at `index`, in the working dtype."""
        if index is None:
            index = torch.arange(self.bins, device=like.device)
        return self.low + (index.to(like.dtype) + 0.5) * self.bin_width

    def target_logits(self, values: torch.Tensor, centres: torch.Tensor | None = None) -> torch.Tensor:
        """(..., D) normalised values -> (..., D, bins) logits whose softmax is the target (over `centres`, (..., D, n),
        when given: the loss's band)."""
        centres = self.centres(values) if centres is None else centres
        return -((centres - values.unsqueeze(-1)) ** 2) / (2.0 * self.sigma**2)

    def encode(self, values: torch.Tensor) -> torch.Tensor:
        """(..., D) -> (..., D, bins) target distributions."""
        return torch.softmax(self.target_logits(values), dim=-1)

    def loss(self, logits: torch.Tensor, values: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
        """Mean over joints of KL(target || softmax(logits)), each term times `weight` (..., D) when given.

        With t the target and z the logits, KL = sum_b t_b (log t_b - z_b) + logsumexp(z): the target's terms are
        taken over the `band` bins around each value (outside it t is below 1e-14 of its peak, and the band's target
        is renormalised), the normaliser over all bins. The same number as the dense formula to about 1e-12, in a
        third of the time: this loss was half of an ST model's training step."""
        logits, values = at_least_float32(logits), at_least_float32(values)
        nearest = ((values - self.low) / self.bin_width).floor().long()
        first = (nearest - self.band // 2).clamp(0, self.bins - self.band)
        index = first.unsqueeze(-1) + torch.arange(self.band, device=values.device)
        with torch.no_grad():
            log_target = torch.log_softmax(self.target_logits(values, self.centres(values, index)), dim=-1)
            target = log_target.exp()
        kl = (target * (log_target - logits.gather(-1, index))).sum(-1) + torch.logsumexp(logits, dim=-1)
        return kl.mean() if weight is None else (weight * kl).mean()

    def decode(self, logits: torch.Tensor, mode: str = "argmax") -> torch.Tensor:
        """(..., D, bins) -> (..., D): the argmax bin's centre (the paper's rule) or the expectation."""
        centres = self.centres(logits)
        if mode == "argmax":
            return centres[logits.argmax(-1)]
        if mode == "expectation":
            return torch.softmax(logits, dim=-1) @ centres
        raise ValueError(f"SoftmaxTransform.decode: unknown mode {mode!r}")
