"""The driver protocol: what a new arm or tactile sensor implements to run tactrl's envs (DESIGN §7.9).

A :class:`RobotDriver` moves one arm; a :class:`TactileDriver` reads one tactile sensor. Both are context
managers: ``with driver:`` connects and, on the way out (also on an exception), a robot is stopped and
then closed. :class:`~tactrl.hardware.HardwareEnv` composes one robot and its tactile drivers, puts the
safety layer between the policy and :meth:`RobotDriver.send`, and checks every reading it gets.

Shapes: a robot's command and position are ``[n]`` in the task's command space (cable: gripper x, y in m
and velocity commands in m/s; page: joints J2, J4, J6 in rad and position targets in rad).
"""

from __future__ import annotations

import abc
import functools
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

CommandMode = Literal["velocity", "position"]


@dataclass
class RobotState:
    """One reading of the arm.

    Attributes:
        position: ``[n]`` where the arm is (cable: gripper x, y in m; page: joint angles in rad).
        velocity: ``[n]`` its velocity (m/s or rad/s).
        time_s: when it was read, on the driver's clock (s; the loopback: the server's wall clock).
        estopped: the emergency stop is engaged.
        extra: privileged ground truth this driver provides (e.g. motion capture) -> ``("state", k)``;
            the keys are those of :attr:`RobotDriver.state_keys`.
        flags: events the robot side saw since the last reading (``slipped``, ``unstable``) -> ``("safety", k)``.
    """

    position: np.ndarray
    velocity: np.ndarray
    time_s: float = field(default_factory=time.time)
    estopped: bool = False
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    flags: dict[str, bool] = field(default_factory=dict)


@dataclass
class TactileFrame:
    """One timestamped tactile reading: ``data`` keyed like ``("tactile", k)`` (e.g. ``markers`` ``[130, 2]`` mm,
    or BioTac ``pdc`` / ``pac`` / ``electrodes`` / ``tdc`` / ``tac`` counts), ``time_s`` when it was taken (s)."""

    data: dict[str, np.ndarray]
    time_s: float = field(default_factory=time.time)
    seq: int = -1  # the device's frame counter, where it has one (-1: unknown)


class _Device(abc.ABC):
    """Connect / close / context manager shared by robot and tactile drivers."""

    def __init__(self) -> None:
        self._connected = False

    def connect(self):
        if not self._connected:
            self._connect()
            self._connected = True
        return self

    def close(self) -> None:
        if self._connected:
            self._connected = False
            self._close()

    @property
    def connected(self) -> bool:
        return self._connected

    def __enter__(self):
        return self.connect()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @abc.abstractmethod
    def _connect(self) -> None:
        """Open the link to the device."""

    @abc.abstractmethod
    def _close(self) -> None:
        """Release it."""


class RobotDriver(_Device):
    """One robot arm, as the safety layer and :class:`~tactrl.hardware.HardwareEnv` see it.

    Implement :meth:`_connect`, :meth:`_close`, :meth:`read_state`, :meth:`_send`, :meth:`stop` and
    :meth:`move_to`; set :attr:`dim` and :attr:`mode`. :meth:`stop` may be called from another thread
    (the watchdog) or a signal handler: keep it short, non-blocking and safe to call at any time, also twice.

    Attributes:
        dim: length ``n`` of commands and positions.
        mode: ``"velocity"`` (commands are velocities) or ``"position"`` (commands are position targets).
        state_keys: privileged ``("state", k)`` keys (name -> shape) that :meth:`read_state` fills in ``extra``.
    """

    dim: int = 0
    mode: CommandMode = "velocity"
    state_keys: dict[str, tuple[int, ...]] = {}

    def __init__(self) -> None:
        super().__init__()
        self._estopped = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Wrap a subclass's :meth:`read_state` so every reading's ``estopped`` is recorded for :attr:`estopped`
        (a driver only returns ``RobotState(estopped=...)``; it need not know about the property)."""
        super().__init_subclass__(**kwargs)
        read = cls.__dict__.get("read_state")
        if read is None or getattr(read, "__isabstractmethod__", False) or getattr(read, "_records_estop", False):
            return

        @functools.wraps(read)
        def read_state(self: "RobotDriver") -> RobotState:
            state = read(self)
            self._estopped = bool(state.estopped)
            return state

        read_state._records_estop = True  # type: ignore[attr-defined]
        cls.read_state = read_state  # type: ignore[method-assign]

    def __exit__(self, *exc: Any) -> None:
        """Stop the arm (also on an exception), then close the link."""
        try:
            if self._connected:
                self.stop()
        finally:
            self.close()

    # ------------------------------------------------------------------ to implement (and _connect, _close)
    @abc.abstractmethod
    def read_state(self) -> RobotState:
        """Read the arm now. Raise :class:`~tactrl.hardware.DriverError` (or a subclass) when it fails."""

    @abc.abstractmethod
    def _send(self, command: np.ndarray) -> np.ndarray:
        """Send one finite, in-limits command ``[n]``; return what the arm will execute (after its own clipping)."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Bring the arm to rest now (velocity mode: zero velocity; position mode: hold where it is)."""

    @abc.abstractmethod
    def move_to(self, position: np.ndarray, duration_s: float) -> RobotState:
        """Blocking move to ``position`` ``[n]`` in about ``duration_s`` s, planned by the arm's own controller
        (resets only; not a control command), then at rest."""

    def begin_episode(self, seed: int) -> None:
        """An episode starts with seed ``seed`` (a simulator reseeds its world; a real arm may ignore it)."""

    # ------------------------------------------------------------------ provided
    def send(self, command: np.ndarray) -> np.ndarray:
        """Send ``command`` ``[n]`` (already checked by the safety layer); returns the command actually sent."""
        command = np.asarray(command, dtype=np.float64)
        if command.shape != (self.dim,) or not np.isfinite(command).all():
            # the last line of defence: a driver never passes on a non-finite command
            from ._errors import NonFiniteCommandError

            raise NonFiniteCommandError(f"{type(self).__name__}.send: command must be finite with shape [{self.dim}], "
                                        f"got {command.tolist()}", driver=type(self).__name__)
        return np.asarray(self._send(command), dtype=np.float64)

    @property
    def estopped(self) -> bool:
        """The e-stop state seen at the last reading."""
        return self._estopped


class TactileDriver(_Device):
    """One tactile sensor. Implement :meth:`_connect`, :meth:`_close`, :meth:`read` and set :attr:`keys`.

    Attributes:
        keys: what :meth:`read` returns, ``{name: (shape, dtype)}`` -> ``("tactile", name)``.
    """

    keys: dict[str, tuple[tuple[int, ...], Any]] = {}

    @abc.abstractmethod
    def read(self) -> TactileFrame:
        """The newest frame. Raise :class:`~tactrl.hardware.DriverError` (or a subclass) when there is none."""

    def set_reference(self) -> None:
        """Take the reference (zero) frame now: called at reset, with the arm at its baseline pose.
        A GelSight reports marker displacements from it; a sensor with absolute readings ignores it."""
