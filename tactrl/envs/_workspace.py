"""The cable world's workspace: an annular sector in (d, alpha) around the anchor point."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PolarWorkspace:
    """Grasp-point workspace ``d in [d_min, d_max]`` (m), ``alpha in [alpha_min, alpha_max]`` (rad).

    The sector is convex in (d, alpha), so moving along a straight line in those coordinates
    between two points inside it never leaves it (a Cartesian chord could cut the inner arc).
    """

    d_min: float
    d_max: float
    alpha_min: float
    alpha_max: float

    def __post_init__(self) -> None:
        if not 0 < self.d_min < self.d_max:
            raise ValueError(f"workspace needs 0 < d_min < d_max, got d_min={self.d_min}, d_max={self.d_max}")
        if not -math.pi < self.alpha_min < self.alpha_max < math.pi:
            raise ValueError(
                f"workspace needs -pi < alpha_min < alpha_max < pi, got {self.alpha_min}, {self.alpha_max}")

    @staticmethod
    def to_polar(xy: np.ndarray) -> tuple[float, float]:
        return float(math.hypot(xy[0], xy[1])), float(math.atan2(xy[1], xy[0]))

    @staticmethod
    def to_xy(d: float, alpha: float) -> np.ndarray:
        return np.array([d * math.cos(alpha), d * math.sin(alpha)])

    def contains(self, d: float, alpha: float, tol: float = 1e-9) -> bool:
        return (self.d_min - tol <= d <= self.d_max + tol) and (self.alpha_min - tol <= alpha <= self.alpha_max + tol)

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, bool]:
        """Closest point of the sector in (d, alpha) coordinates; ``(xy', moved)``."""
        d, alpha = self.to_polar(xy)
        d_c = min(max(d, self.d_min), self.d_max)
        a_c = min(max(alpha, self.alpha_min), self.alpha_max)
        moved = (d_c != d) or (a_c != alpha)
        return (self.to_xy(d_c, a_c) if moved else np.asarray(xy, dtype=np.float64)), moved

    def path(self, start_xy: np.ndarray, end_xy: np.ndarray, n: int) -> np.ndarray:
        """``n`` points ``[n, 2]`` from start (exclusive) to end (inclusive), linear in (d, alpha)."""
        d0, a0 = self.to_polar(start_xy)
        d1, a1 = self.to_polar(end_xy)
        s = np.arange(1, n + 1) / n
        d = d0 + (d1 - d0) * s
        a = a0 + (a1 - a0) * s
        return np.stack([d * np.cos(a), d * np.sin(a)], axis=-1)

    def limit_step(self, start_xy: np.ndarray, end_xy: np.ndarray, max_len: float) -> np.ndarray:
        """``end_xy`` pulled back along the (d, alpha) line from ``start_xy`` until the chord is <= ``max_len``.

        Both points inside the sector give a point inside it (the sector is convex in (d, alpha)).
        """
        start = np.asarray(start_xy, dtype=np.float64)
        end = np.asarray(end_xy, dtype=np.float64)
        chord = float(np.hypot(*(end - start)))
        if chord <= max_len:
            return end
        d0, a0 = self.to_polar(start)
        d1, a1 = self.to_polar(end)
        s = max_len / chord
        for _ in range(16):
            p = self.to_xy(d0 + (d1 - d0) * s, a0 + (a1 - a0) * s)
            length = float(np.hypot(*(p - start)))
            if length <= max_len:
                return p
            s *= max_len / length * (1 - 1e-9)
        return start
