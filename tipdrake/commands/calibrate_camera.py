"""`tipdrake calibrate-camera`: camera intrinsics from chessboard photos, as camera yaml.

Writes the tipdrake-camera/1 file that the hardware camera source and TagTilt read, so the
numbers that detect the tag are the ones calibrated here.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

from tipdrake.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate-camera",
        help="camera intrinsics from chessboard images (writes the camera yaml)",
        description="Calibrate a camera from photos of a flat chessboard (OpenCV). Take 10-20 "
        "photos at the resolution you will run at, the board filling different parts of the "
        "image and tilted 10-45 deg.",
    )
    p.add_argument("images", nargs="*", metavar="IMAGE", help="chessboard photos (png, jpg)")
    p.add_argument("--rows", type=int, required=True, help="INNER corners along a column")
    p.add_argument("--cols", type=int, required=True, help="INNER corners along a row")
    p.add_argument("--square", type=float, required=True, help="square edge, metres")
    p.add_argument("--out", type=Path, required=True, help="camera yaml to write")
    p.add_argument(
        "--free-k3",
        action="store_true",
        help="also fit the 6th-order radial term (default: fixed at 0; free it only for "
        "wide-angle lenses and many views)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from tipdrake.vision.calibration import CalibrationError, calibrate_chessboard
    from tipdrake.vision.intrinsics import save_camera_yaml

    if not args.images:
        raise UsageError("no images given")
    try:
        result = calibrate_chessboard(
            _read_images(args.images), args.rows, args.cols, args.square, fix_k3=not args.free_k3
        )
    except CalibrationError as e:
        raise UsageError(str(e)) from None
    try:
        save_camera_yaml(args.out, result.intrinsics, result.rms_reprojection_px)
    except OSError as e:
        raise UsageError(f"cannot write {args.out}: {e.strerror}") from None
    k = result.intrinsics
    print(
        f"{args.out}: {k.width}x{k.height} fx={k.fx:.1f} fy={k.fy:.1f} cx={k.cx:.1f} "
        f"cy={k.cy:.1f} px, RMS reprojection {result.rms_reprojection_px:.3f} px, "
        f"{result.views_used} of {len(args.images)} images used"
    )
    for index in result.views_without_corners:
        print(f"  no chessboard found in {args.images[index]}")
    if result.rms_reprojection_px > 1.0:
        print("  warning: RMS reprojection above 1 px: blurred photos or a board that is not flat")
    return 0


def _read_images(paths: list[str]) -> Iterator:
    """Yield images one at a time (a dozen full-HD photos need not all sit in memory)."""
    import cv2

    for path in paths:
        image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise UsageError(f"cannot read image {path}")
        yield image
