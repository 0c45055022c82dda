"""Camera yaml, undistortion, chessboard calibration and `tipdrake calibrate-camera`."""

import math

import cv2
import numpy as np
import pytest

from tipdrake.cli import main
from tipdrake.errors import UsageError
from tipdrake.vision.calibration import CalibrationError, calibrate_chessboard
from tipdrake.vision.intrinsics import (
    CameraIntrinsics,
    Undistorter,
    load_camera_yaml,
    save_camera_yaml,
)
from tipdrake.vision.render import chessboard_target, render_target, rotation_about_axis

TRUE = CameraIntrinsics(640, 480, 820.0, 815.0, 325.0, 236.0)
ROWS, COLS, SQUARE = 6, 9, 0.025


def _chessboard_views(n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    target = chessboard_target(ROWS, COLS, SQUARE)
    views = []
    for _ in range(n):
        tilt_axis = [rng.normal(), rng.normal(), 0.3 * rng.normal()]
        R = rotation_about_axis(tilt_axis, math.radians(rng.uniform(15, 40)))
        p = [rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.45, 0.6)]
        views.append(render_target(target, TRUE, R, p, rng=rng))
    return views


def test_chessboard_calibration_recovers_intrinsics():
    result = calibrate_chessboard(_chessboard_views(8, seed=1), ROWS, COLS, SQUARE)
    k = result.intrinsics
    assert abs(k.fx / TRUE.fx - 1) < 0.02 and abs(k.fy / TRUE.fy - 1) < 0.02
    assert abs(k.cx - TRUE.cx) < 5 and abs(k.cy - TRUE.cy) < 5
    assert (k.width, k.height) == (640, 480)
    assert result.views_used == 8 and result.rms_reprojection_px < 0.5


def test_calibration_refuses_too_few_boards():
    blank = [np.full((480, 640), 200, np.uint8)] * 4
    with pytest.raises(CalibrationError, match="found in 1 of 5 images"):
        calibrate_chessboard(blank + _chessboard_views(1, seed=2), ROWS, COLS, SQUARE)
    with pytest.raises(CalibrationError, match="no images"):
        calibrate_chessboard([], ROWS, COLS, SQUARE)
    with pytest.raises(CalibrationError, match="640x480"):
        calibrate_chessboard([blank[0], np.zeros((10, 10), np.uint8)], ROWS, COLS, SQUARE)


def test_camera_yaml_round_trip_and_errors(tmp_path):
    k = CameraIntrinsics(1280, 720, 1012.5, 1011.0, 639.2, 361.4, (0.1, -0.2, 1e-3, 2e-3, 0.0))
    path = tmp_path / "camera.yaml"
    save_camera_yaml(path, k, rms_reprojection_px=0.2)
    assert load_camera_yaml(path) == k
    cases = {
        "missing.yaml": None,
        "bad.yaml": "fx: [1, 2\n",
        "list.yaml": "- 1\n",
        "nokey.yaml": "width: 640\nheight: 480\nfx: 1\nfy: 1\ncx: 1\n",
        "format.yaml": "format: other/1\n",
        "negative.yaml": "width: 640\nheight: 480\nfx: -1\nfy: 1\ncx: 1\ncy: 1\n",
        "halfpixel.yaml": "width: 640.5\nheight: 480\nfx: 1\nfy: 1\ncx: 1\ncy: 1\n",
    }
    for name, text in cases.items():
        if text is not None:
            (tmp_path / name).write_text(text)
        with pytest.raises(UsageError) as info:
            load_camera_yaml(tmp_path / name)
        assert name in str(info.value) and "\n" not in str(info.value)


def test_from_fov_matches_drake_camera_info():
    from pydrake.systems.sensors import CameraInfo

    info = CameraInfo(640, 480, 0.8)
    k = CameraIntrinsics.from_fov_y(640, 480, 0.8)
    assert (k.fx, k.fy, k.cx, k.cy) == pytest.approx(
        (info.focal_x(), info.focal_y(), info.center_x(), info.center_y())
    )


def test_undistorter_moves_a_point_to_its_pinhole_position():
    k = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, (-0.3, 0.08, 0.0, 0.0, 0.0))
    p_C = np.array([[0.35, -0.25, 1.0]])  # off-centre, where distortion is large
    distorted, _ = cv2.projectPoints(p_C, np.zeros(3), np.zeros(3), k.K, np.array(k.distortion))
    u, v = distorted.ravel()
    image = np.zeros((480, 640), np.uint8)
    cv2.circle(image, (round(u * 16), round(v * 16)), 3 * 16, 255, -1, cv2.LINE_AA, shift=4)
    out = Undistorter(k)(image).astype(float)
    ys, xs = np.indices(out.shape)
    centroid = np.array([(xs * out).sum(), (ys * out).sum()]) / out.sum()
    ideal = (k.K @ p_C[0])[:2] / p_C[0, 2]
    assert np.linalg.norm(ideal - [u, v]) > 10  # the lens moved it by > 10 px
    assert np.linalg.norm(centroid - ideal) < 0.5
    plain = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    assert Undistorter(plain)(image) is image
    with pytest.raises(ValueError, match="calibration is for 640x480"):
        Undistorter(k)(np.zeros((10, 10), np.uint8))


def test_calibrate_camera_command(tmp_path, capsys):
    paths = []
    for i, view in enumerate(_chessboard_views(6, seed=3) + [np.full((480, 640), 90, np.uint8)]):
        paths.append(str(tmp_path / f"view{i}.png"))
        cv2.imwrite(paths[-1], view)
    out = tmp_path / "camera.yaml"
    args = ["--rows", str(ROWS), "--cols", str(COLS), "--square", str(SQUARE), "--out", str(out)]
    assert main(["calibrate-camera", *paths, *args]) == 0
    k = load_camera_yaml(out)
    assert abs(k.fx / TRUE.fx - 1) < 0.03
    printed = capsys.readouterr().out
    assert "6 of 7 images used" in printed and "view6.png" in printed


@pytest.mark.parametrize(
    "images, message",
    [
        ([], "no images given"),
        (["blank"], "found in 0 of 1 images"),
        (["nothere.png"], "cannot read image"),
    ],
)
def test_calibrate_camera_bad_input_is_one_line(tmp_path, capsys, images, message):
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((480, 640), 90, np.uint8))
    paths = [str(tmp_path / (p if p.endswith(".png") else p + ".png")) for p in images]
    out = str(tmp_path / "camera.yaml")
    code = main(
        [
            "calibrate-camera",
            *paths,
            "--rows",
            "6",
            "--cols",
            "9",
            "--square",
            "0.025",
            "--out",
            out,
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
