"""Start the loopback robot server: a MuJoCo world served in real time over ZeroMQ + msgpack on localhost.

    python tools/loopback_server.py --task cable                       # tcp://127.0.0.1:5555 (conf/env/hardware_cable.yaml)
    python tools/loopback_server.py --task page --address tcp://127.0.0.1:5556
    python tools/loopback_server.py --task cable --address tcp://127.0.0.1:0    # a free port, printed
    python tools/loopback_server.py --task cable --options '{"gelsight": {"noise_std_mm": 0.02}, "privileged": false}'

Then, in another shell: python recipes/collect.py env=hardware_cable (env.robot.address=... for another port).
Ctrl-C stops it.
"""

from __future__ import annotations

import sys

from tactrl.hardware import run_loopback_server

if __name__ == "__main__":
    sys.exit(run_loopback_server(sys.argv[1:]))
