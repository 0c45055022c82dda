"""Generated campaign objects: their mass and CoM are exact, and Drake reads the SDF as the
same rigid body that the row records as the truth."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from tipdrake.campaign.objects import (
    HEIGHT_RANGE,
    KINDS,
    MASS_RANGE,
    draw_object,
    inertia_about_com,
    object_sdf,
)


@pytest.mark.parametrize("kind", KINDS)
def test_objects_are_inside_the_distribution_with_a_com_inside_the_body(kind):
    rng = np.random.default_rng(7)
    for k in range(50):
        obj = draw_object(rng, f"o{k}", kind)
        assert MASS_RANGE[0] <= obj.mass <= MASS_RANGE[1]
        assert HEIGHT_RANGE[0] <= obj.size[2] <= HEIGHT_RANGE[1]
        assert math.isclose(sum(p.mass for p in obj.parts), obj.mass, rel_tol=1e-12)
        half = np.array(obj.size[:2]) / 2
        assert np.all(np.abs(obj.com[:2]) < half) and 0 < obj.com[2] < obj.size[2]
        assert np.all(np.linalg.eigvalsh(inertia_about_com(obj)) > 0)


def test_an_insert_moves_the_com_off_the_centre_and_stays_inside_the_shell():
    rng = np.random.default_rng(3)
    objs = [draw_object(rng, f"i{k}", "insert") for k in range(40)]
    for obj in objs:
        shell, block = obj.parts
        assert not block.collides
        for axis in range(3):
            lo = shell.center[axis] - shell.size[axis] / 2
            hi = shell.center[axis] + shell.size[axis] / 2
            assert lo <= block.center[axis] - block.size[axis] / 2
            assert block.center[axis] + block.size[axis] / 2 <= hi
    offsets = np.array([np.abs(o.com[:2]) / np.array(o.size[:2]) for o in objs])
    assert offsets.max() > 0.05  # inserts give planar CoM offsets, not just the centre


def test_the_sdf_states_the_exact_mass_and_com():
    obj = draw_object(np.random.default_rng(1), "l", "l_shape")
    root = ET.fromstring(object_sdf(obj).split("\n", 1)[1])
    inertial = root.find("model/link/inertial")
    assert float(inertial.find("mass").text) == pytest.approx(obj.mass, rel=1e-9)
    pose = [float(x) for x in inertial.find("pose").text.split()[:3]]
    np.testing.assert_allclose(pose, obj.com, atol=1e-9)
    assert len(root.findall("model/link/collision")) == 2


@pytest.mark.parametrize("kind", KINDS)
def test_drake_reads_each_kind_as_a_tippable_object(kind, tmp_path):
    from tipdrake.station import GetTippingSetup, LoadScenario, ResolveScenario

    obj = draw_object(np.random.default_rng(11), f"campaign_{kind}", kind)
    path = tmp_path / f"{obj.name}.sdf"
    path.write_text(object_sdf(obj))
    scenario = LoadScenario()
    scenario.object = str(path)
    setup = GetTippingSetup(ResolveScenario(scenario))
    assert setup.mass == pytest.approx(obj.mass, rel=1e-9)
    # z_c above the table, d from the far (pivot) edge: the object frame's origin is the
    # footprint's centre on the table, the push along +x of the object
    assert setup.z_c == pytest.approx(obj.com[2], abs=1e-6)
    assert setup.d == pytest.approx(obj.size[0] / 2 - obj.com[0], abs=1e-6)
