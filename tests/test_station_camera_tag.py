"""camera0 sees a tag on every object and every push: the model's own where it faces the
camera, else a plate the station adds on the camera-side face. The camera looks along the
push's pivot axis from the side away from the arm, and what it renders is a tag the
detector reads where the station put it."""

import numpy as np
import pytest

from tipdrake.commands.simulate import object_scenario
from tipdrake.objects import TAG_ID, TAG_SIZE, models_dir
from tipdrake.probe_plan import plan_probe
from tipdrake.station import (
    CameraPoseOf,
    GetTippingSetup,
    LoadScenario,
    ResolveScenario,
    camera_tag,
)
from tipdrake.station.placement import resting_object_pose
from tipdrake.systems.camera_worker import InlineCameraScene
from tipdrake.vision.detection import TagDetector
from tipdrake.vision.intrinsics import CameraIntrinsics

EXAMPLES = models_dir().parent / "examples" / "objects"


def _plain(name: str):
    scenario = LoadScenario()
    scenario.object = str(EXAMPLES / f"{name}.sdf")
    return scenario


def _tag_in_camera(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Where the station's geometry puts the tag in camera0's frame: p_CT and its normal."""
    from tipdrake.objects import load_object_geometry, resolve_object

    scenario = ResolveScenario(scenario)
    _, path, _ = resolve_object(scenario.object)
    X_WO = resting_object_pose(scenario, load_object_geometry(path))
    X_CT = CameraPoseOf(scenario).inverse() @ X_WO @ camera_tag(scenario).X_OT
    return X_CT.translation(), X_CT.rotation().col(1)


@pytest.mark.parametrize("name", ["box", "heart", "flashlight", "monitor"])
def test_the_catalogue_objects_keep_their_own_tag(name):
    tag = camera_tag(object_scenario(name, "--object"))
    assert tag is not None and not tag.added


@pytest.mark.parametrize("name", ["cylinder", "offset_block", "heavy_low"])
def test_a_plain_sdf_gets_a_plate_facing_the_camera_on_its_side(name):
    scenario = _plain(name)
    tag = camera_tag(scenario)
    assert tag is not None and tag.added
    p_CT, normal_C = _tag_in_camera(scenario)
    # centred in the view, at the camera's distance, its thin axis along the line of sight
    assert np.linalg.norm(p_CT[:2]) < 1e-9
    assert p_CT[2] == pytest.approx(scenario.camera.distance)
    assert abs(normal_C[2]) == pytest.approx(1.0)


def test_an_object_too_low_for_a_plate_has_no_tag(tmp_path):
    low = tmp_path / "slab.sdf"
    low.write_text(
        (EXAMPLES / "heavy_low.sdf")
        .read_text()
        .replace("0.08 0.08 0.16", "0.08 0.08 0.04")
        .replace("0 0 0.08 0 0 0", "0 0 0.02 0 0 0")
        .replace("0 0 0.065 0 0 0", "0 0 0.02 0 0 0")
    )
    scenario = LoadScenario()
    scenario.object = str(low)
    assert camera_tag(scenario) is None


def test_each_probe_push_looks_along_its_pivot_axis_from_away_from_the_arm():
    plan = plan_probe(object_scenario("box", "--object"))
    for face in plan.pushable:
        setup = GetTippingSetup(face.scenario)
        X_WC = CameraPoseOf(face.scenario)
        view = X_WC.rotation().col(2)
        assert abs(view @ setup.pivot_axis_W) == pytest.approx(1.0)
        # the camera stands farther from the robot base than the object does
        base = face.scenario.robot_base.GetDeterministicValue().translation()
        assert np.linalg.norm((X_WC.translation() - base)[:2]) > np.linalg.norm(
            setup.com_xy_W - base[:2]
        )
        tag = camera_tag(face.scenario)
        # the box's own tag faces the -x push's camera; the others get the station's
        assert tag.added == (face.face != "-x"), face.face


@pytest.mark.slow
@pytest.mark.parametrize("which", ["cylinder", "probe +y"])
def test_camera0_renders_a_tag_the_detector_reads_where_the_station_put_it(which):
    if which == "cylinder":
        scenario = _plain("cylinder")
    else:
        plan = plan_probe(object_scenario("box", "--object"))
        scenario = next(f.scenario for f in plan.pushable if f.face == "+y")
    scenario = ResolveScenario(scenario)
    image = InlineCameraScene.build(scenario).render()
    cam = scenario.camera
    detector = TagDetector(CameraIntrinsics.from_fov_y(cam.width, cam.height, cam.fov_y), TAG_SIZE)
    detection = detector.find(np.asarray(image.data), TAG_ID)
    assert detection is not None, "camera0 sees no tag"
    p_CT, normal_C = _tag_in_camera(scenario)
    np.testing.assert_allclose(detection.p_CT, p_CT, atol=0.01)
    assert abs(detection.R_CT[:, 2] @ normal_C) > np.cos(np.radians(3.0))
