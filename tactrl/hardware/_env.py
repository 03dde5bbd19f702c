"""HardwareEnv: one robot and its tactile drivers behind the same TorchRL interface as the sim envs.

Task ``cable`` has the keys and specs of :class:`~tactrl.envs.CableEnv`, task ``page`` those of
:class:`~tactrl.envs.PageFlipEnv` (both from the shared task modules, :mod:`tactrl.envs._cable_task` and
:mod:`tactrl.envs._page_task`), plus ``("time","wall")`` (Unix s) and ``("time","jitter")`` (s, when the
observation was taken minus its nominal tick), and the hardware safety flags ``("safety","accel_limited")``,
``("safety","stale")`` (the watchdog stopped the robot since the last step) and, for ``page``,
``("safety","projected")`` (a target clamped into the joint limits). ``("time","sim")`` is the nominal
episode clock (steps x period), so a policy sees the same clock as in sim. Privileged ``("state", k)`` keys
appear only where the robot driver provides them (``RobotDriver.state_keys``, e.g. motion capture); the
cable task always has ``("state","gripper_xy")`` (the arm's own position).

Stepping is fixed-rate: ``step`` sends the command (through the :class:`~tactrl.hardware.SafetyLayer`),
keeps it fresh with heartbeats while it waits for the next tick (when the period exceeds half the watchdog
timeout), then reads the robot and every tactile driver (failed reads are retried ``read_retries`` times,
then the env deactivates itself with :class:`~tactrl.hardware.HardwareReadError`, robot stopped).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any, Callable, TypeVar

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Unbounded
from torchrl.envs import EnvBase

from ..envs import (
    CABLE_SAFETY_FLAGS, PAGE_SAFETY_FLAGS, PAGE_TACTILE_KEYS, PAGE_WIDTHS_M, EpisodeSeeder, PageWorldParams,
    PolarWorkspace, cable_frame, cable_specs, coerce_params, observation_leaves, page_frame, page_specs, step_output,
)
from . import _signals
from ._drivers import RobotDriver, RobotState, TactileDriver, TactileFrame
from ._errors import (
    DriverError, EStopError, HardwareDeactivatedError, HardwareError, HardwareReadError, InvalidReadingError,
    NonFiniteCommandError,
)
from ._limits import CableLimits, PageLimits
from ._safety import SafetyLayer, Watchdog

log = logging.getLogger(__name__)
T = TypeVar("T")
HW_FLAGS = ("accel_limited", "stale")


@dataclass
class HardwareCableParams:
    """The cable task's protocol on a robot (§3.4.2; workspace and speeds are in :class:`CableLimits`)."""

    control_hz: float = 5.0  # §3.4.2: actions and touch at 5 Hz
    episode_steps: int = 450  # §3.4.2: 90 s rollouts
    start_length_m: float = 0.20  # §3.4.2: start with the cable minimally stretched
    start_angle_deg: float | None = None  # None: drawn per episode in [alpha_min, alpha_max] (as CableEnv)
    baseline_length_m: float = 0.15  # §3.4.2: reference frame with the cable not quite taut
    settle_s: float = 1.0  # wait at the baseline pose before the reference frame (and half of it at the start)
    move_s: float = 1.0  # duration of each reset move

    def __post_init__(self) -> None:
        _positive(self, ("control_hz", "start_length_m", "baseline_length_m", "move_s"))
        _nonneg(self, ("settle_s",))
        if int(self.episode_steps) < 1:
            raise ValueError(f"HardwareCableParams.episode_steps must be >= 1, got {self.episode_steps!r}")

    @property
    def step_s(self) -> float:
        return 1.0 / self.control_hz


@dataclass
class HardwarePageParams:
    """The page task's protocol on a robot (§2.4.3: 100 Hz; joint limits and speeds in :class:`PageLimits`)."""

    control_hz: float = 100.0  # §2.4.3: BioTac channels at 100 Hz
    episode_steps: int = 600
    page: str = "small"  # where the home pose is (PageFlipEnv's home for this page) unless home_joints_rad is set
    home_joints_rad: list[float] | None = None  # J2, J4, J6 at the start of an episode (rad)
    settle_s: float = 0.5
    move_s: float = 2.0

    def __post_init__(self) -> None:
        _positive(self, ("control_hz", "move_s"))
        _nonneg(self, ("settle_s",))
        if int(self.episode_steps) < 1:
            raise ValueError(f"HardwarePageParams.episode_steps must be >= 1, got {self.episode_steps!r}")
        if self.home_joints_rad is not None and (len(self.home_joints_rad) != 3 or not np.isfinite(
                np.asarray(self.home_joints_rad, dtype=np.float64)).all()):
            raise ValueError(f"HardwarePageParams.home_joints_rad must be 3 finite angles, got {self.home_joints_rad}")

    @property
    def step_s(self) -> float:
        return 1.0 / self.control_hz

    def home(self) -> np.ndarray:
        if self.home_joints_rad is not None:
            return np.asarray(self.home_joints_rad, dtype=np.float64)
        return self.arm().ik(self.geometry().home_pose)

    def arm(self):
        """The 3-joint planar arm of this page's world (:class:`~tactrl.primitives.PlanarArm`, §2.4.3)."""
        return PageWorldParams(page=self.page).arm

    def geometry(self):
        """Spine, page width and grasp of this page (:class:`~tactrl.primitives.FlipGeometry`, m)."""
        from ..primitives import FlipGeometry

        w = PageWorldParams(page=self.page)
        return FlipGeometry(w.spine_yz_m, w.page_width_m, w.grasp_inset_m)


def _positive(obj: Any, names: Sequence[str]) -> None:
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{type(obj).__name__}.{n} must be finite and > 0, got {v!r}")


def _nonneg(obj: Any, names: Sequence[str]) -> None:
    for n in names:
        v = getattr(obj, n)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{type(obj).__name__}.{n} must be finite and >= 0, got {v!r}")


class HardwareEnv(EnvBase):
    """A task (``cable`` or ``page``) on a robot: same keys and specs as its sim env (see the module docstring).

    Args:
        task: ``"cable"`` (velocity commands, GelSight markers) or ``"page"`` (joint targets, BioTacs).
        robot: the arm's :class:`RobotDriver` (connected here; stopped and closed by :meth:`close`).
        tactile: its :class:`TactileDriver` s (a list, or a mapping name -> driver).
        world: :class:`HardwareCableParams` / :class:`HardwarePageParams` (or a mapping of their fields).
        limits: :class:`CableLimits` / :class:`PageLimits` (or a mapping): validated here, naming the field.
        read_retries: retries of a failed read before the env deactivates itself.
        retry_backoff_s: wait between retries (s).
        seed, first_episode: per-episode seeds, as the sim envs (``("meta","reset_seed")`` on reset replays one).
        handle_signals: on SIGINT/SIGTERM stop the robot first, then pass the signal on.
        page: task ``page`` only: ``"small"`` or ``"large"``, overriding ``world.page`` (as ``PageFlipEnv(page=)``,
            so the page recipes build either env alike: ``instantiate(cfg.env, page=..., seed=...)``).

    Task ``page`` also has :attr:`arm`, :attr:`geometry` and :attr:`home_joints`, as :class:`PageFlipEnv` (the
    demonstrations and DMPs are made from them).
    """

    batch_locked = True

    def __init__(
        self,
        task: str,
        robot: RobotDriver,
        tactile: Sequence[TactileDriver] | Mapping[str, TactileDriver] | None = None,
        world: HardwareCableParams | HardwarePageParams | Mapping[str, Any] | None = None,
        limits: CableLimits | PageLimits | Mapping[str, Any] | None = None,
        read_retries: int = 2,
        retry_backoff_s: float = 0.005,
        seed: int | None = None,
        first_episode: int = 0,
        handle_signals: bool = True,
        page: str | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        if task not in ("cable", "page"):
            raise ValueError(f"HardwareEnv.task must be 'cable' or 'page', got {task!r}")
        if page is not None and task != "page":
            raise ValueError(f"HardwareEnv.page is for task 'page' only (task is {task!r}), got page={page!r}")
        if page is not None and page not in PAGE_WIDTHS_M:
            raise ValueError(f"HardwareEnv.page must be one of {sorted(PAGE_WIDTHS_M)}, got {page!r}")
        if int(read_retries) < 0:
            raise ValueError(f"HardwareEnv.read_retries must be >= 0, got {read_retries!r}")
        self.task = task
        params_cls, limits_cls = ((HardwareCableParams, CableLimits) if task == "cable"
                                  else (HardwarePageParams, PageLimits))
        self.world = coerce_params(world, params_cls, "world")
        if page is not None:
            self.world = replace(self.world, page=page)
        self.limits = coerce_params(limits, limits_cls, "limits")
        self.read_retries, self.retry_backoff_s = int(read_retries), float(retry_backoff_s)
        if not isinstance(robot, RobotDriver):
            raise TypeError(f"HardwareEnv.robot must be a RobotDriver, got {type(robot).__name__}")
        drivers = dict(tactile) if isinstance(tactile, Mapping) else {
            f"tactile{i}": t for i, t in enumerate(tactile or ())}
        for name, t in drivers.items():
            if not isinstance(t, TactileDriver):
                raise TypeError(f"HardwareEnv.tactile[{name!r}] must be a TactileDriver, got {type(t).__name__}")
        self.robot, self.tactile = robot, drivers
        self._active, self._cause = True, None
        self._closed_drivers = False
        self._seeder = EpisodeSeeder(first_episode)
        self._episode_seed = 0
        self._steps = 0
        self._t0 = time.monotonic()
        self._state: RobotState | None = None
        self._applied = np.zeros(0)
        self.watchdog: Watchdog | None = None
        self._handle_signals = bool(handle_signals)
        try:
            robot.connect()
            for t in drivers.values():
                t.connect()
            self._check_drivers()
            step_s = self.world.step_s
            self.safety = (SafetyLayer.for_cable(self.limits, step_s) if task == "cable"
                           else SafetyLayer.for_page(self.limits, step_s))
            self._check_reset_poses()
            self._make_specs()
            self.watchdog = Watchdog(self.limits.watchdog_s, self._watchdog_stop)
        except BaseException:
            self._close_drivers()
            raise
        if self._handle_signals:
            _signals.register(self)
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ construction
    def _check_drivers(self) -> None:
        r = self.robot
        want_dim, want_mode = (2, "velocity") if self.task == "cable" else (3, "position")
        if r.dim != want_dim or r.mode != want_mode:
            raise HardwareError(f"HardwareEnv(task={self.task!r}) needs a {want_mode}-commanded robot with "
                                f"{want_dim} axes; {type(r).__name__} has mode={r.mode!r}, dim={r.dim}", field="robot")
        keys = {k: v for t in self.tactile.values() for k, v in t.keys.items()}
        need = {"markers": None} if self.task == "cable" else {k: s for k, s in PAGE_TACTILE_KEYS.items()}
        missing = sorted(set(need) - set(keys))
        if missing:
            raise HardwareError(f"HardwareEnv(task={self.task!r}): no tactile driver provides {missing}; "
                                f"they provide {sorted(keys)}", field="tactile")
        if self.task == "cable":
            shape = tuple(keys["markers"][0])
            if len(shape) != 2 or shape[1] != 2:
                raise HardwareError(f"tactile 'markers' must be [M, 2], got {list(shape)}", field="tactile")
            self.num_markers = shape[0]
        self._tactile_keys = keys
        self.sensor = next((t for t in self.tactile.values() if "markers" in t.keys), None)  # the GelSight

    def _check_reset_poses(self) -> None:
        if self.task == "cable":
            w, lim = self.world, self.limits
            if not lim.d_min_m <= w.start_length_m <= lim.d_max_m:
                raise ValueError(f"HardwareCableParams.start_length_m={w.start_length_m} must lie in the workspace "
                                 f"[{lim.d_min_m}, {lim.d_max_m}]")
            if w.start_angle_deg is not None and not lim.alpha_min_deg <= w.start_angle_deg <= lim.alpha_max_deg:
                raise ValueError(f"HardwareCableParams.start_angle_deg={w.start_angle_deg} must lie in "
                                 f"[{lim.alpha_min_deg}, {lim.alpha_max_deg}]")
        else:
            home = self.world.home()
            box = self.limits.box
            if not (np.all(home >= box[:, 0]) and np.all(home <= box[:, 1])):
                raise ValueError(f"HardwarePageParams home pose {home.tolist()} is outside PageLimits")
            self._home = home

    def _make_specs(self) -> None:
        state_keys = dict(self.robot.state_keys)
        if self.task == "cable":
            state_keys["gripper_xy"] = (2,)
            extra = {k: _spec(s, d) for k, (s, d) in self._tactile_keys.items() if k != "markers"}
            self._flags = CABLE_SAFETY_FLAGS + HW_FLAGS
            specs = cable_specs(self.num_markers, self.limits.max_speed_m_per_s, state_keys, self._flags,
                                wall_time=True, tactile_extra=extra)
        else:
            self._flags = ("projected",) + PAGE_SAFETY_FLAGS + HW_FLAGS
            specs = page_specs(self.limits.box, state_keys, self._flags, wall_time=True)
        self.observation_spec = specs["observation"]
        self.action_spec = specs["action"]
        self.reward_spec = specs["reward"]
        self.full_done_spec = specs["done"]
        self._leaves = observation_leaves(self.observation_spec)

    # ------------------------------------------------------------------ faults
    def _check_active(self) -> None:
        if not self._active:
            raise HardwareDeactivatedError(f"HardwareEnv({self.task}) was deactivated: {self._cause}",
                                           cause=self._cause)

    def _deactivate(self, cause: str) -> None:
        if self._active:
            log.error("HardwareEnv(%s): deactivated, robot stopped: %s", self.task, cause)
        self._active, self._cause = False, cause
        if self.watchdog is not None:
            self.watchdog.disarm()
        try:
            self.robot.stop()
        except Exception:
            log.exception("HardwareEnv: stopping the robot failed")

    def emergency_stop(self, reason: str) -> None:
        """Stop the robot now and deactivate the env (the signal handler calls it; safe from anywhere)."""
        self._deactivate(reason)

    @property
    def active(self) -> bool:
        return self._active

    def _watchdog_stop(self) -> None:
        self.robot.stop()

    def _retry(self, what: str, fn: Callable[[], T]) -> T:
        last: Exception | None = None
        for attempt in range(self.read_retries + 1):
            try:
                return fn()
            except DriverError as err:
                last = err
                log.warning("HardwareEnv: %s failed (attempt %d of %d): %s", what, attempt + 1, self.read_retries + 1,
                            err)
                if attempt < self.read_retries and self.retry_backoff_s > 0:
                    time.sleep(self.retry_backoff_s)
        cause = f"{what} failed {self.read_retries + 1} times: {last}"
        self._deactivate(cause)
        raise HardwareReadError(f"HardwareEnv({self.task}): {cause}; the env is deactivated and the robot stopped",
                                what=what, attempts=self.read_retries + 1) from last

    def _read_state(self) -> RobotState:
        def read() -> RobotState:
            s = self.robot.read_state()
            pos, vel = np.asarray(s.position, np.float64), np.asarray(s.velocity, np.float64)
            if pos.shape != (self.robot.dim,) or not (np.isfinite(pos).all() and np.isfinite(vel).all()):
                raise InvalidReadingError(f"robot state not finite / not [{self.robot.dim}]: position={pos.tolist()}, "
                                          f"velocity={vel.tolist()}", what="state")
            extra = dict(s.extra)
            for k, shape in self.robot.state_keys.items():  # declared privileged keys, in their spec shapes
                if k not in extra:
                    raise InvalidReadingError(f"robot state lacks extra {k!r} (declared in state_keys)", what=k)
                v = np.asarray(extra[k], dtype=np.float64)
                if v.size != math.prod(shape):
                    raise InvalidReadingError(f"robot state extra {k!r} has {v.size} values; state_keys declares "
                                              f"shape {list(shape)}", what=k)
                extra[k] = v.reshape(shape)
            for k, v in extra.items():
                if not np.isfinite(np.asarray(v, dtype=np.float64)).all():
                    raise InvalidReadingError(f"robot state extra {k!r} is not finite", what=k)
            return replace(s, extra=extra)

        state = self._retry("reading the robot state", read)
        if state.estopped:
            cause = "the robot's emergency stop is engaged"
            self._deactivate(cause)
            raise EStopError(f"HardwareEnv({self.task}): {cause}; the env is deactivated")
        return state

    def _read_tactile(self) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for name, t in self.tactile.items():
            def read(t=t) -> TactileFrame:
                f = t.read()
                for k, v in f.data.items():
                    arr = np.asarray(v)
                    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                        raise InvalidReadingError(f"tactile {name}/{k} has non-finite values", what=k)
                return f

            out.update(self._retry(f"reading tactile driver {name!r}", read).data)
        return out

    def _send(self, command: np.ndarray) -> np.ndarray:
        def send() -> np.ndarray:
            return self.robot.send(command)

        sent = self._retry("sending the command", send)
        if self.watchdog is not None:  # a command reached the robot: fresh until watchdog_s from now
            self.watchdog.feed()
        return sent

    # ------------------------------------------------------------------ EnvBase
    def _set_seed(self, seed: int | None) -> None:
        self._seeder.set_base(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self._check_active()
        if self.watchdog is not None:
            self.watchdog.disarm()
        self._episode_seed = seed = self._seeder.next(tensordict)
        try:
            self.robot.stop()
            self.robot.begin_episode(seed)
            rest = self._reset_moves(seed)
        except DriverError as err:
            self._deactivate(f"reset failed: {err}")
            raise HardwareReadError(f"HardwareEnv({self.task}): reset failed: {err}; the env is deactivated") from err
        state = self._read_state()
        tactile = self._read_tactile()
        self.safety.reset(rest)
        self._state = state
        self._applied = np.zeros(2) if self.task == "cable" else rest.copy()
        self._steps = 0
        if self.watchdog is not None:
            self.watchdog.take_fired()
        self._t0 = time.monotonic()
        return self._output(state, tactile, {}, 0.0, reset=True)

    def _reset_moves(self, seed: int) -> np.ndarray:
        """The task's reset protocol; returns where the safety layer starts from."""
        w = self.world
        if self.task == "page":
            self.robot.move_to(self._home, w.move_s)
            time.sleep(w.settle_s)
            for t in self.tactile.values():
                t.set_reference()
            return self._home.copy()
        lim = self.limits
        rng = np.random.default_rng(seed)
        rng.integers(2**63 - 1)  # CableEnv draws its sensor seed first: the same episode seed, the same start angle
        alpha0 = (math.radians(w.start_angle_deg) if w.start_angle_deg is not None
                  else float(rng.uniform(math.radians(lim.alpha_min_deg), math.radians(lim.alpha_max_deg))))
        # §3.4.2: reference frame at the slack baseline pose (outside the control workspace: a reset move,
        # planned by the arm's controller), then the start pose, minimally stretched
        self.robot.move_to(PolarWorkspace.to_xy(w.baseline_length_m, alpha0), w.move_s)
        time.sleep(w.settle_s)
        for t in self.tactile.values():
            t.set_reference()
        state = self.robot.move_to(PolarWorkspace.to_xy(w.start_length_m, alpha0), w.move_s)
        time.sleep(w.settle_s / 2)
        return np.asarray(state.position, dtype=np.float64)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._check_active()
        stale = self.watchdog.take_fired() if self.watchdog is not None else False
        if stale:
            self.safety.stopped(self._state.position if self._state is not None else None)
        position = self._state.position if self._state is not None else np.zeros(self.robot.dim)
        action = tensordict.get("action", None)
        if action is None:
            raise NonFiniteCommandError(f"missing 'action' in the input tensordict (expected shape "
                                        f"[{self.robot.dim}])")
        try:
            safe = self.safety.filter(action, position)
        except NonFiniteCommandError as err:
            held = self.safety.hold()
            self._send(held)
            err.context["held"] = held.tolist()
            raise
        sent = self._send(safe.command)
        self._applied = sent
        step_s = self.world.step_s
        deadline = self._t0 + (self._steps + 1) * step_s
        heartbeat = self.limits.watchdog_s / 2
        if step_s > heartbeat:  # keep the command fresh for the robot's watchdog until the tick
            while deadline - time.monotonic() > heartbeat:
                time.sleep(heartbeat)
                self._send(safe.command)
        _sleep_until(deadline)
        t_obs = time.monotonic()
        jitter = t_obs - deadline
        if jitter > step_s:  # missed a whole tick (a slow policy): the schedule slides, the jitter says by how much
            self._t0 += jitter
        self._steps += 1
        state = self._read_state()
        tactile = self._read_tactile()
        self._state = state
        flags = {**safe.flags, **state.flags, "stale": stale}
        return self._output(state, tactile, flags, jitter, reset=False)

    def _output(self, state: RobotState, tactile: dict[str, np.ndarray], flags: dict[str, bool], jitter: float,
                reset: bool) -> TensorDict:
        unstable = bool(flags.get("unstable", False))
        truncated = unstable or self._steps >= int(self.world.episode_steps)
        t_sim = self._steps * self.world.step_s
        wall = time.time()
        st = state.extra  # the declared state_keys, checked and shaped by _read_state
        if self.task == "cable":
            st = {**st, "gripper_xy": state.position}
            extra = {k: v for k, v in tactile.items() if k != "markers"}
            frame = cable_frame(tactile["markers"], self._applied, flags, t_sim, self._episode_seed, st,
                                safety_flags=self._flags, wall_s=wall, jitter_s=jitter, tactile_extra=extra)
        else:
            frame = page_frame(tactile, state.position, state.velocity, self._applied, flags, t_sim,
                               self._episode_seed, st, safety_flags=self._flags, wall_s=wall, jitter_s=jitter)
        return step_output(frame, self._leaves, reset=reset, truncated=truncated, device=self.device)

    # ------------------------------------------------------------------ lifecycle
    def _close_drivers(self) -> None:
        if self._closed_drivers:
            return
        self._closed_drivers = True
        if self.watchdog is not None:
            self.watchdog.close()
        try:
            if self.robot.connected:
                self.robot.stop()
        except Exception:
            log.exception("HardwareEnv: stopping the robot at close failed")
        finally:
            self.robot.close()
            for t in self.tactile.values():
                try:
                    t.close()
                except Exception:
                    log.exception("HardwareEnv: closing a tactile driver failed")
        if self._handle_signals:
            _signals.unregister(self)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Stop the robot, close every driver (also after a fault)."""
        self._close_drivers()
        super().close(raise_if_closed=raise_if_closed)

    def __enter__(self) -> "HardwareEnv":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close(raise_if_closed=False)

    # ------------------------------------------------------------------ the page task's arm (as PageFlipEnv)
    def _page_only(self, name: str) -> None:
        if self.task != "page":
            raise AttributeError(f"HardwareEnv.{name} exists for task 'page' only (this env's task is {self.task!r})")

    @property
    def arm(self):
        """The 3-joint planar arm (:class:`~tactrl.primitives.PlanarArm`; task ``page``)."""
        self._page_only("arm")
        return self.world.arm()

    @property
    def geometry(self):
        """The page's flip geometry (:class:`~tactrl.primitives.FlipGeometry`; task ``page``)."""
        self._page_only("geometry")
        return self.world.geometry()

    @property
    def home_joints(self) -> np.ndarray:
        """J2, J4, J6 at the start of an episode ``[3]`` (rad; task ``page``)."""
        self._page_only("home_joints")
        return self.world.home()

    def mjcf_attachments(self) -> list[tuple[str, bytes, str]]:
        """No MJCF to embed in a recording: a robot is not a MuJoCo model (the sim envs return theirs)."""
        return []

    def params_dict(self) -> dict[str, Any]:
        """Task, protocol, limits and drivers, for recordings and summaries."""
        return {"task": self.task, "world": asdict(self.world), "limits": asdict(self.limits),
                "robot": {"driver": type(self.robot).__name__, "state_keys": {k: list(v) for k, v in
                                                                              self.robot.state_keys.items()}},
                "tactile": {n: type(t).__name__ for n, t in self.tactile.items()}}


def _spec(shape: tuple[int, ...], dtype: Any):
    dtype = np.dtype(dtype)
    if dtype == np.bool_:
        return Binary(n=int(np.prod(shape)), shape=tuple(shape), dtype=torch.bool)
    return Unbounded(shape=tuple(shape), dtype=torch.float32 if dtype.kind == "f" else torch.int64)


def _sleep_until(deadline: float) -> None:
    """Sleep until ``deadline`` (time.monotonic)."""
    left = deadline - time.monotonic()
    while left > 0:
        time.sleep(left)
        left = deadline - time.monotonic()
