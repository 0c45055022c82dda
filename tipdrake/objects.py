"""The objects of the tipping experiments: ground truth, model files, and the tipping setup.

The catalogue lists objects.md's truth next to each model, but the tipping geometry an
experiment needs (pivot edge, planar CoM, d, the pushed face) is derived FROM THE MODEL
(collision geometry + <inertial>) at its pose on the table, so a custom object SDF works the
same way and a model that disagrees with its truth shows up in the tests.

The catalogue imports no Drake; `derive_tipping_setup` parses the model with pydrake.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import tipdrake
from tipdrake.errors import UsageError

if TYPE_CHECKING:
    from pydrake.math import RigidTransform

PACKAGE_NAME = "tipdrake_models"
TAG_ID = 0  # tag36h11 id on every object's camera-side plate
TAG_SIZE = 0.04  # m, black-square edge (0.05 m plate, see models/objects/make_apriltag.py)
TABLE_FRICTION = 0.6  # object-table Coulomb coefficient (effective pair value)
CUSTOM_PUSH_HEIGHT_FRACTION = 0.9  # push height of a custom object, fraction of its height
BOTTOM_TOLERANCE = 1e-4  # m: collision points this close to the lowest one touch the table
MIN_BASE_WIDTH = 0.01  # m: a base narrower than this is a line the object would roll on
TAG_PLATE = (0.05, 0.001, 0.05)  # m: the tag plate (x, thickness, z), as on the catalogue objects
TAG_STANDOFF = 0.001  # m: plate centre off the surface (half its thickness plus a gap)


@dataclass(frozen=True)
class ObjectInfo:
    """One catalogued object: objects.md truth and where its model is."""

    name: str
    mass: float  # kg
    z_c: float  # m, CoM height above the table at rest
    d: float  # m, pivot line to CoM projection (for pushes along the object's +x)
    theta_star: float  # rad, atan(d / z_c)
    push_height: float  # m above the table (the paper's)
    sdf_url: str  # package:// url

    @property
    def sdf_path(self) -> Path:
        return models_dir() / "objects" / f"{self.name}.sdf"


def _info(name: str, mass: float, z_c: float, d: float, push_height: float) -> ObjectInfo:
    url = f"package://{PACKAGE_NAME}/objects/{name}.sdf"
    return ObjectInfo(name, mass, z_c, d, float(np.arctan2(d, z_c)), push_height, url)


OBJECTS: dict[str, ObjectInfo] = {
    o.name: o
    for o in (
        _info("box", 0.658, 0.14624, 0.0462, 0.28),
        _info("heart", 0.219, 0.0980, 0.0436, 0.18),
        _info("flashlight", 0.336, 0.09656, 0.0261, 0.173),
        _info("monitor", 5.040, 0.2320, 0.06107, 0.475),
    )
}


def models_dir() -> Path:
    """The repository's models/ directory (the package is installed editable)."""
    path = Path(tipdrake.__file__).resolve().parents[1] / "models"
    if not (path / "package.xml").is_file():
        raise UsageError(
            f"tipdrake models not found at {path} (expected models/package.xml next to the "
            "tipdrake package: install the repository editable, pip install -e .)"
        )
    return path


def resolve_object(name_or_path: str) -> tuple[str, Path, ObjectInfo | None]:
    """(name, SDF path, catalogue entry or None) for a catalogue name or an SDF file path."""
    if name_or_path in OBJECTS:
        info = OBJECTS[name_or_path]
        return info.name, info.sdf_path, info
    path = Path(name_or_path).expanduser()
    if path.suffix.lower() not in (".sdf", ".urdf") or not path.is_file():
        names = ", ".join(OBJECTS)
        raise UsageError(f"unknown object '{name_or_path}': use one of {names} or an .sdf file")
    return path.stem, path.resolve(), None


@dataclass
class TippingSetup:
    """Everything an experiment needs to know about tipping one object at one pose.

    pivot_axis_W is oriented so that a right-hand rotation by +theta about it is the tipping
    sense (push along +x: +y). d is measured in the horizontal plane from the pivot line to
    com_xy_W. push_height and top_height are world z values.
    """

    name: str
    mass: float
    z_c: float
    d: float
    theta_star: float
    pivot_point_W: np.ndarray
    pivot_axis_W: np.ndarray
    com_xy_W: np.ndarray
    push_height: float
    p_W_near_face: np.ndarray
    top_height: float
    push_direction_W: np.ndarray


def _check_single_inertial_body(path: Path) -> None:
    """Refuse models that cannot carry a truth: exactly one link, with an <inertial>."""
    text = path.read_text()
    if "xmlns:drake" not in text:  # Drake accepts an undeclared drake: prefix, XML does not
        text = text.replace("<sdf", '<sdf xmlns:drake="http://drake.mit.edu"', 1)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise UsageError(f"{path}: not valid XML ({e})") from None
    links = list(root.iter("link"))
    if len(links) != 1 or links[0].find("inertial") is None:
        raise UsageError(
            f"{path}: an object model needs exactly one link with an <inertial> block "
            f"(found {len(links)} link(s)); its mass and CoM are the ground truth"
        )


def _shape_points(shape, n_circle: int = 720) -> np.ndarray:
    """Boundary points (N, 3) of a shape in its geometry frame (circles densely sampled)."""
    from pydrake.geometry import Box, Convex, Cylinder, Mesh, Sphere

    ang = np.linspace(0, 2 * np.pi, n_circle, endpoint=False)
    circle = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], axis=1)
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return signs * half
    if isinstance(shape, Cylinder):
        r, h = shape.radius(), shape.length() / 2
        return np.concatenate([circle * r + [0, 0, -h], circle * r + [0, 0, h]])
    if isinstance(shape, Sphere):
        rings = [
            circle * np.cos(lat) + [0, 0, np.sin(lat)]
            for lat in np.linspace(-np.pi / 2, np.pi / 2, 91)
        ]
        return np.concatenate(rings) * shape.radius()
    if isinstance(shape, (Mesh, Convex)):
        return _mesh_vertices_and_triangles(shape)[0]
    raise UsageError(
        f"collision shape {type(shape).__name__} is not supported for objects "
        "(use Box, Cylinder, Sphere or an .obj Mesh/Convex)"
    )


def _mesh_vertices_and_triangles(shape) -> tuple[np.ndarray, np.ndarray]:
    path = shape.source().path()
    if path.suffix.lower() != ".obj":
        raise UsageError(f"object mesh {path}: only .obj meshes are supported")
    stat = path.stat()
    return _read_obj(path, tuple(shape.scale3()), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _read_obj(path: Path, scale: tuple, size: int, mtime_ns: int) -> tuple[np.ndarray, np.ndarray]:
    # Kept per file version, read-only, as the object parses are: planning a probe casts
    # rays at one mesh many times.
    from pydrake.geometry import ReadObjToTriangleSurfaceMesh

    mesh = ReadObjToTriangleSurfaceMesh(path, np.array(scale))
    verts = np.array(mesh.vertices())
    tris = np.array([[t.vertex(i) for i in range(3)] for t in mesh.triangles()])
    verts.flags.writeable = tris.flags.writeable = False
    return verts, tris


def _ray_entry(shape, origin: np.ndarray, direction: np.ndarray) -> float | None:
    """Smallest s >= 0 where origin + s*direction enters the shape (geometry frame)."""
    from pydrake.geometry import Box, Convex, Cylinder, Mesh, Sphere

    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - origin) / direction
            t2 = (half - origin) / direction
        lo = np.where(
            direction == 0, np.where(np.abs(origin) <= half, -np.inf, np.inf), np.minimum(t1, t2)
        )
        hi = np.where(
            direction == 0, np.where(np.abs(origin) <= half, np.inf, -np.inf), np.maximum(t1, t2)
        )
        enter, leave = lo.max(), hi.min()
        return float(max(enter, 0.0)) if enter <= leave and leave >= 0 else None
    if isinstance(shape, Sphere):
        b = origin @ direction
        disc = b * b - (origin @ origin - shape.radius() ** 2)
        return float(max(-b - np.sqrt(disc), 0.0)) if disc >= 0 else None
    if isinstance(shape, Cylinder):
        r, h = shape.radius(), shape.length() / 2
        hits = []
        a = direction[0] ** 2 + direction[1] ** 2
        b = origin[0] * direction[0] + origin[1] * direction[1]
        c = origin[0] ** 2 + origin[1] ** 2 - r * r
        if a > 1e-15 and b * b - a * c >= 0:
            s = (-b - np.sqrt(b * b - a * c)) / a
            if abs(origin[2] + s * direction[2]) <= h:
                hits.append(s)
        if abs(direction[2]) > 1e-15:
            for zc in (-h, h):
                s = (zc - origin[2]) / direction[2]
                p = origin + s * direction
                if p[0] ** 2 + p[1] ** 2 <= r * r:
                    hits.append(s)
        hits = [s for s in hits if s >= 0]
        return float(min(hits)) if hits else None
    if isinstance(shape, (Mesh, Convex)):
        verts, tris = _mesh_vertices_and_triangles(shape)
        return _ray_mesh_entry(verts[tris], origin, direction)
    return None


def _ray_mesh_entry(tri: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float | None:
    """Möller-Trumbore over all triangles (T, 3, 3); nearest non-negative hit."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pvec = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, pvec)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = origin - tri[:, 0]
    u = np.einsum("ij,ij->i", tvec, pvec) * inv
    qvec = np.cross(tvec, e1)
    v = (qvec @ direction) * inv
    s = np.einsum("ij,ij->i", e2, qvec) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (s >= 0)
    return float(s[hit].min()) if hit.any() else None


@dataclass
class ObjectModelGeometry:
    """An object model as parsed: the body's inertial and collision shapes, in the model frame O."""

    mass: float
    p_OCm: np.ndarray  # CoM in O
    shapes: list  # [(shape, X_OG)]
    body_name: str
    X_OB: RigidTransform  # the body's pose in O

    def collision_points_O(self) -> np.ndarray:
        pts = [X_OG.multiply(_shape_points(shape).T).T for shape, X_OG in self.shapes]
        return np.concatenate(pts)


def load_object_geometry(sdf_path: Path) -> ObjectModelGeometry:
    """Parse one object model: its single body's mass, CoM and collision shapes in O.

    A parse is kept per file version (path, size, modification time) and shared, read-only:
    planning and building a trial ask for the same model many times, and each parse costs
    tens of milliseconds.
    """
    path = Path(sdf_path).resolve()
    stat = path.stat()
    return _parse_object_geometry(path, stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _parse_object_geometry(sdf_path: Path, size: int, mtime_ns: int) -> ObjectModelGeometry:
    # size and mtime_ns only key the cache: an edited file is parsed again.
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    _check_single_inertial_body(sdf_path)
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    (instance,) = parser.AddModels(str(sdf_path))
    (body_index,) = plant.GetBodyIndices(instance)
    body = plant.get_body(body_index)
    X_OB = plant.GetDefaultFloatingBaseBodyPose(body)
    inspector = scene_graph.model_inspector()
    shapes = []
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        if inspector.GetProximityProperties(geometry_id) is None:
            continue
        X_BG = inspector.GetPoseInFrame(geometry_id)
        shapes.append((inspector.GetShape(geometry_id), X_OB @ X_BG))
    if not shapes:
        raise UsageError(f"{sdf_path}: the object has no collision geometry to stand on")
    p_OCm = np.array(X_OB.multiply(body.default_com()))
    p_OCm.flags.writeable = False
    return ObjectModelGeometry(float(body.default_mass()), p_OCm, shapes, body.name(), X_OB)


def resting_offset_z(geometry: ObjectModelGeometry) -> float:
    """Lowest collision point's z in O: the model sits on the table when O is this far below."""
    return float(geometry.collision_points_O()[:, 2].min())


def derive_tipping_setup(
    name_or_path: str,
    X_WO,
    push_direction_W=(1.0, 0.0, 0.0),
    push_height: float | None = None,
    table_z: float = 0.0,
) -> TippingSetup:
    """The tipping setup of an object standing on the table at X_WO, pushed along a direction.

    X_WO (RigidTransform) is the model frame's pose; its z is ignored: the object stands on
    the table (lowest collision point at table_z). push_direction_W must be horizontal. The
    pivot is the far bottom edge along the push (for a round base, the rim point), taken on
    the push line through the CoM projection. push_height is measured from the table top
    (default: the paper's for catalogued objects, 90 % of the height for custom ones).
    """
    name, _, info = resolve_object(name_or_path)
    u = np.asarray(push_direction_W, dtype=float)
    if abs(u[2]) > 1e-9 or np.linalg.norm(u) < 1e-9:
        raise UsageError("the push direction must be a non-zero horizontal vector")
    u = u / np.linalg.norm(u)
    geometry, X_WO = standing_pose(name_or_path, X_WO, table_z)

    pts_W = X_WO.multiply(geometry.collision_points_O().T).T
    p_WCm = X_WO.multiply(geometry.p_OCm)
    com_xy = p_WCm[:2]
    bottom = pts_W[pts_W[:, 2] <= table_z + BOTTOM_TOLERANCE]
    _check_stands(name, bottom[:, :2], com_xy)
    d = float(((bottom[:, :2] - com_xy) @ u[:2]).max())
    if d <= 0:
        raise UsageError(f"{name}: the CoM projection is outside the base along the push")
    z_c = float(p_WCm[2] - table_z)
    top = float(pts_W[:, 2].max())
    if push_height is None:
        fraction = CUSTOM_PUSH_HEIGHT_FRACTION * (top - table_z)
        push_height = info.push_height if info is not None else fraction
    push_z = table_z + push_height
    if not table_z < push_z < top:
        raise UsageError(f"{name}: push height {push_height:.3f} m is not on the object")

    start = np.array([*(com_xy - 10.0 * u[:2]), push_z])
    entry = _entry(geometry, X_WO, start, u)
    if entry is None:
        raise UsageError(f"{name}: the push line at {push_height:.3f} m misses the object")
    return TippingSetup(
        name=name,
        mass=geometry.mass,
        z_c=z_c,
        d=d,
        theta_star=float(np.arctan2(d, z_c)),
        pivot_point_W=np.array([*(com_xy + d * u[:2]), table_z]),
        pivot_axis_W=np.cross([0.0, 0.0, 1.0], u),
        com_xy_W=com_xy.copy(),
        push_height=push_z,
        p_W_near_face=start + entry * u,
        top_height=top,
        push_direction_W=u,
    )


def _check_stands(name: str, base_xy: np.ndarray, com_xy: np.ndarray) -> None:
    """UsageError unless the object stands upright on its own: its base touches the table
    over an area (not a point or a line, on which it would roll or fall) and its CoM lies
    over that area (the convex hull of the base's contact points)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(base_xy)
    except (QhullError, ValueError):
        raise UsageError(
            f"{name}: cannot stand upright: its base touches the table at a point or along a line"
        ) from None
    # Facets as n . p + c <= 0 inside. The base's narrowest width is the smallest of its
    # extents normal to a facet (a lying cylinder's contact strip is a few mm: it rolls).
    normals, offsets = hull.equations[:, :2], hull.equations[:, 2]
    width = float((-(base_xy[hull.vertices] @ normals.T + offsets)).max(axis=0).min())
    if width < MIN_BASE_WIDTH:
        raise UsageError(
            f"{name}: cannot stand upright: its base touches the table along a line "
            f"({1e3 * width:.1f} mm wide)"
        )
    # The CoM's largest signed distance to the facets.
    outside = float((normals @ com_xy + offsets).max())
    if outside >= 0.0:
        raise UsageError(
            f"{name}: cannot stand upright: its CoM lies {1e3 * outside:.1f} mm outside its base"
        )


def _entry(geometry: ObjectModelGeometry, X_WO, start: np.ndarray, u: np.ndarray) -> float | None:
    """Distance along u from start (W) to where the line first enters the object."""
    entries = []
    for shape, X_OG in geometry.shapes:
        X_GW = (X_WO @ X_OG).inverse()
        s = _ray_entry(shape, X_GW.multiply(start), X_GW.rotation().multiply(u))
        if s is not None:
            entries.append(s)
    return min(entries) if entries else None


def face_profile(setup: TippingSetup, X_WO, heights, name_or_path: str) -> list[float | None]:
    """Where the pushed face lies, along the push, at each height (W z) of the push plane,
    relative to the push point (m; None where the line misses the object): the face's
    profile in the plane the finger moves in as the object tips.

    X_WO as for derive_tipping_setup (its z is ignored: the object stands on the table).
    """
    geometry, X_WO = standing_pose(name_or_path, X_WO, float(setup.pivot_point_W[2]))
    u = np.asarray(setup.push_direction_W, dtype=float)
    out = []
    for z in heights:
        start = np.array([*(setup.com_xy_W - 10.0 * u[:2]), z])
        entry = _entry(geometry, X_WO, start, u)
        out.append(None if entry is None else float((start + entry * u - setup.p_W_near_face) @ u))
    return out


def pivot_support(setup: TippingSetup, X_WO, name_or_path: str) -> tuple[float, float]:
    """Where the base touches the table along the pivot line: the span (m along the pivot
    axis, from the push line through the CoM) of the bottom points within BOTTOM_TOLERANCE
    of the pivot line. Tipping stays in the push plane only when the span straddles 0; a
    base that rests on the pivot line beside the push line (one lobe of a round base) rolls
    sideways onto its rim as it tips."""
    geometry, X_WO = standing_pose(name_or_path, X_WO, float(setup.pivot_point_W[2]))
    pts = X_WO.multiply(geometry.collision_points_O().T).T
    table_z = float(setup.pivot_point_W[2])
    rel = pts[pts[:, 2] <= table_z + BOTTOM_TOLERANCE][:, :2] - setup.com_xy_W
    along = rel @ np.asarray(setup.push_direction_W)[:2]
    lateral = rel[along >= setup.d - 5 * BOTTOM_TOLERANCE] @ np.asarray(setup.pivot_axis_W)[:2]
    return float(lateral.min()), float(lateral.max())


def standing_pose(name_or_path: str, X_WO, table_z: float):
    """The object's parsed geometry and X_WO with its z replaced so that the object stands
    on the table (lowest collision point at table_z)."""
    from pydrake.math import RigidTransform

    _, path, _ = resolve_object(name_or_path)
    geometry = load_object_geometry(path)
    p = np.asarray(X_WO.translation(), dtype=float).copy()
    p[2] = table_z - resting_offset_z(geometry)
    return geometry, RigidTransform(X_WO.rotation(), p)


def camera_tag_pose(setup: TippingSetup, X_WO, name_or_path: str, view_W: np.ndarray):
    """X_OT: where a tag plate goes so that a camera looking along view_W (the pivot axis,
    either way) sees it face on: on the object's face toward the camera, above the CoM
    projection at the CoM's height (kept a plate's half edge clear of the table and the
    top). None where that line of sight misses the object.

    The plate's frame is the catalogue tags' as their camera sees them (x along the push
    and y along the view for a camera looking along +pivot axis, z up at rest), so every tag
    looks to its camera as the catalogue's do. A curved face gets a flat plate touching it
    at the centre: the tag's tilt is the object's either way.
    """
    from pydrake.math import RigidTransform, RotationMatrix

    table_z = float(setup.pivot_point_W[2])
    geometry, X_WO = standing_pose(name_or_path, X_WO, table_z)
    half = TAG_PLATE[2] / 2
    if setup.top_height - table_z < 2 * half + 2 * TAG_STANDOFF:
        return None
    z = float(np.clip(table_z + setup.z_c, table_z + half + TAG_STANDOFF, setup.top_height - half))
    view = np.asarray(view_W, dtype=float)
    side = float(np.sign(view @ setup.pivot_axis_W))
    start = np.array([*(setup.com_xy_W - 10.0 * view[:2]), z])
    entry = _entry(geometry, X_WO, start, view)
    if entry is None:
        return None
    p_WT = start + (entry - TAG_STANDOFF) * view
    R_WT = RotationMatrix(np.column_stack([side * setup.push_direction_W, view, [0.0, 0.0, 1.0]]))
    return X_WO.inverse() @ RigidTransform(R_WT, p_WT)
