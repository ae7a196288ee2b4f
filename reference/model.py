"""The model family: SARNN, HSARNN, SARNNST and HSARNNST are one `DPLModel`
built from the parts in `layers`, `cores` and `softmax_transform`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from .config import ModelConfig
from .cores import HierarchicalCore, LSTMCore, State
from .layers import InverseSpatialSoftmax, SpatialSoftmax, at_least_float32, conv_encoder, image_decoder
from .softmax_transform import SoftmaxTransform


@dataclass
class SequenceOutput:
    """Teacher-forced outputs over T steps; index t predicts time t + 1."""

    joint_out: torch.Tensor  # (N, T, D) values, or (N, T, D, B) logits for ST
    joints: torch.Tensor  # (N, T, D) decoded, normalised
    enc_points: torch.Tensor  # (N, T, 2k) attention points of the input images
    dec_points: torch.Tensor  # (N, T, 2k) predicted points of the next image
    images: torch.Tensor  # (N, T, 3, H, W) predicted next images, or (N, S, 3, H, W) at `image_steps` only
    image_steps: torch.Tensor | None = None  # the steps whose next image was predicted; None: every step


@dataclass
class StepOutput:
    """One closed-loop step."""

    joints: torch.Tensor  # (N, D) next joints, decoded, normalised
    points: torch.Tensor  # (N, 2k) predicted next attention points
    enc_points: torch.Tensor  # (N, 2k) attention points of the input image
    image: torch.Tensor | None  # (N, 3, H, W) predicted next image; None in control-only mode
    joint_distribution: torch.Tensor | None  # (N, D, B) softmax over bins for ST models
    state: State


class DPLModel(nn.Module):
    """Deep-predictive-learning model: attention encoder, recurrent core, heads, image decoder."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        k, d, slope = config.k_points, config.joint_dim, config.leaky_slope
        self.pos_encoder = conv_encoder(k, slope)
        self.spatial_softmax = SpatialSoftmax(config.temperature)
        self.im_encoder = conv_encoder(k, slope)
        if config.core == "lstm":
            self.core: LSTMCore | HierarchicalCore = LSTMCore(2 * k, d, config.hidden_dim)
        else:
            self.core = HierarchicalCore(2 * k, d, config.modality_dim, config.union_dim)
        if config.joint_head == "softmax":
            self.softmax_transform: SoftmaxTransform | None = SoftmaxTransform(config.st_bins, config.st_margin, config.st_sigma)
            self.joint_head = nn.Sequential(nn.Linear(self.core.joints_features, d * config.st_bins))
        else:
            self.softmax_transform = None
            self.joint_head = nn.Sequential(nn.Linear(self.core.joints_features, d), nn.LeakyReLU(slope))
        self.point_head = nn.Sequential(nn.Linear(self.core.points_features, 2 * k), nn.LeakyReLU(slope))
        self.heatmap = InverseSpatialSoftmax(*config.feature_size, config.heatmap_size)
        self.decoder_image = image_decoder(k, slope)

    # Per-frame parts: independent of the recurrent state, so training runs them batched over time.
    def encode_points(self, images: torch.Tensor) -> torch.Tensor:
        """(M, 3, H, W) in [0,1] -> (M, 2k) attention points [x1, y1, x2, y2, ...]."""
        # float32 even under autocast: the spatial softmax amplifies rounding of its input 1e4-fold.
        with torch.autocast(images.device.type, enabled=False):
            return self.spatial_softmax(self.pos_encoder(at_least_float32(images))).flatten(1)

    def encode_features(self, images: torch.Tensor) -> torch.Tensor:
        """(M, 3, H, W) -> (M, k, H-6, W-6) image features."""
        return self.im_encoder(images)

    def decode_image(self, points: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """Predicted points (M, 2k) and current features -> predicted next image (M, 3, H, W)."""
        heatmap = self.heatmap(points.reshape(points.shape[0], -1, 2))
        return self.decoder_image(heatmap.to(features.dtype) * features)

    def initial_state(self, batch_size: int, like: torch.Tensor | None = None) -> State:
        """Zero state of the core, in `like`'s dtype and device (else float32 on the model's device)."""
        ref = like if like is not None else next(self.parameters())
        return tuple(torch.zeros(batch_size, n, dtype=ref.dtype, device=ref.device) for n in self.core.state_sizes)

    def heads(self, points_hidden: torch.Tensor, joints_hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Core outputs (..., units) -> (joint head output (..., D) or logits (..., D, B), predicted points (..., 2k))."""
        joint_out = self.joint_head(joints_hidden)
        if self.softmax_transform is not None:
            joint_out = joint_out.unflatten(-1, (self.config.joint_dim, self.config.st_bins))
        return joint_out, self.point_head(points_hidden)

    def recurrent_step(self, points: torch.Tensor, joints: torch.Tensor, state: State) -> tuple[torch.Tensor, torch.Tensor, State]:
        """(points (N, 2k), joints (N, D), state) -> (joint head output, predicted points, new state)."""
        points_hidden, joints_hidden, state = self.core(points, joints, state)
        return *self.heads(points_hidden, joints_hidden), state

    def decode_joints(self, joint_out: torch.Tensor) -> torch.Tensor:
        """Joint head output -> normalised joints (identity for the linear head)."""
        if self.softmax_transform is None:
            return joint_out
        return self.softmax_transform.decode(joint_out, self.config.st_decode)

    def forward(self, images: torch.Tensor, joints: torch.Tensor, state: State | None = None,
                image_steps: torch.Tensor | None = None, feedback: float | torch.Tensor = 0.0) -> SequenceOutput:
        """Teacher forcing over a sequence: images (N, T, 3, H, W) in [0,1], joints (N, T, D) normalised.

        `image_steps` (S,) limits the image encoder and decoder to those steps: they feed nothing back, so a
        training run that takes its image loss on a subset of steps need not compute the rest.
        `feedback` in [0, 1] mixes the model's own (detached, decoded) prediction into each step's joint input,
        x_t <- (1 - feedback) x_t + feedback y_(t-1), as the closed loop feeds back the joints its commands
        reached (scheduled sampling); 0 is pure teacher forcing. A tensor (D,) gives each joint its own share."""
        n, t = joints.shape[:2]
        frames = images.flatten(0, 1)
        enc_points = self.encode_points(frames).reshape(n, t, -1)
        decoded = images if image_steps is None else images[:, image_steps]
        features = self.encode_features(decoded.flatten(0, 1))
        joint_out, dec, _ = self.run_core(enc_points, joints, state, feedback)
        dec_decoded = dec if image_steps is None else dec[:, image_steps]
        pred_images = self.decode_image(dec_decoded.flatten(0, 1), features).reshape(decoded.shape)
        return SequenceOutput(joint_out, self.decode_joints(joint_out), enc_points, dec, pred_images, image_steps)

    def run_core(self, enc_points: torch.Tensor, joints: torch.Tensor, state: State | None = None,
                 feedback: float | torch.Tensor = 0.0, heads: bool = True) -> tuple[torch.Tensor | None, torch.Tensor | None, State]:
        """The recurrent core over encoded points (N, T, 2k) and joints (N, T, D): (joint head output, predicted
        points, final state), the heads batched over time; `heads=False` returns the state only (burn-in).
        The core and the heads stay float32 under autocast: the joints are the output, and bf16 keeps three digits."""
        n, t = joints.shape[:2]
        with torch.autocast(joints.device.type, enabled=False):
            joints = at_least_float32(joints)
            if state is None:
                state = self.initial_state(n, joints)
            share = torch.as_tensor(feedback, dtype=joints.dtype, device=joints.device)
            feeding = bool(share.any())
            # fed back, each step's heads run anyway (their decoded guess is the next input), so per step their outputs
            # (joint head output, points) are kept; teacher forced, the core's (points, joints features), for the heads
            # to run once, batched over time
            per_step = []
            x = joints[:, 0]
            for i in range(t):
                hp, hj, state = self.core(enc_points[:, i].to(joints.dtype), x, state)
                per_step.append(self.heads(hp, hj) if feeding else (hp, hj))
                if i + 1 < t:
                    x = joints[:, i + 1]
                    if feeding:
                        x = torch.lerp(x, self.decode_joints(per_step[-1][0].detach()), share)
            if not heads:
                return None, None, state
            stacked = [torch.stack(parts, dim=1) for parts in zip(*per_step)]
            joint_out, dec = stacked if feeding else self.heads(*stacked)
        return joint_out, dec, state

    def warm_state(self, images: torch.Tensor, joints: torch.Tensor, state: State | None = None) -> State:
        """The core's state after teacher forcing over images (N, T, 3, H, W) and joints (N, T, D); no heads run.
        Training on windows of a sequence starts each window from this state over the steps before it (burn-in)."""
        n, t = joints.shape[:2]
        return self.run_core(self.encode_points(images.flatten(0, 1)).reshape(n, t, -1), joints, state, heads=False)[2]

    def step(self, image: torch.Tensor, joints: torch.Tensor, state: State | None = None, with_image: bool = True) -> StepOutput:
        """One closed-loop step: image (N, 3, H, W) in [0,1], joints (N, D) normalised.

        `with_image=False` is the control-only mode: the image encoder and decoder
        do not affect the joint command, so they are skipped.
        """
        if state is None:
            state = self.initial_state(image.shape[0], joints)
        enc_points = self.encode_points(image).to(joints.dtype)
        joint_out, points, state = self.recurrent_step(enc_points, joints, state)
        pred_image = self.decode_image(points, self.encode_features(image)) if with_image else None
        distribution = torch.softmax(joint_out, dim=-1) if self.softmax_transform is not None else None
        return StepOutput(self.decode_joints(joint_out), points, enc_points, pred_image, distribution, state)


def joint_mask(joints: Sequence[int] | None, dim: int, what: str, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """(dim,) ones at the named joint indices (None: every joint), zeros elsewhere: which joints a feedback share
    applies to. An index outside [0, dim) is an error naming `what`."""
    if joints is None:
        return torch.ones(dim, dtype=dtype)
    for index in joints:
        if not 0 <= index < dim:
            raise ValueError(f"{what} {index} is not among the {dim} joints")
    return torch.zeros(dim, dtype=dtype).index_fill_(0, torch.tensor(list(joints), dtype=torch.long), 1.0)


def eipl_init(model: nn.Module) -> None:
    """EIPL's initialisation (eipl/model/SARNN.py, "Tensorflow/Keras-like"): xavier-uniform weights and zero biases
    for every convolution, transposed convolution and linear layer; LSTM cells' input weights xavier-uniform,
    recurrent weights orthogonal, biases zero."""
    for module in model.modules():
        if isinstance(module, nn.LSTMCell):
            nn.init.xavier_uniform_(module.weight_ih)
            nn.init.orthogonal_(module.weight_hh)
            nn.init.zeros_(module.bias_ih)
            nn.init.zeros_(module.bias_hh)
        elif isinstance(module, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
            nn.init.xavier_uniform_(module.weight)
            nn.init.zeros_(module.bias)
