"""Pinhole camera model, its calibration file ("tipdrake-camera/1" yaml) and undistortion.

One file format connects the calibration command, the hardware camera source and the tag
pose estimate, so the intrinsics that detected the tag are always the ones that were
calibrated. Pixel convention is OpenCV's (and Drake's CameraInfo): pixel centres at integer
coordinates, so an ideal centred camera has cx = width / 2 - 0.5.

The file:

    format: tipdrake-camera/1
    width: 1280            # px
    height: 720            # px
    fx: 1012.3             # px
    fy: 1011.8
    cx: 639.1
    cy: 361.4
    distortion: [k1, k2, p1, p2, k3]   # OpenCV's plumb-bob model; may be all zero
    rms_reprojection_px: 0.21          # optional, written by calibrate-camera
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import yaml

from tipdrake.errors import UsageError

FORMAT = "tipdrake-camera/1"


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of one camera at one resolution (px), plus lens distortion."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        values = (self.fx, self.fy, self.cx, self.cy, *self.distortion)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("camera intrinsics must be finite")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if len(self.distortion) not in (4, 5, 8, 12, 14):
            raise ValueError(
                f"distortion needs 4, 5, 8, 12 or 14 OpenCV coefficients, got "
                f"{len(self.distortion)}"
            )

    @classmethod
    def from_fov_y(cls, width: int, height: int, fov_y: float) -> CameraIntrinsics:
        """An ideal camera like Drake's CameraInfo(width, height, fov_y) (fov_y in rad)."""
        f = 0.5 * height / math.tan(0.5 * fov_y)
        return cls(width, height, f, f, width / 2 - 0.5, height / 2 - 0.5)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return any(abs(k) > 0.0 for k in self.distortion)

    def undistorted(self) -> CameraIntrinsics:
        """The intrinsics of images after `Undistorter`: same K, no distortion."""
        return CameraIntrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy)


def save_camera_yaml(
    path: str | Path, intrinsics: CameraIntrinsics, rms_reprojection_px: float | None = None
) -> None:
    """Write a tipdrake-camera/1 file."""
    data: dict = {
        "format": FORMAT,
        "width": int(intrinsics.width),
        "height": int(intrinsics.height),
        "fx": float(intrinsics.fx),
        "fy": float(intrinsics.fy),
        "cx": float(intrinsics.cx),
        "cy": float(intrinsics.cy),
        "distortion": [float(k) for k in intrinsics.distortion],
    }
    if rms_reprojection_px is not None:
        data["rms_reprojection_px"] = float(rms_reprojection_px)
    Path(path).write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def load_camera_yaml(path: str | Path) -> CameraIntrinsics:
    """Read a tipdrake-camera/1 file; any problem is a one-line UsageError naming the file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as e:
        raise UsageError(f"{path}: cannot read camera calibration ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise UsageError(f"{path}: not valid yaml ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise UsageError(f"{path}: expected a mapping with fx, fy, cx, cy, width, height")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise UsageError(f"{path}: format is {fmt!r}, expected {FORMAT!r}")
    missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in data]
    if missing:
        raise UsageError(f"{path}: missing key(s) {', '.join(missing)}")
    try:
        distortion = tuple(float(k) for k in data.get("distortion", [0.0] * 5))
        return CameraIntrinsics(
            width=_as_int(data["width"]),
            height=_as_int(data["height"]),
            fx=float(data["fx"]),
            fy=float(data["fy"]),
            cx=float(data["cx"]),
            cy=float(data["cy"]),
            distortion=distortion,
        )
    except (TypeError, ValueError) as e:
        raise UsageError(f"{path}: {e}") from None


def _as_int(value: object) -> int:
    if isinstance(value, bool) or not float(value).is_integer():  # type: ignore[arg-type]
        raise ValueError(f"image size must be an integer number of pixels, got {value!r}")
    return int(value)  # type: ignore[call-overload]


class Undistorter:
    """Removes lens distortion keeping the same camera matrix K (maps computed once).

    Keeping K means the undistorted image has exactly the intrinsics of
    `CameraIntrinsics.undistorted()`, so the tag detector needs no second set of numbers;
    the few border pixels that fall outside the source image turn black.
    """

    def __init__(self, intrinsics: CameraIntrinsics):
        self.intrinsics = intrinsics
        self._maps = None
        if intrinsics.has_distortion:
            self._maps = cv2.initUndistortRectifyMap(
                intrinsics.K,
                np.asarray(intrinsics.distortion),
                None,
                intrinsics.K,
                (intrinsics.width, intrinsics.height),
                cv2.CV_16SC2,
            )

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """Undistort one image of the calibrated size (any channel count)."""
        h, w = image.shape[:2]
        if (w, h) != (self.intrinsics.width, self.intrinsics.height):
            raise ValueError(
                f"image is {w}x{h} but the calibration is for "
                f"{self.intrinsics.width}x{self.intrinsics.height}"
            )
        if self._maps is None:
            return image
        return cv2.remap(image, self._maps[0], self._maps[1], cv2.INTER_LINEAR)
