"""A GelSight read from a camera: an OpenCV capture device (``source=0``) or a video file, tracked by
:class:`~tactrl.sensors.MarkerTracker` into the sim's ``("tactile","markers")`` ``[130, 2]`` (mm) plus
``("tactile","lost")`` ``[130]`` (bool: the marker was not found in this frame and holds its last value)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..envs import coerce_params
from ..sensors import MarkerTracker, TrackerParams, TrackingError
from ._drivers import TactileDriver, TactileFrame
from ._errors import DriverError, FrameError


class GelSightCameraDriver(TactileDriver):
    """GelSight from frames: ``source`` an OpenCV device index, a video file or an image sequence pattern
    (``frames/%04d.png``), or a callable returning one frame per call (BGR or grey uint8; None: no frame).

    Args:
        source: see above.
        tracker: :class:`~tactrl.sensors.TrackerParams` (or a mapping of its fields).
        width, height: ask the device for this frame size (devices only; 0: leave it).
        reference_frames: frames averaged into the reference at reset: the first sets the grid, the others are
            tracked and the reference is the markers' mean position over all of them (less noise).
    """

    def __init__(self, source: int | str | Callable[[], np.ndarray | None] = 0,
                 tracker: TrackerParams | dict[str, Any] | None = None, width: int = 0, height: int = 0,
                 reference_frames: int = 1) -> None:
        super().__init__()
        if int(reference_frames) < 1:
            raise ValueError(f"GelSightCameraDriver.reference_frames must be >= 1, got {reference_frames!r}")
        self.source = source
        self.params = coerce_params(tracker, TrackerParams, "tracker")
        self.tracker = MarkerTracker(self.params)
        self.markers_mm = self.tracker.markers_mm
        self.width, self.height, self.reference_frames = int(width), int(height), int(reference_frames)
        m = self.params.num_markers
        self.keys = {"markers": ((m, 2), np.float32), "lost": ((m,), np.bool_)}
        self._cap = None
        self._seq = 0

    def _connect(self) -> None:
        if callable(self.source):
            return
        import cv2

        cap = cv2.VideoCapture(self.source)
        if not cap.isOpened():
            raise DriverError(f"GelSightCameraDriver: cannot open camera/video source {self.source!r}",
                              source=str(self.source))
        if self.width:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        if self.height:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        self._cap = cap

    def _close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def grab(self) -> np.ndarray:
        """The next frame; :class:`~tactrl.hardware.FrameError` when there is none."""
        if callable(self.source):
            frame = self.source()
        else:
            if self._cap is None:
                raise DriverError("GelSightCameraDriver: not connected")
            ok, frame = self._cap.read()
            frame = frame if ok else None
        if frame is None or np.asarray(frame).size == 0:
            raise FrameError(f"GelSightCameraDriver: no frame from {self.source!r} (end of file, or the camera gave "
                             "none)", reason="missing")
        self._seq += 1
        return frame

    def set_reference(self) -> None:
        try:
            self.tracker.set_reference(self.grab())
            if self.reference_frames > 1:
                fields = [self.tracker.track(self.grab())[0] for _ in range(self.reference_frames - 1)]
                shift = np.mean([np.zeros_like(fields[0]), *fields], axis=0)  # mean of the frames' positions
                self.tracker.set_reference_positions(self.tracker.reference_px + shift * self.params.px_per_mm)
        except TrackingError as err:
            raise FrameError(f"GelSightCameraDriver: reference frame unusable: {err}", reason=err.reason) from err

    def read(self) -> TactileFrame:
        frame = self.grab()
        t = time.time()
        try:
            disp, lost = self.tracker.track(frame)
        except TrackingError as err:
            raise FrameError(f"GelSightCameraDriver: {err}", reason=err.reason) from err
        return TactileFrame(data={"markers": disp.astype(np.float32), "lost": lost}, time_s=t, seq=self._seq)
