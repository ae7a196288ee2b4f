"""The client side of `hsarnn-rt run` (src/control.rs has the frames): the simulator, a benchmark or a robot
driver sends observations to the control process and reads its commands. No MuJoCo here."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np


def rt_binary() -> Path:
    """`hsarnn-rt`: $HSARNN_RT, else the release build beside this checkout, else the one on PATH."""
    for candidate in (os.environ.get("HSARNN_RT"), Path(__file__).resolve().parents[1] / "target/release/hsarnn-rt",
                      shutil.which("hsarnn-rt")):
        if candidate and Path(candidate).is_file():
            return Path(candidate)
    raise FileNotFoundError("hsarnn-rt: not built; `cargo build --release --bin hsarnn-rt` (make setup does it)")


class RtPolicy:
    """The model in its own control process, `hsarnn-rt run`, spoken to over its stdin and stdout in the frames of
    `hsarnn::control` (src/control.rs): no Python between the camera frame and the joint command."""

    def __init__(self, path: str | Path, rate_hz: float = 0.0, preexec_fn=None):
        self.process = subprocess.Popen([str(rt_binary()), "run", "--model", str(path), "--rate", str(rate_hz)],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        preexec_fn=preexec_fn)
        kind, body = self._read()
        if kind != b"H":
            raise RuntimeError(f"hsarnn-rt run: expected its hello, got {kind!r}")
        hello = json.loads(body)
        self.name, self.joint_dim, self.k_points = hello["model"], hello["joint_dim"], hello["k_points"]
        self.summary: dict | None = None
        self.last_status = 0

    def _read(self) -> tuple[bytes, bytes]:
        head = self.process.stdout.read(4)
        if len(head) < 4:
            raise RuntimeError(f"hsarnn-rt run ended: {self.process.stderr.read().decode(errors='replace').strip()}")
        body = self.process.stdout.read(int.from_bytes(head, "little"))
        return body[:1], body[1:]

    def _send(self, kind: bytes, body: bytes = b"") -> None:
        self.process.stdin.write((len(body) + 1).to_bytes(4, "little") + kind + body)
        self.process.stdin.flush()

    def reset(self) -> None:
        self._send(b"R")

    def act(self, image: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._send(b"O", joints.astype("<f4").tobytes() + np.ascontiguousarray(image, dtype=np.uint8).tobytes())
        kind, body = self._read()
        if kind != b"C":
            raise RuntimeError(f"hsarnn-rt run: expected a command, got {kind!r}")
        self.last_status = body[4]
        if self.last_status == 2:  # nothing valid to hold yet: the arm stays where it is
            if not np.isfinite(joints).all():
                raise RuntimeError("hsarnn-rt run: no command yet this episode and the joint readings are not finite")
            return joints.astype(np.float64), np.zeros(2 * self.k_points, np.float32)
        values = np.frombuffer(body, "<f4", offset=6)
        return values[:self.joint_dim].astype(np.float64), values[self.joint_dim:].copy()

    def close(self) -> dict:
        """Ends the control process; returns its summary (counts, deadline misses, jitter)."""
        if self.summary is None:
            self._send(b"Q")
            kind, body = self._read()
            self.summary = json.loads(body) if kind == b"S" else {}
            self.process.wait(timeout=10)
        return self.summary
