"""Past the simulator: robot and tactile drivers, the safety layer, HardwareEnv, the loopback robot server.

A new arm plugs in by subclassing :class:`RobotDriver`, a new sensor by subclassing :class:`TactileDriver`;
:class:`HardwareEnv` composes them behind the sim envs' keys and specs, with :class:`SafetyLayer` between
the policy and the arm. :func:`start_loopback` serves the MuJoCo worlds in real time over ZeroMQ so
everything runs without a robot (:class:`SocketDriver`, :class:`SocketTactileDriver` are its clients).
See tactrl/hardware/README.md for the fault table.
"""

from ._camera import GelSightCameraDriver
from ._drivers import CommandMode, RobotDriver, RobotState, TactileDriver, TactileFrame
from ._env import HardwareCableParams, HardwareEnv, HardwarePageParams
from ._errors import (
    ConnectionRefusedByServer, DriverError, DriverTimeoutError, EStopError, FrameError, HardwareDeactivatedError,
    HardwareError, HardwareReadError, InvalidReadingError, LimitError, NonFiniteCommandError, SafetyViolationError,
)
from ._limits import CableLimits, PageLimits
from ._loopback import LoopbackProcess, LoopbackServer, start_loopback
from ._loopback import main as run_loopback_server
from ._safety import JointBox, SafeCommand, SafetyLayer, SectorWorkspace, Watchdog
from ._socket import SocketDriver, SocketTactileDriver, loopback_request

__all__ = [
    "CableLimits",
    "CommandMode",
    "ConnectionRefusedByServer",
    "DriverError",
    "DriverTimeoutError",
    "EStopError",
    "FrameError",
    "GelSightCameraDriver",
    "HardwareCableParams",
    "HardwareDeactivatedError",
    "HardwareEnv",
    "HardwareError",
    "HardwarePageParams",
    "HardwareReadError",
    "InvalidReadingError",
    "JointBox",
    "LimitError",
    "LoopbackProcess",
    "LoopbackServer",
    "NonFiniteCommandError",
    "PageLimits",
    "RobotDriver",
    "RobotState",
    "SafeCommand",
    "SafetyLayer",
    "SafetyViolationError",
    "SectorWorkspace",
    "SocketDriver",
    "SocketTactileDriver",
    "TactileDriver",
    "TactileFrame",
    "Watchdog",
    "loopback_request",
    "run_loopback_server",
    "start_loopback",
]
