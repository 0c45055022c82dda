"""Object models against objects.md truth, derived from the models themselves; custom SDFs."""

import subprocess
import sys

import cv2
import numpy as np
import pupil_apriltags
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from tipdrake.errors import UsageError
from tipdrake.objects import OBJECTS, derive_tipping_setup, models_dir

# objects.md, Table II: mass, z_c, d, theta* (deg), push height.
TRUTH = {
    "box": (0.658, 0.14624, 0.0462, 17.532, 0.28),
    "heart": (0.219, 0.0980, 0.0436, 23.984, 0.18),
    "flashlight": (0.336, 0.09656, 0.0261, 15.126, 0.173),
    "monitor": (5.040, 0.2320, 0.06107, 14.748, 0.475),
}


@pytest.mark.parametrize("name", list(TRUTH))
def test_model_matches_objects_md(name):
    mass, z_c, d, theta_deg, push = TRUTH[name]
    info = OBJECTS[name]
    assert (info.mass, info.z_c, info.d, info.push_height) == (mass, z_c, d, push)
    setup = derive_tipping_setup(name, RigidTransform([0.6, 0.0, 0.0]))
    assert setup.mass == pytest.approx(mass, abs=1e-12)
    assert setup.z_c == pytest.approx(z_c, abs=1e-9)
    assert setup.d == pytest.approx(d, abs=1e-6)
    assert np.degrees(setup.theta_star) == pytest.approx(theta_deg, abs=1e-3)
    np.testing.assert_allclose(setup.pivot_axis_W, [0, 1, 0])
    np.testing.assert_allclose(setup.pivot_point_W, [setup.com_xy_W[0] + d, 0.0, 0.0], atol=1e-6)
    # The pushed face is behind the CoM, on the push line, at the push height.
    assert setup.p_W_near_face[0] < setup.com_xy_W[0]
    assert setup.p_W_near_face[2] == pytest.approx(push)
    assert push < setup.top_height


def test_rotated_pose_and_push_direction():
    yaw = 0.7
    u = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(yaw), [0.5, 0.2, 0.3])
    setup = derive_tipping_setup("box", X_WO, push_direction_W=u, table_z=0.1)
    np.testing.assert_allclose(setup.com_xy_W, [0.5, 0.2], atol=1e-12)
    np.testing.assert_allclose(
        setup.pivot_point_W, [*(np.array([0.5, 0.2]) + 0.0462 * u[:2]), 0.1], atol=1e-9
    )
    np.testing.assert_allclose(setup.pivot_axis_W, [-np.sin(yaw), np.cos(yaw), 0], atol=1e-12)
    np.testing.assert_allclose(
        setup.p_W_near_face, [*(np.array([0.5, 0.2]) - 0.0462 * u[:2]), 0.38], atol=1e-9
    )
    assert setup.z_c == pytest.approx(0.14624)


CUSTOM = """<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="crate">
    <link name="crate">
      {inertial}
      <collision name="c">
        <pose>0.01 0 0.1 0 0 0</pose>
        <geometry><box><size>0.12 0.08 0.2</size></box></geometry>
        <drake:proximity_properties><drake:rigid_hydroelastic/>
          <drake:mu_dynamic>1.0</drake:mu_dynamic></drake:proximity_properties>
      </collision>
    </link>
    {extra}
  </model>
</sdf>
"""
INERTIAL = """<inertial><pose>0.02 0.01 0.07 0 0 0</pose><mass>1.3</mass>
  <inertia><ixx>0.005</ixx><iyy>0.005</iyy><izz>0.002</izz></inertia></inertial>"""


def test_custom_object_truth_from_inertial_and_pivot_from_geometry(tmp_path):
    path = tmp_path / "crate.sdf"
    path.write_text(CUSTOM.format(inertial=INERTIAL, extra=""))
    setup = derive_tipping_setup(str(path), RigidTransform([0.6, 0.0, 0.0]))
    assert setup.name == "crate" and setup.mass == pytest.approx(1.3)
    assert setup.z_c == pytest.approx(0.07)
    assert setup.d == pytest.approx(0.07 - 0.02)  # far face at x = 0.01 + 0.06
    np.testing.assert_allclose(setup.com_xy_W, [0.62, 0.01])
    assert setup.push_height == pytest.approx(0.9 * 0.2)
    assert setup.p_W_near_face[0] == pytest.approx(0.6 + 0.01 - 0.06)


@pytest.mark.parametrize(
    "inertial, extra, message",
    [
        ("", "", "<inertial>"),
        (INERTIAL, '<link name="lid">' + INERTIAL + "</link>", "exactly one link"),
    ],
    ids=["no_inertial", "two_links"],
)
def test_custom_object_refused(tmp_path, inertial, extra, message):
    path = tmp_path / "bad.sdf"
    path.write_text(CUSTOM.format(inertial=inertial, extra=extra))
    with pytest.raises(UsageError, match=message):
        derive_tipping_setup(str(path), RigidTransform())


def test_custom_object_without_collision_refused(tmp_path):
    path = tmp_path / "ghost.sdf"
    text = CUSTOM.format(inertial=INERTIAL, extra="")
    start, end = text.index("<collision"), text.index("</collision>") + len("</collision>")
    path.write_text(text[:start] + text[end:])
    with pytest.raises(UsageError, match="no collision geometry"):
        derive_tipping_setup(str(path), RigidTransform())


def test_a_model_that_cannot_stand_upright_is_refused_in_one_line(tmp_path, capsys):
    """Its CoM outside its base, or a base that meets the table along a line (a cylinder
    lying on its side): it would fall or roll before any push, so it is bad input (exit 2),
    named with the reason."""
    from tipdrake.cli import main

    text = CUSTOM.format(inertial=INERTIAL, extra="")
    leaning = tmp_path / "leaning.sdf"
    leaning.write_text(
        text.replace("<pose>0.02 0.01 0.07 0 0 0</pose>", "<pose>0.2 0 0.07 0 0 0</pose>")
    )
    with pytest.raises(
        UsageError, match="cannot stand upright: its CoM lies .* mm outside its base"
    ):
        derive_tipping_setup(str(leaning), RigidTransform())
    assert main(["simulate", "--object", str(leaning), "--tilt", "truth"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot stand upright" in err and "\n" not in err

    start, end = text.index("<geometry>"), text.index("</geometry>") + len("</geometry>")
    lying = text[:start] + "<geometry><cylinder><radius>0.03</radius><length>0.2</length>"
    lying += "</cylinder></geometry>" + text[end:]
    lying = lying.replace("<pose>0.01 0 0.1 0 0 0</pose>", "<pose>0.01 0 0.03 1.5708 0 0</pose>")
    lying = lying.replace("<drake:rigid_hydroelastic/>", "")
    path = tmp_path / "lying.sdf"
    path.write_text(lying.replace("0.02 0.01 0.07 0 0 0", "0.01 0 0.03 0 0 0"))
    with pytest.raises(UsageError, match="cannot stand upright: its base touches the table along"):
        derive_tipping_setup(str(path), RigidTransform())


def test_unknown_object_refused():
    with pytest.raises(UsageError, match="unknown object"):
        derive_tipping_setup("teapot", RigidTransform())


@pytest.mark.slow
def test_heart_mesh_is_closed_and_regenerates_identically(tmp_path):
    obj = models_dir() / "objects" / "heart.obj"
    committed = obj.read_text()
    script = models_dir() / "objects" / "make_heart_mesh.py"
    copy = tmp_path / "make_heart_mesh.py"
    copy.write_text(script.read_text())
    subprocess.run([sys.executable, str(copy)], check=True, capture_output=True)
    assert (tmp_path / "heart.obj").read_text() == committed
    faces = [line.split()[1:] for line in committed.splitlines() if line.startswith("f ")]
    edges = {}
    for face in faces:
        idx = [int(f.split("/")[0]) for f in face]
        for a, b in zip(idx, idx[1:] + idx[:1], strict=True):
            edges[(a, b)] = edges.get((a, b), 0) + 1
    # Watertight and consistently oriented: every directed edge has its reverse exactly once.
    assert all(edges.get((b, a)) == 1 for (a, b) in edges)


def test_apriltag_texture_is_tag36h11_id0():
    image = cv2.imread(str(models_dir() / "objects" / "tag36h11_0.png"), cv2.IMREAD_GRAYSCALE)
    padded = cv2.copyMakeBorder(image, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    detections = pupil_apriltags.Detector(families="tag36h11").detect(padded)
    assert [d.tag_id for d in detections] == [0]
    side = np.ptp(detections[0].corners[:, 0])
    assert side / image.shape[1] == pytest.approx(0.8, abs=0.01)  # TAG_SIZE / plate size
