"""Where a policy reaches for its first cup as the stack moves along the line of the five positions.

The map from the stack's Y to the hand's Y at its first grasp says what a model makes of the positions between
its lessons: a line along the diagonal (it interpolates, as the paper's untaught positions ask), a staircase
(it snaps to the nearest lesson), or something else. One short closed-loop run per stack position, no image
noise and no jitter, so that the map is the model's alone."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .scene import POSITIONS, TAUGHT
from .task import StackingTask
from .teacher import HOME


@dataclass(frozen=True)
class ReachConfig:
    step_mm: float = 10.0  # spacing of the stack positions from A to E
    steps: int = 60  # control steps per run; the lessons close on their first cup at step 32 and lift it by 40
    speed: float = 1.0
    rate_hz: float = 10.0


# The commanded finger opening (m) below which a model is taken to close on a cup: halfway between the
# teacher's open 40 mm and closed 30 mm.
CLOSING = 0.035


@dataclass
class Reach:
    stack_y: float  # m, the stack's Y (A at -0.10 ... E at +0.10)
    hand_y: float  # m, the hand's Y when the model first closes its fingers (or at the run's end if it never does)
    closed: bool  # the model commanded its fingers closed within the run
    grasped: bool  # ... and took a cup by the run's end
    step: int  # the control step of the first close (or the last step)


def reach_map(agent, config: ReachConfig = ReachConfig(), task: StackingTask | None = None) -> list[Reach]:
    """`agent` has reset() and act(image, joints) -> (command, attention), as robot.evaluate's policies."""
    task = task or StackingTask()
    start, stop = min(POSITIONS.values()), max(POSITIONS.values())
    count = int(round((stop - start) * 1000 / config.step_mm)) + 1
    period = 1.0 / (config.rate_hz * config.speed)
    rows = []
    for stack_y in np.linspace(start, stop, count):
        task.reset("C", HOME, offset=np.array([0.0, stack_y - POSITIONS["C"]]))
        agent.reset()
        closed_at = None
        for step in range(config.steps):
            image, joints = task.observe()
            command, _ = agent.act(image, joints)
            if closed_at is None and command[7] < CLOSING:
                closed_at = (float(task.data.xpos[task.tcp][1]), step)
            task.command(command, period)
            task.advance(period)
        hand_y, step = closed_at or (float(task.data.xpos[task.tcp][1]), config.steps - 1)
        rows.append(Reach(float(stack_y), hand_y, closed_at is not None, bool(task.grasped), step))
    return rows


def markdown(name: str, rows: list[Reach]) -> str:
    lines = [f"Reach map of {name}: the hand's Y where the model first closes its fingers, as the stack moves from "
             "A to E (1x, no noise, no jitter); * taught", "",
             "| stack Y (mm) | hand Y (mm) | hand - stack (mm) | closed | cup taken | step |", "|---|---|---|---|---|---|"]
    names = {round(y * 1000): p for p, y in POSITIONS.items()}
    for r in rows:
        mm = round(r.stack_y * 1000)
        label = f"{mm:+d}" + (f" ({names[mm]}{'*' if names[mm] in TAUGHT else ''})" if mm in names else "")
        lines.append(f"| {label} | {r.hand_y * 1000:+.0f} | {(r.hand_y - r.stack_y) * 1000:+.0f} | "
                     f"{'yes' if r.closed else 'no'} | {'yes' if r.grasped else 'no'} | {r.step} |")
    grasped = sum(r.grasped for r in rows)
    lines += ["", f"A cup taken at {grasped} of {len(rows)} stack positions."]
    return "\n".join(lines) + "\n"


def plot(name: str, rows: list[Reach], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stack = np.array([r.stack_y for r in rows]) * 1000
    hand = np.array([r.hand_y for r in rows]) * 1000
    grasped = np.array([r.grasped for r in rows])
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([-150, 150], [-150, 150], color="0.8", lw=1, label="hand on the stack")
    ax.plot(stack, hand, color="0.5", lw=1)
    ax.scatter(stack[grasped], hand[grasped], color="tab:green", zorder=3, label="cup taken")
    ax.scatter(stack[~grasped], hand[~grasped], color="tab:red", marker="x", zorder=3, label="no cup")
    for p, y in POSITIONS.items():
        ax.axvline(y * 1000, color="0.9" if p not in TAUGHT else "0.6", lw=0.8, zorder=0)
        ax.text(y * 1000, 155, p + ("*" if p in TAUGHT else ""), ha="center")
    ax.set(xlabel="stack Y (mm)", ylabel="hand Y where the fingers first close (mm)", title=f"{name}: reach map (1 cm steps)",
           xlim=(-150, 150), ylim=(-170, 170))
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write(name: str, rows: list[Reach], out: str | Path, config: ReachConfig) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}_reach.json", out / f"{name}_reach.md", out / f"{name}_reach.png"]
    paths[0].write_text(json.dumps({"model": name, "config": asdict(config), "rows": [asdict(r) for r in rows]}, indent=2))
    paths[1].write_text(markdown(name, rows))
    plot(name, rows, paths[2])
    return paths
