"""Re-expressing a model for other joint bounds.

A model reads and predicts joints normalised by its dataset's bounds. Lessons with a wider range of a joint (the
teacher's wrist turn) have other bounds, so a fine-tune from a model trained on the old ones would first have to
relearn that joint's scale and offset in every layer that touches it. `rebound` instead rewrites the two layers
that do, so that the model computes the same thing in joint units under the new bounds:

- input: with x_old = A x_new + B per joint (A = new span / old span, B = (new low - old low) / old span), the
  input weights' joint columns become W A and the input bias b + W B (exact);
- MSE head: y_new = (y_old - B) / A, a scaled and shifted last linear layer (exact wherever the LeakyReLU after it
  passes its input, as it does for every normalised joint above the new low bound);
- ST head: the logits of a new bin are the old logits at the same joint value, linearly interpolated between the
  two nearest old bins (edge rows beyond the old span), so the argmax is the old one's to within a bin of each.
"""

from __future__ import annotations

import numpy as np
import torch

from .model import DPLModel


def rebound(model: DPLModel, old: np.ndarray, new: np.ndarray) -> None:
    """In place: the model's joint input and joint head re-expressed from `old` joint bounds (2, D) to `new`."""
    old, new = np.asarray(old, dtype=np.float64), np.asarray(new, dtype=np.float64)
    d = model.config.joint_dim
    if old.shape != (2, d) or new.shape != (2, d):
        raise ValueError(f"rebound: joint bounds must be (2, {d}), got {old.shape} and {new.shape}")
    changed = np.flatnonzero((old != new).any(axis=0))
    if changed.size == 0:
        return
    span_old, span_new = old[1] - old[0], new[1] - new[0]
    scale, shift = span_new / span_old, (new[0] - old[0]) / span_old  # x_old = scale * x_new + shift
    with torch.no_grad():
        _rebound_input(model, torch.tensor(scale), torch.tensor(shift))
        head = model.joint_head[0]
        if model.softmax_transform is None:
            head.weight.div_(torch.tensor(scale, dtype=head.weight.dtype)[:, None])
            head.bias.sub_(torch.tensor(shift, dtype=head.bias.dtype)).div_(torch.tensor(scale, dtype=head.bias.dtype))
        else:
            _rebound_bins(model, head, changed, scale, shift)


def _rebound_input(model: DPLModel, scale: torch.Tensor, shift: torch.Tensor) -> None:
    core, d = model.core, model.config.joint_dim
    lstm = core.joints_lstm if hasattr(core, "joints_lstm") else core.lstm  # the LSTM core reads [points, joints]
    columns = lstm.weight_ih[:, -d:]
    lstm.bias_ih.add_((columns.double() @ shift.double()).to(lstm.bias_ih.dtype))
    columns.mul_(scale.to(columns.dtype))


def _rebound_bins(model: DPLModel, head: torch.nn.Linear, joints: np.ndarray, scale: np.ndarray,
                  shift: np.ndarray) -> None:
    st, bins = model.softmax_transform, model.config.st_bins
    centres = st.low + (np.arange(bins) + 0.5) * st.bin_width
    weight = head.weight.view(model.config.joint_dim, bins, -1)
    bias = head.bias.view(model.config.joint_dim, bins)
    for j in joints:
        # the old bin (fractional) whose centre is each new centre's joint value
        position = np.clip((scale[j] * centres + shift[j] - st.low) / st.bin_width - 0.5, 0.0, bins - 1.0)
        below = np.minimum(np.floor(position).astype(np.int64), bins - 2)
        upper = torch.from_numpy(position - below).to(weight.dtype)
        below_t = torch.from_numpy(below)
        old_w, old_b = weight[j].clone(), bias[j].clone()
        weight[j] = torch.lerp(old_w[below_t], old_w[below_t + 1], upper[:, None])
        bias[j] = torch.lerp(old_b[below_t], old_b[below_t + 1], upper)
