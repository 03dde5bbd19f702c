"""Loopback robot server: a MuJoCo world served in real time, in its own process, over ZeroMQ + msgpack.

The server is the robot's controller as a client sees it: a ROUTER socket on localhost answers requests
(:mod:`tactrl.hardware._wire`), and a fixed-rate loop advances the world by one tick (cable 20 ms, page
10 ms) under the command in force. Like a real arm's controller (MoveIt Servo, a UR's speedj) it has its
own command watchdog: no ``command`` for ``watchdog_s`` -> the robot stops (zero velocity / hold). It
rejects non-finite commands (and holds), refuses commands while its e-stop is engaged, and clips to its
own limits. Faults can be switched on for tests (``fault`` op): reply latency, NaN in state or tactile
replies, a dropped connection (the socket closed and bound again), a crash (the process exits at once).

Run it with ``python tools/loopback_server.py --task cable`` (or ``python -m tactrl.hardware._loopback``);
it prints ``tactrl-loopback ready <address>`` when it listens. ``--address tcp://127.0.0.1:0`` picks a
free port. :func:`start_loopback` runs one as a child process (tests, benchmarks).
"""

from __future__ import annotations

import argparse
import heapq
import itertools
import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

log = logging.getLogger(__name__)
READY = "tactrl-loopback ready"


@dataclass
class Faults:
    """Faults a test switches on: every reply ``latency_s`` late; NaN in state/tactile replies; ``silent``:
    requests are read but never answered."""

    latency_s: float = 0.0
    nan_state: bool = False
    nan_tactile: bool = False
    silent: bool = False


@dataclass
class ServerStats:
    ticks: int = 0
    overruns: int = 0
    commands: int = 0
    rejected: int = 0
    watchdog_stops: int = 0
    stops: int = 0
    requests: int = 0
    last_command_age_s: float = -1.0
    moving: bool = False
    command: list[float] = field(default_factory=list)


class LoopbackServer:
    """Serve ``world`` (a :class:`~tactrl.hardware._served.ServedWorld`) at ``address`` in real time.

    Args:
        world: the served world (its ``tick_s`` sets the loop's period).
        address: ZeroMQ endpoint to bind, e.g. ``tcp://127.0.0.1:5555``; port 0 picks a free one.
        watchdog_s: stop the robot when no command came for this long (s).
    """

    def __init__(self, world, address: str = "tcp://127.0.0.1:5555", watchdog_s: float = 0.1) -> None:
        import zmq

        if not watchdog_s > 0:
            raise ValueError(f"watchdog_s must be > 0, got {watchdog_s!r}")
        self.world = world
        self.watchdog_s = float(watchdog_s)
        self._zmq = zmq
        self._ctx = zmq.Context()
        self._requested = address
        self._sock = None
        self.address = self._bind(address)
        self.faults = Faults()
        self.stats = ServerStats()
        self._command: np.ndarray | None = None  # None: stopped
        self._last_command = 0.0
        self._estop = False
        self._pending: list[tuple[float, int, list[bytes]]] = []  # (due, n, frames): late replies
        self._counter = itertools.count()
        self._drop_at: float | None = None
        self._rebind_at: float | None = None
        self._running = False

    def _bind(self, address: str) -> str:
        zmq = self._zmq
        sock = self._ctx.socket(zmq.ROUTER)
        sock.setsockopt(zmq.LINGER, 0)
        host, _, port = address.rpartition(":")
        if port in ("0", "*"):
            port_n = sock.bind_to_random_port(host)
            address = f"{host}:{port_n}"
        else:
            sock.bind(address)
        self._sock = sock
        return address

    # ------------------------------------------------------------------ requests
    def _reply(self, envelope: list[bytes], message: dict[str, Any]) -> None:
        from ._wire import pack

        frames = [*envelope, pack(message)]
        if self.faults.latency_s > 0:
            heapq.heappush(self._pending, (time.monotonic() + self.faults.latency_s, next(self._counter), frames))
        elif self._sock is not None:
            self._sock.send_multipart(frames)

    def _flush(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            _, _, frames = heapq.heappop(self._pending)
            if self._sock is not None:
                self._sock.send_multipart(frames)

    def _handle(self, frames: list[bytes]) -> bool:
        """One request; returns False on ``shutdown``."""
        from ._wire import unpack

        envelope, payload = frames[:-1], frames[-1]
        self.stats.requests += 1
        try:
            msg = unpack(payload)
            op = msg.get("op")
            oneway = bool(msg.get("oneway", False))
            out = self._op(op, msg)
        except _Crash:
            os._exit(70)
        except Exception as err:  # a bad request never takes the robot down: say what was wrong
            out, oneway, op = {"ok": False, "error": f"{type(err).__name__}: {err}"}, False, None
        if op == "fault" or not (oneway or self.faults.silent):
            self._reply(envelope, out)
        return op != "shutdown"

    def _op(self, op: str | None, msg: dict[str, Any]) -> dict[str, Any]:
        w = self.world
        now = time.monotonic()
        if op == "hello":
            return {"ok": True, **w.info(), "watchdog_s": self.watchdog_s, "pid": os.getpid()}
        if op == "begin_episode":
            self._command = None
            w.reset(int(msg["seed"]))
            return {"ok": True}
        if op == "command":
            u = np.asarray(msg.get("u"), dtype=np.float64)
            if self._estop:
                self._command = None
                self.stats.rejected += 1
                return {"ok": False, "error": "e-stop engaged: command refused"}
            if u.shape != (w.dim,) or not np.isfinite(u).all():
                self._command = None if w.mode == "velocity" else self._command  # hold: at rest / last target
                self.stats.rejected += 1
                return {"ok": False, "error": f"command must be finite with shape [{w.dim}], got {u.tolist()}: "
                                              "rejected, robot held"}
            applied = w.clip(u)
            self._command = applied
            self._last_command = now
            self.stats.commands += 1
            return {"ok": True, "applied": applied, "time": time.time()}
        if op == "state":
            s = w.state()
            if self.faults.nan_state:
                s["position"] = np.full_like(s["position"], np.nan)
            return {"ok": True, **s, "time": time.time(), "estop": self._estop}
        if op == "tactile":
            t = w.tactile()
            if self.faults.nan_tactile:
                t["data"] = {k: np.full_like(v, np.nan) for k, v in t["data"].items()}
            return {"ok": True, **t}
        if op == "move_to":
            if self._estop:
                return {"ok": False, "error": "e-stop engaged: move refused"}
            self._command = None
            w.move_to(np.asarray(msg["position"], dtype=np.float64), float(msg.get("duration_s", 1.0)))
            return {"ok": True, **w.state(), "time": time.time(), "estop": self._estop}
        if op == "stop":
            self._stop()
            return {"ok": True}
        if op == "estop":
            self._estop = bool(msg.get("on", True))
            if self._estop:
                self._stop()
            return {"ok": True, "estop": self._estop}
        if op == "fault":
            if msg.get("crash"):
                raise _Crash()
            for k in ("latency_s", "nan_state", "nan_tactile", "silent"):
                if k in msg:
                    setattr(self.faults, k, type(getattr(self.faults, k))(msg[k]))
            if msg.get("drop_s"):  # drop a moment later, once this reply is out
                self._drop_at = now + 0.05
                self._rebind_at = self._drop_at + float(msg["drop_s"])
            return {"ok": True, "faults": self.faults.__dict__}
        if op == "stats":
            st = self.stats
            st.last_command_age_s = now - self._last_command if self._last_command else -1.0
            st.moving = self._command is not None
            st.command = [] if self._command is None else self._command.tolist()
            return {"ok": True, **st.__dict__}
        if op == "shutdown":
            return {"ok": True}
        raise ValueError(f"unknown op {op!r}")

    def _stop(self) -> None:
        self._command = None
        self.stats.stops += 1

    # ------------------------------------------------------------------ loop
    def serve_forever(self, ready: threading.Event | None = None) -> None:
        zmq = self._zmq
        tick = self.world.tick_s
        next_tick = time.monotonic()
        self._running = True
        if ready is not None:
            ready.set()
        try:
            while self._running:
                now = time.monotonic()
                wait = next_tick - now
                if self._drop_at is not None:
                    wait = min(wait, self._drop_at - now)
                if self._pending:
                    wait = min(wait, self._pending[0][0] - now)
                if self._sock is not None and self._sock.poll(max(int(wait * 1000), 0), zmq.POLLIN):
                    while self._sock.poll(0, zmq.POLLIN):
                        if not self._handle(self._sock.recv_multipart()):
                            self._running = False
                            break
                elif self._sock is None:
                    time.sleep(max(min(wait, 0.005), 0.0))
                now = time.monotonic()
                self._flush(now)
                if self._drop_at is not None and now >= self._drop_at:
                    self._drop_at = None
                    self._drop()
                if self._rebind_at is not None and self._drop_at is None and now >= self._rebind_at and self._sock is None:
                    try:
                        self._bind(self.address)
                        self._rebind_at = None
                    except zmq.ZMQError:  # the old socket's port not released yet: try again next tick
                        self._sock = None
                if now >= next_tick:
                    if self._command is not None and now - self._last_command > self.watchdog_s:
                        log.warning("loopback: no command for %.3f s: watchdog stops the robot", now - self._last_command)
                        self._command = None
                        self.stats.watchdog_stops += 1
                    self.world.tick(self._command)
                    self.stats.ticks += 1
                    next_tick += tick
                    if time.monotonic() - next_tick > tick:  # fell behind by a whole tick: count and resync
                        self.stats.overruns += 1
                        next_tick = time.monotonic() + tick
        finally:
            self.close()

    def _drop(self) -> None:
        """Close the socket (clients see a dropped connection) until ``_rebind_at``."""
        self._pending.clear()
        if self._sock is not None:
            self._sock.close(linger=200)  # the fault op's own reply still goes out
            self._sock = None

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close(linger=0)
            self._sock = None
        self._ctx.term()
        self.world.close()


class _Crash(Exception):
    pass


# ---------------------------------------------------------------------- process helpers
@dataclass
class LoopbackProcess:
    """A loopback server running as a child process (from :func:`start_loopback`)."""

    address: str
    process: subprocess.Popen
    task: str

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.poll() is None

    def kill(self) -> None:
        if self.alive():
            self.process.kill()
        self.process.wait(timeout=10)


def _read_ready(proc: subprocess.Popen, log_file, timeout_s: float) -> str:
    """Wait for the ready line; keep draining stdout after it (so the child never blocks on a full pipe)."""
    out: list[str] = []
    ready = threading.Event()

    def reader() -> None:
        for line in proc.stdout:  # type: ignore[union-attr]
            if len(out) < 200:
                out.append(line)
            if line.startswith(READY):
                ready.set()

    threading.Thread(target=reader, daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while not ready.wait(0.05):
        if proc.poll() is not None or time.monotonic() > deadline:
            break
    for line in out:
        if line.startswith(READY):
            return line.split()[2]
    log_file.seek(0)
    err = log_file.read()[-3000:]
    raise RuntimeError(f"loopback server did not start within {timeout_s:.0f} s (exit {proc.poll()}): "
                       f"{''.join(out)[-2000:]}{err}")


@contextmanager
def start_loopback(task: str = "cable", address: str = "tcp://127.0.0.1:0", watchdog_s: float = 0.1,
                   timeout_s: float = 120.0, **world: Any) -> Iterator[LoopbackProcess]:
    """Run a loopback server for ``task`` in a child process; yields its :class:`LoopbackProcess` and shuts it
    down (then kills it, if it must) on exit. ``world``: options of the served world (``world={...}``,
    ``gelsight={...}``, ``tick_hz``, ``privileged``, ``seed``; page: ``page``, ``biotac``)."""
    cmd = [sys.executable, "-m", "tactrl.hardware._loopback", "--task", task, "--address", address,
           "--watchdog-s", str(watchdog_s), "--options", json.dumps(world)]
    log_file = tempfile.TemporaryFile(mode="w+")  # the server's log (stderr): read back when it fails to start
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log_file, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    server: LoopbackProcess | None = None
    try:
        server = LoopbackProcess(_read_ready(proc, log_file, timeout_s), proc, task)
        yield server
    finally:
        if proc.poll() is None and server is not None:
            try:
                from ._socket import loopback_request

                loopback_request(server.address, {"op": "shutdown"}, timeout_s=1.0)
            except Exception:  # gone or deaf: killed below
                pass
        if proc.poll() is None:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()
        log_file.close()


def main(argv: list[str] | None = None) -> int:
    """The server's command line (``tools/loopback_server.py``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", choices=("cable", "page"), default="cable")
    parser.add_argument("--address", default="tcp://127.0.0.1:5555",
                        help="ZeroMQ endpoint to bind; port 0 picks a free port (printed)")
    parser.add_argument("--watchdog-s", type=float, default=0.1, help="stop the robot after this long without a command")
    parser.add_argument("--options", default="{}", help="JSON options of the served world (world, gelsight, tick_hz, "
                                                        "privileged, seed; page: page, biotac)")
    args = parser.parse_args(argv)
    if not args.address.startswith(("tcp://127.", "tcp://localhost", "ipc://", "inproc://", "tcp://[::1]")):
        parser.error("the loopback server binds to localhost only (tcp://127.0.0.1:PORT)")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    import tactrl  # noqa: F401  (picks an offscreen GL backend before mujoco loads)

    from ._served import make_world

    world = make_world(args.task, json.loads(args.options))
    server = LoopbackServer(world, args.address, args.watchdog_s)
    print(f"{READY} {server.address} task={args.task} tick_hz={1.0 / world.tick_s:g}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
