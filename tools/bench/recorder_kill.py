"""SIGKILL loss vs chunk size on cable-shaped steps: what ``kill -9`` costs a recording, in steps and seconds.

    python tools/bench/recorder_kill.py [--chunks-kib 1 2 4 8 16 64] [--kills 3]

A child process records cable-shaped steps (the 21 channels of ``CableEnv``: a 130 x 2 marker field, the 260-D
observation, time, flags, state, action) one ``write`` per 0.2 s step, as a robot run at 5 Hz would, only as
fast as it can (``--pace-s 0.2``: at 5 Hz); after a random delay it is SIGKILLed. Lost = steps the child had written (``write`` returned)
minus the steps McapDataset reads back; seconds = lost x 0.2 s. One JSON line per chunk size (worst of
``--kills``). Never asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

CHILD = r'''
import os, sys, torch
from tensordict import TensorDict
from tactrl.record import Recorder
import time
out, status, chunk, flush_s, pace_s = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], float(sys.argv[5])
g = torch.Generator().manual_seed(0)
def state(k):
    return {"observation": torch.randn(260, generator=g), "tactile": {"markers": torch.randn(130, 2, generator=g)},
            "time": {"sim": torch.tensor([0.2 * k], dtype=torch.float64)}, "done": torch.tensor([False]),
            "terminated": torch.tensor([False]), "truncated": torch.tensor([False]),
            "state": {n: torch.randn(1, generator=g) for n in ("cable_length", "cable_angle", "cable_tension")}
            | {"gripper_xy": torch.randn(2, generator=g)},
            "safety": {"applied_action": torch.randn(2, generator=g), "clipped": torch.tensor([False]),
                       "projected": torch.tensor([False]), "slipped": torch.tensor([False]),
                       "unstable": torch.tensor([False])},
            "meta": {"episode_seed": torch.tensor([7])}}
rec = Recorder(out, chunk_size=chunk, flush_s=None if flush_s == "none" else float(flush_s))
fd = os.open(status, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
cur = state(0)
for k in range(10**9):
    nxt = state(k + 1)
    rec.write(TensorDict({**cur, "action": torch.randn(2, generator=g), "next": {**nxt, "reward": torch.zeros(1)}}, []))
    os.pwrite(fd, f"{k + 1}".ljust(20).encode(), 0)
    cur = nxt
    time.sleep(pace_s)
'''


def one_kill(tmp: Path, chunk: int, delay: float, flush_s: str, pace_s: float) -> tuple[int, int, int]:
    from tactrl.record import iter_episodes

    out, status = tmp / f"k{chunk}.mcap", tmp / "status"
    status.unlink(missing_ok=True)
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out), str(status), str(chunk), flush_s, str(pace_s)])
    while not (status.exists() and status.read_text().strip()):
        time.sleep(0.01)
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = int(status.read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        read = sum(e.length for e in iter_episodes(out))
    return written, read, out.stat().st_size


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--chunks-kib", type=float, nargs="+", default=[1, 2, 4, 8, 16, 64])
    ap.add_argument("--kills", type=int, default=3)
    ap.add_argument("--flush-s", default="none", help="Recorder flush_s ('none': chunks close only when full)")
    ap.add_argument("--pace-s", type=float, default=0.0, help="sleep between steps (0.2: a real-time 5 Hz run)")
    a = ap.parse_args()
    rng = random.Random(0)
    with tempfile.TemporaryDirectory() as tmp:
        for kib in a.chunks_kib:
            chunk = int(kib * 1024)
            runs = [one_kill(Path(tmp), chunk, rng.uniform(0.5, 2.0) + 10 * a.pace_s, a.flush_s, a.pace_s)
                    for _ in range(a.kills)]
            lost = [w - r for w, r, _ in runs]
            print(json.dumps({"figure": "sigkill_loss", "chunk_kib": kib, "value": max(lost), "unit": "steps",
                              "seconds": round(max(lost) * 0.2, 3), "goal": "< 0.2 s (one 5 Hz cable step)",
                              "flush_s": a.flush_s, "pace_s": a.pace_s, "lost_steps": lost, "written_steps": [w for w, _, _ in runs],
                              "bytes_per_step": round(sum(s for _, _, s in runs) / max(sum(r for _, r, _ in runs), 1))}),
                  flush=True)


if __name__ == "__main__":
    main()
