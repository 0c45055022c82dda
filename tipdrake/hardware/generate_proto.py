"""Regenerate tipdrake/hardware/egm_pb2.py from egm.proto (a developer tool, not a runtime one).

    python -m tipdrake.hardware.generate_proto           # rewrite egm_pb2.py + its stamp
    python -m tipdrake.hardware.generate_proto --check   # exit 1 if the committed module is stale

It runs protoc from the `grpcio-tools` package with the interpreter it is started with. Use
grpcio-tools 1.62.x (protoc 25, protobuf 4.25 gencode): its output has no gencode/runtime
version gate, so the committed module imports with every protobuf runtime from 4.21 up to the
7.x installed here. Newer protoc releases stamp a minimum runtime into the module. The tool
pins protobuf < 5, so install it in a throw-away venv, not in the project's:

    python -m venv /tmp/protoc-venv && /tmp/protoc-venv/bin/pip install "grpcio-tools==1.62.3"
    /tmp/protoc-venv/bin/python -m tipdrake.hardware.generate_proto   # from the repo root

Next to the module it writes egm_pb2.stamp.json: the SHA-256 of egm.proto it was generated
from and the protoc version. The tests compare that hash with the .proto on disk (no protoc
needed), so editing the .proto without regenerating fails loudly.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

HARDWARE_DIR = Path(__file__).resolve().parent
PROTO_PATH = HARDWARE_DIR / "egm.proto"
MODULE_PATH = HARDWARE_DIR / "egm_pb2.py"
STAMP_PATH = HARDWARE_DIR / "egm_pb2.stamp.json"


def proto_sha256(proto_path: Path = PROTO_PATH) -> str:
    """Hash of the .proto text: what the stamp records and the tests re-check."""
    return hashlib.sha256(proto_path.read_bytes()).hexdigest()


def _run_protoc(args: list[str]) -> str:
    result = subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", *args],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(f"protoc failed ({result.returncode}): {result.stderr.strip()}")
    return result.stdout.strip()


def protoc_version() -> str:
    return _run_protoc(["--version"])


def descriptor_set_from_proto(proto_path: Path = PROTO_PATH) -> bytes:
    """A serialized FileDescriptorSet that protoc builds from `proto_path` (no source info)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "egm.desc"
        _run_protoc(
            [f"--proto_path={proto_path.parent}", f"--descriptor_set_out={out}", proto_path.name]
        )
        return out.read_bytes()


def generate(out_dir: Path = HARDWARE_DIR, proto_path: Path = PROTO_PATH) -> None:
    """Write egm_pb2.py and egm_pb2.stamp.json into `out_dir`."""
    _run_protoc([f"--proto_path={proto_path.parent}", f"--python_out={out_dir}", proto_path.name])
    stamp = {
        "proto": proto_path.name,
        "proto_sha256": proto_sha256(proto_path),
        "protoc": protoc_version(),
    }
    (out_dir / STAMP_PATH.name).write_text(json.dumps(stamp, indent=2) + "\n")


def check() -> list[str]:
    """Differences between the committed module and a fresh protoc run (empty when current)."""
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        problems = []
        if (Path(tmp) / MODULE_PATH.name).read_text() != MODULE_PATH.read_text():
            problems.append(f"{MODULE_PATH.name} differs from protoc's output for egm.proto")
        fresh = json.loads((Path(tmp) / STAMP_PATH.name).read_text())
        committed = json.loads(STAMP_PATH.read_text()) if STAMP_PATH.exists() else {}
        if fresh["proto_sha256"] != committed.get("proto_sha256"):
            problems.append(f"{STAMP_PATH.name} does not record the current egm.proto hash")
        return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    if args.check:
        problems = check()
        for problem in problems:
            print(f"stale: {problem}", file=sys.stderr)
        return 1 if problems else 0
    generate()
    print(f"wrote {MODULE_PATH} and {STAMP_PATH.name} ({protoc_version()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
