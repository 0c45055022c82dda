"""The table top: a compliant half-space that holds an object still, on any friction."""

import numpy as np
import pytest
from pydrake.geometry import HalfSpace
from pydrake.systems.analysis import Simulator

from tipdrake.campaign.objects import draw_object, object_sdf
from tipdrake.campaign.plan import PLANT_STEP_S
from tipdrake.station import LoadScenario, MakeStation, ResolveScenario
from tipdrake.station.contact import TABLE_SLAB_THICKNESS


def _station(obj: str, table_friction: float, time_step: float = 1e-3):
    scenario = LoadScenario()
    scenario.object = obj
    scenario.table_friction = table_friction
    scenario.plant.time_step = time_step
    scenario.camera.enabled = False
    scenario = ResolveScenario(scenario)
    return scenario, MakeStation(scenario)


def test_the_table_top_is_a_compliant_half_space():
    _, station = _station("box", 0.6)
    plant = station.GetSubsystemByName("plant")
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    (top,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("table"))
    assert isinstance(inspector.GetShape(top), HalfSpace)
    props = inspector.GetProximityProperties(top)
    assert props.GetProperty("hydroelastic", "slab_thickness") == TABLE_SLAB_THICKNESS
    assert props.GetProperty("hydroelastic", "hydroelastic_modulus") == 1e10


@pytest.mark.parametrize("time_step", [1e-3, PLANT_STEP_S])
@pytest.mark.parametrize(
    "kind,table_friction",
    [("insert", 0.3), ("cylinder", 0.03), ("heart", 0.03)],
)
def test_a_light_object_stays_at_rest_on_a_low_friction_table(
    tmp_path, kind, table_friction, time_step
):
    """Without the top's contact margin, each of these rocked itself over or off the table
    within a second at the station's 1 ms step: a 0.14 kg generated insert block and
    cylinder, and the paper's heart on a slippery table. The campaign's 2 ms step holds
    them too."""
    if kind == "heart":
        obj = "heart"
    else:
        path = tmp_path / f"{kind}.sdf"
        path.write_text(object_sdf(draw_object(np.random.default_rng(3), kind, kind)))
        obj = str(path)
    scenario, station = _station(obj, table_friction, time_step)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("irb120.position").FixValue(context, scenario.q0)
    station.GetInputPort("ft_sensor.tare").FixValue(context, [0.0])
    X_WO_start = station.GetOutputPort("object.pose").Eval(context)
    simulator.AdvanceTo(1.0)
    X_WO = station.GetOutputPort("object.pose").Eval(context)
    assert np.linalg.norm(X_WO.translation() - X_WO_start.translation()) < 1e-5
    tilt = np.arccos(np.clip(X_WO.rotation().matrix()[2, 2], -1.0, 1.0))
    assert np.degrees(tilt) < 0.01
