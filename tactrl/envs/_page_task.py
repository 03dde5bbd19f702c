"""The page-flipping task's interface (dissertation §2.4.3, §2.5.1), defined once for its sim env
(:class:`~tactrl.envs.PageFlipEnv`, step path and open-loop fast path alike) and its hardware env
(:class:`~tactrl.hardware.HardwareEnv`, task ``page``): the specs, and one observation frame from plain arrays
(turned into outputs by :mod:`tactrl.envs._task`).

Legend: q -> ``("joints","pos")`` ``[3]`` (J2, J4, J6, rad), q' -> ``("joints","vel")`` (rad/s), u_t ->
``"action"`` ``[3]`` (joint position targets, rad, inside the joint limits), P_dc, P_ac, E, T_dc, T_ac ->
``("tactile", pdc | pac | electrodes | tdc | tac)`` (12-bit counts, fingers (top, bottom)); the binder markers
(what D_markers of eq. 2.20 integrates, :func:`tactrl.sensors.binder_displacement_mm`) ->
``("state","binder_marker_yz")`` ``[3, 2]`` (y–z displacement since reset, m) and ``("state","binder_markers")``
``[3]`` (its norms, m); ``("state","page_angle")`` ``[1]`` (rad); ``("state","pinch_pos")`` ``[3]`` (y, z m,
phi rad).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded

from ..sensors import BioTacModel
from ._task import F32, Frame, frame_tail, state_spec, task_spec_tail, task_specs

FINGERS = ("top", "bottom")  # named by where they are at home (above / below the page)
JOINTS = ("J2", "J4", "J6")
NUM_ELECTRODES = BioTacModel.num_electrodes  # 19
PAC_SAMPLES = BioTacModel.pac_samples  # 22 per 10 ms step: 2200 Hz
COUNTS_MAX = 4095.0  # 12-bit counts
PAGE_TACTILE_KEYS: dict[str, tuple[int, ...]] = {
    "pdc": (len(FINGERS),), "pac": (len(FINGERS), PAC_SAMPLES), "electrodes": (len(FINGERS), NUM_ELECTRODES),
    "tdc": (len(FINGERS),), "tac": (len(FINGERS),),
}
# privileged ground truth ("state", k) -> shape, in the sim env's order; a hardware env has the ones its
# drivers provide (motion capture)
PAGE_STATE_KEYS: dict[str, tuple[int, ...]] = {
    "binder_markers": (3,), "binder_marker_yz": (3, 2), "page_angle": (1,), "pinch_pos": (3,),
}
PAGE_SAFETY_FLAGS: tuple[str, ...] = ("clipped", "unstable")
PAGE_ACTION_DIM = 3
_TACTILE_FRAME_KEYS = tuple((k, ("tactile", k)) for k in PAGE_TACTILE_KEYS)


def page_specs(
    joint_limits_rad: np.ndarray,
    state_keys: Mapping[str, Sequence[int]] | None = None,
    safety_flags: Sequence[str] = PAGE_SAFETY_FLAGS,
    wall_time: bool = False,
    pixels_hw: tuple[int, int] | None = None,
) -> dict[str, TensorSpec]:
    """``{"observation": ..., "action": ..., "reward": ..., "done": ...}`` specs of the page task (unbatched).

    Args:
        joint_limits_rad: ``[3, 2]`` (low, high) per joint: bounds of ``"action"`` and ``applied_action``.
        state_keys: privileged ``("state", k)`` keys present, name -> shape (default: all of
            :data:`PAGE_STATE_KEYS`; ``{}``: none, and no ``"state"`` entry). Known keys keep the sim's order and
            shapes.
        safety_flags: the ``("safety", flag)`` ``[1]`` bool flags (the sim's two, plus any a hardware env adds).
        wall_time: add ``("time","wall")`` and ``("time","jitter")`` (hardware).
        pixels_hw: add ``"pixels"`` ``[H, W, 3]`` uint8.
    """
    lim = torch.as_tensor(np.asarray(joint_limits_rad, dtype=np.float32))
    counts = lambda shape: Bounded(low=0.0, high=COUNTS_MAX, shape=shape, dtype=F32)  # noqa: E731
    obs = Composite(
        tactile=Composite({k: counts(s) for k, s in PAGE_TACTILE_KEYS.items()}),
        joints=Composite(pos=Unbounded(shape=(3,), dtype=F32), vel=Unbounded(shape=(3,), dtype=F32)),
    )
    state_keys = PAGE_STATE_KEYS if state_keys is None else state_keys
    if state_keys:
        obs["state"] = state_spec(state_keys, PAGE_STATE_KEYS)
    joints = lambda: Bounded(low=lim[:, 0], high=lim[:, 1], shape=(3,), dtype=F32)  # noqa: E731
    return task_specs(task_spec_tail(obs, joints(), safety_flags, wall_time, pixels_hw), joints())


def page_frame(
    tactile: Mapping[str, np.ndarray],
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    applied_action: np.ndarray,
    flags: Mapping[str, Any],
    time_s: float,
    episode_seed: int,
    state: Mapping[str, Any] | None = None,
    *,
    safety_flags: Sequence[str] = PAGE_SAFETY_FLAGS,
    wall_s: float | None = None,
    jitter_s: float | None = None,
    pixels: np.ndarray | None = None,
) -> Frame:
    """One observation of the page task as a frame ``{key tuple: numpy value}`` (see :mod:`tactrl.envs._task`).

    Args:
        tactile: ``{pdc [2], pac [2, 22], electrodes [2, 19], tdc [2], tac [2]}`` counts.
        joint_pos, joint_vel: ``[3]`` (rad, rad/s).
        applied_action: ``[3]`` the joint targets actually sent (rad).
        flags: ``("safety", name)`` values; names in ``safety_flags`` missing here are False.
        time_s: seconds since the episode started; ``wall_s`` / ``jitter_s`` on hardware.
        state: privileged values ``{name: value}`` in their spec shapes (scalars fill ``[1]``); keys the spec
            lacks are ignored.
    """
    frame = {fkey: tactile[k] for k, fkey in _TACTILE_FRAME_KEYS}
    frame[("joints", "pos")] = joint_pos
    frame[("joints", "vel")] = joint_vel
    if state:
        for k, v in state.items():
            frame[("state", k)] = v
    return frame_tail(frame, applied_action, flags, safety_flags, time_s, episode_seed, wall_s, jitter_s, pixels)
