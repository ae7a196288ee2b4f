"""Recurrent cores. A core maps (points, joints, state) to one hidden vector
that the point head reads, one that the joint head reads, and the new state.
States are flat tuples of (batch, units) tensors, so they export as plain
inputs and outputs (ONNX, the Rust engine)."""

from __future__ import annotations

import torch
from torch import nn

State = tuple[torch.Tensor, ...]


class LSTMCore(nn.Module):
    """SARNN's core: one LSTMCell over [points, joints]; both heads read its hidden state."""

    def __init__(self, points_dim: int, joint_dim: int, hidden_dim: int) -> None:
        super().__init__()
        self.lstm = nn.LSTMCell(points_dim + joint_dim, hidden_dim)
        self.state_sizes = (hidden_dim, hidden_dim)  # (h, c)
        self.points_features = self.joints_features = hidden_dim

    @property
    def points_reader(self) -> nn.LSTMCell:
        """The cell whose first inputs are the points."""
        return self.lstm

    def forward(self, points: torch.Tensor, joints: torch.Tensor, state: State) -> tuple[torch.Tensor, torch.Tensor, State]:
        h, c = self.lstm(torch.cat([points, joints], dim=-1), state)
        return h, h, (h, c)


class HierarchicalCore(nn.Module):
    """The hierarchical RNN of the paper: Modality LSTMs under a Union LSTM.

    The paper: "One Modality RNN receives visual information k_t and the other
    receives motion information a_t, and then each Modality RNN predicts their
    values at the next time (k_{t+1}, a_{t+1}) independently. The hidden state
    of each Modality RNN is input to Union RNN, and the predicted internal state
    at the next time is fed back to Modality RNN."

    One step, with [.,.] concatenation:
        h_k, c_k = LSTM_k(k_t, (f_k, c_k'))           points modality
        h_a, c_a = LSTM_a(a_t, (f_a, c_a'))           joints modality
        h_u, c_u = LSTM_u([h_k, h_a], (h_u', c_u'))   union
        f_k = tanh(W_k h_u + b_k),  f_a = tanh(W_a h_u + b_a)
    The point head reads h_k and the joint head h_a (each modality predicts its
    own next value); f_k and f_a, the Union's projected prediction, replace the
    modalities' hidden states at the next step (tanh keeps them in an LSTM
    hidden state's (-1, 1) range). The cell states c_k, c_a stay the
    modalities' own. State: (f_k, c_k, f_a, c_a, h_u, c_u).
    """

    def __init__(self, points_dim: int, joint_dim: int, modality_dim: int, union_dim: int) -> None:
        super().__init__()
        self.points_lstm = nn.LSTMCell(points_dim, modality_dim)
        self.joints_lstm = nn.LSTMCell(joint_dim, modality_dim)
        self.union_lstm = nn.LSTMCell(2 * modality_dim, union_dim)
        self.to_points_state = nn.Linear(union_dim, modality_dim)
        self.to_joints_state = nn.Linear(union_dim, modality_dim)
        self.state_sizes = (modality_dim, modality_dim, modality_dim, modality_dim, union_dim, union_dim)
        self.points_features = self.joints_features = modality_dim

    @property
    def points_reader(self) -> nn.LSTMCell:
        """The cell whose inputs are the points."""
        return self.points_lstm

    def forward(self, points: torch.Tensor, joints: torch.Tensor, state: State) -> tuple[torch.Tensor, torch.Tensor, State]:
        fk, ck, fa, ca, hu, cu = state
        hk, ck = self.points_lstm(points, (fk, ck))
        ha, ca = self.joints_lstm(joints, (fa, ca))
        hu, cu = self.union_lstm(torch.cat([hk, ha], dim=-1), (hu, cu))
        fk = torch.tanh(self.to_points_state(hu))
        fa = torch.tanh(self.to_joints_state(hu))
        return hk, ha, (fk, ck, fa, ca, hu, cu)
