"""`hsarnn eval`: a trained model in closed loop with the simulator at k-times
speed, over start positions and seeded trials; the paper's Table 1 for it.

Each trial starts from the position with its cups moved by up to 3 mm and
Gaussian image noise; every 0.1/k s of simulated time the model sees the
camera image and the measured joints and returns the next joint command. A
trial lasts as many model steps as a demonstration (400): at 3x the learned
motion is played three times faster.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .scene import POSITIONS, TAUGHT
from .task import StackingTask
from .teacher import HOME
from .rt_client import RtPolicy
from .trajectories import TrialSet, write_trials

BACKENDS = ("rust", "torch", "rt")  # rt: the hsarnn-rt control process (RtPolicy)


@dataclass(frozen=True)
class EvalConfig:
    speed: float = 3.0
    positions: tuple[str, ...] = tuple(POSITIONS)
    trials: int = 10
    steps: int = 400
    rate_hz: float = 10.0  # the demonstrations' rate; the model runs at rate_hz * speed
    jitter: float = 0.003
    image_noise: float = 0.01
    settle_seconds: float = 1.0
    seed: int = 0
    # share of the policy's previous command in its joint input, at these joints (None: every joint); see Feedback
    feedback: float = 0.0
    feedback_joints: tuple[int, ...] | None = None
    smooth: float = 0.0  # share of the previous command sent in the one sent now; see Smoothed
    # the same share per lesson step (1 / rate_hz) instead of per control step: at `speed` each step keeps
    # time_smooth ** (1 / speed), so the filter's time constant is one at every speed (step_smooth)
    time_smooth: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.feedback <= 1.0:
            raise ValueError(f"EvalConfig.feedback: {self.feedback} is not in [0, 1]")
        for name in ("smooth", "time_smooth"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"EvalConfig.{name}: {getattr(self, name)} is not in [0, 1)")
        if self.smooth and self.time_smooth:
            raise ValueError(f"EvalConfig: smooth {self.smooth} and time_smooth {self.time_smooth}: one or the other")

    @property
    def step_smooth(self) -> float:
        """The share of the previous command each control step keeps (Smoothed): `smooth`, or `time_smooth`
        spread over the `speed` control steps of one lesson step."""
        return self.time_smooth ** (1.0 / self.speed) if self.time_smooth else self.smooth


class TorchPolicy:
    def __init__(self, path: str | Path):
        import torch

        from reference.artifact import load_artifact

        self.torch = torch
        artifact = load_artifact(path)
        self.model, self.bounds = artifact.model.eval(), np.asarray(artifact.joint_bounds, dtype=np.float64)
        self.name = self.model.config.name
        self.state = None

    def reset(self) -> None:
        self.state = None

    def act(self, image: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        from reference.data import denormalize_joints, normalize_joints

        torch = self.torch
        for what, values in (("joints", joints), ("image", image)):  # the Rust engine's live-input rule
            bad = np.flatnonzero(~np.isfinite(values))
            if len(bad):
                raise ValueError(f"{what}: value {bad[0]} is not finite")
        with torch.no_grad():
            frame = torch.from_numpy(image).permute(2, 0, 1)[None].float().div_(255.0)
            normalized = torch.from_numpy(normalize_joints(joints, self.bounds)).float()[None]
            out = self.model.step(frame, normalized, self.state, with_image=False)
        self.state = out.state
        # commands stay within the joint bounds, as the Rust engine clamps them
        command = np.clip(denormalize_joints(out.joints[0].double().numpy(), self.bounds), self.bounds[0], self.bounds[1])
        return command, out.enc_points[0].numpy()


class RustPolicy:
    def __init__(self, path: str | Path):
        import hsarnn

        self.model = hsarnn.Model(str(path))
        self.name = self.model.name

    def reset(self) -> None:
        self.model.reset()

    def act(self, image: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = self.model.step(np.ascontiguousarray(image), joints.astype(np.float32), mode="control")
        return out["joints"].astype(np.float64), out["enc_points"]


class Feedback:
    """A policy whose joint input blends the measured joints with its own previous command,
    x_t = (1 - share) * measured_t + share * command_(t-1) at the joints named (every joint if None), the measured
    joints alone at a trial's first step. This is the mixture scheduled sampling trains on (`hsarnn train --feedback`)
    and EIPL's sequential generation (`test.py --input_param P`, P = 1 - share, there on the image too). A model
    that keys its timing to a reading which depends on where the cups stand (the fingers' stall on a cup met off its
    axis) then sees that reading only in part. The trajectories keep the measured joints."""

    def __init__(self, agent, share: float, joints: tuple[int, ...] | None = None):
        self.agent, self.share, self.joints = agent, share, list(joints) if joints is not None else slice(None)
        self.name = agent.name
        self.previous: np.ndarray | None = None

    def reset(self) -> None:
        self.agent.reset()
        self.previous = None

    def act(self, image: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.previous is not None:
            joints = joints.copy()
            joints[self.joints] = (1.0 - self.share) * joints[self.joints] + self.share * self.previous[self.joints]
        command, attention = self.agent.act(image, joints)
        self.previous = np.array(command, dtype=np.float64)
        return command, attention


class Smoothed:
    """A policy whose commands are low-passed before they reach the servos: sent_t = share * sent_(t-1) +
    (1 - share) * command_t, the command itself at a trial's first step (an exponential moving average, about
    share / (1 - share) steps of lag). The arm's lag at 3x does this to a command's one-step zig-zag, which at 1x the
    servos follow (a hand that sinks as its fingers close); this applies it at every speed. The wrapped policy's
    own state and joint input (Feedback's previous command) stay its raw commands; the trajectories keep the sent."""

    def __init__(self, agent, share: float):
        self.agent, self.share, self.name = agent, share, agent.name
        self.sent: np.ndarray | None = None

    def reset(self) -> None:
        self.agent.reset()
        self.sent = None

    def act(self, image: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        command, attention = self.agent.act(image, joints)
        command = np.asarray(command, dtype=np.float64)
        self.sent = command if self.sent is None else self.share * self.sent + (1.0 - self.share) * command
        return self.sent.copy(), attention


def deployed(agent, config: EvalConfig):
    """`agent` run as `config` deploys it: its joint input blended with its own previous command (Feedback), its
    commands low-passed (Smoothed)."""
    agent = Feedback(agent, config.feedback, config.feedback_joints) if config.feedback else agent
    return Smoothed(agent, config.step_smooth) if config.step_smooth else agent


def _recorded_deploy(model_path: str | Path) -> tuple[Path, dict | None]:
    """The "deploy" of a shipped model's record, MODEL.json beside MODEL.safetensors (`hsarnn ship`, `deploy`)."""
    record = Path(model_path).with_suffix(".json")
    if not record.is_file():
        return record, None
    try:
        deploy = json.loads(record.read_text()).get("deploy")
    except (json.JSONDecodeError, AttributeError) as e:
        raise ValueError(f"{record}: not a JSON object ({e})") from None
    if deploy and (not isinstance(deploy, dict) or not isinstance(deploy.get("feedback"), (int, float))):
        raise ValueError(f"{record}: deploy: {deploy!r} has no numeric \"feedback\"")
    return record, deploy or None


def recorded_blend(model_path: str | Path) -> tuple[float, tuple[int, ...] | None]:
    """The joint-input blend (EvalConfig.feedback, .feedback_joints) a shipped model is run with, from its record's
    "deploy"; measured joints only (0) without one."""
    _, deploy = _recorded_deploy(model_path)
    if deploy is None:
        return 0.0, None
    joints = deploy.get("feedback_joints")
    return float(deploy["feedback"]), tuple(int(j) for j in joints) if joints else None


def recorded_smooth(model_path: str | Path) -> tuple[float, float]:
    """The command smoothing (EvalConfig.smooth, .time_smooth) a shipped model is run with, from its record's
    "deploy"; 0 and 0 (its commands as they come) without one."""
    record, deploy = _recorded_deploy(model_path)
    shares = []
    for name in ("smooth", "time_smooth"):
        share = (deploy or {}).get(name, 0.0)
        if not isinstance(share, (int, float)) or not 0.0 <= share < 1.0:
            raise ValueError(f"{record}: deploy: {name} {share!r} is not a number in [0, 1)")
        shares.append(float(share))
    if all(shares):
        raise ValueError(f"{record}: deploy: smooth {shares[0]} and time_smooth {shares[1]}: one or the other")
    return shares[0], shares[1]


def policy(path: str | Path, backend: str):
    if backend not in BACKENDS:
        raise ValueError(f"backend: {backend!r} is none of {BACKENDS}")
    return {"rust": RustPolicy, "torch": TorchPolicy, "rt": RtPolicy}[backend](path)


@dataclass
class Trial:
    success: bool
    reason: str
    cups_grasped: int
    carried: list[str]  # "cup0 with cup1": a cup that went up with the held one (StackingTask.carried)
    sunk_mm: float  # the deepest any cup went below its settled height before the first lift (StackingTask.sunk)
    commanded: np.ndarray
    measured: np.ndarray
    points: np.ndarray  # (steps, 2k) attention points of each input image
    frames: list[np.ndarray] = field(default_factory=list)
    latencies: np.ndarray = field(default_factory=lambda: np.empty(0))
    held: np.ndarray = field(default_factory=lambda: np.empty(0, int))  # (steps,) cup in the hand after each step, -1: none
    stack_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))  # X, Y (m): where the jitter put the stack


def run_trial(task: StackingTask, agent, position: str, trial: int, config: EvalConfig, keep_frames: bool = False) -> Trial:
    rng = np.random.default_rng([config.seed, ord(position), trial])
    task.reset(position, HOME, config.jitter, rng)
    agent.reset()
    period = 1.0 / (config.rate_hz * config.speed)
    commanded, measured, points, latencies, frames, held = [], [], [], [], [], []
    for _ in range(config.steps):
        image, joints = task.observe(config.image_noise, rng)
        tic = time.perf_counter()
        command, attention = agent.act(image, joints)
        latencies.append(time.perf_counter() - tic)
        task.command(command, period)
        task.advance(period)
        commanded.append(command)
        measured.append(joints)
        points.append(attention)
        held.append(-1 if task.held is None else task.held)
        if keep_frames:
            frames.append(image)
    task.advance(config.settle_seconds)
    outcome = task.outcome()
    carried = [f"cup{cup} with cup{held}" for cup, held in sorted(task.carried)]
    return Trial(outcome.success, outcome.reason, len(task.grasped), carried, float(task.sunk.max() * 1e3),
                 np.array(commanded), np.array(measured),
                 np.array(points), frames, np.array(latencies), np.array(held), task.stack_offset)


def evaluate(model_path: str | Path, backend: str, out: str | Path, config: EvalConfig = EvalConfig(),
             progress: bool = True) -> dict:
    from .scene import arm_joint_names

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    backend_agent = policy(model_path, backend)
    agent = deployed(backend_agent, config)
    task = StackingTask()
    results = {"model": agent.name, "artifact": str(model_path), "backend": backend, "speed": config.speed,
               "trials": config.trials, "steps": config.steps, "model_rate_hz": config.rate_hz * config.speed,
               "feedback": config.feedback, "feedback_joints": config.feedback_joints, "smooth": config.step_smooth,
               "time_smooth": config.time_smooth,
               "servo": task.servo_config.to_dict(), "positions": {}}
    latencies = []
    jobs = [(p, k) for p in config.positions for k in range(config.trials)]
    bar = tqdm(total=len(jobs), desc=f"eval {agent.name} {config.speed:g}x", unit="trial", disable=not progress)
    try:
        for position in config.positions:
            trials = []
            for k in range(config.trials):
                trials.append(run_trial(task, agent, position, k, config, keep_frames=(position == "C" and k == 0)))
                bar.update()
            latencies.append(np.concatenate([t.latencies for t in trials]))
            successes = [t.success for t in trials]
            results["positions"][position] = {
                "taught": position in TAUGHT, "success_rate": float(np.mean(successes)), "successes": successes,
                "reasons": [t.reason for t in trials], "cups_grasped": [t.cups_grasped for t in trials],
                "carried": [t.carried for t in trials], "sunk_mm": [t.sunk_mm for t in trials],
                "stack_offset_mm": [[round(float(v) * 1e3, 3) for v in t.stack_offset] for t in trials],
                "latency_ms": [{"p50": float(np.percentile(t.latencies, 50) * 1e3),
                                "p99": float(np.percentile(t.latencies, 99) * 1e3)} for t in trials]}
            write_trials(out / "trajectories", TrialSet(agent.name, position, np.stack([t.commanded for t in trials]),
                                                        np.stack([t.measured for t in trials]), arm_joint_names(),
                                                        np.array(successes), config.rate_hz * config.speed,
                                                        np.stack([t.points for t in trials]),
                                                        np.stack([t.stack_offset for t in trials])))
            if position == "C":
                write_attention_gif(trials[0], out / f"{agent.name}_C.gif")
    finally:
        bar.close()
        task.close()
        if isinstance(backend_agent, RtPolicy):  # its counts and timing: held steps, clamps, deadline misses
            results["control_process"] = backend_agent.close()
    all_latency = np.concatenate(latencies) * 1e3
    results["average_success_rate"] = float(np.mean([p["success_rate"] for p in results["positions"].values()]))
    results["latency_ms"] = {"p50": float(np.percentile(all_latency, 50)), "p99": float(np.percentile(all_latency, 99))}
    (out / f"{agent.name}.json").write_text(json.dumps(results, indent=1) + "\n")
    rows = collect_results(out)
    (out / "table.md").write_text(success_table(rows) + "\n" + grasp_table(rows) + "\n" + carried_table(rows)
                                  + "\n" + sunk_table(rows))
    return results


def collect_results(out: Path) -> list[dict]:
    """Every model evaluated into `out` (one JSON each), in the paper's row order."""
    from .analyze import _model_order

    found = {}
    for path in sorted(out.glob("*.json")):
        result = json.loads(path.read_text())
        found[result["model"]] = result
    return [found[m] for m in _model_order(found)]


def _position_table(rows: list[dict], value, fmt: str) -> str:
    """Rows: models; columns: start positions (taught starred) and their mean; value(row, position) fills a cell."""
    positions = [p for p in POSITIONS if any(p in r["positions"] for r in rows)]
    head = [f"{p}*" if p in TAUGHT else p for p in positions]
    lines = ["| model | " + " | ".join(head) + " | average |", "|---" * (len(positions) + 2) + "|"]
    for r in rows:
        values = {p: value(r, p) for p in positions if p in r["positions"]}
        cells = [format(values[p], fmt) if p in values else "-" for p in positions]
        lines.append(f"| {r['model']} | " + " | ".join(cells) + f" | {format(float(np.mean(list(values.values()))), fmt)} |")
    return "\n".join(lines) + "\n"


def success_table(rows: list[dict]) -> str:
    """The paper's Table 1: success rate (%) per start position and on average; taught positions marked."""
    speed = {r["speed"] for r in rows}
    return (f"Success rate (%) at {', '.join(f'{s:g}x' for s in sorted(speed))} speed, "
            f"{rows[0]['trials'] if rows else 0} trials per position; * taught\n\n"
            + _position_table(rows, lambda r, p: 100 * r["positions"][p]["success_rate"], ".0f"))


def grasp_table(rows: list[dict]) -> str:
    """Cups grasped per trial (0..3), mean per start position: how far the trials got, success or not."""
    return ("Cups grasped per trial (of 3), mean\n\n"
            + _position_table(rows, lambda r, p: float(np.mean(r["positions"][p]["cups_grasped"])), ".1f"))


def carried_table(rows: list[dict]) -> str:
    """Trials in which a cup went up with the held one: the nested cup below, wedged in it when the hand went on
    down after taking it (1 mm is enough). Results written before the count was kept have none."""
    return ("Trials in which a nested cup went up with the held one (count per position)\n\n"
            + _position_table(rows, lambda r, p: float(sum(bool(c) for c in r["positions"][p].get("carried", []))), ".1f"))


def sunk_table(rows: list[dict]) -> str:
    """How far the hand pushed the stack down before its first lift: the deepest any cup went below its settled
    height (mean over trials). The teacher, replayed, pushes it about 0.1 mm. Results written before the
    measure was kept have none."""
    return ("Deepest a cup sank into the stack before the first lift (mm, mean)\n\n"
            + _position_table(rows, lambda r, p: float(np.mean(r["positions"][p].get("sunk_mm", [np.nan]))), ".2f"))


def write_attention_gif(trial: Trial, path: Path, every: int = 4, scale: int = 3) -> Path:
    """The camera image of one trial with the model's attention points drawn (crosses), every few steps."""
    from PIL import Image, ImageDraw

    frames = []
    for t in range(0, len(trial.frames), every):
        frame = Image.fromarray(trial.frames[t]).resize((64 * scale, 64 * scale), Image.NEAREST)
        draw = ImageDraw.Draw(frame)
        # points are [x, y] in [0, 1] over the 58x58 map of the valid 3x3 convolutions: 3 pixels in from each side
        for x, y in trial.points[t].reshape(-1, 2):
            cx, cy = (3 + x * 57) * scale, (3 + y * 57) * scale
            draw.line([(cx - 4, cy), (cx + 4, cy)], fill=(255, 255, 0), width=2)
            draw.line([(cx, cy - 4), (cx, cy + 4)], fill=(255, 255, 0), width=2)
        draw.text((4, 2), f"t={t}", fill=(255, 255, 255))
        frames.append(frame)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=every * 100, loop=0)
    return path
