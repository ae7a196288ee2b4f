"""The `hsarnn` console command: the layer that joins the PyTorch reference
(training, export) and the simulator (collect, eval, feasibility), so that
`reference` never imports `robot`; `robot` depends on `reference`, not back."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from reference.config import MODEL_NAMES, PRESETS, named_config, preset


def _hand_mixes(data, path):
    """train --mix-space hand: the lessons' mixes where the hand is, for the pairs the mix draws."""
    from reference.train import nearest_lessons

    from .mixes import hand_mix_table

    names = data.meta.get("joint_names")
    if not names:
        raise ValueError(f"--mix-space hand: {path}: dataset.json names no joints (joint_names), which the hand's "
                         "kinematics needs")
    pairs = nearest_lessons(data.joint_tensor(), positions=data.meta.get("positions")).numpy()  # train()'s pairs
    return hand_mix_table(data.joints, pairs, names)


def _train(args: argparse.Namespace) -> None:
    import torch

    from reference.data import load_dataset, load_validation
    from reference.train import train

    if args.threads:
        torch.set_num_threads(args.threads)
    if args.device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available")
    data, validation = load_dataset(args.data), load_validation(args.data)
    if "assumed" in data.meta:
        print(f"hsarnn train: note: {args.data}: {'; '.join(data.meta['assumed'].values())}", file=sys.stderr)
    _warn_if_recorded_on_another_arm(data.meta, args.data)
    _, _, joint_dim = data.shape
    config = named_config(args.model, joint_dim=joint_dim, image_size=data.image_size)
    for flag, value in (("--st-sigma", args.st_sigma), ("--finger-st-sigma", args.finger_st_sigma)):
        if value is not None and config.joint_head != "softmax":
            raise ValueError(f"{flag}: {args.model} has no Softmax Transformation (only sarnnst and hsarnnst do)")
    if args.st_sigma is not None:
        config = dataclasses.replace(config, st_sigma=args.st_sigma)
    cfg = preset(args.preset, epochs=args.epochs, seed=args.seed, image_loss_share=args.image_loss_share,
                 joint_noise_std=args.joint_noise, window=args.window, burn_in=args.burn_in,
                 aligned_windows=args.aligned_windows, batch_size=args.batch_size,
                 lr=args.lr, feedback=args.feedback, feedback_ramp_epochs=args.feedback_ramp, feedback_start=args.feedback_start,
                 feedback_joints=None if args.feedback_joints is None else _named_joints(args.feedback_joints, "--feedback-joints"),
                 freeze_vision_after=args.freeze_vision_after, cache_copies=args.cache_copies, vision_from=args.vision_from,
                 init_from=args.init_from, ema=args.ema, grad_clip=args.grad_clip, point_shift=args.point_shift, mix=args.mix,
                 mix_feedback=args.mix_feedback, mix_joint_spread=args.mix_joint_spread,
                 start_windows=args.start_windows, mix_beyond=args.mix_beyond, mix_space=args.mix_space,
                 mix_unsure_points=args.mix_unsure_points, mix_unsure_rule=args.mix_unsure_rule,
                 mix_drift=args.mix_drift, mix_drift_from=args.mix_drift_from,
                 point_glitch=args.point_glitch, point_drop=args.point_drop, point_loss_weight=args.point_loss_weight,
                 joint_shift=args.joint_shift,
                 ignored_points=_ignored_points(args, data),
                 finger_stall=args.finger_stall,
                 hold=args.hold, hold_steps=args.hold_steps, hold_at_rest=args.hold_at_rest or None,
                 action_weight=args.action_weight, finger_st_sigma=args.finger_st_sigma,
                 joint_shift_joints=None if args.shift_joints is None else _named_joints(args.shift_joints, "--shift-joints"),
                 checkpoint_every=args.checkpoint_every, lr_decay_start=args.lr_decay_start,
                 lr_decay_epochs=args.lr_decay_epochs, lr_final_factor=args.lr_final_factor)
    check = None
    if args.eval_every:
        from reference.train import ClosedLoopCheck

        positions = args.eval_positions or ",".join(dict.fromkeys(str(p) for p in data.meta.get("positions", [])))
        positions = _check_positions(positions or "A,C,E")  # before training, not at the first check
        speeds = tuple(float(k) for k in args.eval_speeds.split(","))
        _check_deploy(args.eval_feedback, args.eval_time_smooth)
        check = ClosedLoopCheck(args.eval_every,
                                lambda artifact: _closed_loop(artifact, positions, speeds, args.eval_trials,
                                                              args.eval_seed, args.eval_feedback, cfg.feedback_joints,
                                                              args.eval_time_smooth))
    if int(os.environ.get("RANK", "0")) == 0:
        from reference.record import log_session

        log_session(args.out)
    result = train(config, data, args.out, cfg, resume=args.resume, device=args.device, closed_loop=check,
                   validation=validation, mix_table=_hand_mixes(data, args.data) if cfg.mix_space == "hand" else None)
    if int(os.environ.get("RANK", "0")) == 0:  # one report under torchrun
        print(json.dumps({"run_dir": str(result.run_dir.root), "epochs_run": result.epochs_run,
                          "seconds_per_epoch": result.seconds_per_epoch, "frames_per_second": result.frames_per_second,
                          "final_losses": result.final_losses}, indent=2))


def _ship(args: argparse.Namespace) -> None:
    from reference.record import ship

    joints = None if args.feedback_joints is None else _named_joints(args.feedback_joints, "--feedback-joints")
    for path in ship(args.run_dir, args.out, args.weights, args.feedback, joints):
        print(f"wrote {path}")


def _deploy(args: argparse.Namespace) -> None:
    from reference.record import redeploy

    joints = None if args.feedback_joints is None else _named_joints(args.feedback_joints, "--feedback-joints")
    print(f"wrote {redeploy(args.model, args.feedback, joints, args.reason, args.smooth, args.time_smooth)}")


def _closed_loop(artifact: Path, positions: str, speeds: tuple[float, ...], trials: int, seed: int = 0,
                 feedback: float = 0.0, feedback_joints: tuple[int, ...] | None = None,
                 time_smooth: float = 0.0) -> dict[str, float]:
    """`hsarnn eval --seed SEED [--feedback F --feedback-joints J] [--time-smooth S]` of the artifact at each speed
    on `positions`, each in a process of its own: the simulator's renderer stays out of the training process
    (there, a MuJoCo renderer created before torch.optim.Adam makes Adam segfault) and the reference package stays
    free of the simulator."""
    import subprocess
    import tempfile

    metrics: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="hsarnn-check-") as tmp:
        for speed in speeds:
            out = Path(tmp) / f"{speed:g}x"
            command = [sys.executable, "-m", "robot.cli", "eval", "--model", str(artifact), "--speed", f"{speed:g}",
                       "--positions", positions, "--trials", str(trials), "--seed", str(seed), "--out", str(out)]
            # explicit: never a record's that may lie beside the artifact
            command += ["--feedback", repr(feedback), "--smooth", "0"]
            if feedback and feedback_joints:  # TrainConfig's () and None both mean every joint, eval's default
                command += ["--feedback-joints", ",".join(str(j) for j in feedback_joints)]
            if time_smooth:
                command += ["--time-smooth", repr(time_smooth)]
            done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
            if done.returncode != 0:
                raise RuntimeError(f"closed-loop check at {speed:g}x failed: {done.stderr.strip()[-2000:]}")
            (result,) = [json.loads(p.read_text()) for p in out.glob("*.json")]
            cups = [c for p in result["positions"].values() for c in p["cups_grasped"]]
            metrics[f"success_{speed:g}x"] = result["average_success_rate"]
            metrics[f"cups_grasped_{speed:g}x"] = sum(cups) / len(cups)
            for position, trials_at in result["positions"].items():  # which taught position a check loses
                metrics[f"success_{speed:g}x_{position}"] = trials_at["success_rate"]
    metrics["success"] = sum(metrics[f"success_{k:g}x"] for k in speeds) / len(speeds)
    metrics["cups_grasped"] = sum(metrics[f"cups_grasped_{k:g}x"] for k in speeds) / len(speeds)
    return metrics


def _check_deploy(feedback: float, time_smooth: float) -> None:
    """--eval-feedback and --eval-time-smooth held to `hsarnn eval`'s own rule (EvalConfig) before training, not at
    the first check."""
    from .evaluate import EvalConfig

    try:
        EvalConfig(feedback=feedback, time_smooth=time_smooth)
    except ValueError as err:
        raise ValueError(f"--eval-feedback {feedback:g}, --eval-time-smooth {time_smooth:g}: {err}") from None


def _check_positions(text: str) -> str:
    """--eval-positions "A,B" -> "A,B", each one of the scene's."""
    from .scene import POSITIONS

    positions = [p.strip() for p in text.split(",") if p.strip()]
    unknown = [p for p in positions if p not in POSITIONS]
    if unknown or not positions:
        raise ValueError(f"--eval-positions: {text!r}: each must be one of {', '.join(POSITIONS)}")
    return ",".join(positions)


def _indices(text: str) -> tuple[int, ...]:
    """"7" or "0,3,7" (or "" for none) -> joint indices."""
    try:
        return tuple(int(i) for i in text.split(",") if i.strip())
    except ValueError:
        raise ValueError(f"joint indices: {text!r} is not a comma-separated list of integers") from None


def _ignored_points(args: argparse.Namespace, data) -> tuple[int, ...] | None:
    """--ignore-points: indices, or `idle`: the points of the --vision-from donor that idle on the lessons' first
    frames (reference.train.idle_points), resolved here so that the run's config records the indices."""
    if args.ignore_points is None:
        return None
    if args.ignore_points.strip() != "idle":
        return _indices(args.ignore_points)
    if not args.vision_from:
        raise ValueError("--ignore-points idle: needs --vision-from, the vision whose points are judged")
    import torch

    from reference.artifact import load_artifact
    from reference.train import idle_points

    first = data.image_tensor(slice(0, 1))[:, 0]
    with torch.no_grad():
        points = load_artifact(args.vision_from).model.encode_points(first)
    idle = idle_points(points.reshape(len(first), -1, 2))
    print(f"hsarnn train: note: --ignore-points idle: {','.join(map(str, idle)) or 'none'} "
          f"({args.vision_from}'s points that stay put across the lessons' first frames)", file=sys.stderr)
    return idle


def _named_joints(text: str, flag: str) -> tuple[int, ...]:
    """--feedback-joints, --shift-joints: at least one index; TrainConfig reads none as every joint, which "" must
    not mean."""
    joints = _indices(text)
    if not joints:
        raise ValueError(f"{flag}: names no joint (leave it out for every joint)")
    return joints


def _joint_input_blend(args: argparse.Namespace) -> tuple[float, tuple[int, ...] | None]:
    """eval's and stand's --feedback F [--feedback-joints J]: without F, the blend the record beside --model deploys
    it with (`recorded_blend`), at the record's joints unless J names others; with F, at J (default: every joint)."""
    from .evaluate import recorded_blend

    joints = None if args.feedback_joints is None else _named_joints(args.feedback_joints, "--feedback-joints")
    if args.feedback is not None:
        return args.feedback, joints
    feedback, recorded_joints = recorded_blend(args.model)
    return feedback, recorded_joints if joints is None else joints


def _warn_if_recorded_on_another_arm(meta: dict, path: Path) -> None:
    """A dataset from the simulator names the servos it was recorded with; a model trained on another arm's
    demonstrations learns that arm's lag, so say so (other datasets, a real robot's, have no such record)."""
    if "servo" not in meta:
        return
    from .servo import ServoConfig

    current = ServoConfig().to_dict()
    differ = sorted(k for k in set(current) | set(meta["servo"]) if meta["servo"].get(k) != current.get(k))
    if differ:
        print(f"hsarnn train: warning: {path}: recorded with other servo parameters than the simulator's current ones "
              f"({', '.join(differ)}); a model trained on it learns another arm's motion. Re-collect to match.",
              file=sys.stderr)


def _export(args: argparse.Namespace) -> None:
    from reference.artifact import export_checkpoint
    from reference.onnx_export import export_onnx
    from reference.train import load_checkpoint

    ckpt = load_checkpoint(args.checkpoint)
    model = export_checkpoint(ckpt, args.out)
    print(f"wrote {args.out} ({model.config.name}, epoch {ckpt['epoch']})")
    if args.onnx:
        export_onnx(model, args.onnx, with_image=True)
        print(f"wrote {args.onnx} (one full step; state as inputs state0.. and outputs new_state0..)")


def _require_fit(model, data, path: Path) -> None:
    """Refuses a dataset whose images or joint count the model was not built for, naming the dataset."""
    if data.image_size != model.config.image_size or data.shape[2] != model.config.joint_dim:
        raise ValueError(f"{path}: images {data.image_size} and {data.shape[2]} joints do not fit the model "
                         f"({model.config.image_size}, {model.config.joint_dim} joints)")


def _replay(args: argparse.Namespace) -> None:
    import numpy as np

    from reference.artifact import load_artifact
    from reference.data import denormalize_joints, load_dataset
    from reference.rollout import rollout

    artifact = load_artifact(args.model)
    data = load_dataset(args.data)
    model = artifact.model
    _require_fit(model, data, args.data)
    fed = None if args.fed_joints is None else list(_indices(args.fed_joints))
    result = rollout(model, data.image_tensor(), data.joint_tensor(), feedback=args.feedback, with_image=False,
                     fed_joints=fed)
    predicted = result.joints[:, :-1].numpy()
    recorded = data.joint_tensor()[:, 1:].numpy()
    rmse = np.sqrt(((predicted - recorded) ** 2).mean(axis=(1, 2)))
    names = data.meta.get("joint_names") or [str(i) for i in range(data.shape[2])]
    positions = data.meta.get("positions") or [str(i) for i in range(data.shape[0])]
    by_position = {str(p): float(np.mean([e for q, e in zip(positions, rmse) if q == p])) for p in dict.fromkeys(positions)}
    summary = {"model": model.config.name, "feedback": args.feedback, "fed_joints": "all" if fed is None else fed,
               "rmse_normalised": by_position,  # mean over each position's sequences
               "rmse_per_sequence": [float(e) for e in rmse],
               "rmse_per_joint": dict(zip(names, np.sqrt(((predicted - recorded) ** 2).mean(axis=(0, 1))).tolist()))}
    args.out.mkdir(parents=True, exist_ok=True)
    np.save(args.out / "predicted_joints.npy", denormalize_joints(result.joints.numpy(), artifact.joint_bounds).astype(np.float32))
    (args.out / "replay.json").write_text(json.dumps(summary, indent=2) + "\n")
    _plot_replay(recorded[0], predicted[0], f"{model.config.name}, sequence {positions[0]}", args.out / "replay.png")
    print(json.dumps(summary, indent=2))


def _plot_replay(recorded, predicted, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for j in range(recorded.shape[1]):
        line, = ax.plot(recorded[:, j], lw=1.0, alpha=0.5)
        ax.plot(predicted[:, j], "--", lw=1.0, color=line.get_color())
    ax.set_xlabel("step")
    ax.set_ylabel("normalised joint (solid: recorded, dashed: closed loop)")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _bench(args: argparse.Namespace) -> None:
    from reference.bench import markdown, run_bench, write

    results = run_bench(args.model, threads=args.threads, steps=args.steps, warmup=args.warmup)
    if args.out:
        write(results, args.out)
    print(markdown(results))


def _add_backend(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", default="rust", choices=("rust", "torch", "rt"),
                   help="rust: the engine in this process; torch: the reference; rt: the hsarnn-rt control process")


def _rt_bench(args: argparse.Namespace) -> None:
    from .rt_bench import markdown, run_loop_bench, write

    results = run_loop_bench(args.model, args.data, args.steps, args.rate, load=not args.no_load, realtime=args.realtime)
    if args.out:
        write(results, args.out)
    print(markdown(results), end="")


def _synth(args: argparse.Namespace) -> None:
    from reference.data import save_dataset, synthetic_dataset

    save_dataset(synthetic_dataset(args.sequences, args.steps, args.image_size, args.joints, args.seed), args.out)
    print(f"wrote {args.out}")
    if args.trajectories:
        from .synthetic import write_synthetic_trials

        written = write_synthetic_trials(args.trajectories, seed=args.seed)
        print(f"wrote {len(written)} trajectory files of known spread under {args.trajectories}")


def _analyze(args: argparse.Namespace) -> None:
    from .analyze import analyze

    summary = analyze(args.trajectories, args.out, urdf=args.urdf, frame=args.frame, source=args.source, lesson=args.lesson)
    print((args.out / "spread.md").read_text(), end="")
    if args.lesson is not None:
        print(f"wrote {args.out / 'releases.md'}: each release against the lesson's")
    print(f"wrote {args.out / 'closes.md'}: where the hand closes at each grasp, against the stack")
    print(f"wrote {args.out / 'spread.json'} and {', '.join(summary['figures'])}")


def _collect(args: argparse.Namespace) -> None:
    from reference.data import save_dataset
    from .collect import CollectConfig, collect, to_dataset, write_gif
    from .teacher import TeacherConfig

    positions = tuple(p.strip() for p in args.positions.split(",") if p.strip())
    config = CollectConfig(positions, args.per_position, args.seed, args.jitter, args.image_noise)
    pauses = {name: value for name, value in (("settle_seconds", args.settle), ("gripper_seconds", args.gripper_pause))
              if value is not None}
    teacher = TeacherConfig(steps=args.steps, aim_error=args.aim_error, blind=args.blind, tempo=args.tempo,
                            wrist_turn=args.wrist_turn, gripper_step=args.gripper_step, close_lift=args.close_lift,
                            **pauses)
    demos, seeds = collect(config, teacher)
    save_dataset(to_dataset(demos, seeds, config, teacher), args.out)
    gif = write_gif(demos[0], args.out / "demonstration.gif")
    print(f"wrote {len(demos)} demonstrations ({', '.join(d.position for d in demos)}) to {args.out}, and {gif}")


def _relabel(args: argparse.Namespace) -> None:
    from .relabel import RelabelConfig, relabel

    positions = tuple(p.strip() for p in args.positions.split(",") if p.strip()) if args.positions else None
    record = relabel(args.model, args.data, args.out, RelabelConfig(args.trials, args.seed, args.feedback, positions))
    rollouts = record["rollouts"]
    stacked = sum(r["success"] for r in rollouts)
    taught = sum(r["steps_taught"] for r in rollouts)
    print(f"wrote {args.out}: the lessons of {args.data} and {len(rollouts)} trials of {args.model} ({stacked} stacked), "
          f"{taught} of their steps labelled from their lessons")


def _stand(args: argparse.Namespace) -> None:
    from reference.artifact import load_artifact
    from reference.data import load_dataset
    from reference.rollout import LEAVE_DISTANCE, standstills

    model, data = load_artifact(args.model).model, load_dataset(args.data)
    _require_fit(model, data, args.data)
    if args.steps < 1:
        raise ValueError(f"--steps: {args.steps} is not positive")
    feedback, joints = _joint_input_blend(args)
    found = standstills(model, data.image_tensor(), data.joint_tensor(), args.steps, feedback, fed_joints=joints)
    positions = data.meta.get("positions") or [str(i) for i in range(data.shape[0])]
    at = "" if joints is None else f" at joints {','.join(map(str, joints))} (the others measured)"
    print(f"{model.config.name} on the blend {feedback:g}{at}: steps until a joint is commanded {LEAVE_DISTANCE} of its "
          f"range away from each waypoint of the lessons, the scene standing still there for {args.steps} steps")
    print("| lesson | waypoints (first step: steps to leave) | stays |")
    print("|---|---|---|")
    for n, position in enumerate(positions):
        mine = [f for f in found if f.sequence == n]
        cells = ", ".join(f"{f.step}: {'stays' if f.departure is None else f.departure}" for f in mine)
        print(f"| {position} | {cells} | {sum(f.departure is None for f in mine)} of {len(mine)} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"model": model.config.name, "feedback": feedback,
                                        "feedback_joints": None if joints is None else list(joints), "steps": args.steps,
                                        "leave": LEAVE_DISTANCE, "standstills": [
                                            {"lesson": positions[f.sequence], "step": f.step,
                                             "departure": f.departure} for f in found]}, indent=2) + "\n")


def _between(args: argparse.Namespace) -> None:
    from reference.artifact import load_artifact
    from reference.data import load_dataset
    from reference.rollout import between_lessons, lesson_mass
    from reference.train import nearest_lessons

    model, data = load_artifact(args.model).model.eval(), load_dataset(args.data)
    _require_fit(model, data, args.data)
    if args.steps < 2:
        raise ValueError(f"--steps: {args.steps} is fewer than two")
    positions = [str(p) for p in data.meta.get("positions") or range(data.shape[0])]
    joints = data.joint_tensor()
    if args.pairs:
        pairs = []
        for pair in args.pairs.split(","):
            names = pair.strip().split(":")
            if len(names) != 2 or any(name not in positions for name in names) or names[0] == names[1]:
                raise ValueError(f"--pairs: {pair.strip()!r} is not two of the lessons {', '.join(positions)} as X:Y")
            pairs.append((positions.index(names[0]), positions.index(names[1])))
    else:
        near = nearest_lessons(joints, positions=data.meta.get("positions"))  # the pairs train() mixes
        pairs = [(i, j) for i in range(len(near)) for j in range(i + 1, len(near)) if near[i, j] or near[j, i]]
    shares = [float(s) for s in args.shares.split(",")]
    if any(not 0.0 <= s <= 1.0 for s in shares):
        raise ValueError(f"--shares: {args.shares!r}: each must be in [0, 1]")
    if not 0.0 <= args.feedback <= 1.0:
        raise ValueError(f"--feedback: {args.feedback} is not in [0, 1]")
    images = data.image_tensor()
    found = between_lessons(model, images, joints, pairs, shares, args.steps, args.feedback)
    how = "teacher forced" if not args.feedback else f"on {args.feedback:g} of its own predictions as joint input"
    print(f"{model.config.name}, {how} over the first {args.steps} steps of two lessons mixed (share x the first + "
          "the rest x the second, points and joints): the share of the first its predictions follow")
    print("| lessons | " + " | ".join(f"share {s:g}" for s in shares) + " |")
    print("|---|" + "---|" * len(shares))
    for i, j in pairs:
        row = [b.followed for b in found if (b.first, b.second) == (i, j)]
        print(f"| {positions[i]}:{positions[j]} | " + " | ".join(f"{f:.2f}" for f in row) + " |")

    def mean_gap(shares_in) -> float | None:
        gaps = [abs(b.followed - b.share) for b in found if shares_in(b.share)]
        return sum(gaps) / len(gaps) if gaps else None

    gap, gap_ends = mean_gap(lambda s: 0.0 < s < 1.0), mean_gap(lambda s: s in (0.0, 1.0))
    if gap is not None:
        print(f"mean |followed - share| over the shares strictly between 0 and 1: {gap:.2f} (0: it interpolates)")
    if gap_ends is not None:  # a core that follows neither lesson may look as if it interpolated
        print(f"mean |followed - share| at the lessons themselves (0 and 1): {gap_ends:.2f} (0: it follows them)")
    mass = []
    if model.softmax_transform is not None:
        mass = lesson_mass(model, images, joints, pairs, 0.5, args.steps)
        print("its ST head's mass at share 0.5, teacher forced, on the joints that tell the lessons apart: near "
              "each lesson's value, or elsewhere (a head that interpolates puts it elsewhere; one that blends its "
              "lessons' distributions splits it)")
        print("| lessons | near the first | near the second | elsewhere |\n|---|---|---|---|")
        for m in mass:
            print(f"| {positions[m.first]}:{positions[m.second]} | {m.near_first:.2f} | {m.near_second:.2f} | "
                  f"{m.elsewhere:.2f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"model": model.config.name, "steps": args.steps, "feedback": args.feedback,
                                        "gap": gap, "gap_ends": gap_ends, "between": [
            {"first": positions[b.first], "second": positions[b.second], "share": b.share, "followed": b.followed}
            for b in found], "mass": [
            {"first": positions[m.first], "second": positions[m.second], "near_first": m.near_first,
             "near_second": m.near_second, "elsewhere": m.elsewhere} for m in mass]}, indent=2) + "\n")


def _eval(args: argparse.Namespace) -> None:
    from .evaluate import EvalConfig, evaluate, recorded_smooth

    positions = tuple(p.strip() for p in args.positions.split(",") if p.strip())
    feedback, joints = _joint_input_blend(args)
    if args.feedback is None and feedback:
        print(f"hsarnn eval: note: the joint input blends in {feedback:g} of the model's previous command, as its "
              f"record {args.model.with_suffix('.json')} deploys it (--feedback 0 for measured joints only)",
              file=sys.stderr)
    if args.smooth is None and args.time_smooth is None:
        smooth, time_smooth = recorded_smooth(args.model)
        if smooth or time_smooth:
            print(f"hsarnn eval: note: each command sent keeps {smooth or time_smooth:g} of the one before"
                  f"{' per lesson step' if time_smooth else ''}, as its record {args.model.with_suffix('.json')} "
                  f"deploys it (--smooth 0 for the commands as they come)", file=sys.stderr)
    else:
        smooth, time_smooth = args.smooth or 0.0, args.time_smooth or 0.0
    config = EvalConfig(speed=args.speed, positions=positions, trials=args.trials, steps=args.steps, seed=args.seed,
                        feedback=feedback, feedback_joints=joints, smooth=smooth, time_smooth=time_smooth)
    result = evaluate(args.model, args.backend, args.out, config)
    print((args.out / "table.md").read_text(), end="")
    print(f"step latency ({args.backend}): p50 {result['latency_ms']['p50']:.3f} ms, p99 {result['latency_ms']['p99']:.3f} ms; "
          f"trajectories for `hsarnn analyze` in {args.out / 'trajectories'}")


def _reach(args: argparse.Namespace) -> None:
    from .evaluate import EvalConfig, deployed, policy, recorded_blend, recorded_smooth
    from .reach import ReachConfig, markdown, reach_map, write

    config = ReachConfig(step_mm=args.step_mm, speed=args.speed)
    for path in args.models:
        feedback, joints = recorded_blend(path)  # as sweep: each model as it is deployed
        smooth, time_smooth = recorded_smooth(path)
        deployment = EvalConfig(speed=args.speed, feedback=feedback, feedback_joints=joints, smooth=smooth,
                                time_smooth=time_smooth)
        rows = reach_map(deployed(policy(path, args.backend), deployment), config)
        print(markdown(path.stem, rows), end="")
        print("wrote " + ", ".join(str(p) for p in write(path.stem, rows, args.out, config)))


def _sweep(args: argparse.Namespace) -> None:
    from .sweep import sweep

    speeds = [float(k) for k in args.speeds.split(",")]
    positions = tuple(p.strip() for p in args.positions.split(",") if p.strip())
    sweep(args.models, speeds, args.out, args.trials, positions, args.backend)
    print((args.out / "sweep.md").read_text(), end="")
    print(f"wrote {args.out / 'sweep.json'} and {args.out / 'success_vs_speed.png'}")


def _feasibility(args: argparse.Namespace) -> None:
    from .feasibility import measure, write

    speeds = tuple(float(k) for k in args.speeds.split(","))
    positions = tuple(p.strip() for p in args.positions.split(",") if p.strip())
    table = write(measure(speeds, positions, args.seeds, args.jitter), args.out)
    print(table.read_text(), end="")
    print(f"wrote {table} and {args.out / 'feasibility.json'}")


def _tolerance(args: argparse.Namespace) -> None:
    from .tolerance import ToleranceConfig, lessons_teacher, measure, write

    millimetres = lambda text: tuple(float(v) / 1000 for v in text.split(",") if v.strip())
    config = ToleranceConfig(args.position, args.speed, millimetres(args.dy), millimetres(args.close_z), args.seed,
                             args.jitter)
    teacher = lessons_teacher(args.lessons)
    table = write(measure(teacher, config), teacher, config, args.out)
    print(table.read_text(), end="")
    print(f"wrote {table} and {args.out / 'tolerance.json'}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hsarnn", description="Deep predictive learning models for fast robot motion.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train one model on an EIPL-layout dataset")
    p.add_argument("--model", required=True, choices=MODEL_NAMES)
    p.add_argument("--data", required=True, type=Path,
                   help="dataset directory (images.npy, joints.npy, joint_bounds.npy, dataset.json optional), or EIPL's "
                        "layout: train/ and test/ with images.npy and joints.npy, joint_bounds.npy beside them")
    p.add_argument("--out", required=True, type=Path, help="run directory: checkpoint, metrics.jsonl, loss_curve.png")
    p.add_argument("--preset", default="quick", choices=sorted(PRESETS))
    p.add_argument("--epochs", type=int, help="override the preset's epoch count")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true", help="continue from RUN_DIR/checkpoint")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    p.add_argument("--image-loss-share", type=float, help="share of steps whose next image enters the image loss, "
                   "a fresh random subset per batch (default: the preset's; 1 = every step, as EIPL)")
    p.add_argument("--window", type=int, help="train on windows of this many steps (0: whole sequences, as EIPL)")
    p.add_argument("--burn-in", type=int, help="steps run without gradients before a window to warm its state")
    p.add_argument("--aligned-windows", action="store_true", default=None,
                   help="every sequence's windows start at the same steps and a batch holds one start, so each window "
                        "gets min(start, --burn-in) steps of burn-in (with --burn-in 400: from the lesson's first step)")
    p.add_argument("--batch-size", type=int, help="sequences (or windows) per optimiser step")
    p.add_argument("--freeze-vision-after", type=int, help="from this epoch on, train only the core and heads on "
                   "cached attention points of augmented copies (0: never); may be set on --resume at or after the "
                   "checkpoint's epoch")
    p.add_argument("--vision-from", metavar="ARTIFACT", help="start from this artifact's position encoder, image encoder "
                   "and image decoder and keep them frozen from epoch 0 (only the core and heads train)")
    p.add_argument("--init-from", metavar="ARTIFACT", help="start from all of this artifact's weights (the same model), "
                   "with a fresh optimiser: a fine-tune; with --vision-from, the vision is then the donor's")
    p.add_argument("--st-sigma", type=float, help="the Softmax Transformation's target width, normalised joint units "
                   "(default 0.01, about 18 bins; ST models only); no weight depends on it, so --init-from may change it")
    p.add_argument("--finger-st-sigma", type=float, help="the fingers' (last joint's) target width, where --st-sigma "
                   "is then the arm's: wide arm targets interpolate between lessons, the fingers act open or closed "
                   "(default: --st-sigma's)")
    p.add_argument("--ema", type=float, help="decay per update of a moving average of the weights, which the checks, "
                   "best.safetensors and an exported checkpoint then use (0: none, the default)")
    p.add_argument("--grad-clip", type=float, help="scale the gradients' global norm down to this before each "
                   "step (0: never, the default; not in EIPL); metrics.jsonl logs each epoch's largest norm, unclipped")
    p.add_argument("--point-shift", type=float, help="while the vision is frozen, move each window's attention points "
                   "by a constant N(0, S) per coordinate ([0, 1] scale), the joints unchanged (0: none, the default)")
    p.add_argument("--point-glitch", type=float, help="while the vision is frozen, each attention point the core "
                   "reads is with this probability per step the same point at another step of its window, the targets "
                   "unchanged (0: none, the default)")
    p.add_argument("--point-drop", type=float, help="while the vision is frozen, each attention point the core reads "
                   "is with this probability per window uniform noise on [0, 1] at every step, the targets unchanged "
                   "(0: none, the default)")
    p.add_argument("--ignore-points", help="while the vision is frozen, attention points (indices, e.g. 2,4) that the "
                   "core does not read: their input weights zeroed, their mean over the lessons folded into the bias; "
                   "`idle`: the --vision-from donor's points that stay within 0.1 across the lessons' first frames")
    p.add_argument("--mix", type=float, help="while the vision is frozen, the share of windows that mix two lessons, "
                   "lambda * one + (1 - lambda) * one of its nearest with lambda ~ U(0, 1), points and joints alike, to "
                   "show the core what lies between its taught positions (0: none, the default; the lessons must "
                   "share timing)")
    p.add_argument("--mix-feedback", type=float, help="with --mix, the share of the model's own prediction in the "
                   "joint input of the mixed windows, as the closed loop feeds its own joints (default: --feedback)")
    p.add_argument("--start-windows", type=int, help="with --window, windows per lesson and epoch that start at step 0, "
                   "where the closed loop picks the stack's position from the points alone (1, the default: one)")
    p.add_argument("--mix-beyond", type=float, help="with --mix, lambda ~ U(-R, 1 + R): mixes past the two lessons on "
                   "their line too, so the lessons at the ends are mixed on both sides (0: between them only, the default)")
    p.add_argument("--mix-space", choices=("joints", "hand"), help="with --mix, mix the lessons' joints linearly "
                   "(joints, the default) or, at each step, solve the arm joints that put the hand at the mix of the "
                   "lessons' hand poses (hand; robot.mixes: a joint-space mix puts the hand up to 4 mm off)")
    p.add_argument("--mix-unsure-points", type=float, help="with --mix, where a lesson's attention point lies more than "
                   "this ([0, 1] image scale) from its neighbours' mean, the mixed windows read the points at a share "
                   "U(0, 1) of their own, the joints at lambda: the core carries the position through the steps at "
                   "which the points do not move with the stack (0: none, the default; needs a lesson between two)")
    p.add_argument("--mix-unsure-rule", choices=("share", "pick"), help="with --mix-unsure-points, how a mixed "
                   "window reads those points: a share U(0, 1) of its own (share, the default) or its own lesson's "
                   "with probability lambda, else its partner's (pick: a point that jumps off the stack is an event, "
                   "not a place to blend)")
    p.add_argument("--mix-drift", type=float, help="with --mix, from step --mix-drift-from on, a mixed window's input "
                   "points and joints at lambda + N(0, D) per window, its targets at lambda: a hand drifted along the "
                   "stack's line, to be brought back to where the reach saw the stack (0: none, the default)")
    p.add_argument("--mix-drift-from", type=int, help="the lesson's first step at which --mix-drift applies, after the "
                   "reach (0, the default: every step; the lessons' first close is at step 30 or 31)")
    p.add_argument("--mix-joint-spread", type=float, help="with --mix, each window's input joints at lambda + N(0, S) "
                   "between its two lessons, its points and targets at lambda, so the joints do not tell the lessons "
                   "apart (0: none, the default)")
    p.add_argument("--joint-shift", type=float, help="move each window's input joints by a constant N(0, S) per joint "
                   "([0, 1] scale; targets clean), so that no move is timed by a reading that is off for a while (0: "
                   "none, the default)")
    p.add_argument("--finger-stall", type=float, help="let each window's fingers (the last joint) stall at the "
                   "lessons' reading on a held cup plus U(0, S) ([0, 1] scale), inputs and the targets after a stalled "
                   "step alike: grasps that stall wider, as on a cup off the hand's axis (0: none, the default)")
    p.add_argument("--hold", type=float, help="the share of windows in which the arm stands still: one frame repeats "
                   "U(1, --hold-steps) more times and the joint loss skips the repeats (their commands are not taught), so "
                   "that the model keys which cup comes next to what it did, not to the clock (0: none, the default)")
    p.add_argument("--hold-steps", type=int, help="the longest pause of --hold, in steps (default 20)")
    p.add_argument("--hold-at-rest", action="store_true", help="pause --hold's windows only at a step where the "
                   "lesson's arm stands still anyway (its waypoints), where a model in closed loop can come to rest "
                   "for good")
    p.add_argument("--action-weight", type=float, help="weight of the joint loss where a joint's target moves more "
                   "than a tenth of its range in one step (fingers commanded at once, hsarnn collect --gripper-step), "
                   "so that an ST model unsure when to act acts rather than waits (1: none, the default)")
    p.add_argument("--shift-joints", metavar="I,J,...", help="the joints --joint-shift moves (default: all)")
    p.add_argument("--point-loss-weight", type=float, help="weight of the attention points' prediction loss (default "
                   "0.1, as EIPL; the joint loss weighs 1)")
    p.add_argument("--cache-copies", type=int, help="augmented copies of each sequence encoded for the frozen phase")
    p.add_argument("--lr", type=float, help="Adam's learning rate (default: the preset's; EIPL: 1e-3)")
    p.add_argument("--checkpoint-every", type=int, help="epochs between checkpoints (default: the preset's)")
    p.add_argument("--lr-decay-start", type=int, help="epoch from which the learning rate decays (cosine; 0: constant)")
    p.add_argument("--lr-decay-epochs", type=int, help="epochs the decay takes (default 1000)")
    p.add_argument("--lr-final-factor", type=float, help="the rate after the decay, as a share of --lr (default 0.1)")
    p.add_argument("--feedback", type=float, help="share of the model's own prediction in the joint input (0: teacher "
                   "forcing, as EIPL; 1: the closed loop's)")
    p.add_argument("--feedback-ramp", type=int, help="epochs over which the feedback share ramps in linearly")
    p.add_argument("--feedback-joints", metavar="I,J,...", help="feed back only these joint indices (default: all)")
    p.add_argument("--feedback-start", type=int, help="epoch from which the feedback ramps in (default 0); may be set "
                   "on --resume at or after the checkpoint's epoch")
    p.add_argument("--joint-noise", type=float, help="std of the Gaussian noise on the input joints, [0, 1] scale "
                   "(default: the preset's; EIPL: 0.1)")
    p.add_argument("--eval-every", type=int, default=0, metavar="N",
                   help="every N epochs, run the current weights in the simulator on the dataset's positions (success "
                        "and cups grasped into metrics.jsonl and the figure; best weights as RUN_DIR/best.safetensors)")
    p.add_argument("--eval-speeds", default="1,3", help="speeds of the closed-loop check")
    p.add_argument("--eval-positions", help="positions of the closed-loop check, e.g. A,B,C,D,E to judge the "
                   "untaught ones too (default: the dataset's taught positions; best.safetensors by their average)")
    p.add_argument("--eval-trials", type=int, default=2, help="seeded trials per position and speed in the check")
    p.add_argument("--eval-seed", type=int, default=0, help="the check's trial seed (`hsarnn eval --seed`): another "
                   "than the final evaluation's (0) keeps the choice of best weights off the trials that report them")
    p.add_argument("--eval-feedback", type=float, default=0.0, help="the checks blend this share of the model's "
                   "previous command into its joint input (`hsarnn eval --feedback`), at the --feedback-joints; "
                   "0: measured joints (the default)")
    p.add_argument("--eval-time-smooth", type=float, default=0.0, help="the checks keep this share of the previous "
                   "command per lesson step in the command sent (`hsarnn eval --time-smooth`), to check on the deploy "
                   "the model is to ship with; 0: the commands as they come (the default)")
    p.set_defaults(func=_train)

    p = sub.add_parser("ship", help="a run's best (or latest, or last checkpoint's) weights as OUT.safetensors, "
                       "with its training record OUT.json")
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", required=True, type=Path, help="e.g. models/sarnn (writes .safetensors and .json)")
    p.add_argument("--weights", default="best", choices=("best", "latest", "checkpoint"),
                   help="the best closed-loop check's, the last check's, or the last checkpoint's")
    p.add_argument("--feedback", type=float, help="the joint-input blend to deploy it with, recorded in OUT.json for "
                   "`hsarnn eval` and `sweep` (default: the share of its own predictions it was trained on, --feedback)")
    p.add_argument("--feedback-joints", metavar="I,J,...", help="the joints that blend takes (default: those it was "
                   "trained to feed back, --feedback-joints; the others read measured joints)")
    p.set_defaults(func=_ship)

    p = sub.add_parser("deploy", help="give a shipped model's record a new joint-input blend and command smoothing "
                       "to be run with (`hsarnn eval`, `sweep` and `reach` read them); the deploy it replaces is kept "
                       "in its deploy_history")
    p.add_argument("model", type=Path, help="MODEL.safetensors, its record MODEL.json beside it")
    p.add_argument("--feedback", required=True, type=float, help="the share of its own previous command in the input")
    p.add_argument("--feedback-joints", metavar="I,J,...", help="the joints that blend takes (default: every joint)")
    p.add_argument("--smooth", type=float, default=0.0, help="the share of the previous command sent in each command "
                   "sent (`hsarnn eval --smooth`; 0, the default: the commands as they come)")
    p.add_argument("--time-smooth", type=float, default=0.0, help="as --smooth, but the share per lesson step, the "
                   "same time constant at every speed (`hsarnn eval --time-smooth`; instead of --smooth)")
    p.add_argument("--reason", required=True, help="why, with the measurement; kept in the record")
    p.set_defaults(func=_deploy)

    p = sub.add_parser("export", help="write the single-file .safetensors artifact of a checkpoint")
    p.add_argument("checkpoint", type=Path, help="RUN_DIR/checkpoint, or RUN_DIR")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--onnx", type=Path, help="also write an ONNX graph of one step")
    p.set_defaults(func=_export)

    p = sub.add_parser("replay", help="closed-loop rollout of an artifact over a dataset's recorded images")
    p.add_argument("--model", required=True, type=Path, help="model artifact (.safetensors)")
    p.add_argument("--data", required=True, type=Path)
    p.add_argument("--out", required=True, type=Path, help="directory for replay.json, replay.png, predicted_joints.npy")
    p.add_argument("--feedback", type=float, default=1.0, help="1: feed back the model's own joints; 0: the recorded ones")
    p.add_argument("--fed-joints", metavar="I,J,...", help="feed back only these joint indices (default: all); the "
                   "others are the recorded ones")
    p.set_defaults(func=_replay)

    p = sub.add_parser("stand", help="where the lessons' arm stands still (their waypoints), whether the model starts "
                       "it again when the scene stands still there: a closed loop that comes to rest at a waypoint "
                       "otherwise stays for good")
    p.add_argument("--model", required=True, type=Path, help="model artifact (.safetensors)")
    p.add_argument("--data", required=True, type=Path, help="its lessons")
    p.add_argument("--steps", type=int, default=60, help="how long the scene stands still at each waypoint")
    p.add_argument("--feedback", type=float, help="share of the model's previous command in its joint input, as "
                   "hsarnn eval; default: the record's \"deploy\" blend, else 0")
    p.add_argument("--feedback-joints", metavar="I,J,...", help="blend only these joint indices (default: all, or "
                   "the record's with its blend)")
    p.add_argument("--out", type=Path, help="also write the findings to this JSON file")
    p.set_defaults(func=_stand)

    p = sub.add_parser("between", help="on two lessons mixed (its own predictions as joint input, or teacher "
                       "forced), which share of each the model follows: a core that interpolates follows the mix, one that snaps to its nearest lesson 0 or 1 "
                       "(why it fails at an untaught position; no simulator)")
    p.add_argument("--model", required=True, type=Path, help="model artifact (.safetensors)")
    p.add_argument("--data", required=True, type=Path, help="its lessons")
    p.add_argument("--pairs", help="lessons to mix by position, e.g. A:C,C:E (default: each lesson and its nearest "
                   "ones, as train --mix pairs them)")
    p.add_argument("--shares", default="0,0.25,0.5,0.75,1", help="shares of the first lesson in the input")
    p.add_argument("--steps", type=int, default=60, help="steps from the start (the first grasp is at step 31)")
    p.add_argument("--feedback", type=float, default=1.0, help="share of its own previous prediction in the joint "
                   "input (1, the default: its own joints after step 0, the points alone steering it, as near a "
                   "closed loop as the lessons allow; 0: teacher forced, where following the joints interpolates)")
    p.add_argument("--out", type=Path, help="also write the findings to this JSON file")
    p.set_defaults(func=_between)

    p = sub.add_parser("bench", help="per-step latency: PyTorch eager, TorchScript, ONNX Runtime and the Rust engine")
    p.add_argument("--model", required=True, type=Path, help="model artifact (.safetensors)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--warmup", type=int, default=30)
    p.add_argument("--out", type=Path, help="directory for bench.json and bench.md")
    p.set_defaults(func=_bench)

    from .urdf import ARM_URDF, HAND_FRAME

    p = sub.add_parser("rt-bench", help="the hsarnn-rt control loop at a fixed rate with the other core loaded: "
                                         "deadline misses and jitter")
    p.add_argument("--model", required=True, type=Path, help="model artifact (.safetensors)")
    p.add_argument("--data", required=True, type=Path, help="dataset whose frames and joints are fed, cycled")
    p.add_argument("--steps", type=int, default=10_000)
    p.add_argument("--rate", type=float, default=30.0, help="control rate (Hz)")
    p.add_argument("--no-load", action="store_true", help="leave the other core idle")
    p.add_argument("--realtime", action="store_true", help="run the control process under SCHED_FIFO (root)")
    p.add_argument("--out", type=Path, help="directory for rt_loop.json and rt_loop.md")
    p.set_defaults(func=_rt_bench)

    p = sub.add_parser("analyze", help="hand trajectories via FK and their spread across trials (YZ plane)")
    p.add_argument("--trajectories", required=True, type=Path, help="directory of <model>/<position>.npz trial files")
    p.add_argument("--out", required=True, type=Path, help="directory for spread.json, spread.md, hand_yz_<position>.png "
                   "and closes.md (the hand at each grasp against the stack)")
    p.add_argument("--urdf", type=Path, default=ARM_URDF, help="robot description (default: the project's arm)")
    p.add_argument("--frame", default=HAND_FRAME, help="hand frame (a link of the URDF)")
    p.add_argument("--source", default="commanded", choices=("commanded", "measured"), help="joints drawn in the figures")
    p.add_argument("--lesson", type=Path, help="the dataset the models learned: also write releases.md, each trial's "
                   "releases (fingers opening) against the lesson's, in mm at the hand")
    p.set_defaults(func=_analyze)

    p = sub.add_parser("collect", help="scripted demonstrations of the stacking task in MuJoCo, as an EIPL-layout dataset")
    p.add_argument("--out", required=True, type=Path, help="dataset directory (also demonstration.gif)")
    p.add_argument("--positions", default="A,C,E", help="start positions, from A..E (default: the taught A,C,E)")
    p.add_argument("--per-position", type=int, default=1, help="demonstrations per position")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jitter", type=float, default=0.0, help="seeded cup placement variation (m), e.g. 0.003")
    p.add_argument("--image-noise", type=float, default=0.0, help="seeded Gaussian image noise (share of 255)")
    p.add_argument("--steps", type=int, default=400, help="steps per demonstration at 10 Hz")
    p.add_argument("--aim-error", type=float, default=0.0, help="each grasp aims off the cup's axis along the "
                   "fingers by a seeded U(-M, M) m, e.g. 0.004: the lessons then show stalled grasps (default 0)")
    p.add_argument("--tempo", type=float, default=0.0, help="each cup's share of the lesson's time is scaled by a "
                   "seeded U(1-T, 1+T), e.g. 0.2, the total kept: the phases do not keep time (default 0, equal shares)")
    p.add_argument("--blind", action="store_true", help="the teacher plans as if the stack stood at the taught "
                   "position, wherever --jitter put it: the lessons show the stalled grasps a replaying model meets")
    p.add_argument("--wrist-turn", type=float, default=0.0, help="the hand turns about the vertical by 0, +W and -W rad "
                   "for the first, second and third cup, e.g. 0.5, so that the pose tells which carry it is (default 0)")
    p.add_argument("--gripper-step", action="store_true", help="the fingers are commanded to their new opening at "
                   "once and move at the hand's speed, as a gripper's button does (default: the arm's smooth time law)")
    p.add_argument("--settle", type=float, help="pause (s, at the teaching rate) at a grasp or place pose before "
                   "the fingers move (default: TeacherConfig's 0.3)")
    p.add_argument("--gripper-pause", type=float, help="pause (s) after the fingers have moved, before the arm "
                   "does (default: TeacherConfig's 0.5)")
    p.add_argument("--close-lift", type=float, default=0.0, help="the hand rises this far (m) while the fingers "
                   "close on a cup instead of standing still, e.g. 0.005, at most half the grasp depth (default 0)")
    p.set_defaults(func=_collect)

    p = sub.add_parser("relabel", help="a model's own 1x trials at its lessons' positions, each step labelled with "
                       "the joints its lesson reaches next from the same point of the task (DAgger, the lesson as "
                       "the expert), written with the lessons as one dataset (targets.npy)")
    p.add_argument("--model", required=True, type=Path, help="model artifact (.safetensors)")
    p.add_argument("--data", required=True, type=Path, help="the lessons (a dataset that names its positions)")
    p.add_argument("--out", required=True, type=Path, help="dataset directory")
    p.add_argument("--trials", type=int, default=5, help="trials per position")
    p.add_argument("--seed", type=int, default=100, help="the trials' seed (the evaluation's are 0 and up)")
    p.add_argument("--feedback", type=float, default=0.0, help="the blend the model is deployed with, as hsarnn eval")
    p.add_argument("--positions", help="where the trials run, e.g. A,B,C,D,E (default: the lessons' positions); one "
                   "between two lessons' positions is labelled from their mix where the hand is, at its share")
    p.set_defaults(func=_relabel)

    p = sub.add_parser("eval", help="closed-loop evaluation in the simulator at k-times speed (the paper's Table 1)")
    p.add_argument("--model", required=True, type=Path, help="model artifact (.safetensors)")
    _add_backend(p)
    p.add_argument("--speed", type=float, default=3.0, help="model steps come this many times faster than the teaching rate")
    p.add_argument("--positions", default="A,B,C,D,E")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--steps", type=int, default=400, help="model steps per trial")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--feedback", type=float, help="share of the model's previous command in its joint input, the "
                   "rest measured (0: measured only; EIPL's test.py --input_param is 1 minus it); default: the "
                   "\"deploy\" blend of the record MODEL.json beside the artifact (`hsarnn ship`), else 0")
    p.add_argument("--feedback-joints", metavar="I,J,...", help="blend only these joint indices (default: all)")
    p.add_argument("--smooth", type=float, help="share of the previous command sent in the command sent now, an "
                   "exponential moving average of the model's commands (0: as they come); default: the \"deploy\" "
                   "smoothing of the record beside the artifact (`hsarnn deploy --smooth`), else 0")
    p.add_argument("--time-smooth", type=float, help="as --smooth, but the share kept per lesson step (1 / 10 Hz): "
                   "at kx each control step keeps its k-th root, so the filter's time constant is the same at every "
                   "speed (instead of --smooth; default: the record's, as --smooth)")
    p.add_argument("--out", required=True, type=Path, help="directory: <model>.json, table.md, trajectories/, <model>_C.gif")
    p.set_defaults(func=_eval)

    p = sub.add_parser("sweep", help="models in closed loop at several speeds: success against speed, table and figure")
    p.add_argument("models", nargs="+", type=Path, help="model artifacts (.safetensors)")
    p.add_argument("--speeds", default="1,2,3,4,5")
    p.add_argument("--positions", default="A,B,C,D,E")
    p.add_argument("--trials", type=int, default=10, help="seeded trials per position and speed")
    _add_backend(p)
    p.add_argument("--out", required=True, type=Path, help="directory: <k>x/ per speed, sweep.md, sweep.json, "
                   "success_vs_speed.png")
    p.set_defaults(func=_sweep)

    p = sub.add_parser("reach", help="where each model reaches for its first cup as the stack moves from A to E: "
                       "whether it interpolates between its taught positions (table and figure); each on the blend "
                       "its record deploys it with, as sweep")
    p.add_argument("models", nargs="+", type=Path, help="model artifacts (.safetensors)")
    p.add_argument("--step-mm", type=float, default=10.0, help="spacing of the stack positions (mm)")
    p.add_argument("--speed", type=float, default=1.0)
    _add_backend(p)
    p.add_argument("--out", required=True, type=Path, help="directory: <artifact stem>_reach.json, .md and .png")
    p.set_defaults(func=_reach)

    p = sub.add_parser("feasibility", help="the arm without a model: the teacher run k times faster, and a 1x "
                       "demonstration's measured joints replayed open loop at kx (success, hand lag)")
    p.add_argument("--out", required=True, type=Path, help="directory for feasibility.json and feasibility.md")
    p.add_argument("--speeds", default="1,2,3,4,5")
    p.add_argument("--positions", default="A,B,C,D,E")
    p.add_argument("--seeds", type=int, default=3, help="seeded trials per position and speed")
    p.add_argument("--jitter", type=float, default=0.003, help="cup placement variation (m)")
    p.set_defaults(func=_feasibility)

    p = sub.add_parser("tolerance", help="the hand errors at a grasp the task forgives: the teacher of a set of "
                       "lessons with its second and third grasps moved along Y and its hand moved up or down while "
                       "the fingers close (success, cups lifted with the held one)")
    p.add_argument("--lessons", required=True, type=Path, help="a dataset of robot.collect: its teacher's settings")
    p.add_argument("--out", required=True, type=Path, help="directory for tolerance.json and table.md")
    p.add_argument("--position", default="D")
    p.add_argument("--speed", type=float, default=1.0)
    p.add_argument("--dy", default="0,6,10,14", help="mm along world Y, every grasp after the first")
    p.add_argument("--close-z", default="7,0,-2,-4", help="mm up (+) or down (-) while the fingers close")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jitter", type=float, default=0.003, help="cup placement variation (m)")
    p.set_defaults(func=_tolerance)

    p = sub.add_parser("synth", help="write a synthetic EIPL-layout dataset (a stand-in until the simulator exists)")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--sequences", type=int, default=3)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--joints", type=int, default=8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--trajectories", type=Path,
                   help="also write trial trajectories of known spread for `hsarnn analyze` (a stand-in for the evaluator)")
    p.set_defaults(func=_synth)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (ValueError, OSError) as err:  # DatasetError, ArtifactError, CheckpointError are ValueErrors
        print(f"hsarnn {args.command}: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
