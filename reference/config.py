"""Typed configurations: the model family and the training presets."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any, Literal

MODEL_NAMES = ("sarnn", "hsarnn", "sarnnst", "hsarnnst")

# Upper bounds on a model config, checked before anything is allocated, so that an artifact that
# asks for too much is refused by name instead of exhausting memory. The Rust engine checks the same
# (src/config.rs, `limits`); they sit far above the paper's sizes (64x64, 8 joints, 5 points, 50, 2000).
LIMITS = {"image_side": 512, "joint_dim": 64, "k_points": 64, "hidden_dim": 4096, "modality_dim": 4096,
          "union_dim": 4096, "st_bins": 100_000, "values": 1 << 28}  # values: any one tensor or buffer


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a model; stored verbatim in the artifact.

    Defaults follow EIPL's SARNN (ogata-lab/eipl) and DESIGN.md.
    """

    name: str = "sarnn"
    joint_dim: int = 8
    k_points: int = 5
    image_size: tuple[int, int] = (64, 64)  # (height, width)
    # Recurrent core. "lstm": SARNN's single LSTMCell of `hidden_dim` units.
    # "hierarchical": Modality LSTMs of `modality_dim` units for points and
    # joints, and a Union LSTM of `union_dim` units over them.
    core: Literal["lstm", "hierarchical"] = "lstm"
    hidden_dim: int = 50
    modality_dim: int = 50
    union_dim: int = 20
    # Joint head. "linear": Linear(hidden -> D) + LeakyReLU, as SARNN.
    # "softmax": the Softmax Transformation, D distributions over `st_bins`.
    joint_head: Literal["linear", "softmax"] = "linear"
    st_bins: int = 2000
    st_margin: float = 0.05  # the bins span [-margin, 1 + margin]
    st_sigma: float = 0.01  # target width, normalised joint units (about 18 bins)
    st_decode: Literal["argmax", "expectation"] = "argmax"
    temperature: float = 1e-4
    heatmap_size: float = 0.1
    leaky_slope: float = 0.3

    def __post_init__(self) -> None:
        object.__setattr__(self, "image_size", tuple(int(s) for s in self.image_size))
        if self.core not in ("lstm", "hierarchical"):
            raise ValueError(f"ModelConfig.core: unknown core {self.core!r}")
        if self.joint_head not in ("linear", "softmax"):
            raise ValueError(f"ModelConfig.joint_head: unknown head {self.joint_head!r}")
        if self.st_decode not in ("argmax", "expectation"):
            raise ValueError(f"ModelConfig.st_decode: unknown decode {self.st_decode!r}")
        h, w = self.image_size
        if h < 7 or w < 7:
            raise ValueError(f"ModelConfig.image_size: {self.image_size} is below 7x7, the three 3x3 convs need more")
        if max(h, w) > LIMITS["image_side"]:
            raise ValueError(f"ModelConfig.image_size: {self.image_size} is above the bound {LIMITS['image_side']} per side")
        for name in ("joint_dim", "k_points", "hidden_dim", "modality_dim", "union_dim", "st_bins"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ModelConfig.{name} must be a positive integer, got {value!r}")
            if value > LIMITS[name]:
                raise ValueError(f"ModelConfig.{name}: {value} is above the bound {LIMITS[name]}")
        for name, strictly in (("temperature", True), ("heatmap_size", True), ("st_sigma", True),
                               ("st_margin", False), ("leaky_slope", False)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and (value > 0 if strictly else value >= 0)):
                raise ValueError(f"ModelConfig.{name} must be finite and {'positive' if strictly else 'not negative'}, got {value!r}")
        for what, values in self._largest_buffers().items():
            if values > LIMITS["values"]:
                raise ValueError(f"ModelConfig: {what} would hold {values} values, above the bound {LIMITS['values']}")

    def _largest_buffers(self) -> dict[str, int]:
        """The largest tensors and engine buffers this config implies, as src/config.rs computes them."""
        h, w = self.image_size
        k, d = self.k_points, self.joint_dim
        features = self.hidden_dim if self.core == "lstm" else self.modality_dim
        joint_out = d * self.st_bins if self.joint_head == "softmax" else d
        widest = max(self.hidden_dim, self.modality_dim, self.union_dim)
        return {"joint_head.0.weight": joint_out * features, "an LSTM weight": 4 * widest * max(widest, 2 * k + d),
                "the conv scratch": max(k, 32) * 9 * (h + 4) * (w + 4), "the image buffer": 3 * h * w}

    @property
    def feature_size(self) -> tuple[int, int]:
        """Size of the encoders' feature maps: three unpadded 3x3 convs."""
        h, w = self.image_size
        return (h - 6, w - 6)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ModelConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"ModelConfig: unknown fields {unknown}")
        return cls(**data)

    @classmethod
    def from_json(cls, text: str) -> "ModelConfig":
        return cls.from_dict(json.loads(text))


def named_config(name: str, **overrides: Any) -> ModelConfig:
    """One of the paper's four models: H = hierarchical core, ST = Softmax Transformation."""
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r}; choose one of {', '.join(MODEL_NAMES)}")
    core = "hierarchical" if name.startswith("h") else "lstm"
    head = "softmax" if name.endswith("st") else "linear"
    return ModelConfig(name=name, core=core, joint_head=head, **overrides)


@dataclass(frozen=True)
class TrainConfig:
    """Training hyper-parameters. Defaults are EIPL's recipe as its SARNN tutorials run it
    (eipl/tutorials/*/sarnn/bin/train.py, eipl/data/dataset.py, eipl/model/SARNN.py); README, "Training",
    lists where the presets deviate."""

    epochs: int = 2000
    lr: float = 1e-3
    # Cosine decay of the learning rate from `lr` at epoch `lr_decay_start` (0: constant, as EIPL) to
    # `lr * lr_final_factor` over `lr_decay_epochs` epochs, then constant: fixed in epochs, not in the run's
    # length, so a run resumed with more epochs keeps the rates it already used.
    lr_decay_start: int = 0
    lr_decay_epochs: int = 1000
    lr_final_factor: float = 0.1
    adam_eps: float = 1e-7
    batch_size: int = 3  # sequences per optimiser step
    image_loss_weight: float = 0.1
    joint_loss_weight: float = 1.0
    point_loss_weight: float = 0.1
    point_loss_ramp_epochs: int = 100  # EIPL's "s"-curve ramp of the point loss from 0
    # Share of the steps whose predicted next image enters the image loss (a fresh random subset per batch); the
    # image encoder and decoder run only there. EIPL: 1 (every step).
    image_loss_share: float = 1.0
    # Optimiser steps on windows of `window` steps instead of whole sequences (0: whole sequences, as EIPL): more
    # updates per frame seen. A window not at a sequence's start first runs the core, without gradients, over up to
    # `burn_in` steps before it, so its state is not a cold start mid-motion.
    window: int = 0
    burn_in: int = 0
    # Every sequence's windows start at the same steps in an epoch, and a batch holds the windows of one start, so
    # that its burn-in is min(start, burn_in) for each: with burn_in >= the sequence's length every window is warmed
    # from the lesson's first step. Otherwise a window mid-lesson sees only burn_in steps of its past (a core trained
    # so cannot learn to hold what its reach saw through a carry of 70 steps; README, "The ladder", thirty-fifth
    # sitting).
    aligned_windows: bool = False
    # Windows per sequence and epoch that start at step 0, where the closed loop starts from a zero state with the
    # lessons' joints all at rest, so that only the points can tell it where the stack is (1: the one every epoch
    # has). The extra ones are batched apart, so the others keep their burn-in.
    start_windows: int = 1
    # Share of the model's own prediction mixed into each step's joint input (reference.model.DPLModel.forward),
    # ramped in linearly over `feedback_ramp_epochs` from epoch `feedback_start`: the closed loop feeds back what its
    # commands reached, and a model trained only on recorded joints drifts away once its own errors come back
    # (0: teacher forcing, EIPL). Like the decay, fixed in epochs, so it can be switched on when a run is resumed.
    feedback: float = 0.0
    feedback_ramp_epochs: int = 0
    feedback_start: int = 0
    feedback_joints: tuple[int, ...] = ()  # the joints fed back (joint indices); empty: all
    # From epoch `freeze_vision_after` on (0: never), the image encoders and decoder are frozen and only the
    # recurrent core and the heads train, on the attention points of `cache_copies` augmented copies of every
    # sequence, encoded once: a window update then costs the core alone, tens of times less, and the joints
    # (what the closed loop needs) get that many more updates. The image loss is not taken while frozen.
    freeze_vision_after: int = 0
    cache_copies: int = 8
    # While frozen, each window's cached attention points (inputs and point targets alike) are moved by a constant
    # N(0, point_shift) per coordinate ([0, 1] scale of the 58-pixel map: 0.017 a pixel, about 9 mm at the cups),
    # with the joints left as they are, so that the core learns to repeat its lesson when the cups are a few
    # millimetres from where it was taught (0: no shift, as EIPL).
    point_shift: float = 0.0
    # While frozen, each attention point the core reads is, with this probability per step, the same point at
    # another step of its window (targets unchanged): a point whose softmax ties between two places (as one does
    # at C, nineteenth sitting) jumps between them from step to step, and the MSE cores answer each jump (0: none).
    point_glitch: float = 0.0
    # While frozen, each attention point the core reads is, with this probability per window, replaced by uniform
    # noise on [0, 1] at every step of the window (targets unchanged), so that the core cannot lean on any one point:
    # at C two of the borrowed vision's points sit on bare table and jump about, and pinned they mend HSARNN there
    # (twentieth sitting) (0: none).
    point_drop: float = 0.0
    # While frozen, the core does not read these attention points (indices): their input weights are set to zero,
    # what they contributed on average over the lessons folded into the bias, and they read zero in training, so
    # that the core learns from the others and the closed loop cannot move it through them. At C two of the
    # borrowed vision's points idle on bare table and jump between two places there (twentieth sitting).
    ignored_points: tuple[int, ...] = ()
    # Each window's (or sequence's) joint input at the `joint_shift_joints` (empty: all) moved by a constant
    # N(0, joint_shift) per joint ([0, 1] scale), over the i.i.d. noise, targets clean: a reading that is off by
    # the same amount for a while, as the fingers' opening on a held cup is (the cup's radius plus the hand's
    # offset from its axis along the fingers, which the cups' placement moves), so that the model does not time
    # its moves by such a reading (0: none, as EIPL).
    joint_shift: float = 0.0
    joint_shift_joints: tuple[int, ...] = ()
    # Each window's (or sequence's) fingers (the last joint) stall at the lessons' reading on a held cup plus one
    # draw of U(0, finger_stall) ([0, 1] scale): the input reads no lower, and the targets after a stalled step are
    # held there too (reference.augment.stalled_fingers). Fingers that close on a cup off the hand's axis along
    # them stall wider (the far finger meets the wall at radius + offset, about 1 mm of reading per mm), and a
    # model that replays its lesson meets cups standing up to 6 mm from the lesson's (0: none, as EIPL).
    finger_stall: float = 0.0
    # The share of windows (or sequences) in which the arm stands still for a while: the frame at one random trained
    # step repeats U(1, hold_steps) more times, and the lesson goes on after it. The scripted teacher's phases keep
    # their timing to a step, so a model can tell which cup comes next by the clock alone; it then places a cup it
    # took late (its own fingers hesitating) where the next one goes. A pause ties the phase to what was done, not
    # to the time. The pause's commands are not taught (the joint loss skips them): taught to stay, the first
    # version's HSARNNST stood still for good after its first cup (README, "The ladder", thirteenth sitting).
    # What it sees and its points are, since the scene stands still too (0: none, as EIPL).
    hold: float = 0.0
    hold_steps: int = 20
    # The pause only where the lesson's arm stands (nearly) still anyway (reference.train.resting_steps): the scripted
    # teacher's waypoints, where the arm of an ST model in closed loop comes to rest and can stay for good (SARNNST
    # at C: 60 steps at the lift above the third cup, README, "The ladder", twenty-fifth sitting). Paused there, the
    # lesson shows that the arm goes on however long it stood (False: anywhere among the trained steps).
    hold_at_rest: bool = False
    # Weight of the joint loss where a joint's target moves more than reference.train.ACTION_CHANGE of its range in
    # one step: only fingers commanded at once move that fast (hsarnn collect --gripper-step). An ST model unsure
    # of the step at which to act puts a share of its mass on acting at each of several steps; under the argmax it
    # then never acts (it stands at the grasp for good). Weighted W times, acting a step early costs less than
    # waiting, and the mass at the lesson's step grows (1: none, as EIPL).
    action_weight: float = 1.0
    # While frozen, the share of windows that are a mix of two lessons: lambda * this lesson + (1 - lambda) * another,
    # lambda uniform in [0, 1], for the cached points and the joints alike (inputs and targets), so that the core
    # is shown what lies between its lessons; the other lesson is one of its nearest in joint space
    # (reference.train.nearest_lessons). It assumes lessons whose phases share their timing (the scripted
    # teacher's do, to a step) and points that move linearly with the objects (0: none, as EIPL).
    mix: float = 0.0
    # The share of the model's own prediction in the joint input of the mixed windows (None: the run's `feedback`).
    # In closed loop the joints come from the model itself, and a core that interpolates on mixed inputs when
    # teacher forced still snapped to its nearest lesson on its own joints (README, "The ladder", twenty-seventh
    # sitting); at 1 the mixed windows are learnt as the closed loop runs them, so the points must carry the share.
    # It follows the run's feedback schedule (feedback_start, feedback_ramp_epochs), so that a run from scratch is
    # teacher forced until it has something of its own to feed back.
    mix_feedback: float | None = None
    # With a mix, each window's input joints lie at lambda + N(0, this) between its two lessons (clamped to the range
    # lambda is drawn from) while its points and targets stay at lambda: the joints then no longer say which lesson
    # it is, and the core learns to take the position from the points and pull its joints to it (0: none).
    mix_joint_spread: float = 0.0
    # With a mix, lambda ~ U(-this, 1 + this) instead of U(0, 1): a lesson at the end of the line (A, E) is then mixed
    # on both sides, not only inward, which drew its own reach inward (README, "The ladder", twenty-eighth sitting)
    # (0: between the lessons only).
    mix_beyond: float = 0.0
    # Where the lessons are mixed: "joints" (their joints, linearly) or "hand" (at each step the arm joints that put
    # the hand at the mix of the lessons' hand poses, which the command line solves with robot.mixes and passes to
    # reference.train.train as its mix_table). A joint-space mix puts the hand up to 4 mm off the mix of the hands.
    mix_space: Literal["joints", "hand"] = "joints"
    # With a mix, the distance ([0, 1] image scale) beyond which an attention point is taken not to move linearly
    # with the stack at a step: where a lesson's point lies further than this from the mean of its neighbours'
    # (reference.train.unsure_points; it needs a lesson between two others). There the mixed windows read the points
    # at a share of their own, U(0, 1) per window, while their joints and targets stay at lambda: at an untaught
    # position the camera's points are then not the lessons' mix (at the second and third grasps the vision attends
    # to other things at each taught position), and the core is to carry the position through (0: none).
    mix_unsure_points: float = 0.0
    # How a mixed window reads its unsure point coordinates: "share" (a share U(0, 1) of its own, per window) or
    # "pick" (its own lesson's with probability lambda, else its partner's, per window). An attention point that
    # jumps away from the stack (at C's third grasp the borrowed vision's read points sit at the image's corner for
    # 30 steps, at A and E they do not) is an event, not a place: a share of it puts the point where no camera frame
    # between the lessons does, a pick puts it where one of them does (README, thirty-ninth sitting).
    mix_unsure_rule: Literal["share", "pick"] = "share"
    # With a mix, the spread (in shares of the gap between the two lessons) of a drift along the stack's line: from
    # step mix_drift_from of the lesson on, and after the window's burn-in (which shows the core the lesson undrifted)
    # unless that burn-in starts at the lesson's first step (it then shows the undrifted reach),
    # a mixed window's input points and joints lie at lambda + N(0, mix_drift) per window while its targets stay at
    # lambda. After the first grasp the camera's points follow the hand, not the stack, so a core that reads its
    # position from them holds wherever its hand has drifted to (the mixed models set their first cup down up to 37 mm
    # off its place, SD 4 to 18 mm; the unmixed HSARNN within 5, SD 2); the drift teaches it to bring the hand back
    # to where its reach saw the stack (0: none; README, "The ladder", thirty-fourth sitting).
    mix_drift: float = 0.0
    # The first step of the lesson at which mix_drift applies: after the reach, whose points see the stack (the
    # lessons' first close is at step 30 or 31).
    mix_drift_from: int = 0
    # The fingers' (the last joint's) ST target width in training, where the arm's is the model's st_sigma (0: the
    # same for every joint). Wide arm targets let the core interpolate between its lessons when teacher forced; the
    # fingers act open or closed, and under wide targets their argmax waits at the grasp for good (README, "The
    # ladder", twenty-seventh sitting, where the wide arm's argmax also jumped in closed loop).
    finger_st_sigma: float = 0.0
    # An artifact (.safetensors) whose position encoder, image encoder and image decoder the run starts from and
    # keeps frozen from epoch 0: the core and heads train alone on its attention points ('': the model's own vision,
    # trained). Vision does not depend on the joint head, so an ST model can borrow an MSE model's.
    vision_from: str = ""
    # An artifact of the same model whose weights, all of them, the run starts from: a fine-tune (the optimiser
    # starts afresh). '' starts from the initialisation. With vision_from as well, the vision is then the donor's.
    init_from: str = ""
    # Decay per optimiser step of an exponential moving average of the weights (0: none). With it, the weights
    # that leave the run (closed-loop checks, best.safetensors, latest.safetensors, an exported checkpoint) are
    # the average's, while training goes on with its own.
    ema: float = 0.0
    # The gradients' global norm is scaled down to this before each step (0: never). Not in EIPL: a run fed
    # back on its own outputs at a high lr can meet a batch whose gradient is many times the usual (see README).
    grad_clip: float = 0.0
    # "eipl": xavier-uniform conv, conv-transpose and linear weights, zero biases, LSTM input weights xavier and
    # recurrent weights orthogonal; "torch": PyTorch's defaults
    init: Literal["eipl", "torch"] = "eipl"
    # Input augmentation (reference.augment), one draw per sequence; targets stay clean.
    image_noise_std: float = 0.02
    joint_noise_std: float = 0.1  # on the [0, 1] scale
    erasing_p: float = 0.5  # random erasing of one rectangle
    brightness: float = 0.4  # factors uniform in [1 - b, 1 + b], torchvision ColorJitter's meaning
    contrast: float = 0.4
    saturation: float = 0.4
    hue: float = 0.04  # shift uniform in [0, hue] turns
    # "bf16" runs the image encoder and decoder under bfloat16 autocast; the
    # position encoder stays float32 because a temperature of 1e-4 would
    # amplify bf16 rounding of its logits 1e4-fold, and the recurrent core and
    # the heads stay float32 because the joints they output need more than
    # bf16's three digits. A CPU without native bfloat16 computes a bf16 run in
    # float32 (reference.train.bf16_autocast).
    precision: Literal["fp32", "bf16"] = "fp32"
    channels_last: bool = False
    # Subnormals from the heatmaps and the 1e-4 softmax make x86 arithmetic slow; flush them.
    flush_denormals: bool = True
    checkpoint_every: int = 50
    seed: int = 0

    def __post_init__(self) -> None:
        if self.precision not in ("fp32", "bf16"):
            raise ValueError(f"TrainConfig.precision: unknown precision {self.precision!r}")
        if not 0.0 < self.image_loss_share <= 1.0:
            raise ValueError(f"TrainConfig.image_loss_share: {self.image_loss_share} is not in (0, 1]")
        if self.init not in ("eipl", "torch"):
            raise ValueError(f"TrainConfig.init: unknown initialisation {self.init!r}")
        object.__setattr__(self, "feedback_joints", tuple(int(i) for i in self.feedback_joints))  # JSON gives lists
        object.__setattr__(self, "joint_shift_joints", tuple(int(i) for i in self.joint_shift_joints))
        object.__setattr__(self, "ignored_points", tuple(int(i) for i in self.ignored_points))
        if not 0.0 <= self.feedback <= 1.0 or self.feedback_ramp_epochs < 0 or self.feedback_start < 0 \
                or any(i < 0 for i in self.feedback_joints):
            raise ValueError(f"TrainConfig.feedback: {self.feedback} is not in [0, 1] (or a negative ramp or start)")
        if not 0.0 <= self.mix <= 1.0:
            raise ValueError(f"TrainConfig.mix: {self.mix} is not a share in [0, 1]")
        if self.mix_feedback is not None and not (self.mix and 0.0 <= self.mix_feedback <= 1.0):
            raise ValueError(f"TrainConfig.mix_feedback: {self.mix_feedback} is not a share in [0, 1] "
                             f"or there is no mix (mix {self.mix})")
        if self.mix_space not in ("joints", "hand"):
            raise ValueError(f"TrainConfig.mix_space: {self.mix_space!r}, expected 'joints' or 'hand'")
        if self.mix_space == "hand" and not self.mix:
            raise ValueError(f"TrainConfig.mix_space hand: there is no mix (mix {self.mix})")
        if self.mix_space == "hand" and self.mix_beyond:
            raise ValueError(f"TrainConfig.mix_space hand: mixes lie between two lessons; mix_beyond {self.mix_beyond} "
                             "goes past them")
        if self.mix_unsure_points < 0 or (self.mix_unsure_points and not self.mix):
            raise ValueError(f"TrainConfig.mix_unsure_points: {self.mix_unsure_points} is negative or there is no mix "
                             f"(mix {self.mix})")
        if self.mix_unsure_rule not in ("share", "pick") or (self.mix_unsure_rule == "pick" and not self.mix_unsure_points):
            raise ValueError(f"TrainConfig.mix_unsure_rule: {self.mix_unsure_rule!r}, expected 'share' or 'pick' "
                             f"('pick' with mix_unsure_points, here {self.mix_unsure_points})")
        if self.mix_drift < 0 or (self.mix_drift and not self.mix) or self.mix_drift_from < 0:
            raise ValueError(f"TrainConfig.mix_drift: {self.mix_drift} is negative or there is no mix (mix {self.mix}), "
                             f"or mix_drift_from {self.mix_drift_from} is negative")
        if self.mix_beyond < 0 or (self.mix_beyond and not self.mix):
            raise ValueError(f"TrainConfig.mix_beyond: {self.mix_beyond} is negative or there is no mix (mix {self.mix})")
        if self.mix_joint_spread < 0 or (self.mix_joint_spread and not self.mix):
            raise ValueError(f"TrainConfig.mix_joint_spread: {self.mix_joint_spread} is negative or there is no mix "
                             f"(mix {self.mix})")
        if self.mix and not (self.vision_from or self.freeze_vision_after):
            raise ValueError("TrainConfig.mix: mixes cached attention points, so it needs a frozen vision "
                             "(vision_from or freeze_vision_after)")
        if self.point_shift < 0:
            raise ValueError(f"TrainConfig.point_shift: {self.point_shift} is negative")
        if not 0.0 <= self.point_glitch <= 1.0:
            raise ValueError(f"TrainConfig.point_glitch: {self.point_glitch} is not a probability in [0, 1]")
        if not 0.0 <= self.point_drop <= 1.0:
            raise ValueError(f"TrainConfig.point_drop: {self.point_drop} is not a probability in [0, 1]")
        if self.ignored_points and not (self.vision_from or self.freeze_vision_after):
            raise ValueError("TrainConfig.ignored_points: the points read zero in the cached inputs, so it needs a "
                             "frozen vision (vision_from or freeze_vision_after)")
        if any(i < 0 for i in self.ignored_points):
            raise ValueError(f"TrainConfig.ignored_points: {self.ignored_points} holds a negative index")
        if self.joint_shift < 0:
            raise ValueError(f"TrainConfig.joint_shift: {self.joint_shift} is negative")
        if not 0.0 <= self.hold <= 1.0 or self.hold_steps < 1:
            raise ValueError(f"TrainConfig.hold: {self.hold} is not a share in [0, 1], or hold_steps "
                             f"{self.hold_steps} is not positive")
        if self.hold_at_rest and not self.hold:
            raise ValueError("TrainConfig.hold_at_rest: it places hold's pause, so it needs hold > 0")
        if self.finger_st_sigma < 0:
            raise ValueError(f"TrainConfig.finger_st_sigma: {self.finger_st_sigma} is negative")
        if self.action_weight <= 0:
            raise ValueError(f"TrainConfig.action_weight: {self.action_weight} is not positive")
        if self.finger_stall < 0:
            raise ValueError(f"TrainConfig.finger_stall: {self.finger_stall} is negative")
        if self.grad_clip < 0:
            raise ValueError(f"TrainConfig.grad_clip: {self.grad_clip} is negative")
        if not 0.0 <= self.ema < 1.0:
            raise ValueError(f"TrainConfig.ema: {self.ema} is not in [0, 1)")
        if self.freeze_vision_after < 0 or self.cache_copies < 1:
            raise ValueError("TrainConfig: freeze_vision_after must be non-negative and cache_copies positive")
        if self.start_windows < 1 or (self.start_windows > 1 and not self.window):
            raise ValueError(f"TrainConfig.start_windows: {self.start_windows} is below 1, or above 1 without windows")
        if self.window < 0 or self.window == 1 or self.burn_in < 0:
            raise ValueError(f"TrainConfig: window must be 0 (whole sequences) or at least 2, burn_in non-negative; "
                             f"got window {self.window}, burn_in {self.burn_in}")
        if self.aligned_windows and not self.window:
            raise ValueError("TrainConfig.aligned_windows: needs a window (whole sequences start at step 0 anyway)")
        if self.lr_decay_start < 0 or self.lr_decay_epochs < 1 or not 0.0 < self.lr_final_factor <= 1.0:
            raise ValueError("TrainConfig: lr_decay_start must be non-negative, lr_decay_epochs positive and "
                             f"lr_final_factor in (0, 1]; got {self.lr_decay_start}, {self.lr_decay_epochs}, "
                             f"{self.lr_final_factor}")
        if self.epochs < 1 or self.batch_size < 1 or self.checkpoint_every < 1:
            raise ValueError("TrainConfig: epochs, batch_size and checkpoint_every must be positive")


PRESETS: dict[str, TrainConfig] = {
    # batch_size 1: three optimiser steps per epoch of three sequences, and on 2 CPU cores
    # an epoch is faster than with one batch of three (smaller activations stay in cache).
    # quick: minutes on 2 CPU cores, to see the pipeline work end to end.
    "quick": TrainConfig(epochs=50, batch_size=1, point_loss_ramp_epochs=20, checkpoint_every=10, precision="bf16", channels_last=True),
    # paper: 80 to 100 minutes on 2 CPU cores (see README, "Training throughput").
    "paper": TrainConfig(epochs=800, batch_size=1, point_loss_ramp_epochs=100, checkpoint_every=25, precision="bf16", channels_last=True),
}


def preset(name: str, **overrides: Any) -> TrainConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return dataclasses.replace(PRESETS[name], **{k: v for k, v in overrides.items() if v is not None})


__all__ = ["MODEL_NAMES", "ModelConfig", "TrainConfig", "PRESETS", "named_config", "preset"]
