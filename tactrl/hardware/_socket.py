"""Drivers that talk to a robot server over ZeroMQ + msgpack: the loopback server, or a real arm's bridge
that speaks the same protocol (:mod:`tactrl.hardware._wire`).

Requests go over a REQ socket in ZeroMQ's relaxed, correlated mode (a timed-out request never wedges the
socket; a late reply to it is dropped), each with its own timeout; ``stop`` goes over a separate DEALER
socket, so the watchdog thread or a signal handler can stop the robot while a request is in flight, and waits
up to 0.1 s for the server's ack (a SIGTERM acting right after it would otherwise end the process before
ZeroMQ's I/O thread sent the stop).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from ._drivers import RobotDriver, RobotState, TactileDriver, TactileFrame
from ._errors import ConnectionRefusedByServer, DriverError, DriverTimeoutError, InvalidReadingError
from ._wire import pack, unpack


def _zmq():
    try:
        import zmq
    except ImportError as err:  # pragma: no cover - a dependency of tactrl
        raise ImportError("tactrl.hardware's socket drivers need pyzmq: pip install pyzmq msgpack") from err
    return zmq


class _Link:
    """One REQ socket (relaxed + correlated) with per-request timeouts."""

    def __init__(self, address: str, owner: str) -> None:
        zmq = _zmq()
        self.address, self.owner = address, owner
        self._zmq = zmq
        self._ctx = zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.REQ)
        for opt, val in ((zmq.LINGER, 0), (zmq.REQ_RELAXED, 1), (zmq.REQ_CORRELATE, 1), (zmq.IMMEDIATE, 1),
                         (zmq.RECONNECT_IVL, 20), (zmq.RECONNECT_IVL_MAX, 200)):
            self._sock.setsockopt(opt, val)
        self._sock.connect(address)
        self._lock = threading.Lock()

    def request(self, op: str, timeout_s: float, **fields: Any) -> dict[str, Any]:
        zmq = self._zmq
        with self._lock:
            if self._sock is None:
                raise DriverError(f"{self.owner}: link to {self.address} is closed", op=op)
            try:
                # IMMEDIATE: nothing queues for a peer that is not connected; wait for one up to the timeout
                if not self._sock.poll(max(int(timeout_s * 1000), 1), zmq.POLLOUT):
                    raise zmq.Again()
                self._sock.send(pack({"op": op, **fields}), flags=zmq.NOBLOCK)
            except zmq.Again:
                raise DriverTimeoutError(f"{self.owner}: {op!r} could not be sent to {self.address} (no connection)",
                                         op=op, address=self.address) from None
            if not self._sock.poll(max(int(timeout_s * 1000), 1), zmq.POLLIN):
                raise DriverTimeoutError(f"{self.owner}: no reply to {op!r} from {self.address} within "
                                         f"{timeout_s * 1000:.0f} ms", op=op, address=self.address)
            reply = unpack(self._sock.recv())
        if not reply.get("ok", False):
            raise DriverError(f"{self.owner}: {op!r} failed at {self.address}: {reply.get('error')}", op=op,
                              address=self.address)
        return reply

    def close(self) -> None:
        with self._lock:
            if self._sock is not None:
                self._sock.close(linger=0)
                self._sock = None


def loopback_request(address: str, message: dict[str, Any], timeout_s: float = 1.0) -> dict[str, Any]:
    """One request to a loopback server on a fresh socket (tools, tests: ``stats``, ``fault``, ``shutdown``)."""
    link = _Link(address, "loopback_request")
    try:
        message = dict(message)
        return link.request(message.pop("op"), timeout_s, **message)
    finally:
        link.close()


def _hello(link: _Link, connect_timeout_s: float, timeout_s: float) -> dict[str, Any]:
    deadline = time.monotonic() + connect_timeout_s
    while True:
        try:
            return link.request("hello", min(max(timeout_s, 0.2), connect_timeout_s))
        except DriverTimeoutError:
            if time.monotonic() > deadline:
                raise DriverTimeoutError(f"{link.owner}: no robot server answers at {link.address} (waited "
                                         f"{connect_timeout_s:.0f} s); start one with tools/loopback_server.py",
                                         address=link.address) from None
            time.sleep(0.05)


def _finite(owner: str, what: str, arr: np.ndarray) -> np.ndarray:
    if not np.isfinite(arr).all():
        raise InvalidReadingError(f"{owner}: {what} has non-finite values", what=what)
    return arr


class SocketDriver(RobotDriver):
    """A robot behind a ZeroMQ server (the loopback, or a bridge to a real arm speaking the same protocol).

    Args:
        address: the server's endpoint (``tcp://127.0.0.1:5555``).
        timeout_s: reply timeout of each request (s); reads that time out are retried by the env.
        connect_timeout_s: how long :meth:`connect` waits for the server to answer ``hello``.
        task: the task the server must serve (``cable`` / ``page``); a mismatch is refused at connect.
        reset_timeout_s: timeout of ``begin_episode`` and ``move_to`` (plus the move's duration).
    """

    def __init__(self, address: str = "tcp://127.0.0.1:5555", timeout_s: float = 0.1, connect_timeout_s: float = 10.0,
                 task: str | None = None, reset_timeout_s: float = 30.0) -> None:
        super().__init__()
        for name, v in (("timeout_s", timeout_s), ("connect_timeout_s", connect_timeout_s),
                        ("reset_timeout_s", reset_timeout_s)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"SocketDriver.{name} must be finite and > 0, got {v!r}")
        self.address, self.timeout_s = str(address), float(timeout_s)
        self.connect_timeout_s, self.reset_timeout_s = float(connect_timeout_s), float(reset_timeout_s)
        self.task = task
        self.info: dict[str, Any] = {}
        self._link: _Link | None = None
        self._stop_sock = None
        self._stop_lock = threading.Lock()

    def _connect(self) -> None:
        zmq = _zmq()
        self._link = _Link(self.address, "SocketDriver")
        try:
            info = _hello(self._link, self.connect_timeout_s, self.timeout_s)
            if self.task is not None and info.get("task") != self.task:
                raise ConnectionRefusedByServer(f"SocketDriver: {self.address} serves task {info.get('task')!r}, "
                                                f"expected {self.task!r}", address=self.address)
        except BaseException:
            self._link.close()
            raise
        self.info = info
        self.dim, self.mode = int(info["dim"]), str(info["mode"])
        self.state_keys = {k: tuple(v) for k, v in info.get("state_keys", {}).items()}
        sock = zmq.Context.instance().socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 200)
        sock.setsockopt(zmq.SNDHWM, 4)
        sock.connect(self.address)
        self._stop_sock = sock

    def _close(self) -> None:
        if self._link is not None:
            self._link.close()
        with self._stop_lock:
            if self._stop_sock is not None:
                self._stop_sock.close()
                self._stop_sock = None

    def _req(self, op: str, timeout_s: float | None = None, **fields: Any) -> dict[str, Any]:
        if self._link is None:
            raise DriverError(f"SocketDriver: not connected to {self.address}", op=op)
        return self._link.request(op, self.timeout_s if timeout_s is None else timeout_s, **fields)

    def read_state(self) -> RobotState:
        r = self._req("state")
        return self._state(r)

    def _state(self, r: dict[str, Any]) -> RobotState:
        self._estopped = bool(r.get("estop", False))
        pos = _finite("SocketDriver", "state.position", np.asarray(r["position"], dtype=np.float64))
        vel = _finite("SocketDriver", "state.velocity", np.asarray(r["velocity"], dtype=np.float64))
        if pos.shape != (self.dim,) or vel.shape != (self.dim,):
            raise InvalidReadingError(f"SocketDriver: state has shapes {list(pos.shape)}, {list(vel.shape)}; "
                                      f"expected [{self.dim}]", what="state")
        extra = {k: _finite("SocketDriver", f"state.extra.{k}", np.asarray(v, dtype=np.float64).reshape(-1))
                 for k, v in (r.get("extra") or {}).items()}
        return RobotState(position=pos, velocity=vel, time_s=float(r.get("time", time.time())),
                          estopped=self._estopped, extra=extra, flags={k: bool(v) for k, v in
                                                                       (r.get("flags") or {}).items()})

    def _send(self, command: np.ndarray) -> np.ndarray:
        r = self._req("command", u=command)
        return np.asarray(r["applied"], dtype=np.float64)

    def send_raw(self, command: Any) -> dict[str, Any]:
        """Send ``command`` as is, bypassing every check (tests of the server's own rejection only)."""
        return self._req("command", u=np.asarray(command, dtype=np.float64))

    def stop(self) -> None:
        zmq = _zmq()
        # non-blocking: the watchdog thread and a signal handler may both get here; one stop is enough
        if not self._stop_lock.acquire(timeout=0.05):
            return
        try:
            if self._stop_sock is not None:
                try:
                    self._stop_sock.send_multipart([b"", pack({"op": "stop"})], flags=zmq.NOBLOCK)
                except zmq.Again:  # no connection: the server's own watchdog stops the robot
                    return
                # wait (briefly) for the server's ack: zmq sends from its own thread, so a signal acting right after
                # this call (SIGTERM's default: the process ends) could otherwise drop the stop before it left
                if self._stop_sock.poll(int(min(self.timeout_s, 0.1) * 1000), zmq.POLLIN):
                    while self._stop_sock.poll(0, zmq.POLLIN):  # this ack, and any left by an earlier stop
                        self._stop_sock.recv_multipart()
        finally:
            self._stop_lock.release()

    def move_to(self, position: np.ndarray, duration_s: float) -> RobotState:
        r = self._req("move_to", self.reset_timeout_s + float(duration_s), position=np.asarray(position, np.float64),
                      duration_s=float(duration_s))
        return self._state(r)

    def begin_episode(self, seed: int) -> None:
        self._req("begin_episode", self.reset_timeout_s, seed=int(seed))

    # loopback extras (tests, tools)
    def estop(self, on: bool = True) -> None:
        """Engage (or release) the server's e-stop (the loopback's stand-in for the red button)."""
        self._req("estop", on=bool(on))

    def fault(self, **faults: Any) -> dict[str, Any]:
        """Switch loopback faults (latency_s, nan_state, nan_tactile, silent, drop_s, crash)."""
        return self._req("fault", **faults)

    def stats(self) -> dict[str, Any]:
        return self._req("stats")


class SocketTactileDriver(TactileDriver):
    """The tactile stream of a robot server (the loopback serves its sim sensor: GelSight markers or BioTac).

    Args:
        address: the server's endpoint.
        timeout_s: reply timeout (s).
        max_age_s: a frame older than this (its server timestamp against now) is stale: an invalid reading.
        reference_frames: frames averaged into the reference at :meth:`set_reference` (§3.4.2: 10).
        connect_timeout_s: how long :meth:`connect` waits for the server.
    """

    def __init__(self, address: str = "tcp://127.0.0.1:5555", timeout_s: float = 0.1, max_age_s: float = 0.5,
                 reference_frames: int = 10, connect_timeout_s: float = 10.0) -> None:
        super().__init__()
        if int(reference_frames) < 1:
            raise ValueError(f"SocketTactileDriver.reference_frames must be >= 1, got {reference_frames!r}")
        for name, v in (("timeout_s", timeout_s), ("max_age_s", max_age_s), ("connect_timeout_s", connect_timeout_s)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"SocketTactileDriver.{name} must be finite and > 0, got {v!r}")
        self.address, self.timeout_s, self.max_age_s = str(address), float(timeout_s), float(max_age_s)
        self.reference_frames = int(reference_frames)
        self.connect_timeout_s = float(connect_timeout_s)
        self.markers_mm: np.ndarray | None = None
        self._referenced: list[str] = []
        self._reference: dict[str, np.ndarray] = {}
        self._link: _Link | None = None

    def _connect(self) -> None:
        self._link = _Link(self.address, "SocketTactileDriver")
        try:
            info = _hello(self._link, self.connect_timeout_s, self.timeout_s)
        except BaseException:
            self._link.close()
            raise
        self.keys = {k: (tuple(v[0]), np.dtype(v[1])) for k, v in info["tactile_keys"].items()}
        self._referenced = list(info.get("referenced", []))
        if info.get("marker_grid_mm") is not None:
            self.markers_mm = np.asarray(info["marker_grid_mm"], dtype=np.float64)

    def _close(self) -> None:
        if self._link is not None:
            self._link.close()

    def _raw(self) -> TactileFrame:
        if self._link is None:
            raise DriverError(f"SocketTactileDriver: not connected to {self.address}")
        r = self._link.request("tactile", self.timeout_s)
        t = float(r.get("time", time.time()))
        age = time.time() - t
        if age > self.max_age_s:
            raise InvalidReadingError(f"SocketTactileDriver: frame is {age:.3f} s old (max_age_s={self.max_age_s})",
                                      what="tactile", age_s=age)
        data = {}
        for k, (shape, dtype) in self.keys.items():
            arr = np.asarray(r["data"][k], dtype=dtype)
            if arr.shape != shape:
                raise InvalidReadingError(f"SocketTactileDriver: {k} has shape {list(arr.shape)}, expected "
                                          f"{list(shape)}", what=k)
            data[k] = _finite("SocketTactileDriver", k, arr)
        return TactileFrame(data=data, time_s=t, seq=int(r.get("seq", -1)))

    def read(self) -> TactileFrame:
        frame = self._raw()
        for k, ref in self._reference.items():
            frame.data[k] = (frame.data[k] - ref).astype(self.keys[k][1])
        return frame

    def set_reference(self) -> None:
        """Average ``reference_frames`` successive new frames of the referenced keys (GelSight markers)."""
        self._reference = {}
        if not self._referenced:
            return
        frames, last = [], None
        deadline = time.monotonic() + max(10 * self.reference_frames * self.max_age_s, 5.0)
        while len(frames) < self.reference_frames:
            f = self._raw()
            if f.seq != last:
                frames.append(f)
                last = f.seq
            elif time.monotonic() > deadline:
                raise InvalidReadingError("SocketTactileDriver: no new frames for the reference", what="reference")
            else:
                time.sleep(0.002)
        self._reference = {k: np.mean([f.data[k] for f in frames], axis=0).astype(np.float64)
                           for k in self._referenced}
