"""GelSight marker tracking from camera images: the 130 x 2 displacement field a real sensor gives.

Per frame: the gel's illumination is estimated by a grey-level closing (which erases the dark markers), the
markers are what lies ``threshold`` below it, each connected blob's centroid is weighted by how far each
pixel lies below the threshold (sub-pixel, and free of pixel-locking at the blob's rim), and the blobs are
matched to the markers' last positions by a minimum-cost assignment within ``search_radius_px``. A marker
with no blob in reach is *lost*: its displacement holds its last tracked value and its ``lost`` flag is set
(the sim GelSight's dropout does the same); it is found again when a blob comes back within reach.

Legend: p_i^ref -> the reference centroid of marker i (px), taken by :meth:`MarkerTracker.set_reference`
at reset; p_i(t) -> its tracked centroid (px); s -> ``px_per_mm``; u_i(t) = (p_i(t) - p_i^ref) / s ->
``("tactile","markers")`` (mm). Image x (right) is the pad's x, image y (down) the pad's y, and markers are
numbered row-major like :func:`~tactrl.sensors.marker_grid_mm` (x fastest).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gelsight import marker_grid_mm


class TrackingError(ValueError):
    """A frame the tracker cannot use: missing, black / without contrast, or no marker grid in it."""

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason  # "missing" | "black" | "grid"


@dataclass
class TrackerParams:
    """Marker grid, camera scale and detection settings (units in the names)."""

    rows: int = 10  # 10 x 13 = 130 markers (§3.4.2)
    cols: int = 13
    spacing_mm: float = 1.5
    px_per_mm: float = 25.0  # camera scale on the gel (640 x 480 px over ~25 x 19 mm)
    marker_radius_px: float = 4.0  # about: sizes the background closing and the blob-area window
    threshold: float = 25.0  # grey levels below the background that count as marker
    search_radius_px: float | None = None  # None: 0.45 x the marker spacing in px
    black_level: float = 15.0  # a frame whose mean grey is below this is black
    min_contrast: float = 3.0  # ... or whose grey-level std is below this (a blank, covered or saturated view)

    def __post_init__(self) -> None:
        for name in ("rows", "cols"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"TrackerParams.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("spacing_mm", "px_per_mm", "marker_radius_px", "threshold"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"TrackerParams.{name} must be finite and > 0, got {getattr(self, name)!r}")
        if self.search_radius_px is not None and not (np.isfinite(self.search_radius_px) and self.search_radius_px > 0):
            raise ValueError(f"TrackerParams.search_radius_px must be finite and > 0, got {self.search_radius_px!r}")

    @property
    def num_markers(self) -> int:
        return int(self.rows) * int(self.cols)

    @property
    def spacing_px(self) -> float:
        return self.spacing_mm * self.px_per_mm

    @property
    def radius_px(self) -> float:
        return self.search_radius_px if self.search_radius_px is not None else 0.45 * self.spacing_px


def _cv2():
    try:
        import cv2
    except ImportError as err:  # pragma: no cover - a dependency of tactrl
        raise ImportError("marker tracking needs OpenCV: pip install opencv-python-headless") from err
    return cv2


def to_gray(frame: np.ndarray | None) -> np.ndarray:
    """``[H, W]`` or ``[H, W, 3]`` (BGR) frame -> ``[H, W]`` uint8 grey; None / empty -> :class:`TrackingError`."""
    if frame is None or np.asarray(frame).size == 0:
        raise TrackingError("no camera frame (the device or file gave none)", "missing")
    frame = np.asarray(frame)
    if frame.ndim == 3:
        frame = _cv2().cvtColor(frame, _cv2().COLOR_BGR2GRAY if frame.shape[2] == 3 else _cv2().COLOR_BGRA2GRAY)
    if frame.ndim != 2:
        raise TrackingError(f"a camera frame must be [H, W] or [H, W, 3], got {list(frame.shape)}", "missing")
    if frame.dtype != np.uint8:
        frame = np.clip(np.round(frame), 0, 255).astype(np.uint8)
    return frame


def detect_markers(frame: np.ndarray, params: TrackerParams) -> np.ndarray:
    """Centroids ``[K, 2]`` (x, y px, sub-pixel) of the dark blobs in ``frame``."""
    cv2 = _cv2()
    gray = to_gray(frame)
    mean, std = (float(v[0, 0]) for v in cv2.meanStdDev(gray))
    if mean < params.black_level or std < params.min_contrast:
        raise TrackingError(f"black or blank frame (mean grey {mean:.1f}, std {std:.1f}; black_level="
                            f"{params.black_level}, min_contrast={params.min_contrast})", "black")
    k = int(2 * np.ceil(2 * params.marker_radius_px) + 1)  # a closing wider than a marker erases it: the gel's shading
    background = cv2.morphologyEx(gray, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)))
    below = cv2.subtract(background, gray)  # how far below the background, saturating uint8
    mask = (below > params.threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return np.zeros((0, 2))
    ys, xs = np.nonzero(mask)
    lab = labels[ys, xs]
    weight = below[ys, xs].astype(np.float64) - params.threshold  # 0 at the rim: no pixel locking
    total = np.bincount(lab, weights=weight, minlength=n)
    cx = np.bincount(lab, weights=weight * xs, minlength=n)
    cy = np.bincount(lab, weights=weight * ys, minlength=n)
    area = stats[:, cv2.CC_STAT_AREA]
    r = params.marker_radius_px
    ok = (area >= max(0.15 * np.pi * r * r, 3)) & (area <= 4.0 * np.pi * r * r) & (total > 0)
    ok[0] = False  # the background label
    return np.stack([cx[ok] / total[ok], cy[ok] / total[ok]], axis=-1)


class MarkerTracker:
    """Tracks the ``rows x cols`` marker grid through frames (see the module docstring).

    :meth:`set_reference` at reset (all markers visible); :meth:`track` per frame ->
    ``(displacement [M, 2] mm, lost [M] bool)``.
    """

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = params if params is not None else TrackerParams()
        p = self.params
        self.markers_mm = marker_grid_mm(int(p.rows), int(p.cols), p.spacing_mm)  # the pad grid, [M, 2] mm
        self.reference_px: np.ndarray | None = None
        self._last_px: np.ndarray | None = None
        self._last_disp = np.zeros((p.num_markers, 2))

    @property
    def num_markers(self) -> int:
        return self.params.num_markers

    def set_reference(self, frame: np.ndarray) -> np.ndarray:
        """Take ``frame`` as the reference (zero displacement): every marker must be found. Returns ``[M, 2]`` px."""
        p = self.params
        pts = detect_markers(frame, p)
        rows, cols = int(p.rows), int(p.cols)
        if len(pts) != rows * cols:
            raise TrackingError(f"reference frame: found {len(pts)} markers, expected {rows} x {cols} = {rows * cols} "
                                "(check TrackerParams.threshold / marker_radius_px, and that the gel is in view)",
                                "grid")
        pts = pts[np.argsort(pts[:, 1], kind="stable")]
        grid = pts.reshape(rows, cols, 2)
        grid = np.take_along_axis(grid, np.argsort(grid[..., 0], axis=1)[..., None], axis=1)
        # each row's markers must lie closer to their own row than to the next (an axis-aligned grid)
        row_y = grid[..., 1].mean(axis=1)
        if rows > 1 and (np.ptp(grid[..., 1], axis=1).max() > 0.5 * np.min(np.diff(row_y))):
            raise TrackingError("reference frame: the markers do not form an axis-aligned grid of rows", "grid")
        self.reference_px = grid.reshape(-1, 2)
        self._last_px = self.reference_px.copy()
        self._last_disp = np.zeros((rows * cols, 2))
        return self.reference_px.copy()

    def set_reference_positions(self, positions_px: np.ndarray) -> None:
        """Replace the reference centroids ``[M, 2]`` (px), e.g. by a mean over several tracked frames."""
        ref = np.asarray(positions_px, dtype=np.float64)
        if ref.shape != (self.num_markers, 2) or not np.isfinite(ref).all():
            raise ValueError(f"reference positions must be finite [{self.num_markers}, 2], got {list(ref.shape)}")
        self.reference_px = ref.copy()
        if self._last_px is None:
            self._last_px = ref.copy()
        self._last_disp = (self._last_px - ref) / self.params.px_per_mm

    def track(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(displacement [M, 2] mm, lost [M] bool)`` for ``frame`` (a lost marker holds its last value)."""
        if self.reference_px is None or self._last_px is None:
            raise RuntimeError("MarkerTracker.set_reference(frame) must be called (at reset) before track()")
        from scipy.optimize import linear_sum_assignment

        p = self.params
        pts = detect_markers(frame, p)
        m = self.num_markers
        lost = np.ones(m, dtype=bool)
        if len(pts):
            cost = np.linalg.norm(self._last_px[:, None, :] - pts[None, :, :], axis=-1)  # [M, K]
            big = 1e6
            rows, cols = linear_sum_assignment(np.where(cost <= p.radius_px, cost, big))
            keep = cost[rows, cols] <= p.radius_px
            rows, cols = rows[keep], cols[keep]
            self._last_px[rows] = pts[cols]
            lost[rows] = False
            self._last_disp[rows] = (pts[cols] - self.reference_px[rows]) / p.px_per_mm
        return self._last_disp.copy(), lost


def render_markers(positions_px: np.ndarray, shape: tuple[int, int] = (480, 640), radius_px: float = 4.0,
                   edge_px: float = 0.7, background: float = 190.0, depth: float = 140.0, noise_std: float = 2.0,
                   shading: float = 20.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """A synthetic GelSight frame ``[H, W]`` uint8: dark discs with soft edges (``0.5 (1 - tanh((r - R) / w))``,
    evaluated at pixel centres) at ``positions_px`` ``[M, 2]`` (x, y px) on a shaded bright gel, plus noise.
    For testing trackers against known marker positions."""
    h, w = int(shape[0]), int(shape[1])
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    img = background + shading * ((xx / w - 0.5) + 0.5 * (yy / h - 0.5))  # uneven illumination
    half = int(np.ceil(radius_px + 6 * edge_px)) + 1
    for x, y in np.asarray(positions_px, dtype=np.float64):
        x0, x1 = max(int(x) - half, 0), min(int(x) + half + 1, w)
        y0, y1 = max(int(y) - half, 0), min(int(y) + half + 1, h)
        if x0 >= x1 or y0 >= y1:
            continue
        r = np.hypot(xx[y0:y1, x0:x1] - x, yy[y0:y1, x0:x1] - y)
        img[y0:y1, x0:x1] -= depth * 0.5 * (1.0 - np.tanh((r - radius_px) / edge_px))
    if noise_std > 0:
        rng = np.random.default_rng(0) if rng is None else rng
        img = img + rng.normal(0.0, noise_std, size=img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def grid_positions_px(params: TrackerParams, shape: tuple[int, int] = (480, 640),
                      displacement_mm: np.ndarray | None = None) -> np.ndarray:
    """Marker centres ``[M, 2]`` (x, y px) of the grid centred in an image of ``shape``, displaced by
    ``displacement_mm`` ``[M, 2]`` (pad frame, mm)."""
    grid = marker_grid_mm(int(params.rows), int(params.cols), params.spacing_mm)
    if displacement_mm is not None:
        grid = grid + np.asarray(displacement_mm, dtype=np.float64)
    return grid * params.px_per_mm + np.array([shape[1] / 2.0, shape[0] / 2.0])
