"""Real camera frames as a Drake source: OpenCV VideoCapture -> `camera0.rgb_image`.

The port carries ImageRgba8U, exactly what the simulated RgbdSensor produces, so TagTilt
and everything after it cannot tell the rig from the simulation. Frames are undistorted
with the calibration (same camera matrix, see vision.intrinsics.Undistorter): wire
`source.intrinsics` (no distortion) into TagTilt.

Two ways to read, because live cameras and files behave differently:
- live (a device index or a stream URL): a background thread reads continuously and keeps
  only the newest frame, so the driver's frame queue never adds latency; each tick takes
  the newest frame if it is younger than max_frame_age (wall clock), else the camera is
  considered stalled;
- file (a path): one frame per tick, so a recorded video replays frame-exact at rate_hz.
When no usable frame exists (stalled or unplugged camera, end of file) the port carries a
BLACK image and `frames_missed` counts it: holding the last picture would show a tag that
looks current to TagTilt, while a black frame makes it report the tag not visible and lets
tilt_age grow, which is what the safety monitor watches.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.systems.framework import Context, LeafSystem, State
from pydrake.systems.sensors import ImageRgba8U

from tipdrake.errors import UsageError
from tipdrake.vision.intrinsics import CameraIntrinsics, Undistorter, load_camera_yaml


class FrameCapture(Protocol):
    """The part of cv2.VideoCapture used here (tests substitute a fake camera)."""

    def isOpened(self) -> bool: ...
    def read(self) -> tuple[bool, np.ndarray | None]: ...
    def set(self, prop: int, value: float) -> bool: ...
    def release(self) -> None: ...


class _LatestFrameReader:
    """Reads a live capture on its own thread and keeps only the newest frame."""

    def __init__(self, capture: FrameCapture):
        self._capture = capture
        self._lock = threading.Lock()
        self._frame: np.ndarray | None = None
        self._stamp = -np.inf  # time.monotonic() of the newest frame
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera-reader", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            ok, frame = self._capture.read()
            if ok and frame is not None:
                with self._lock:
                    self._frame, self._stamp = frame, time.monotonic()
            else:
                self._stop.wait(0.005)  # camera hiccup or gone: do not spin

    def newest(self, max_age: float) -> np.ndarray | None:
        with self._lock:
            fresh = time.monotonic() - self._stamp <= max_age
            return self._frame if fresh else None

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class CameraSource(LeafSystem):
    """Periodic source of undistorted RGBA frames from a camera or a video file."""

    def __init__(
        self,
        source: int | str,
        calibration: CameraIntrinsics | str | Path,
        *,
        rate_hz: float = 30.0,
        camera: str = "camera0",
        live: bool | None = None,
        max_frame_age: float | None = None,
        capture: FrameCapture | None = None,
    ):
        """source: device index, stream URL or video file; calibration: intrinsics or a
        camera yaml path. live defaults to True for device indices and URLs ("://"), False
        for files. max_frame_age (live only, s) defaults to 2.5 frame periods. capture
        replaces cv2.VideoCapture(source) (for tests)."""
        super().__init__()
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        calib = (
            calibration
            if isinstance(calibration, CameraIntrinsics)
            else load_camera_yaml(calibration)
        )
        self._undistort = Undistorter(calib)
        self.intrinsics = calib.undistorted()
        self._live = _is_live(source) if live is None else live
        self._max_frame_age = 2.5 / rate_hz if max_frame_age is None else max_frame_age
        self.frames_delivered = 0
        self.frames_missed = 0

        self._capture = capture if capture is not None else cv2.VideoCapture(source)
        if not self._capture.isOpened():
            raise UsageError(f"cannot open camera source {source!r}")
        if self._live:
            self._capture.set(cv2.CAP_PROP_FRAME_WIDTH, calib.width)
            self._capture.set(cv2.CAP_PROP_FRAME_HEIGHT, calib.height)
        self._reader = _LatestFrameReader(self._capture) if self._live else None

        w, h = calib.width, calib.height
        self._black = ImageRgba8U(w, h)
        self._black.mutable_data[:, :, 3] = 255
        self._image_index = self.DeclareAbstractState(AbstractValue.Make(self._black))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, 0.0, self._on_tick)
        self.DeclareAbstractOutputPort(
            f"{camera}.rgb_image",
            lambda: Value[ImageRgba8U](w, h),
            self._calc_image,
            {self.abstract_state_ticket(self._image_index)},
        )

    def close(self) -> None:
        """Stop the reader thread and release the device (idempotent)."""
        if self._reader is not None:
            self._reader.stop()
            self._reader = None
        if self._capture is not None:
            self._capture.release()
            self._capture = None

    def _grab(self) -> np.ndarray | None:
        if self._capture is None:
            return None
        if self._reader is not None:
            return self._reader.newest(self._max_frame_age)
        ok, frame = self._capture.read()
        return frame if ok else None

    def _on_tick(self, context: Context, state: State) -> None:
        frame = self._grab()
        if frame is None:
            self.frames_missed += 1
            image = self._black
        else:
            self.frames_delivered += 1
            image = self._to_rgba(frame)
        state.get_mutable_abstract_state(self._image_index).set_value(image)

    def _to_rgba(self, frame: np.ndarray) -> ImageRgba8U:
        """BGR or grey camera frame -> undistorted RGBA ImageRgba8U (size is checked)."""
        try:
            frame = self._undistort(frame)
        except ValueError as e:  # wrong resolution: the calibration does not apply
            raise UsageError(f"camera frame does not match the calibration: {e}") from None
        if frame.ndim == 2:
            code = cv2.COLOR_GRAY2RGBA
        else:
            code = cv2.COLOR_BGRA2RGBA if frame.shape[2] == 4 else cv2.COLOR_BGR2RGBA
        image = ImageRgba8U(self.intrinsics.width, self.intrinsics.height)
        image.mutable_data[:] = cv2.cvtColor(frame, code)
        return image

    def _calc_image(self, context: Context, output: AbstractValue) -> None:
        output.set_value(context.get_abstract_state(self._image_index).get_value())


def _is_live(source: int | str) -> bool:
    return isinstance(source, int) or "://" in str(source) and not str(source).startswith("file://")
