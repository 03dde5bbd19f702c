"""Child process of test_signals: a HardwareEnv on a loopback server, recording every step, until signalled."""

import logging
import sys

import torch

import tactrl  # noqa: F401
from tactrl.hardware import HardwareEnv, SocketDriver, SocketTactileDriver
from tactrl.record import Recorder

logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format="%(name)s: %(message)s")
address, path = sys.argv[1], sys.argv[2]
with Recorder(path) as rec:  # opened first, as recipes/collect.py does: the env's handler then runs first
    env = HardwareEnv("cable", SocketDriver(address, task="cable"), [SocketTactileDriver(address, reference_frames=2)],
                      world=dict(settle_s=0.05, move_s=0.1, episode_steps=10_000, control_hz=20.0), seed=0)
    td = env.reset()
    k = 0
    while True:
        td["action"] = torch.tensor([0.02, 0.01])
        out = env.step(td)
        rec.write(out.unsqueeze(0))
        td = env.step_mdp(out)
        k += 1
        if k == 5:
            print("STEPPING", flush=True)
