"""camera0 in Drake's terms: the station makes its render cameras from Drake's
CameraConfig, and a scenario may spell camera0 as one (`cameras: {camera0: ...}`)."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform, RollPitchYaw

from tipdrake.errors import UsageError
from tipdrake.station import CameraIntrinsics, CameraPoseOf, LoadScenario, MakeStation

SPELLED = """
cameras:
  camera0:
    width: 320
    height: 240
    focal: !FocalLength {x: 500.0, y: 500.0}
    fps: 20.0
    output_delay: 0.02
    X_PB:
      base_frame: world
      translation: [0.6, -0.6, 0.15]
      rotation: !Rpy {deg: [-90.0, 0.0, 0.0]}
camera:
  renderer: inline
"""


def test_a_drake_camera_config_spells_camera0():
    scenario = LoadScenario(data=SPELLED)
    camera = scenario.camera
    assert camera.enabled and camera.renderer == "inline" and scenario.cameras == {}
    assert (camera.width, camera.height, camera.rate_hz) == (320, 240, 20.0)
    assert camera.output_delay == pytest.approx(0.02)
    np.testing.assert_allclose(CameraIntrinsics(camera), [500.0, 500.0, 159.5, 119.5])
    X_WC = RigidTransform(RollPitchYaw(np.radians([-90.0, 0.0, 0.0])), [0.6, -0.6, 0.15])
    assert CameraPoseOf(scenario).IsNearlyEqualTo(X_WC, 1e-12)
    # The same camera written with tipdrake's own fields loads to the same scenario.
    again = LoadScenario(data=yaml_dump_typed(scenario))
    assert yaml_dump_typed(again) == yaml_dump_typed(scenario)


def test_the_station_renders_camera0_with_drakes_camera_config():
    scenario = LoadScenario(data=SPELLED)
    station = MakeStation(scenario)
    sensor = station.GetSubsystemByName("camera0")
    intrinsics = sensor.default_color_render_camera().core().intrinsics()
    assert (intrinsics.width(), intrinsics.height()) == (320, 240)
    assert intrinsics.focal_y() == pytest.approx(500.0)
    assert sensor.default_X_PB().IsNearlyEqualTo(CameraPoseOf(scenario), 1e-12)


@pytest.mark.parametrize(
    "extra, message",
    [
        ("    depth: true\n", "renders colour only"),
        ("    center_x: 100.0\n", "principal point is the image centre"),
        ("    capture_offset: 0.01\n", "captured from t = 0"),
        ("    background: {rgba: [0, 0, 0, 1]}\n", "background is the station's"),
        ("    clipping_far: 10.0\n", "clipping_far is the station's"),
    ],
)
def test_a_camera_config_tipdrake_cannot_honour_is_bad_input(extra, message):
    data = "cameras:\n  camera0:\n    width: 320\n" + extra
    with pytest.raises(UsageError, match=message) as raised:
        LoadScenario(data=data)
    assert "\n" not in str(raised.value) and "cameras.camera0" in str(raised.value)


def test_only_camera0_exists():
    with pytest.raises(UsageError, match="one camera, camera0, not 'wrist'"):
        LoadScenario(data="cameras:\n  wrist: {width: 320}\n")
    with pytest.raises(UsageError, match="square"):
        LoadScenario(data="cameras:\n  camera0:\n    focal: !FocalLength {x: 900, y: 1000}\n")
