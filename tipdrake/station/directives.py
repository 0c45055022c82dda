"""The station's scene as Drake model directives: the arm, its tool, the table and the object.

MakeStation and MakeArmPlant build the scene from these directives alone. A scenario file
may spell any of the four models as directives itself (models/scenarios/box.yaml) or give
the short named fields (robot_base, table_center, object, object_pose); LoadScenario reads
the directives back into the named fields, because planning (the push start, the camera
pose, the tipping setup) works from them before any plant exists, and one form in memory
keeps the two spellings from disagreeing.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import AddModel, AddWeld, ModelDirective

from tipdrake.errors import UsageError
from tipdrake.objects import OBJECTS, PACKAGE_NAME, models_dir

ARM_MODEL, TOOL_MODEL, TABLE_MODEL, OBJECT_MODEL = "irb120", "tool", "table", "object"
STATION_MODELS = (ARM_MODEL, TOOL_MODEL, TABLE_MODEL, OBJECT_MODEL)

ARM_URL = f"package://{PACKAGE_NAME}/irb120/irb120.sdf"
TOOL_URL = f"package://{PACKAGE_NAME}/irb120/tool.sdf"
TABLE_URL = f"package://{PACKAGE_NAME}/objects/table.sdf"

ARM_BASE_FRAME = f"{ARM_MODEL}::base"
FLANGE_FRAME = f"{ARM_MODEL}::link_6"
TOOL_MOUNT_FRAME = f"{TOOL_MODEL}::ft_sensor"
TABLE_TOP_FRAME = f"{TABLE_MODEL}::table"

# The sensor frame is the flange frame turned +90 deg about y: its z is the flange x axis.
X_FLANGE_SENSOR = RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2), np.zeros(3))

_ANGLE_TOL = 1e-9  # rad: a rotation "about z only" within this


def _weld(parent: str, child: str, X_PC: RigidTransform) -> ModelDirective:
    return ModelDirective(add_weld=AddWeld(parent=parent, child=child, X_PC=Transform(X_PC)))


def _model(name: str, url: str, **kwargs) -> ModelDirective:
    return ModelDirective(add_model=AddModel(file=url, name=name, **kwargs))


def ArmDirectives(X_WBase: RigidTransform) -> list[ModelDirective]:
    """The IRB120 welded to W at X_WBase, and the tool welded to its flange (the F/T
    sensor's mount, whose weld reaction is the sensor's reading)."""
    return [
        _model(ARM_MODEL, ARM_URL),
        _weld("world", ARM_BASE_FRAME, X_WBase),
        _model(TOOL_MODEL, TOOL_URL),
        _weld(FLANGE_FRAME, TOOL_MOUNT_FRAME, X_FLANGE_SENSOR),
    ]


def TableDirectives(X_WT: RigidTransform) -> list[ModelDirective]:
    """The table, its top frame welded to W at X_WT."""
    return [_model(TABLE_MODEL, TABLE_URL), _weld("world", TABLE_TOP_FRAME, X_WT)]


def object_url(object_name_or_path: str) -> str:
    """The object's model URL: package:// for a catalogue object, else file:// and the
    absolute path as it is (Drake reads a file:// URL's path verbatim: a percent-encoded
    space, as Path.as_uri writes it, would name another file)."""
    if object_name_or_path in OBJECTS:
        relative = OBJECTS[object_name_or_path].sdf_path.relative_to(models_dir())
        return f"package://{PACKAGE_NAME}/{relative.as_posix()}"
    return f"file://{Path(object_name_or_path).expanduser().resolve().as_posix()}"


def ObjectDirective(
    object_name_or_path: str, body_name: str, X_WB: RigidTransform | None
) -> ModelDirective:
    """The object as a free body; X_WB, its body's pose at t = 0 (None: not given)."""
    pose = {} if X_WB is None else {body_name: Transform(X_WB)}
    return _model(OBJECT_MODEL, object_url(object_name_or_path), default_free_body_pose=pose)


def _object_from_url(url: str) -> str:
    """A catalogue name or an SDF path from the object directive's file URL."""
    prefix = f"package://{PACKAGE_NAME}/"
    if url.startswith(prefix):
        path = models_dir() / url[len(prefix) :]
        for name, info in OBJECTS.items():
            if info.sdf_path.resolve() == path.resolve():
                return name
        return str(path)
    if url.startswith("file://"):
        return url[len("file://") :]
    raise UsageError(
        f"directives: the object's file must be a package://{PACKAGE_NAME}/ or file:// URL,"
        f" got {url!r}"
    )


def _world_weld(weld: AddWeld) -> AddWeld:
    """The weld, which must hold its child to world; UsageError otherwise."""
    if weld.parent != "world" or weld.X_PC.base_frame not in (None, "", "world"):
        raise UsageError(f"directives: {weld.child} must be welded to world")
    return weld


def upright_yaw(X: RigidTransform, what: str) -> float:
    """The yaw (rad about z) of a pose that must stand upright; UsageError otherwise."""
    R = X.rotation().matrix()
    if abs(R[2, 2] - 1.0) > _ANGLE_TOL:
        raise UsageError(f"directives: {what} must be turned about z only (it stands upright)")
    return float(np.arctan2(R[1, 0], R[0, 0]))


@dataclass
class StationModels:
    """What a scenario's directives say of the station's four models (None: not given).

    table: (x, y, yaw, top z) of the table's top frame; object_pose: the object body's
    X_WB, or None where the object is given without one (placed automatically).
    """

    robot_base: Transform | None = None
    table: tuple[float, float, float, float] | None = None
    object: str | None = None
    object_pose: RigidTransform | None = None
    others: list[ModelDirective] = field(default_factory=list)


def ReadStationDirectives(directives: list[ModelDirective]) -> StationModels:
    """Split a scenario's directives into the station's four models and the rest.

    The arm and tool must be the station's own files, the tool on the flange as
    ArmDirectives welds it (the kinematics and the F/T model assume both); a station model
    that is added must be welded (the object excepted: a free body) and be added once.
    """
    found = StationModels()
    added: dict[str, AddModel] = {}
    welded: dict[str, AddWeld] = {}
    weld_of = {
        ARM_BASE_FRAME: ARM_MODEL,
        TOOL_MOUNT_FRAME: TOOL_MODEL,
        TABLE_TOP_FRAME: TABLE_MODEL,
    }
    for directive in directives:
        model, weld = directive.add_model, directive.add_weld
        if model is not None and model.name in STATION_MODELS:
            if model.name in added:
                raise UsageError(f"directives: the model {model.name!r} is added twice")
            added[model.name] = model
        elif weld is not None and weld.child in weld_of:
            welded[weld_of[weld.child]] = weld
        else:
            found.others.append(directive)
    for name, url in ((ARM_MODEL, ARM_URL), (TOOL_MODEL, TOOL_URL), (TABLE_MODEL, TABLE_URL)):
        if name in added and added[name].file != url:
            raise UsageError(f"directives: the {name} model is the station's own, {url}")
        if (name in added) != (name in welded):
            state = "added but not welded" if name in added else "welded but not added"
            raise UsageError(f"directives: the {name} model is {state}")
        weld = welded.get(name)
        if weld is not None and weld.X_PC is None:
            raise UsageError(f"directives: the weld of {weld.child} needs X_PC")
    if ARM_MODEL in welded:
        found.robot_base = _world_weld(welded[ARM_MODEL]).X_PC
    if TOOL_MODEL in welded:
        weld = welded[TOOL_MODEL]
        X = weld.X_PC.GetDeterministicValue()
        if weld.parent != FLANGE_FRAME or not X.IsNearlyEqualTo(X_FLANGE_SENSOR, 1e-9):
            raise UsageError(
                f"directives: {TOOL_MOUNT_FRAME} must be welded to {FLANGE_FRAME} with"
                " X_PC {rotation: !Rpy {deg: [0, 90, 0]}}"
            )
    if TABLE_MODEL in welded:
        X_WT = _world_weld(welded[TABLE_MODEL]).X_PC.GetDeterministicValue()
        x, y, z = X_WT.translation()
        found.table = (float(x), float(y), upright_yaw(X_WT, "the table"), float(z))
    if OBJECT_MODEL in added:
        model = added[OBJECT_MODEL]
        found.object = _object_from_url(model.file)
        poses = dict(model.default_free_body_pose)
        if len(poses) > 1:
            raise UsageError("directives: the object is one body: give one default_free_body_pose")
        for transform in poses.values():
            if transform.base_frame not in (None, "", "world"):
                raise UsageError("directives: the object's default_free_body_pose is in world")
            found.object_pose = transform.GetDeterministicValue()
    return found
