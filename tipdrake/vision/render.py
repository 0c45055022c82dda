"""Synthetic camera images of planar targets (an AprilTag, a chessboard) at known poses.

The vision pipeline is checked against ground truth it cannot get from a real camera: a
target is drawn on a plane, projected through an ideal pinhole camera with the plane's
homography, then blurred and corrupted with sensor noise. The same renderer serves the tests,
the benchmark and rig design ("is a 4 cm tag at 0.8 m enough?").

Projection is done at `supersample` x the output resolution and box-filtered down, so
edges are anti-aliased like a real sensor's pixels integrate light; only the target's
bounding box is rendered at that resolution, which keeps a 1280x720 frame cheap.
Plane frame P: origin at the target's centre, x right and y down in the target's image,
z = x cross y (into the target, away from a camera that sees its printed face).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from tipdrake.vision.intrinsics import CameraIntrinsics

# tag36h11 is 8 x 8 bits including its black border; `tag_size` is that black square's edge.
_TAG36H11_BITS = 8


@dataclass(frozen=True)
class PlanarTarget:
    """A grey-level texture covering width x height metres of the plane, centred on P."""

    texture: np.ndarray  # (rows, cols) uint8, 0 black .. 255 white
    width: float  # m, along x_P
    height: float  # m, along y_P


def tag36h11_target(
    tag_size: float, tag_id: int = 0, white_border_bits: int = 1, bit_px: int = 24
) -> PlanarTarget:
    """A printed tag36h11: black square of edge `tag_size` (m) plus a white margin.

    Drawn with OpenCV's tag36h11 dictionary (bit-identical to the AprilTag library's).
    """
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(dictionary, tag_id, _TAG36H11_BITS * bit_px)
    pad = white_border_bits * bit_px
    texture = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    side = tag_size * (_TAG36H11_BITS + 2 * white_border_bits) / _TAG36H11_BITS
    return PlanarTarget(texture, side, side)


def chessboard_target(rows: int, cols: int, square: float, square_px: int = 32) -> PlanarTarget:
    """A chessboard with rows x cols INNER corners (so rows+1 x cols+1 squares) of edge
    `square` (m), with a one-square white margin that the corner finder needs."""
    n_rows, n_cols = rows + 1, cols + 1
    ii, jj = np.indices((n_rows, n_cols))
    board = np.where((ii + jj) % 2 == 0, 0, 255).astype(np.uint8)
    board = np.kron(board, np.ones((square_px, square_px), dtype=np.uint8))
    texture = cv2.copyMakeBorder(
        board, square_px, square_px, square_px, square_px, cv2.BORDER_CONSTANT, value=255
    )
    return PlanarTarget(texture, (n_cols + 2) * square, (n_rows + 2) * square)


def render_target(
    target: PlanarTarget,
    intrinsics: CameraIntrinsics,
    R_CP: np.ndarray,
    p_CP: np.ndarray,
    *,
    background: float = 128.0,
    black_level: float = 25.0,
    white_level: float = 230.0,
    blur_sigma_px: float = 0.7,
    noise_sd: float = 2.0,
    rng: np.random.Generator | None = None,
    supersample: int = 3,
) -> np.ndarray:
    """Grey uint8 image (height, width) of `target` with pose X_CP = (R_CP, p_CP) in camera C.

    C is the OpenCV/Drake camera frame (+z forward, +x right, +y down). Distortion in
    `intrinsics` is ignored: the image is ideal pinhole. Raises ValueError if part of the
    target is behind the camera.
    """
    w, h, s = intrinsics.width, intrinsics.height, int(supersample)
    R_CP = np.asarray(R_CP, dtype=float)
    p_CP = np.asarray(p_CP, dtype=float)
    tex = target.texture
    n_rows, n_cols = tex.shape
    # Texture pixel (i, j) centre -> plane point (x, y), metres.
    A = np.array(
        [
            [target.width / n_cols, 0.0, -target.width / 2 + 0.5 * target.width / n_cols],
            [0.0, target.height / n_rows, -target.height / 2 + 0.5 * target.height / n_rows],
            [0.0, 0.0, 1.0],
        ]
    )
    plane_to_camera = np.column_stack([R_CP[:, 0], R_CP[:, 1], p_CP])
    corners_tex = np.array([[0, 0, 1], [n_cols, 0, 1], [0, n_rows, 1], [n_cols, n_rows, 1.0]])
    corners_C = (plane_to_camera @ A @ (corners_tex.T - [[0.5], [0.5], [0.0]])).T
    if np.any(corners_C[:, 2] <= 1e-6):
        raise ValueError("the target is (partly) behind the camera")
    uv = (intrinsics.K @ corners_C.T).T
    uv = uv[:, :2] / uv[:, 2:]

    image = np.full((h, w), float(background), dtype=np.float32)
    x0 = int(np.clip(np.floor(uv[:, 0].min()) - 2, 0, w))
    x1 = int(np.clip(np.ceil(uv[:, 0].max()) + 3, 0, w))
    y0 = int(np.clip(np.floor(uv[:, 1].min()) - 2, 0, h))
    y1 = int(np.clip(np.ceil(uv[:, 1].max()) + 3, 0, h))
    if x1 > x0 and y1 > y0:
        # Supersampled camera whose pixel (0, 0) is the top-left sub-pixel of ROI pixel (x0, y0).
        K_s = np.array(
            [
                [s * intrinsics.fx, 0.0, s * (intrinsics.cx - x0 + 0.5) - 0.5],
                [0.0, s * intrinsics.fy, s * (intrinsics.cy - y0 + 0.5) - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )
        H = K_s @ plane_to_camera @ A
        levels = (black_level + (white_level - black_level) * (tex / 255.0)).astype(np.float32)
        roi = cv2.warpPerspective(
            levels,
            H,
            ((x1 - x0) * s, (y1 - y0) * s),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=float(background),
        )
        image[y0:y1, x0:x1] = cv2.resize(roi, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    if blur_sigma_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_sigma_px)
    if noise_sd > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        image = image + rng.normal(0.0, noise_sd, image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def rotation_about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the rotation matrix by `angle` (rad) about the unit direction of `axis`."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def tilted_pose(
    R_CT0: np.ndarray,
    p_CT0: np.ndarray,
    axis_C: np.ndarray,
    p_C_pivot: np.ndarray,
    theta: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of a tag rigidly attached to an object that tilts by `theta` about the pivot line
    through p_C_pivot along axis_C (all in camera frame C), from its rest pose (R_CT0, p_CT0)."""
    R = rotation_about_axis(axis_C, theta)
    p_pivot = np.asarray(p_C_pivot, dtype=float)
    return R @ R_CT0, p_pivot + R @ (np.asarray(p_CT0, dtype=float) - p_pivot)
