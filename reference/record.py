"""The training record shipped beside a trained model: how to make it again and what it reached.

`RUN_DIR/sessions.json` gets one entry per `hsarnn train` invocation on the run (the command line, when, on what
machine); `ship` copies the chosen weights of a run to `OUT.safetensors` and writes `OUT.json` from the run's
configs, its sessions and its metrics: epochs, wall time, final losses and every closed-loop check."""

from __future__ import annotations

import datetime
import json
import os
import platform
import shutil
import sys
from pathlib import Path

from .durable import write_atomically

SESSIONS = "sessions.json"


def machine() -> dict:
    import torch

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
            "python": platform.python_version(), "system": platform.platform()}


def log_session(run_dir: str | os.PathLike, argv: list[str] | None = None) -> None:
    """Append this invocation to RUN_DIR/sessions.json (written whole, then renamed, so a crash keeps the old one)."""
    path = Path(run_dir) / SESSIONS
    sessions = json.loads(path.read_text()) if path.exists() else []
    sessions.append({"argv": list(sys.argv if argv is None else argv),
                     "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                     "machine": machine()})
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, lambda tmp: tmp.write_text(json.dumps(sessions, indent=1) + "\n"))


def training_record(run_dir: str | os.PathLike) -> dict:
    root = Path(run_dir)
    run = json.loads((root / "run.json").read_text())
    rows = [json.loads(line) for line in (root / "metrics.jsonl").read_text().splitlines() if line.strip()]
    if not rows:
        raise ValueError(f"{root / 'metrics.jsonl'}: no epochs logged")
    checks = [{k.removeprefix("closed_loop_"): v for k, v in r.items() if k.startswith("closed_loop_") or k == "epoch"}
              for r in rows if any(k.startswith("closed_loop_") for k in r)]
    last = rows[-1]
    sessions = json.loads((root / SESSIONS).read_text()) if (root / SESSIONS).exists() else []
    return {"model": run["model"]["name"], "model_config": run["model"], "train_config": run["train"],
            "data": run["data"], "data_shape": run["shape"], "epochs": last["epoch"],
            "training_seconds": round(sum(r["seconds"] for r in rows), 1),
            "final_losses": {k: v for k, v in last.items() if k.endswith("_loss") or k == "loss"},
            "closed_loop_checks": checks, "sessions": sessions,
            **{key: run[key] for key in ("vision_sha256", "init_sha256") if key in run}}


WEIGHTS = ("best", "latest", "checkpoint")


def _deploy(feedback: float, joints, joint_dim: int, smooth: float = 0.0, time_smooth: float = 0.0) -> dict:
    """A record's "deploy": the share of its own previous command in the joint input, at `joints` (None: all), and,
    where not 0, the share of the previous command sent in each command sent, per control step (`smooth`) or per
    lesson step (`time_smooth`) (robot.evaluate.EvalConfig.step_smooth)."""
    if not 0.0 <= feedback <= 1.0:
        raise ValueError(f"feedback: {feedback} is not in [0, 1]")
    if any(not 0 <= j < joint_dim for j in joints or ()):
        raise ValueError(f"feedback_joints: {list(joints)} names a joint outside the model's {joint_dim}")
    shares = {"smooth": smooth, "time_smooth": time_smooth}
    for name, share in shares.items():
        if not 0.0 <= share < 1.0:
            raise ValueError(f"{name}: {share} is not in [0, 1)")
    if smooth and time_smooth:
        raise ValueError(f"smooth {smooth} and time_smooth {time_smooth}: one or the other")
    deploy = {"feedback": feedback, "feedback_joints": list(joints or []) or None}
    return {**deploy, **{name: share for name, share in shares.items() if share}}


def redeploy(model: str | os.PathLike, feedback: float, feedback_joints: tuple[int, ...] | None,
             reason: str, smooth: float = 0.0, time_smooth: float = 0.0) -> Path:
    """A shipped model's record (MODEL.json beside MODEL.safetensors) given a new joint-input blend and command
    smoothing to be run with; the deploy it replaces goes to its "deploy_history" with the date and `reason`. The
    weights are not touched."""
    path = Path(model).with_suffix(".json")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (a shipped model's record, written by `hsarnn ship`)")
    record = json.loads(path.read_text())
    if not reason.strip():
        raise ValueError(f"{path}: a new blend needs a reason, to be kept in its deploy_history")
    new = _deploy(feedback, feedback_joints, record["model_config"]["joint_dim"], smooth, time_smooth)
    history = record.setdefault("deploy_history", [])
    history.append({"deploy": record.get("deploy"), "replaced_by": new, "reason": reason,
                    "date": datetime.date.today().isoformat()})
    record["deploy"] = new
    write_atomically(path, lambda tmp: tmp.write_text(json.dumps(record, indent=1) + "\n"))
    return path


def ship(run_dir: str | os.PathLike, out: str | os.PathLike, weights: str = "best",
         feedback: float | None = None, feedback_joints: tuple[int, ...] | None = None) -> tuple[Path, Path]:
    """A run's weights -> OUT.safetensors, and its record -> OUT.json. `weights`: "best" (the best closed-loop
    check's, RUN_DIR/best.safetensors), "latest" (the last check's) or "checkpoint" (the last checkpoint's); only
    "checkpoint" needs RUN_DIR/checkpoint. The record's "deploy" is the joint-input blend the model is to be run
    with (`hsarnn eval --feedback`): `feedback`, or by default the share of its own predictions it was trained on;
    at `feedback_joints`, or by default the joints it was fed."""
    from .train import _score, load_checkpoint

    if weights not in WEIGHTS:
        raise ValueError(f"weights: {weights!r} is none of {WEIGHTS}")
    root, out = Path(run_dir), Path(out)
    record = training_record(root)
    checks = record["closed_loop_checks"]
    # A finished run may be kept without its optimiser state: then the best check is found again in its metrics,
    # by the training's own rule (the first check of the highest score).
    if (root / "checkpoint").exists() or weights == "checkpoint":
        ckpt = load_checkpoint(root / "checkpoint")
        best_epoch, last_epoch = (ckpt.get("best") or {}).get("epoch"), ckpt["epoch"]
    else:
        best_epoch = max(checks, key=_score)["epoch"] if checks else None
        last_epoch = None
    train_config = record["train_config"]
    share = train_config.get("feedback", 0.0) if feedback is None else feedback
    joints = train_config.get("feedback_joints") if feedback_joints is None else feedback_joints
    record["deploy"] = _deploy(share, joints, record["model_config"]["joint_dim"])
    record["weights"] = weights
    record["weights_epoch"] = {"best": best_epoch, "checkpoint": last_epoch,
                               "latest": max((c["epoch"] for c in checks), default=None)}[weights]
    out.parent.mkdir(parents=True, exist_ok=True)
    artifact, record_path = out.with_suffix(".safetensors"), out.with_suffix(".json")
    if weights == "checkpoint":
        from .artifact import export_checkpoint

        export_checkpoint(ckpt, artifact)
    else:
        source = root / f"{weights}.safetensors"
        # a last check that is also the best is moved to best.safetensors (train keeps one file per check)
        if weights == "latest" and not source.is_file() and record["weights_epoch"] == best_epoch:
            source = root / "best.safetensors"
        if not source.is_file():
            raise FileNotFoundError(f"{source}: missing (weights are written by the closed-loop checks, --eval-every)")
        shutil.copyfile(source, artifact)
    record_path.write_text(json.dumps(record, indent=1) + "\n")
    return artifact, record_path
