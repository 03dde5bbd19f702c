"""The MuJoCo worlds as the loopback server's robots: each tick advances the sim env by one short step under
the command in force, through the envs' public API (``reset`` with a reset seed, ``step``, ``place_grasp``).

A served world is the robot *and* its scene: its controller clips commands to its own limits (the sim's speed
clip, workspace projection and joint limits), it reports privileged ground truth (what motion capture would
give) when asked to, and it has no safety layer of its own beyond those: that is the client's job.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from ..envs import (
    CABLE_STATE_KEYS, PAGE_STATE_KEYS, PAGE_TACTILE_KEYS, CableEnv, CableWorldParams, PageFlipEnv, PageWorldParams,
    PolarWorkspace,
)

_FOREVER = 2**31 - 1  # the served env never ends an episode by itself


def _interp_chunks(steps_per_tick: int) -> int:
    """Mocap updates per tick: one per >= 5 physics steps, as the sim's 20 per 100."""
    best = 1
    for d in range(1, steps_per_tick + 1):
        if steps_per_tick % d == 0 and steps_per_tick // d >= 5:
            best = d
    return best


class ServedWorld:
    """What the loopback server needs of a world."""

    task: str
    dim: int
    mode: str
    tick_s: float

    def info(self) -> dict[str, Any]: ...
    def reset(self, seed: int) -> None: ...
    def tick(self, command: np.ndarray | None) -> None: ...
    def clip(self, command: np.ndarray) -> np.ndarray: ...
    def state(self) -> dict[str, Any]: ...
    def tactile(self) -> dict[str, np.ndarray]: ...
    def move_to(self, position: np.ndarray, duration_s: float) -> None: ...
    def close(self) -> None: ...


class ServedCable(ServedWorld):
    """The cable world at ``tick_hz`` (50 Hz: 10 physics steps of 2 ms per tick); commands: gripper velocity."""

    task, dim, mode = "cable", 2, "velocity"

    def __init__(self, world: dict | None = None, gelsight: dict | None = None, tick_hz: float = 50.0,
                 privileged: bool = True, seed: int = 0) -> None:
        base = CableWorldParams(**(world or {}))
        steps = round(1.0 / (tick_hz * base.timestep_s))
        w = CableWorldParams(**{**asdict(base), "control_hz": float(tick_hz), "episode_steps": _FOREVER,
                                "interp_chunks": _interp_chunks(steps)})
        self.env = CableEnv(world=w, gelsight=gelsight, seed=seed)
        self.tick_s = w.step_s
        self.privileged = bool(privileged)
        self._td: TensorDict | None = None
        self._flags = {"slipped": False, "unstable": False}
        self._seq = 0
        self._frame_time = 0.0

    def info(self) -> dict[str, Any]:
        w = self.env.world
        keys = {k: list(s) for k, s in CABLE_STATE_KEYS.items() if k != "gripper_xy"} if self.privileged else {}
        return {"task": self.task, "dim": self.dim, "mode": self.mode, "tick_hz": 1.0 / self.tick_s,
                "state_keys": keys, "tactile_keys": {"markers": [[self.env.sensor.num_markers, 2], "float32"]},
                "referenced": ["markers"], "marker_grid_mm": self.env.sensor.markers_mm,
                "controller": {"max_speed_m_per_s": w.max_speed_m_per_s, "d_min_m": w.d_min_m, "d_max_m": w.d_max_m,
                               "alpha_min_deg": w.alpha_min_deg, "alpha_max_deg": w.alpha_max_deg},
                "world": asdict(w)}

    def reset(self, seed: int) -> None:
        self._td = self.env.reset(TensorDict({("meta", "reset_seed"): torch.tensor([int(seed)])}, batch_size=[]))
        self._flags = {"slipped": False, "unstable": False}
        self._new_frame()

    def _new_frame(self) -> None:
        import time

        self._seq += 1
        self._frame_time = time.time()

    def clip(self, command: np.ndarray) -> np.ndarray:
        vmax = self.env.world.max_speed_m_per_s
        speed = float(np.linalg.norm(command))
        return command * (vmax / speed) if speed > vmax else command

    def tick(self, command: np.ndarray | None) -> None:
        if self._td is None:
            self.reset(0)
        if self._flags["unstable"]:
            return  # a blown-up world waits for the next episode
        u = np.zeros(2) if command is None else command
        td = self._td.clone(False)
        td.set("action", torch.as_tensor(u, dtype=torch.float32))
        out = self.env.step(td)["next"]
        self._td = out
        self._flags["slipped"] |= bool(out["safety", "slipped"].item())
        self._flags["unstable"] |= bool(out["safety", "unstable"].item())
        self._new_frame()

    def state(self) -> dict[str, Any]:
        td = self._td
        extra = {}
        if self.privileged:
            extra = {k: td["state", k].numpy().astype(np.float64) for k in ("cable_length", "cable_angle",
                                                                              "cable_tension")}
        flags, self._flags = dict(self._flags), {"slipped": False, "unstable": self._flags["unstable"]}
        return {"position": td["state", "gripper_xy"].numpy().astype(np.float64),
                "velocity": td["safety", "applied_action"].numpy().astype(np.float64), "extra": extra,
                "flags": flags}

    def tactile(self) -> dict[str, Any]:
        return {"data": {"markers": self._td["tactile", "markers"].numpy()}, "time": self._frame_time,
                "seq": self._seq}

    def move_to(self, position: np.ndarray, duration_s: float) -> None:
        d, alpha = PolarWorkspace.to_polar(np.asarray(position, dtype=np.float64))
        self.env.place_grasp(d, alpha, seconds=max(float(duration_s), 2 * self.tick_s))
        self.tick(None)  # a fresh observation at rest there

    def close(self) -> None:
        self.env.close()


class ServedPage(ServedWorld):
    """The page world at its own 100 Hz; commands: joint position targets (rad), clipped to the joint limits."""

    task, dim, mode = "page", 3, "position"

    def __init__(self, world: dict | None = None, biotac: dict | None = None, page: str | None = None,
                 privileged: bool = True, seed: int = 0, max_joint_speed_rad_per_s: float = 3.0) -> None:
        base = PageWorldParams(**(world or {}))
        w = PageWorldParams(**{**asdict(base), "episode_steps": _FOREVER})
        self.env = PageFlipEnv(world=w, biotac=biotac, page=page, seed=seed,
                               max_joint_speed_rad_per_s=max_joint_speed_rad_per_s)
        self.tick_s = self.env.world.step_s
        self.privileged = bool(privileged)
        self._td: TensorDict | None = None
        self._target = self.env.home_joints.copy()
        self._unstable = False
        self._seq = 0
        self._frame_time = 0.0

    def info(self) -> dict[str, Any]:
        lim = self.env.joint_limits
        return {"task": self.task, "dim": self.dim, "mode": self.mode, "tick_hz": 1.0 / self.tick_s,
                "state_keys": {k: list(s) for k, s in PAGE_STATE_KEYS.items()} if self.privileged else {},
                "tactile_keys": {k: [list(s), "float32"] for k, s in PAGE_TACTILE_KEYS.items()}, "referenced": [],
                "home": self.env.home_joints, "controller": {"joint_low_rad": lim[:, 0], "joint_high_rad": lim[:, 1],
                                                           "max_joint_speed_rad_per_s": self.env.max_joint_speed},
                "world": asdict(self.env.world)}

    def reset(self, seed: int) -> None:
        self._td = self.env.reset(TensorDict({("meta", "reset_seed"): torch.tensor([int(seed)])}, batch_size=[]))
        self._target = self._td["safety", "applied_action"].numpy().astype(np.float64)
        self._unstable = False
        self._new_frame()

    def _new_frame(self) -> None:
        import time

        self._seq += 1
        self._frame_time = time.time()

    def clip(self, command: np.ndarray) -> np.ndarray:
        lim = self.env.joint_limits
        return np.clip(command, lim[:, 0], lim[:, 1])

    def tick(self, command: np.ndarray | None) -> None:
        if self._td is None:
            self.reset(0)
        if self._unstable:
            return
        target = self._target if command is None else command
        td = self._td.clone(False)
        td.set("action", torch.as_tensor(target, dtype=torch.float32))
        out = self.env.step(td)["next"]
        self._td = out
        self._target = out["safety", "applied_action"].numpy().astype(np.float64)
        self._unstable |= bool(out["safety", "unstable"].item())
        self._new_frame()

    def state(self) -> dict[str, Any]:
        td = self._td
        extra = {k: td["state", k].numpy().astype(np.float64) for k in PAGE_STATE_KEYS} if self.privileged else {}
        return {"position": td["joints", "pos"].numpy().astype(np.float64),
                "velocity": td["joints", "vel"].numpy().astype(np.float64), "extra": extra,
                "flags": {"unstable": self._unstable}, "target": self._target}

    def tactile(self) -> dict[str, Any]:
        return {"data": {k: self._td["tactile", k].numpy() for k in PAGE_TACTILE_KEYS}, "time": self._frame_time,
                "seq": self._seq}

    def move_to(self, position: np.ndarray, duration_s: float) -> None:
        goal = self.clip(np.asarray(position, dtype=np.float64))
        start = self._target.copy()
        n = max(int(math.ceil(float(duration_s) / self.tick_s)), 1)
        for k in range(1, n + 1):  # a straight joint-space ramp; the sim's rate clip holds it to 3 rad/s
            self.tick(start + (goal - start) * (k / n))
        for _ in range(int(math.ceil(np.max(np.abs(goal - self._target)) / (self.env.max_joint_speed * self.tick_s)))):
            self.tick(goal)

    def close(self) -> None:
        self.env.close()


def make_world(task: str, options: dict[str, Any]) -> ServedWorld:
    if task == "cable":
        return ServedCable(**options)
    if task == "page":
        return ServedPage(**options)
    raise ValueError(f"loopback task must be 'cable' or 'page', got {task!r}")
