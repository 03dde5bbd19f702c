"""Child process for the crash tests: records a deterministic stream until killed.

    python _writer_child.py OUT.mcap STATUS_FILE [signals]

Step k of episode e is ``step_td(e, k)``; after every write the child overwrites STATUS_FILE with
``steps messages messages_durable``.
"""

from __future__ import annotations

import os
import sys

import torch
from tensordict import TensorDict

from tactrl.record import Recorder

EPISODE_STEPS = 40


def state(e: int, k: int) -> dict:
    g = torch.Generator().manual_seed(e * 100_003 + k)
    return {"observation": torch.randn(16, generator=g), "tactile": {"markers": torch.randn(8, 2, generator=g)},
            "time": {"sim": torch.tensor([0.2 * k], dtype=torch.float64)},
            "done": torch.tensor([k == EPISODE_STEPS])}


def step_td(e: int, k: int) -> TensorDict:
    nxt = state(e, k + 1)
    nxt["reward"] = torch.tensor([float(k)])
    return TensorDict({**state(e, k), "action": torch.full((2,), float(e * 1000 + k)), "next": nxt}, [])


def main() -> None:
    out, status = sys.argv[1], sys.argv[2]
    signals = len(sys.argv) > 3 and sys.argv[3] == "signals"
    rec = Recorder(out, chunk_size=64 * 1024, handle_signals=signals)
    fd = os.open(status, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    steps = 0
    e = 0
    while True:
        for k in range(EPISODE_STEPS):
            rec.write(step_td(e, k))
            steps += 1
            line = f"{steps} {rec.stats.messages} {rec.stats.messages_durable}".ljust(60).encode()
            os.pwrite(fd, line, 0)
        e += 1


if __name__ == "__main__":
    main()
