import pytest
import torch

from reference.config import MODEL_NAMES, ModelConfig, named_config
from reference.model import DPLModel
from reference.rollout import rollout

# Hand-computed parameter counts for D=8, k=5, 64x64:
#   encoders 2 x (448 + 4640 + 1445) + decoder (1472 + 4624 + 435)            = 19,597
#   SARNN LSTMCell(18->50) 4*50*(18+50) + 2*4*50                               = 14,000
#   hierarchical: LSTMCell(10->50) 12,400, LSTMCell(8->50) 12,000,
#                 union LSTMCell(100->20) 9,760, two Linear(20->50) 2,100     = 36,260
#   heads: joints Linear(50->8) 408 or ST Linear(50->8*2000) 816,000; points Linear(50->10) 510
EXPECTED_PARAMETERS = {
    "sarnn": 19_597 + 14_000 + 408 + 510,  # 34,515, EIPL's SARNN
    "hsarnn": 19_597 + 36_260 + 408 + 510,
    "sarnnst": 19_597 + 14_000 + 816_000 + 510,
    "hsarnnst": 19_597 + 36_260 + 816_000 + 510,
}


def test_sarnn_has_eipl_parameter_count():
    assert sum(p.numel() for p in DPLModel(named_config("sarnn")).parameters()) == 34_515


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_parameter_counts(name):
    assert sum(p.numel() for p in DPLModel(named_config(name)).parameters()) == EXPECTED_PARAMETERS[name]


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_each_config_builds_and_steps(name):
    torch.manual_seed(0)
    model = DPLModel(named_config(name)).eval()
    state = model.initial_state(2)
    out = model.step(torch.rand(2, 3, 64, 64), torch.rand(2, 8), state)
    assert out.joints.shape == (2, 8) and out.points.shape == (2, 10) and out.enc_points.shape == (2, 10)
    assert out.image.shape == (2, 3, 64, 64)
    assert len(out.state) == len(state) and all(s.shape == r.shape for s, r in zip(out.state, state))
    if name.endswith("st"):
        assert out.joint_distribution.shape == (2, 8, 2000)
        torch.testing.assert_close(out.joint_distribution.sum(-1), torch.ones(2, 8))
        # argmax decode returns bin centres inside the margin-extended range
        assert ((out.joints >= -0.05) & (out.joints <= 1.05)).all()
    else:
        assert out.joint_distribution is None
    assert torch.isfinite(out.joints).all() and ((out.points >= -1) & (out.points <= 2)).all()
    control = model.step(torch.rand(2, 3, 64, 64), torch.rand(2, 8), state, with_image=False)
    assert control.image is None


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_teacher_forced_sequence_equals_stepping(name):
    """forward() batches the encoders over time; stepping one frame at a time must give the same numbers."""
    torch.manual_seed(1)
    model = DPLModel(named_config(name, image_size=(20, 24))).double().eval()
    images, joints = torch.rand(2, 6, 3, 20, 24, dtype=torch.float64), torch.rand(2, 6, 8, dtype=torch.float64)
    with torch.no_grad():
        seq = model(images, joints)
    stepped = rollout(model, images, joints, feedback=0.0)
    torch.testing.assert_close(seq.joints, stepped.joints, atol=1e-12, rtol=0)
    torch.testing.assert_close(seq.dec_points, stepped.points, atol=1e-12, rtol=0)
    torch.testing.assert_close(seq.images, stepped.images, atol=1e-12, rtol=0)


def test_config_round_trips_through_json_and_rejects_unknown_fields():
    config = named_config("hsarnnst", joint_dim=7, image_size=(48, 40))
    assert ModelConfig.from_json(config.to_json()) == config
    with pytest.raises(ValueError, match="unknown fields"):
        ModelConfig.from_dict({"name": "sarnn", "hiden_dim": 3})
    with pytest.raises(ValueError, match="unknown model"):
        named_config("lstm")


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_bf16_autocast_leaves_the_joint_path_in_float32(name):
    """Training's bf16 autocast may round the image encoder and decoder only: the points come from a float32
    encoder and the core and heads run in float32, so the joint outputs match a float32 pass to round-off."""
    torch.manual_seed(0)
    model = DPLModel(named_config(name, image_size=(24, 24))).eval()
    images, joints = torch.rand(2, 5, 3, 24, 24), torch.rand(2, 5, 8)
    with torch.no_grad():
        plain = model(images, joints)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            mixed = model(images, joints)
    assert mixed.joint_out.dtype == torch.float32
    torch.testing.assert_close(mixed.joint_out, plain.joint_out, rtol=0, atol=1e-6)
    assert mixed.images.dtype == torch.bfloat16  # the decoder did run in bf16


@pytest.mark.parametrize("name", MODEL_NAMES)
@pytest.mark.parametrize("feedback", [0.5, 1.0])
def test_feedback_in_training_is_the_rollout_it_imitates(name, feedback):
    """forward(feedback=f) feeds back its own predictions exactly as reference.rollout steps the model."""
    torch.manual_seed(1)
    model = DPLModel(named_config(name, image_size=(24, 24))).eval()
    images, joints = torch.rand(2, 6, 3, 24, 24), torch.rand(2, 6, 8)
    with torch.no_grad():
        trained = model(images, joints, feedback=feedback)
        stepped = rollout(model, images, joints, feedback=feedback, with_image=False)
    torch.testing.assert_close(trained.joints, stepped.joints, rtol=0, atol=1e-5)
    assert not torch.allclose(trained.joints, model(images, joints).joints)  # feedback did change the inputs


def test_rollout_feeds_back_only_the_named_joints():
    """fed_joints=[7]: the gripper's own prediction comes back, the arm gets the recorded joints, as a loop by hand."""
    torch.manual_seed(2)
    model = DPLModel(named_config("sarnnst", image_size=(24, 24))).double().eval()
    images, joints = torch.rand(2, 6, 3, 24, 24, dtype=torch.float64), torch.rand(2, 6, 8, dtype=torch.float64)
    with torch.no_grad():
        state, x, expected = None, joints[:, 0], []
        for t in range(6):
            out = model.step(images[:, t], x, state, with_image=False)
            state = out.state
            expected.append(out.joints)
            if t + 1 < 6:
                x = joints[:, t + 1].clone()
                x[:, 7] = out.joints[:, 7]
        torch.testing.assert_close(rollout(model, images, joints, with_image=False, fed_joints=[7]).joints,
                                   torch.stack(expected, 1), rtol=0, atol=1e-12)
        torch.testing.assert_close(rollout(model, images, joints, with_image=False, fed_joints=[]).joints,
                                   model(images, joints).joints, rtol=0, atol=1e-12)
        with pytest.raises(ValueError, match="fed joint 8"):
            rollout(model, images, joints, with_image=False, fed_joints=[8])


@pytest.mark.parametrize("name", ["sarnn", "hsarnn"])  # an untrained ST head's argmax stands at one bin
def test_standstills_find_each_waypoint_and_time_the_departure_as_teacher_forcing_does(name):
    """reference.rollout.standstills against model.forward (the batched teacher-forced path, not the step loop)
    over the lesson to a waypoint with its frame repeated: each waypoint's first step, the lesson's last rest left
    out, and the first held step whose command is `leave` away from the frame on any joint."""
    from reference.rollout import standstills
    from reference.train import REST_CHANGE

    torch.manual_seed(4)
    model = DPLModel(named_config(name, image_size=(24, 24))).double().eval()
    images, joints = torch.rand(1, 12, 3, 24, 24, dtype=torch.float64), torch.rand(1, 12, 8, dtype=torch.float64)
    joints[0, 4:7, :-1] = joints[0, 3, :-1] + REST_CHANGE / 4  # a waypoint from step 4 (the fingers may move)
    joints[0, 10:, :-1] = joints[0, 9, :-1]  # the lesson's last rest, to its end: not a waypoint
    steps, feedback = 5, 0.5
    with torch.no_grad():
        frames = torch.cat([torch.arange(5), torch.full((steps,), 4)])
        held = model(images[:, frames], joints[:, frames], feedback=feedback).joints[0, 4:]
    distance = (held - joints[0, 4]).abs().amax(-1)
    assert distance.min() < distance.max()  # the commands wander while the scene stands still
    leave = float(distance.min() + distance.max()) / 2  # some held steps are that far away, some not
    found = standstills(model, images, joints, steps, feedback, leave)
    assert [(f.sequence, f.step) for f in found] == [(0, 4)]
    assert found[0].departure == int((distance > leave).nonzero()[0])
    assert standstills(model, images, joints, steps, feedback, float(distance.max()) + 1)[0].departure is None
    assert standstills(model, images, joints, steps, feedback, 0.0)[0].departure == 0
