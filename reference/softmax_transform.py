"""The Softmax Transformation: each joint as a distribution over bins."""

from __future__ import annotations

import torch
import torch.nn.functional as F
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

    def centres(self, like: torch.Tensor) -> torch.Tensor:
        """Bin centres low + (i + 0.5) * width, computed in the working dtype."""
        index = torch.arange(self.bins, dtype=like.dtype, device=like.device)
        return self.low + (index + 0.5) * self.bin_width

    def target_logits(self, values: torch.Tensor) -> torch.Tensor:
        """(..., D) normalised values -> (..., D, bins) logits whose softmax is the target."""
        return -((self.centres(values) - values.unsqueeze(-1)) ** 2) / (2.0 * self.sigma**2)

    def encode(self, values: torch.Tensor) -> torch.Tensor:
        """(..., D) -> (..., D, bins) target distributions."""
        return torch.softmax(self.target_logits(values), dim=-1)

    def loss(self, logits: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
        """Mean over joints of KL(target || softmax(logits)), through log_softmax."""
        log_target = torch.log_softmax(self.target_logits(at_least_float32(values)), dim=-1)
        log_pred = torch.log_softmax(at_least_float32(logits), dim=-1)
        kl = F.kl_div(log_pred, log_target, reduction="none", log_target=True).sum(-1)
        return kl.mean()

    def decode(self, logits: torch.Tensor, mode: str = "argmax") -> torch.Tensor:
        """(..., D, bins) -> (..., D): the argmax bin's centre (the paper's rule) or the expectation."""
        centres = self.centres(logits)
        if mode == "argmax":
            return centres[logits.argmax(-1)]
        if mode == "expectation":
            return torch.softmax(logits, dim=-1) @ centres
        raise ValueError(f"SoftmaxTransform.decode: unknown mode {mode!r}")
