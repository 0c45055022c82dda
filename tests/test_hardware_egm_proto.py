"""The committed egm_pb2.py is generated from egm.proto, and egm.proto is egm.md's schema."""

import importlib.util
import json

import pytest
from google.protobuf import descriptor_pb2
from google.protobuf.descriptor_pb2 import FieldDescriptorProto as F

from tipdrake.hardware import egm_pb2, generate_proto

OPT, REQ, REP = F.LABEL_OPTIONAL, F.LABEL_REQUIRED, F.LABEL_REPEATED

# egm.md's table: message -> [(number, label, type, name)] ("M" = a message, "E" = an enum)
SCHEMA = {
    "EgmHeader": [(1, OPT, F.TYPE_UINT32, "seqno"), (2, OPT, F.TYPE_UINT32, "tm"),
                  (3, OPT, F.TYPE_ENUM, "mtype")],
    "EgmCartesian": [(i + 1, REQ, F.TYPE_DOUBLE, n) for i, n in enumerate("xyz")],
    "EgmQuaternion": [(i + 1, REQ, F.TYPE_DOUBLE, f"u{i}") for i in range(4)],
    "EgmEuler": [(i + 1, REQ, F.TYPE_DOUBLE, n) for i, n in enumerate("xyz")],
    "EgmClock": [(1, REQ, F.TYPE_UINT64, "sec"), (2, REQ, F.TYPE_UINT64, "usec")],
    "EgmPose": [(1, OPT, F.TYPE_MESSAGE, "pos"), (2, OPT, F.TYPE_MESSAGE, "orient"),
                (3, OPT, F.TYPE_MESSAGE, "euler")],
    "EgmCartesianSpeed": [(1, REP, F.TYPE_DOUBLE, "value")],
    "EgmJoints": [(1, REP, F.TYPE_DOUBLE, "joints")],
    "EgmExternalJoints": [(1, REP, F.TYPE_DOUBLE, "joints")],
    "EgmPlanned": [(1, OPT, F.TYPE_MESSAGE, "joints"), (2, OPT, F.TYPE_MESSAGE, "cartesian"),
                   (3, OPT, F.TYPE_MESSAGE, "externalJoints"), (4, OPT, F.TYPE_MESSAGE, "time")],
    "EgmFeedBack": [(1, OPT, F.TYPE_MESSAGE, "joints"), (2, OPT, F.TYPE_MESSAGE, "cartesian"),
                    (3, OPT, F.TYPE_MESSAGE, "externalJoints"), (4, OPT, F.TYPE_MESSAGE, "time")],
    "EgmSpeedRef": [(1, OPT, F.TYPE_MESSAGE, "joints"), (2, OPT, F.TYPE_MESSAGE, "cartesians"),
                    (3, OPT, F.TYPE_MESSAGE, "externalJoints")],
    "EgmPathCorr": [(1, REQ, F.TYPE_MESSAGE, "pos"), (2, REQ, F.TYPE_UINT32, "age")],
    "EgmMotorState": [(1, REQ, F.TYPE_ENUM, "state")],
    "EgmMCIState": [(1, REQ, F.TYPE_ENUM, "state")],
    "EgmRapidCtrlExecState": [(1, REQ, F.TYPE_ENUM, "state")],
    "EgmTestSignals": [(1, REP, F.TYPE_DOUBLE, "signals")],
    "EgmMeasuredForce": [(1, OPT, F.TYPE_BOOL, "fcActive"), (2, REP, F.TYPE_DOUBLE, "force")],
    "EgmCollisionInfo": [(1, OPT, F.TYPE_BOOL, "collsionTriggered"),
                         (2, REP, F.TYPE_DOUBLE, "collDetQuota")],
    "EgmRAPIDdata": [(1, OPT, F.TYPE_BOOL, "digVal"), (2, REP, F.TYPE_DOUBLE, "dnum")],
    "EgmRobot": [
        (1, OPT, F.TYPE_MESSAGE, "header"), (2, OPT, F.TYPE_MESSAGE, "feedBack"),
        (3, OPT, F.TYPE_MESSAGE, "planned"), (4, OPT, F.TYPE_MESSAGE, "motorState"),
        (5, OPT, F.TYPE_MESSAGE, "mciState"), (6, OPT, F.TYPE_BOOL, "mciConvergenceMet"),
        (7, OPT, F.TYPE_MESSAGE, "testSignals"), (8, OPT, F.TYPE_MESSAGE, "rapidExecState"),
        (9, OPT, F.TYPE_MESSAGE, "measuredForce"), (10, OPT, F.TYPE_DOUBLE, "utilizationRate"),
        (11, OPT, F.TYPE_UINT32, "moveIndex"), (12, OPT, F.TYPE_MESSAGE, "CollisionInfo"),
        (13, OPT, F.TYPE_MESSAGE, "RAPIDfromRobot"),
    ],
    "EgmSensor": [(1, OPT, F.TYPE_MESSAGE, "header"), (2, OPT, F.TYPE_MESSAGE, "planned"),
                  (3, OPT, F.TYPE_MESSAGE, "speedRef"), (4, OPT, F.TYPE_MESSAGE, "RAPIDtoRobot")],
}  # fmt: skip

ENUMS = {
    "EgmHeader.MessageType": ["MSGTYPE_UNDEFINED", "MSGTYPE_COMMAND", "MSGTYPE_DATA",
                              "MSGTYPE_CORRECTION", "MSGTYPE_PATH_CORRECTION"],
    "EgmMotorState.MotorStateType": ["MOTORS_UNDEFINED", "MOTORS_ON", "MOTORS_OFF"],
    "EgmMCIState.MCIStateType": ["MCI_UNDEFINED", "MCI_ERROR", "MCI_STOPPED", "MCI_RUNNING"],
    "EgmRapidCtrlExecState.RapidCtrlExecStateType": ["RAPID_UNDEFINED", "RAPID_STOPPED",
                                                     "RAPID_RUNNING"],
}  # fmt: skip


def test_committed_module_was_generated_from_this_proto():
    stamp = json.loads(generate_proto.STAMP_PATH.read_text())
    assert stamp["proto_sha256"] == generate_proto.proto_sha256(), (
        "egm.proto changed since egm_pb2.py was generated: "
        "run python -m tipdrake.hardware.generate_proto (see its docstring)"
    )


def _file_proto() -> descriptor_pb2.FileDescriptorProto:
    """The module's descriptor as a FileDescriptorProto: labels included (protobuf 7's
    FieldDescriptor no longer exposes them)."""
    proto = descriptor_pb2.FileDescriptorProto()
    egm_pb2.DESCRIPTOR.CopyToProto(proto)
    return proto


def test_module_descriptor_matches_egm_md_schema():
    proto = _file_proto()
    assert proto.package == "abb.egm"
    messages = {m.name: m for m in proto.message_type}
    assert set(messages) == set(SCHEMA)
    for name, fields in SCHEMA.items():
        got = [(f.number, f.label, f.type, f.name) for f in messages[name].field]
        assert sorted(got) == sorted(fields), name
        for f in messages[name].field:
            assert not f.options.packed, f"{name}.{f.name} must stay unpacked"


def test_module_enums_match_egm_md():
    for path, names in ENUMS.items():
        message_name, enum_name = path.split(".")
        enum = egm_pb2.DESCRIPTOR.message_types_by_name[message_name].enum_types_by_name[enum_name]
        assert [(v.name, v.number) for v in enum.values] == [(n, i) for i, n in enumerate(names)]


def test_module_syntax_is_proto2():
    assert _file_proto().syntax in ("", "proto2")


@pytest.mark.skipif(
    importlib.util.find_spec("grpc_tools") is None,
    reason="grpcio-tools (protoc) not installed: a dev tool, see generate_proto.py",
)
def test_module_descriptor_equals_fresh_protoc_output():
    fresh = descriptor_pb2.FileDescriptorSet.FromString(generate_proto.descriptor_set_from_proto())
    committed = _file_proto()
    for file in (fresh.file[0], committed):  # --descriptor_set_out adds json_name; gencode not
        for message in file.message_type:
            for f in message.field:
                f.ClearField("json_name")
    assert fresh.file[0] == committed
