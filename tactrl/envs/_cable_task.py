"""The elastic-cable task's interface (dissertation §3.4.1–3.4.2), defined once for its sim env
(:class:`~tactrl.envs.CableEnv`) and its hardware env (:class:`~tactrl.hardware.HardwareEnv`, task ``cable``):
the specs, and one observation frame from plain arrays (turned into outputs by :mod:`tactrl.envs._task`).

Legend: o_t -> ``"observation"`` ``[260]`` (the marker field flattened, mm), ``("tactile","markers")``
``[130, 2]`` (mm), u_t -> ``"action"`` ``[2]`` (planar gripper velocity, m/s, bounded by ``max_speed``),
d -> ``("state","cable_length")`` (m), alpha -> ``("state","cable_angle")`` (rad), T ->
``("state","cable_tension")`` (N), ``("state","gripper_xy")`` ``[2]`` (m).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded

from ._task import F32, Frame, frame_tail, state_spec, task_spec_tail, task_specs

# privileged ground truth ("state", k) -> shape, in the sim env's order; a hardware env carries the ones its
# drivers provide
CABLE_STATE_KEYS: dict[str, tuple[int, ...]] = {
    "cable_length": (1,), "cable_angle": (1,), "cable_tension": (1,), "gripper_xy": (2,),
}
CABLE_SAFETY_FLAGS: tuple[str, ...] = ("projected", "clipped", "slipped", "unstable")
CABLE_ACTION_DIM = 2


def cable_specs(
    num_markers: int,
    max_speed_m_per_s: float,
    state_keys: Mapping[str, Sequence[int]] | None = None,
    safety_flags: Sequence[str] = CABLE_SAFETY_FLAGS,
    wall_time: bool = False,
    pixels_hw: tuple[int, int] | None = None,
    tactile_extra: Mapping[str, TensorSpec] | None = None,
) -> dict[str, TensorSpec]:
    """``{"observation": ..., "action": ..., "reward": ..., "done": ...}`` specs of the cable task (unbatched).

    Args:
        num_markers: M (130 for the 10 x 13 grid); ``"observation"`` is ``[2M]``.
        max_speed_m_per_s: bound of ``"action"`` and ``("safety","applied_action")``.
        state_keys: the privileged ``("state", k)`` keys present, name -> shape (default: all of
            :data:`CABLE_STATE_KEYS`; ``{}``: none, and no ``"state"`` entry at all). Known keys keep the sim's
            order and shapes.
        safety_flags: the ``("safety", flag)`` ``[1]`` bool flags (the sim's four, plus any a hardware env adds).
        wall_time: add ``("time","wall")`` and ``("time","jitter")`` (hardware).
        pixels_hw: add ``"pixels"`` ``[H, W, 3]`` uint8.
        tactile_extra: further ``("tactile", k)`` specs (e.g. a tracker's ``lost`` flags).
    """
    m = int(num_markers)
    vmax = float(max_speed_m_per_s)
    tactile = Composite(markers=Unbounded(shape=(m, 2), dtype=F32))
    for k, spec in (tactile_extra or {}).items():
        tactile[k] = spec
    obs = Composite(observation=Unbounded(shape=(2 * m,), dtype=F32), tactile=tactile)
    state_keys = CABLE_STATE_KEYS if state_keys is None else state_keys
    if state_keys:
        obs["state"] = state_spec(state_keys, CABLE_STATE_KEYS)
    velocity = lambda: Bounded(low=-vmax, high=vmax, shape=(2,), dtype=F32)  # noqa: E731
    return task_specs(task_spec_tail(obs, velocity(), safety_flags, wall_time, pixels_hw), velocity())


def cable_frame(
    markers_mm: np.ndarray,
    applied_action: np.ndarray,
    flags: Mapping[str, Any],
    time_s: float,
    episode_seed: int,
    state: Mapping[str, Any] | None = None,
    *,
    safety_flags: Sequence[str] = CABLE_SAFETY_FLAGS,
    wall_s: float | None = None,
    jitter_s: float | None = None,
    tactile_extra: Mapping[str, Any] | None = None,
    pixels: np.ndarray | None = None,
) -> Frame:
    """One observation of the cable task as a frame ``{key tuple: numpy value}`` (see :mod:`tactrl.envs._task`).

    Args:
        markers_mm: ``[M, 2]`` marker displacement from the reference frame (mm); ``"observation"`` is it flattened.
        applied_action: ``[2]`` the velocity actually executed (m/s).
        flags: ``("safety", name)`` values; names in ``safety_flags`` missing here are False.
        time_s: seconds since the episode started; ``wall_s`` / ``jitter_s`` on hardware.
        state: privileged values ``{name: value}`` in their spec shapes (scalars fill ``[1]``); keys the spec
            lacks are ignored.
        tactile_extra: further ``("tactile", k)`` values (the spec's ``tactile_extra``).
    """
    markers = np.asarray(markers_mm)
    frame: Frame = {("observation",): markers.reshape(-1), ("tactile", "markers"): markers}
    for k, v in (tactile_extra or {}).items():
        frame[("tactile", k)] = v
    if state:
        for k, v in state.items():
            frame[("state", k)] = v
    return frame_tail(frame, applied_action, flags, safety_flags, time_s, episode_seed, wall_s, jitter_s, pixels)
