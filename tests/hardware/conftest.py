"""Fakes of the driver protocol (in-process, instant) and loopback servers (real time, own process)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tactrl.hardware import (
    DriverError, DriverTimeoutError, RobotDriver, RobotState, TactileDriver, TactileFrame, start_loopback,
)
from tactrl.sensors import marker_grid_mm


class FakeRobot(RobotDriver):
    """A point robot: velocity commands integrate (cable), position targets are reached at once (page).

    ``fail_reads``: the next N reads raise a DriverTimeoutError; ``nan_reads``: the next N give NaN;
    ``extra``: privileged keys it provides."""

    def __init__(self, mode: str = "velocity", dim: int = 2, start=(0.2, 0.0), extra: dict | None = None) -> None:
        super().__init__()
        self.mode, self.dim = mode, dim
        self.state_keys = {k: np.shape(v) for k, v in (extra or {}).items()}
        self._extra = extra or {}
        self.position = np.asarray(start, dtype=np.float64)
        self.velocity = np.zeros(dim)
        self.sent: list[np.ndarray] = []
        self.stops = 0
        self.fail_reads = 0
        self.nan_reads = 0
        self.estop_on = False
        self._t = time.monotonic()
        self._lock = threading.Lock()

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _advance(self) -> None:
        now = time.monotonic()
        if self.mode == "velocity":
            self.position = self.position + self.velocity * (now - self._t)
        self._t = now

    def read_state(self) -> RobotState:
        with self._lock:
            if self.fail_reads > 0:
                self.fail_reads -= 1
                raise DriverTimeoutError("fake: no reply")
            self._advance()
            pos = self.position.copy()
            if self.nan_reads > 0:
                self.nan_reads -= 1
                pos[:] = np.nan
            self._estopped = self.estop_on
            return RobotState(pos, self.velocity.copy(), estopped=self.estop_on,
                              extra={k: np.asarray(v, np.float64).reshape(-1) for k, v in self._extra.items()})

    def _send(self, command: np.ndarray) -> np.ndarray:
        with self._lock:
            if self.estop_on:
                raise DriverError("fake: e-stop engaged")
            self._advance()
            self.sent.append(command.copy())
            if self.mode == "velocity":
                self.velocity = command.copy()
            else:
                self.position = command.copy()
            return command

    def stop(self) -> None:
        with self._lock:
            self._advance()
            self.stops += 1
            self.velocity = np.zeros(self.dim)

    def move_to(self, position: np.ndarray, duration_s: float) -> RobotState:
        with self._lock:
            self.position = np.asarray(position, dtype=np.float64).copy()
            self.velocity = np.zeros(self.dim)
            self._t = time.monotonic()
        return self.read_state()


class FakeGelSight(TactileDriver):
    """Markers = a fixed field plus the frame count (so frames differ); ``fail`` reads raise."""

    def __init__(self, m: int = 130) -> None:
        super().__init__()
        self.keys = {"markers": ((m, 2), np.float32)}
        self.markers_mm = marker_grid_mm(10, 13, 1.5)
        self.m, self.n, self.fail, self.references = m, 0, 0, 0

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def read(self) -> TactileFrame:
        if self.fail > 0:
            self.fail -= 1
            raise DriverTimeoutError("fake gelsight: no frame")
        self.n += 1
        return TactileFrame({"markers": np.full((self.m, 2), 0.01 * self.n, dtype=np.float32)}, seq=self.n)

    def set_reference(self) -> None:
        self.references += 1


class FakeBioTac(TactileDriver):
    """Two BioTacs at their baselines (counts)."""

    def __init__(self) -> None:
        super().__init__()
        from tactrl.envs import PAGE_TACTILE_KEYS

        self.keys = {k: (s, np.float32) for k, s in PAGE_TACTILE_KEYS.items()}

    def _connect(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def read(self) -> TactileFrame:
        return TactileFrame({k: np.full(s, 2000.0, dtype=np.float32) for k, (s, _) in self.keys.items()})


FAST_CABLE = dict(settle_s=0.0, move_s=0.05, episode_steps=5, control_hz=20.0)


@pytest.fixture
def fake_cable_env():
    from tactrl.hardware import HardwareEnv

    envs = []

    def make(robot=None, tactile=None, **kw):
        robot = robot or FakeRobot()
        world = {**FAST_CABLE, **kw.pop("world", {})}
        env = HardwareEnv("cable", robot, [tactile or FakeGelSight()], world=world, seed=0, **kw)
        envs.append(env)
        return env

    yield make
    for e in envs:
        e.close(raise_if_closed=False)


@pytest.fixture(scope="module")
def cable_server():
    """One real-time cable loopback server per test module (its own process, a free port)."""
    with start_loopback("cable") as server:
        yield server


@pytest.fixture
def cable_loopback_env(cable_server):
    """A HardwareEnv(cable) on the module's loopback server, faults cleared before and after."""
    from tactrl.hardware import HardwareEnv, SocketDriver, SocketTactileDriver, loopback_request

    clear = {"op": "fault", "latency_s": 0.0, "nan_state": False, "nan_tactile": False, "silent": False}
    loopback_request(cable_server.address, clear)
    envs = []

    def make(timeout_s: float = 0.1, read_retries: int = 2, **world):
        env = HardwareEnv("cable", SocketDriver(cable_server.address, timeout_s=timeout_s, task="cable"),
                          {"gelsight": SocketTactileDriver(cable_server.address, timeout_s=timeout_s,
                                                           reference_frames=2)},
                          world={"settle_s": 0.05, "move_s": 0.1, "episode_steps": 5, **world},
                          read_retries=read_retries, seed=0)
        envs.append(env)
        return env

    yield make
    for e in envs:
        e.close(raise_if_closed=False)
    if cable_server.alive():  # the crash test leaves none
        loopback_request(cable_server.address, clear, timeout_s=2.0)
