"""ONNX export of one closed-loop step, with the recurrent state as explicit inputs and outputs."""

from __future__ import annotations

import os

import torch
from torch import nn

from .model import DPLModel


class StepGraph(nn.Module):
    """(image (1, 3, H, W), joints (1, D) normalised, *state) -> (joints, points, [image,] *new_state)."""

    def __init__(self, model: DPLModel, with_image: bool) -> None:
        super().__init__()
        self.model, self.with_image = model, with_image

    def forward(self, image: torch.Tensor, joints: torch.Tensor, *state: torch.Tensor):
        out = self.model.step(image, joints, tuple(state), with_image=self.with_image)
        head = (out.joints, out.points, out.image) if self.with_image else (out.joints, out.points)
        return (*head, *out.state)


def state_names(model: DPLModel) -> list[str]:
    return [f"state{i}" for i in range(len(model.core.state_sizes))]


def export_onnx(model: DPLModel, path: str | os.PathLike, with_image: bool = True) -> None:
    model = model.eval()
    h, w = model.config.image_size
    state = model.initial_state(1)
    inputs = (torch.rand(1, 3, h, w), torch.rand(1, model.config.joint_dim), *state)
    outputs = ["next_joints", "next_points", *(["next_image"] if with_image else []), *[f"new_{n}" for n in state_names(model)]]
    torch.onnx.export(StepGraph(model, with_image), inputs, str(path), input_names=["image", "joints", *state_names(model)],
                      output_names=outputs, dynamo=False)
