"""Per-frame cost of the vision pipeline: tag detection + pose, and the tilt tracker.

Renders the paper's rig (a 4 cm tag36h11 at 0.6 m, camera looking along the pivot axis,
blur and noise) at 640x480 (fx 1000 px) and 1280x720 (fx 1424 px: the paper's webcam focal
length, so the tag is as large as in their 1080p frames), tilting 0-30 deg, and prints
median and 95th-percentile milliseconds per frame with the tilt error, for both quad
decimation settings, searching the full frame or a window around the last detection (what
TagTilt does). Also the undistortion remap the hardware camera source does per frame.
Run: /work/venv/bin/python benchmarks/bench_vision.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from tipdrake.vision.detection import TagDetector
from tipdrake.vision.intrinsics import CameraIntrinsics, Undistorter
from tipdrake.vision.render import render_target, tag36h11_target, tilted_pose
from tipdrake.vision.tilt import TiltTracker, TiltTrackerConfig

TAG_SIZE = 0.04
N_FRAMES = 60


def _frames(camera: CameraIntrinsics, rng: np.random.Generator):
    target = tag36h11_target(TAG_SIZE)
    p0 = np.array([0.02, -0.01, 0.6])
    pivot = p0 + [0.05, 0.10, 0.0]
    tilts = np.concatenate([np.zeros(5), np.linspace(0, 30, N_FRAMES - 5)]) * math.pi / 180
    images = []
    for theta in tilts:
        R, p = tilted_pose(np.eye(3), p0, [0, 0, 1], pivot, theta)
        images.append(render_target(target, camera, R, p, rng=rng))
    return tilts, images


def _bench(camera: CameraIntrinsics, quad_decimate: float, windowed: bool, tilts, images) -> str:
    detector = TagDetector(camera, TAG_SIZE, quad_decimate=quad_decimate)
    near = None
    tracker = TiltTracker(TiltTrackerConfig(axis_C=np.array([0.0, 0.0, 1.0]), max_rate=10.0))
    detect_ms, track_ms, errors = [], [], []
    for k, (theta, image) in enumerate(zip(tilts, images, strict=True)):
        t0 = time.perf_counter()
        d = detector.find(image, 0, near)
        t1 = time.perf_counter()
        if windowed:
            near = None if d is None else d.corners_px
        s = tracker.update(k / 30, None if d is None else d.R_CT)
        t2 = time.perf_counter()
        detect_ms.append((t1 - t0) * 1e3)
        track_ms.append((t2 - t1) * 1e3)
        if s.status == "ok":
            errors.append(math.degrees(s.theta - theta))
    total = np.add(detect_ms, track_ms)
    return (
        f"{camera.width}x{camera.height} decimate {quad_decimate:.0f} "
        f"{'window' if windowed else 'full  '}: "
        f"detect+pose {np.median(detect_ms):6.2f} ms (p95 {np.percentile(detect_ms, 95):6.2f}), "
        f"tracker {np.median(track_ms):5.3f} ms, total p95 {np.percentile(total, 95):6.2f} ms; "
        f"{len(errors)}/{len(images) - 5} tilted frames ok, theta error RMS "
        f"{math.sqrt(np.mean(np.square(errors))):.3f} deg, max {np.max(np.abs(errors)):.3f} deg"
    )


def main() -> None:
    rng = np.random.default_rng(0)
    cameras = [
        CameraIntrinsics(640, 480, 1000.0, 1000.0, 319.5, 239.5),
        CameraIntrinsics(1280, 720, 1424.0, 1424.0, 639.5, 359.5),
    ]
    for camera in cameras:
        tilts, images = _frames(camera, rng)
        for quad_decimate in (2.0, 1.0):
            for windowed in (False, True):
                print(_bench(camera, quad_decimate, windowed, tilts, images))
    distorted = CameraIntrinsics(1280, 720, 1424.0, 1424.0, 639.5, 359.5, (-0.1, 0.05, 0, 0, 0))
    undistort = Undistorter(distorted)
    frame = np.zeros((720, 1280, 3), np.uint8)
    t0 = time.perf_counter()
    for _ in range(50):
        undistort(frame)
    print(f"undistort remap 1280x720 BGR: {(time.perf_counter() - t0) / 50 * 1e3:.2f} ms/frame")


if __name__ == "__main__":
    main()
