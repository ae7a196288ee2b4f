"""`hsarnn rt-bench`: the deployment loop's timing. `hsarnn-rt run --rate R` serves recorded frames and joint
readings (a dataset, cycled) for N steps while a busy process loads the other core; the control process, the
feeding client and the load are pinned to their cores, as on a robot controller. Reports deadline misses and
jitter from the control process's own clock."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .rt_client import RtPolicy

BUSY_LOOP = "while True: pass"


def run_loop_bench(model: str | Path, data: str | Path, steps: int = 10_000, rate_hz: float = 30.0,
                   load: bool = True, realtime: bool = False, progress: bool = True) -> dict:
    """With `realtime`, the control process runs under SCHED_FIFO (priority 50), as a robot's would (needs root
    or CAP_SYS_NICE)."""
    from reference.data import load_dataset

    dataset = load_dataset(data)
    images, joints = dataset.images.reshape(-1, *dataset.images.shape[2:]), dataset.joints.reshape(-1, dataset.joints.shape[-1])
    cores = sorted(os.sched_getaffinity(0))
    control_core, load_core = cores[0], cores[-1]
    busy = None
    if load and len(cores) > 1:
        busy = subprocess.Popen([sys.executable, "-c", BUSY_LOOP], preexec_fn=lambda: os.sched_setaffinity(0, {load_core}))
    os.sched_setaffinity(0, {control_core})  # the feeding client (this process) waits on the controller, mostly

    def control_process_setup() -> None:
        os.sched_setaffinity(0, {control_core})
        if realtime:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))

    agent = RtPolicy(model, rate_hz, preexec_fn=control_process_setup)
    try:
        steal_before = _steal_seconds(control_core)
        tic = time.perf_counter()
        for i in tqdm(range(steps), desc=f"rt loop {rate_hz:g} Hz", unit="step", disable=not progress):
            agent.act(images[i % len(images)], joints[i % len(joints)].astype(np.float64))
        wall = time.perf_counter() - tic
        steal = _steal_seconds(control_core) - steal_before
        summary = agent.close()
    finally:
        if busy is not None:
            busy.kill()
        os.sched_setaffinity(0, set(cores))
    return {"model": agent.name, "artifact": str(model), "steps": steps, "rate_hz": rate_hz, "wall_seconds": wall,
            "other_core_loaded": busy is not None, "scheduler": "SCHED_FIFO 50" if realtime else "default",
            "cores": {"control": control_core, "load": load_core}, "steal_seconds_control_core": steal,
            "cpu": _cpu_name(), **summary}


def _steal_seconds(core: int) -> float:
    """Time the hypervisor ran something else on this virtual core (/proc/stat's steal column), in seconds."""
    for line in Path("/proc/stat").read_text().splitlines():
        fields = line.split()
        if fields[0] == f"cpu{core}":
            return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    return float("nan")


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def markdown(r: dict) -> str:
    j, c, k = r["jitter_ms"], r["cycle_ms"], r["compute_ms"]
    return (f"{r['model']}: {r['steps']} steps at {r['rate_hz']:g} Hz, other core {'loaded' if r['other_core_loaded'] else 'idle'}, "
            f"scheduler {r['scheduler']} ({r['cpu']})\n\n"
            "| | p50 | p99 | max |\n|---|---|---|---|\n"
            f"| wake-up jitter (ms) | {j['p50']:.3f} | {j['p99']:.3f} | {j['max']:.3f} |\n"
            f"| cycle: read, step, write (ms) | {c['p50']:.3f} | {c['p99']:.3f} | {c['max']:.3f} |\n"
            f"| engine step (ms) | {k['p50']:.3f} | {k['p99']:.3f} | {k['max']:.3f} |\n\n"
            f"deadline misses: {r['deadline_misses']} of {r['steps']}; held steps {r['held_steps']}; "
            f"clamped joints {r['clamped_joints']}; wall time {r['wall_seconds']:.1f} s, of which the hypervisor "
            f"took {r['steal_seconds_control_core']:.2f} s from the control core (steal)\n")


def write(results: dict, out: str | Path) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "rt_loop.json").write_text(json.dumps(results, indent=1) + "\n")
    (out / "rt_loop.md").write_text(markdown(results))
