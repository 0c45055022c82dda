"""Tilt of an object from camera images of its AprilTag (pure numpy/OpenCV, no Drake).

detection    tag36h11 detection (pupil-apriltags) and tag pose X_CT (OpenCV IPPE)
tilt         theta about the pivot axis from orientations: logs, tracker, axis estimate
quaternion   sign-flip-safe quaternion helpers (w, x, y, z)
intrinsics   pinhole camera model, the tipdrake-camera/1 yaml, undistortion
calibration  chessboard calibration
render       synthetic images of planar targets at known poses (tests, rig design)
"""
