"""Contact properties the station sets on parsed models: pair friction from the scenario,
the finger's hydroelastic resolution, and the contact a plain SDF does not declare.

Drake combines two geometries' coefficients, so the scenario's pair values are reached by
setting one side against the other's.
"""

import numpy as np
from pydrake.geometry import (
    AddRigidHydroelasticProperties,
    RoleAssign,
)
from pydrake.multibody.plant import (
    CoulombFriction,
)

from tipdrake.errors import UsageError


def set_pair_friction(scene_graph, plant, geometry_ids, target: float, other: float) -> None:
    """Give geometries the friction that, combined with `other`, yields `target`.

    Drake combines two coefficients as 2 a b / (a + b), so a = target b / (2 b - target).
    """
    if not 0 < target < 2 * other:
        raise UsageError(f"friction {target} is not reachable against an object mu of {other}")
    mu = target * other / (2 * other - target)
    _replace_proximity_property(
        scene_graph, plant, geometry_ids, "material", "coulomb_friction", CoulombFriction(mu, mu)
    )


def set_mesh_resolution(scene_graph, plant, geometry_ids, hint: float) -> None:
    """Re-mesh compliant hydroelastic geometries at resolution `hint` (m): SceneGraph
    rebuilds a geometry's hydroelastic representation when its properties are replaced."""
    if not (np.isfinite(hint) and hint > 0):
        raise UsageError(f"fingertip_mesh_resolution must be a positive length, got {hint}")
    _replace_proximity_property(
        scene_graph, plant, geometry_ids, "hydroelastic", "resolution_hint", float(hint)
    )


def _replace_proximity_property(scene_graph, plant, geometry_ids, group, name, value) -> None:
    """Set one proximity property on the plant's geometries, keeping all the others."""
    inspector = scene_graph.model_inspector()
    for geometry_id in geometry_ids:
        props = inspector.GetProximityProperties(geometry_id)
        props.UpdateProperty(group, name, value)
        scene_graph.AssignRole(plant.get_source_id(), geometry_id, props, RoleAssign.kReplace)


# m: the resolution hint a plain SDF's round collision shapes get as rigid hydroelastic
# geometry; its rim (the pivot, on an upright cylinder) is a polygon this fine.
PLAIN_SDF_MESH_HINT = 0.003


def complete_object_contact(scene_graph, plant, geometry_ids) -> None:
    """Give a plain SDF's collision geometry what the station's contact needs: a rigid
    hydroelastic representation where it declares none (Drake's point-contact fallback
    makes a flat face on the table chatter) and a friction where it declares none (the
    scenario's pair values replace it). An SDF that declares either keeps its own."""
    inspector = scene_graph.model_inspector()
    for geometry_id in geometry_ids:
        props = inspector.GetProximityProperties(geometry_id)
        changed = False
        if not props.HasProperty("hydroelastic", "compliance_type"):
            AddRigidHydroelasticProperties(PLAIN_SDF_MESH_HINT, props)
            changed = True
        if not props.HasProperty("material", "coulomb_friction"):
            props.AddProperty("material", "coulomb_friction", CoulombFriction(1.0, 1.0))
            changed = True
        if changed:
            scene_graph.AssignRole(plant.get_source_id(), geometry_id, props, RoleAssign.kReplace)


def object_friction(scene_graph, geometry_ids) -> float:
    props = scene_graph.model_inspector().GetProximityProperties(geometry_ids[0])
    return props.GetProperty("material", "coulomb_friction").dynamic_friction()
