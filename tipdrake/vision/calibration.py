"""Camera intrinsics from chessboard images (OpenCV's Zhang calibration).

The tag pose is only as good as the intrinsics. A focal-length error mostly scales the
tag's distance; the in-plane tilt this rig measures is more sensitive to an aspect-ratio
(fx / fy) error and to uncorrected lens distortion near the image edges. So the calibration
reports its RMS reprojection error and how many views it used, and refuses with a one-line
reason rather than return numbers from too few views.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from tipdrake.vision.detection import to_gray
from tipdrake.vision.intrinsics import CameraIntrinsics

MIN_VIEWS = 3


class CalibrationError(ValueError):
    """The images cannot produce a calibration (message says why, in one line)."""


@dataclass(frozen=True)
class ChessboardCalibration:
    intrinsics: CameraIntrinsics
    rms_reprojection_px: float
    views_used: int
    views_without_corners: tuple[int, ...]  # indices of images where no board was found


def find_chessboard(image: np.ndarray, rows: int, cols: int) -> np.ndarray | None:
    """Sub-pixel inner corners (rows * cols, 2) of a chessboard, or None if not found.

    rows, cols count INNER corners (a board of 7 x 10 squares has 6 x 9).
    """
    gray = to_gray(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, (cols, rows), flags=flags)
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)
    return corners.reshape(-1, 2)


def chessboard_points(rows: int, cols: int, square: float) -> np.ndarray:
    """Board-frame coordinates (rows * cols, 3) of the inner corners, in OpenCV's order."""
    jj, ii = np.meshgrid(np.arange(cols), np.arange(rows))
    return np.column_stack([jj.ravel() * square, ii.ravel() * square, np.zeros(rows * cols)])


def calibrate_chessboard(
    images: Iterable[np.ndarray],
    rows: int,
    cols: int,
    square: float,
    *,
    fix_k3: bool = True,
) -> ChessboardCalibration:
    """Intrinsics from several views of one chessboard (rows x cols inner corners, square m).

    fix_k3 keeps the sixth-order radial term at zero: with the dozen or so views people take,
    a free k3 fits noise at the image corners. Raises CalibrationError when the images are
    not all the same size or fewer than MIN_VIEWS show the whole board.
    """
    if rows < 2 or cols < 2:
        raise CalibrationError(f"a chessboard needs at least 2x2 inner corners, got {rows}x{cols}")
    if not square > 0:
        raise CalibrationError(f"square size must be positive (m), got {square}")
    object_points, image_points, missing = [], [], []
    size = None
    board = chessboard_points(rows, cols, square).astype(np.float32)
    n_images = 0
    for index, image in enumerate(images):
        n_images += 1
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise CalibrationError(f"image {index} is {w}x{h}, the first was {size[0]}x{size[1]}")
        corners = find_chessboard(image, rows, cols)
        if corners is None:
            missing.append(index)
            continue
        object_points.append(board)
        image_points.append(corners.astype(np.float32))
    if n_images == 0:
        raise CalibrationError("no images given")
    if len(image_points) < MIN_VIEWS:
        raise CalibrationError(
            f"a {rows}x{cols} inner-corner chessboard was found in {len(image_points)} of "
            f"{n_images} images; need at least {MIN_VIEWS} (check --rows/--cols count inner "
            "corners)"
        )
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    rms, K, dist, _, _ = cv2.calibrateCamera(
        object_points, image_points, size, None, None, flags=flags
    )
    intrinsics = CameraIntrinsics(
        width=size[0],
        height=size[1],
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        distortion=tuple(float(k) for k in np.ravel(dist)[:5]),
    )
    return ChessboardCalibration(intrinsics, float(rms), len(image_points), tuple(missing))
