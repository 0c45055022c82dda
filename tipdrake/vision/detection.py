"""tag36h11 detection (pupil-apriltags) and tag pose X_CT (OpenCV IPPE + refinement).

The pose is the tag frame T (origin at the tag centre, x right, y down, z into the tag as
printed) in the camera frame C (+z forward, +x right, +y down). pupil-apriltags is used to
find and decode the tag only: its corners are taken to OpenCV's pixel convention (AprilTag
puts pixel centres at i + 0.5, OpenCV and Drake at i; ignoring that biases the tag position
by half a pixel) and the pose is solved with cv2.solvePnP (IPPE_SQUARE, the lower
reprojection error of its two solutions, then Levenberg-Marquardt). That uses the lens
distortion of the intrinsics directly, so raw and undistorted frames both work, and it does
not print the C library's pose-ambiguity chatter to stderr.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pupil_apriltags import Detector

from tipdrake.vision.intrinsics import CameraIntrinsics


@dataclass(frozen=True)
class TagDetection:
    """One decoded tag and its pose estimate."""

    tag_id: int
    R_CT: np.ndarray  # (3, 3) rotation of the tag frame in the camera frame
    p_CT: np.ndarray  # (3,) tag centre in the camera frame, m
    corners_px: np.ndarray  # (4, 2) image corners, px
    decision_margin: float  # decoder confidence; small values are unreliable decodes
    hamming: int  # corrected bit errors
    reprojection_error_px: float  # RMS corner residual of the pose fit


class _Tag36h11Detector(Detector):
    """pupil-apriltags' Detector with its destructor fixed.

    pupil-apriltags 1.0.4 frees the tag family first and the detector second, whose
    destructor then reads the freed family (quick_decode_uninit): a use-after-free that
    segfaults intermittently whenever a Detector is garbage-collected (seen in this
    project's benchmark; pupil-labs/apriltags issue 46, fixed in the dt-apriltags fork by
    the same reordering). Free the detector first, as AprilTag's own examples do.
    """

    def __del__(self) -> None:
        if getattr(self, "tag_detector_ptr", None) is None:
            return
        self.libc.apriltag_detector_destroy.restype = None
        self.libc.apriltag_detector_destroy(self.tag_detector_ptr)
        self.tag_detector_ptr = None
        self.libc.tag36h11_destroy.restype = None
        for family in self.tag_families.values():
            self.libc.tag36h11_destroy(family)


def to_gray(image: np.ndarray) -> np.ndarray:
    """uint8 grey view of a grey, RGB or RGBA image (as Drake's ImageRgba8U.data is RGBA)."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"expected a uint8 image, got {image.dtype}")
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        return np.ascontiguousarray(image[:, :, 0])
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_RGBA2GRAY)
    raise ValueError(f"expected a (h, w), (h, w, 3) or (h, w, 4) image, got {image.shape}")


class TagDetector:
    """Finds tag36h11 tags and estimates their poses for one calibrated camera.

    quad_decimate trades speed for range: 2.0 halves the image for quad search (corners are
    still refined at full resolution) and finds a 4 cm tag out to about 1 m at fx = 1000 px;
    use 1.0 for smaller or farther tags. min_decision_margin rejects weak decodes, which are
    the usual false positives on textured backgrounds.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        tag_size: float,
        *,
        quad_decimate: float = 2.0,
        quad_sigma: float = 0.0,
        nthreads: int = 1,
        min_decision_margin: float = 20.0,
        max_hamming: int = 0,
    ):
        if tag_size <= 0:
            raise ValueError(f"tag_size must be positive (m), got {tag_size}")
        self.intrinsics = intrinsics
        self.tag_size = float(tag_size)
        self.min_decision_margin = float(min_decision_margin)
        self.max_hamming = int(max_hamming)
        half = 0.5 * self.tag_size
        self._object_points = np.array(
            [[-half, half, 0.0], [half, half, 0.0], [half, -half, 0.0], [-half, -half, 0.0]]
        )
        self._detector = _Tag36h11Detector(
            families="tag36h11",
            nthreads=nthreads,
            quad_decimate=quad_decimate,
            quad_sigma=quad_sigma,
            refine_edges=1,
        )

    def detect(
        self, image: np.ndarray, window: tuple[int, int, int, int] | None = None
    ) -> list[TagDetection]:
        """All confidently decoded tags in an (undistorted) image of the calibrated size.

        window = (x0, y0, x1, y1) px restricts the search to that part of the image (poses
        and corners stay in full-image coordinates).
        """
        gray = to_gray(image)
        h, w = gray.shape
        if (w, h) != (self.intrinsics.width, self.intrinsics.height):
            raise ValueError(
                f"image is {w}x{h} but the intrinsics are for "
                f"{self.intrinsics.width}x{self.intrinsics.height}"
            )
        x0, y0, x1, y1 = (0, 0, w, h) if window is None else window
        search = gray if window is None else np.ascontiguousarray(gray[y0:y1, x0:x1])
        out = []
        for d in self._detector.detect(search, estimate_tag_pose=False):
            if d.hamming > self.max_hamming or d.decision_margin < self.min_decision_margin:
                continue
            # AprilTag puts pixel centres at i + 0.5, OpenCV at i.
            corners = np.asarray(d.corners, dtype=float) + [x0 - 0.5, y0 - 0.5]
            R_CT, p_CT, rms = self._solve_pose(corners)
            out.append(
                TagDetection(
                    tag_id=int(d.tag_id),
                    R_CT=R_CT,
                    p_CT=p_CT,
                    corners_px=corners,
                    decision_margin=float(d.decision_margin),
                    hamming=int(d.hamming),
                    reprojection_error_px=rms,
                )
            )
        return out

    def _solve_pose(self, corners_px: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """X_CT from the four corners in AprilTag's order, which is the order IPPE_SQUARE
        expects its object points in: (-s, +s), (+s, +s), (+s, -s), (-s, -s), half-size s."""
        K = self.intrinsics.K
        dist = np.asarray(self.intrinsics.distortion, dtype=float)
        _, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            self._object_points, corners_px, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        best = int(np.argmin(np.ravel(errors)))
        rvec, tvec = cv2.solvePnPRefineLM(
            self._object_points, corners_px, K, dist, rvecs[best].copy(), tvecs[best].copy()
        )
        projected, _ = cv2.projectPoints(self._object_points, rvec, tvec, K, dist)
        rms = float(np.sqrt(np.mean(np.sum((projected.reshape(4, 2) - corners_px) ** 2, 1))))
        # IPPE's square frame has x left, y up (in the printed tag image, z into it); turn it
        # by pi about z into T: x right, y down, the frame of the tag image's rows and columns.
        R_CT = cv2.Rodrigues(rvec)[0] @ np.diag([-1.0, -1.0, 1.0])
        return R_CT, tvec.reshape(3), rms

    def find(
        self, image: np.ndarray, tag_id: int, near_px: np.ndarray | None = None
    ) -> TagDetection | None:
        """The detection of `tag_id`, or None when it is not (confidently) in view.

        near_px: image points (e.g. the last detection's corners) where the tag is expected.
        The search then starts in a window of three times the tag's extent around them, a
        few milliseconds instead of tens for a full 720p frame, and falls back to the whole
        image when the tag is not there. If the id is seen twice (a reflection, a second
        print), the stronger decode wins.
        """
        if near_px is not None:
            hit = self._strongest(self.detect(image, self._window(near_px)), tag_id)
            if hit is not None:
                return hit
        return self._strongest(self.detect(image), tag_id)

    @staticmethod
    def _strongest(detections: list[TagDetection], tag_id: int) -> TagDetection | None:
        matches = [d for d in detections if d.tag_id == tag_id]
        return max(matches, key=lambda d: d.decision_margin) if matches else None

    def _window(self, near_px: np.ndarray) -> tuple[int, int, int, int]:
        pts = np.asarray(near_px, dtype=float).reshape(-1, 2)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        margin = max(float(np.max(hi - lo)), 24.0)
        size = np.array([self.intrinsics.width, self.intrinsics.height])
        x0, y0 = np.clip(np.floor(lo - margin), 0, size).astype(int)
        x1, y1 = np.clip(np.ceil(hi + margin) + 1, 0, size).astype(int)
        return int(x0), int(y0), int(x1), int(y1)
