"""Safety limits of each task, validated at construction: finite, positive, ordered — naming the field.

A NaN limit would make every comparison false (a clamp ``min(x, nan)`` silently passes ``x`` in some code,
and ``np.clip`` turns the command into NaN); a negative one inverts a clamp. So a limit is accepted only
when it is a finite number of the right sign, and every (low, high) pair only when ``low < high``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ._errors import LimitError

# JACO2 joint limits of the planar page arm (tactrl.primitives.JACO_LIMITS_DEG), rad
_PAGE_LOW = [math.radians(v) for v in (-43.0, -150.0, -115.0)]
_PAGE_HIGH = [math.radians(v) for v in (223.0, 150.0, 115.0)]


def _number(owner: str, name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise LimitError(f"{owner}.{name} must be a number, got {value!r}", field=f"{owner}.{name}") from None
    if not math.isfinite(x):
        raise LimitError(f"{owner}.{name} must be finite, got {value!r} (a NaN or inf limit would disable its "
                         "clamp)", field=f"{owner}.{name}")
    return x


def positive(owner: str, name: str, value: Any) -> float:
    x = _number(owner, name, value)
    if not x > 0:
        raise LimitError(f"{owner}.{name} must be > 0, got {value!r} (zero or negative would stop or invert "
                         "its clamp)", field=f"{owner}.{name}")
    return x


def ordered(owner: str, low_name: str, high_name: str, low: Any, high: Any) -> tuple[float, float]:
    lo, hi = _number(owner, low_name, low), _number(owner, high_name, high)
    if not lo < hi:
        raise LimitError(f"{owner}.{low_name} < {owner}.{high_name} required, got {lo} and {hi}",
                         field=f"{owner}.{high_name}")
    return lo, hi


@dataclass
class CableLimits:
    """Limits on the cable task's planar gripper velocity commands (defaults: the sim's, conf/env/cable.yaml).

    The workspace is the sim's annular sector around the anchor: d in [d_min_m, d_max_m] (m), alpha in
    [alpha_min_deg, alpha_max_deg] (deg); ``watchdog_s``: the robot is stopped when no fresh command came
    for this long (MoveIt Servo's 0.1 s).
    """

    max_speed_m_per_s: float = 0.05
    max_accel_m_per_s2: float = 0.5  # the §3.4.2 sector switches (6 cm/s at most per 0.2 s step) stay under it
    d_min_m: float = 0.20
    d_max_m: float = 0.32
    alpha_min_deg: float = -60.0
    alpha_max_deg: float = 60.0
    watchdog_s: float = 0.1

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("max_speed_m_per_s", "max_accel_m_per_s2", "d_min_m", "d_max_m", "watchdog_s"):
            setattr(self, name, positive(o, name, getattr(self, name)))
        self.d_min_m, self.d_max_m = ordered(o, "d_min_m", "d_max_m", self.d_min_m, self.d_max_m)
        self.alpha_min_deg, self.alpha_max_deg = ordered(o, "alpha_min_deg", "alpha_max_deg", self.alpha_min_deg,
                                                         self.alpha_max_deg)
        if not (-180.0 < self.alpha_min_deg and self.alpha_max_deg < 180.0):
            raise LimitError(f"{o}.alpha_min_deg, alpha_max_deg must lie in (-180, 180), got {self.alpha_min_deg}, "
                             f"{self.alpha_max_deg}", field=f"{o}.alpha_max_deg")


@dataclass
class PageLimits:
    """Limits on the page task's joint position targets (J2, J4, J6): joint range (rad), joint speed
    (rad/s, the sim's 3 rad/s rate clip), joint acceleration (rad/s^2) and the command watchdog (s)."""

    joint_low_rad: list[float] = field(default_factory=lambda: list(_PAGE_LOW))
    joint_high_rad: list[float] = field(default_factory=lambda: list(_PAGE_HIGH))
    max_joint_speed_rad_per_s: float = 3.0
    max_joint_accel_rad_per_s2: float = 100.0  # the §2.4.3 demonstrations need < 25 (tests/hardware/test_safety.py)
    watchdog_s: float = 0.1

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("max_joint_speed_rad_per_s", "max_joint_accel_rad_per_s2", "watchdog_s"):
            setattr(self, name, positive(o, name, getattr(self, name)))
        low, high = list(self.joint_low_rad), list(self.joint_high_rad)
        if len(low) != 3 or len(high) != 3:
            raise LimitError(f"{o}.joint_low_rad and joint_high_rad must have 3 entries (J2, J4, J6), got "
                             f"{len(low)} and {len(high)}", field=f"{o}.joint_low_rad")
        pairs = [ordered(o, f"joint_low_rad[{i}]", f"joint_high_rad[{i}]", lo, hi) for i, (lo, hi) in
                 enumerate(zip(low, high))]
        self.joint_low_rad = [p[0] for p in pairs]
        self.joint_high_rad = [p[1] for p in pairs]

    @property
    def box(self) -> np.ndarray:
        """``[3, 2]`` (low, high) rad."""
        return np.stack([self.joint_low_rad, self.joint_high_rad], axis=-1)


def limits_dict(limits: CableLimits | PageLimits) -> dict[str, Any]:
    return {f.name: getattr(limits, f.name) for f in fields(limits)}
