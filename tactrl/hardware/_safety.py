"""The safety layer between a policy and a :class:`~tactrl.hardware.RobotDriver`, the same for every robot.

Every command goes through :meth:`SafetyLayer.filter` before it reaches ``driver.send``:

1. non-finite, wrong-shaped or not floating point (a bool / integer action, as the sim envs refuse it) ->
   :class:`~tactrl.hardware.NonFiniteCommandError` (the caller sends
   :meth:`SafetyLayer.hold`: zero velocity, or the last safe position target);
2. speed: velocity commands are scaled to ``|u| <= v_max`` (the sim's ``clipped``), position targets move at
   most ``v_max * dt`` per joint (the sim's rate clip, ``clipped``);
3. acceleration: the change from the last command is bounded by ``a_max * dt`` (``accel_limited``);
4. workspace: a velocity command is planned over ``horizon_s`` (one step plus the watchdog, the longest it
   can run before the next command or a stop) and scaled so the straight path stays inside the workspace;
   a position target is clamped into the joint box (``projected``);
5. a final check that what leaves is finite and inside every limit (else
   :class:`~tactrl.hardware.SafetyViolationError`; never sent).

:class:`Watchdog` stops the robot when no fresh command arrives within ``timeout_s``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..envs import PolarWorkspace, floating_array
from ._drivers import CommandMode
from ._errors import NonFiniteCommandError, SafetyViolationError
from ._limits import CableLimits, PageLimits

log = logging.getLogger(__name__)
_TOL = 1e-9


class SectorWorkspace:
    """The cable task's annular sector, on planar positions ``[2]`` (m)."""

    def __init__(self, sector: PolarWorkspace) -> None:
        self.sector = sector

    def contains(self, xy: np.ndarray, tol: float = 1e-7) -> bool:
        return self.sector.contains(*self.sector.to_polar(xy), tol=tol)

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, bool]:
        return self.sector.project(xy)

    def segment_inside(self, a: np.ndarray, b: np.ndarray, tol: float = 1e-7) -> bool:
        """The straight path a -> b stays inside (its endpoints do, and it never dips inside the inner arc)."""
        if not (self.contains(a, tol) and self.contains(b, tol)):
            return False
        ab = b - a
        n2 = float(ab @ ab)
        if n2 == 0.0:
            return True
        s = min(max(-float(a @ ab) / n2, 0.0), 1.0)  # the closest point to the anchor
        closest = a + s * ab
        if math.hypot(*closest) < self.sector.d_min - tol:
            return False
        # alpha is monotone along a chord that stays away from the anchor: the end points bound it
        return True


class JointBox:
    """The page task's joint range ``[n, 2]`` (rad)."""

    def __init__(self, box: np.ndarray) -> None:
        self.low, self.high = np.asarray(box[:, 0], dtype=np.float64), np.asarray(box[:, 1], dtype=np.float64)

    def contains(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        return bool(np.all(q >= self.low - tol) and np.all(q <= self.high + tol))

    def project(self, q: np.ndarray) -> tuple[np.ndarray, bool]:
        out = np.clip(q, self.low, self.high)
        return out, bool(np.any(out != q))


@dataclass
class SafeCommand:
    """What the safety layer lets through: ``command`` ``[n]`` and the ``("safety", ...)`` flags it raised."""

    command: np.ndarray
    flags: dict[str, bool] = field(default_factory=dict)


class SafetyLayer:
    """Clamp-and-flag filter for one robot's commands (see the module docstring).

    Args:
        mode: ``"velocity"`` or ``"position"`` (what the robot's commands are).
        dim: command length ``n``.
        step_s: the control period dt (s).
        max_speed: v_max (m/s or rad/s): the norm of a velocity command, each joint's rate for position targets.
        max_accel: a_max (m/s^2 or rad/s^2), on the same norm.
        workspace: :class:`SectorWorkspace` (velocity) or :class:`JointBox` (position).
        horizon_s: how long a velocity command may run (dt + watchdog) when checked against the workspace.
    """

    def __init__(self, mode: CommandMode, dim: int, step_s: float, max_speed: float, max_accel: float,
                 workspace: SectorWorkspace | JointBox, horizon_s: float | None = None) -> None:
        if mode not in ("velocity", "position"):
            raise ValueError(f"mode must be 'velocity' or 'position', got {mode!r}")
        for name, v in (("step_s", step_s), ("max_speed", max_speed), ("max_accel", max_accel)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SafetyLayer.{name} must be finite and > 0, got {v!r}")
        self.mode, self.dim, self.step_s = mode, int(dim), float(step_s)
        self.max_speed, self.max_accel = float(max_speed), float(max_accel)
        self.workspace = workspace
        self.horizon_s = float(step_s if horizon_s is None else horizon_s)
        self._last_velocity = np.zeros(self.dim)
        self._last_target = np.zeros(self.dim)

    @classmethod
    def for_cable(cls, limits: CableLimits, step_s: float) -> "SafetyLayer":
        sector = PolarWorkspace(limits.d_min_m, limits.d_max_m, math.radians(limits.alpha_min_deg),
                                math.radians(limits.alpha_max_deg))
        return cls("velocity", 2, step_s, limits.max_speed_m_per_s, limits.max_accel_m_per_s2,
                   SectorWorkspace(sector), horizon_s=step_s + limits.watchdog_s)

    @classmethod
    def for_page(cls, limits: PageLimits, step_s: float) -> "SafetyLayer":
        return cls("position", 3, step_s, limits.max_joint_speed_rad_per_s, limits.max_joint_accel_rad_per_s2,
                   JointBox(limits.box))

    # ------------------------------------------------------------------ state
    def reset(self, position: np.ndarray) -> None:
        """A new episode, robot at rest at ``position`` ``[n]``."""
        self._last_velocity = np.zeros(self.dim)
        self._last_target = np.asarray(position, dtype=np.float64).copy()

    def stopped(self, position: np.ndarray | None = None) -> None:
        """The robot was stopped (watchdog, stop()): the next command ramps up from rest."""
        self._last_velocity = np.zeros(self.dim)
        if self.mode == "position" and position is not None and np.isfinite(position).all():
            self._last_target, _ = self.workspace.project(np.asarray(position, dtype=np.float64))

    def hold(self) -> np.ndarray:
        """The command to send instead of a rejected one: zero velocity, or the last safe target."""
        self._last_velocity = np.zeros(self.dim)
        return np.zeros(self.dim) if self.mode == "velocity" else self._last_target.copy()

    # ------------------------------------------------------------------ filter
    def check_finite(self, command) -> np.ndarray:
        hold = "zero velocity" if self.mode == "velocity" else "the last safe target"
        try:  # the sim envs' check: a bool / integer action would be cast silently (True -> 1 m/s)
            arr = floating_array(command, "action")
        except ValueError as err:
            raw = np.asarray(command.detach().cpu().numpy() if hasattr(command, "detach") else command)
            raise NonFiniteCommandError(f"{err}: holding {hold}", command=raw.tolist(),
                                        dtype=str(getattr(command, "dtype", raw.dtype))) from None
        if arr.shape != (self.dim,) or not np.isfinite(arr).all():
            raise NonFiniteCommandError(
                f"'action' must be finite with shape [{self.dim}], got {np.asarray(arr).tolist()}: holding "
                f"{hold}", command=arr.tolist())
        return arr

    def filter(self, command, position: np.ndarray) -> SafeCommand:
        """The safe version of ``command`` ``[n]`` for a robot at ``position`` ``[n]`` (see the module docstring)."""
        u = self.check_finite(command)
        position = np.asarray(position, dtype=np.float64)
        out = self._velocity(u, position) if self.mode == "velocity" else self._position(u)
        self._verify(out.command, position)
        if self.mode == "velocity":
            self._last_velocity = out.command.copy()
        else:
            self._last_velocity = (out.command - self._last_target) / self.step_s
            self._last_target = out.command.copy()
        return out

    def _velocity(self, u: np.ndarray, p: np.ndarray) -> SafeCommand:
        vmax, dt, h = self.max_speed, self.step_s, self.horizon_s
        flags = {"clipped": False, "accel_limited": False, "projected": False}
        speed = float(np.linalg.norm(u))
        if speed > vmax:
            u = u * (vmax / speed)
            flags["clipped"] = True
        dv = u - self._last_velocity
        ndv, lim = float(np.linalg.norm(dv)), self.max_accel * dt
        if ndv > lim:
            u = self._last_velocity + dv * (lim / ndv)
            flags["accel_limited"] = True
        ws = self.workspace
        target, moved = ws.project(p + u * h)
        if not ws.contains(p):
            # outside (a reset pose, drift): head for the workspace, no faster than v_max
            v = (target - p) / h
            n = float(np.linalg.norm(v))
            u = v * (vmax / n) if n > vmax else v
            flags["projected"] = True
            return SafeCommand(u, flags)
        if moved:
            u = (target - p) / h
            flags["projected"] = True
        if not ws.segment_inside(p, p + u * h):
            lo, hi = 0.0, 1.0  # the largest fraction of u whose straight path stays inside
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if ws.segment_inside(p, p + mid * u * h) else (lo, mid)
            u = u * lo
            flags["projected"] = True
        return SafeCommand(u, flags)

    def _position(self, q: np.ndarray) -> SafeCommand:
        dt = self.step_s
        flags = {"clipped": False, "accel_limited": False, "projected": False}
        q, flags["projected"] = self.workspace.project(q)
        v = (q - self._last_target) / dt
        vc = np.clip(v, -self.max_speed, self.max_speed)
        flags["clipped"] = bool(np.any(vc != v))
        dv = vc - self._last_velocity
        lim = self.max_accel * dt
        dvc = np.clip(dv, -lim, lim)
        flags["accel_limited"] = bool(np.any(np.abs(dv) > lim + _TOL))
        v = np.clip(self._last_velocity + dvc, -self.max_speed, self.max_speed)
        target, moved = self.workspace.project(self._last_target + v * dt)
        flags["projected"] = flags["projected"] or moved
        return SafeCommand(target, flags)

    def _verify(self, command: np.ndarray, position: np.ndarray) -> None:
        if not np.isfinite(command).all():
            raise SafetyViolationError(f"safety layer produced a non-finite command {command.tolist()}")
        if self.mode == "velocity":
            if np.linalg.norm(command) > self.max_speed * (1 + 1e-9):
                raise SafetyViolationError(f"command {command.tolist()} exceeds v_max={self.max_speed}")
            if self.workspace.contains(position) and not self.workspace.segment_inside(position, position +
                                                                                          command * self.horizon_s):
                raise SafetyViolationError(f"command {command.tolist()} leaves the workspace from {position.tolist()}")
        else:
            if not self.workspace.contains(command):
                raise SafetyViolationError(f"target {command.tolist()} is outside the joint limits")
            rate = np.abs(command - self._last_target) / self.step_s
            if np.any(rate > self.max_speed * (1 + 1e-9)):
                raise SafetyViolationError(f"target {command.tolist()} moves faster than {self.max_speed} rad/s")


class Watchdog:
    """Calls ``on_timeout`` (e.g. ``robot.stop``) once when :meth:`feed` was not called for ``timeout_s``.

    Armed by :meth:`feed`, disarmed by :meth:`disarm` (resets, blocking moves) and after it fired;
    :meth:`take_fired` tells (once) whether it fired since the last call. Runs a daemon thread.
    """

    def __init__(self, timeout_s: float, on_timeout: Callable[[], None], name: str = "tactrl-watchdog") -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"watchdog timeout_s must be finite and > 0, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self._on_timeout = on_timeout
        self._lock = threading.Lock()
        self._last = time.monotonic()
        self._armed = False
        self._fired = False
        self.fired_count = 0
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def feed(self) -> None:
        with self._lock:
            self._last = time.monotonic()
            self._armed = True

    def disarm(self) -> None:
        with self._lock:
            self._armed = False

    def take_fired(self) -> bool:
        with self._lock:
            fired, self._fired = self._fired, False
        return fired

    def _run(self) -> None:
        poll = min(self.timeout_s / 5.0, 0.02)
        while not self._closed.wait(poll):
            with self._lock:
                due = self._armed and time.monotonic() - self._last > self.timeout_s
                if due:
                    self._armed = False
                    self._fired = True
                    self.fired_count += 1
            if due:
                log.warning("watchdog: no fresh command for %.3f s: stopping the robot", self.timeout_s)
                try:
                    self._on_timeout()
                except Exception:  # the stop must not kill the watchdog; the server's own watchdog backs it up
                    log.exception("watchdog: stopping the robot failed")

    def close(self) -> None:
        self._closed.set()
        self._thread.join(timeout=1.0)
