import numpy as np
import pytest
import torch

from reference.config import named_config
from reference.model import DPLModel
from reference.onnx_export import export_onnx, state_names


@pytest.mark.parametrize("name", ["sarnn", "hsarnnst"])
@pytest.mark.parametrize("with_image", [True, False])
def test_onnx_step_carries_state_like_the_reference(name, with_image, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    torch.manual_seed(2)
    model = DPLModel(named_config(name, image_size=(32, 32))).eval()
    export_onnx(model, tmp_path / "step.onnx", with_image=with_image)
    session = ort.InferenceSession(str(tmp_path / "step.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["image", "joints", *state_names(model)]
    state = model.initial_state(1)
    onnx_state = [s.numpy() for s in state]
    for t in range(3):
        image, joints = torch.rand(1, 3, 32, 32), torch.rand(1, 8)
        with torch.no_grad():
            expected = model.step(image, joints, state, with_image=with_image)
        outputs = session.run(None, {"image": image.numpy(), "joints": joints.numpy(),
                                     **dict(zip(state_names(model), onnx_state))})
        state, onnx_state = expected.state, outputs[3 if with_image else 2:]
        np.testing.assert_allclose(outputs[0], expected.joints.numpy(), atol=1e-5)
        np.testing.assert_allclose(outputs[1], expected.points.numpy(), atol=1e-5)
        if with_image:
            np.testing.assert_allclose(outputs[2], expected.image.numpy(), atol=1e-5)
        for a, e in zip(onnx_state, state):
            np.testing.assert_allclose(a, e.numpy(), atol=1e-5)
