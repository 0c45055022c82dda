"""Probe sets in the "tipdrake-probe/1" format: several trials of one object, tipped about
different edges, that together fix its mass and its 3-D CoM (docs/contracts.md).

A PROBE.json lists the trials (CSV paths relative to the file; each keeps its own sidecar
with its pivot, com_xy not needed), the widths between opposite edges that a user measured
(`{"trials": [i, j], "width": W, "sd": s}`), and optionally the object's name and its truth
(`{"mass": kg, "com": [x, y, z]}` in W at rest). Reading validates everything and raises
TrialFormatError with one line naming the file and the entry, as trial logs do.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tipdrake.errors import TrialFormatError
from tipdrake.files import write_text_atomic
from tipdrake.trial import Trial, load_json, read_trial, write_trial

FORMAT = "tipdrake-probe/1"


@dataclass(frozen=True)
class Width:
    """Trials i and j tipped about opposite parallel edges W apart (1 SD sd), m."""

    i: int
    j: int
    width: float
    sd: float


@dataclass
class Probe:
    paths: list[Path]
    trials: list[Trial]
    widths: list[Width]
    object: str | None = None
    truth: dict | None = None  # {"mass": kg, "com": np.ndarray (3,)}


def is_probe_file(path: str | os.PathLike) -> bool:
    """A .json file whose `format` is tipdrake-probe/1 (a quick look, no validation)."""
    p = Path(path)
    if p.suffix.lower() != ".json" or not p.is_file():
        return False
    try:
        return json.loads(p.read_text()).get("format") == FORMAT
    except (json.JSONDecodeError, AttributeError, UnicodeDecodeError):
        return False


def read_probe(path: str | os.PathLike) -> Probe:
    """Read and validate a PROBE.json and every trial it lists."""
    path = Path(path)
    where = str(path)
    data = load_json(path, "file not found")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else None
        hint = " (a trial's sidecar: pass its NAME.csv)" if found == "tipdrake-trial/1" else ""
        raise TrialFormatError(f"{where}: 'format' must be \"{FORMAT}\", got {found!r}{hint}")
    names = data.get("trials")
    if not isinstance(names, list) or len(names) < 2 or not all(isinstance(n, str) for n in names):
        raise TrialFormatError(f"{where}: 'trials' must list at least two trial CSV paths")
    # The file's own fields are checked before its trials are read (each one a CSV).
    widths = [_width(entry, k, len(names), where) for k, entry in enumerate(data.get("widths", []))]
    truth = data.get("truth")
    if truth is not None:
        com = truth.get("com") if isinstance(truth, dict) else None
        mass = truth.get("mass") if isinstance(truth, dict) else None
        ok = isinstance(mass, (int, float)) and mass > 0 and isinstance(com, list)
        if not ok or len(com) != 3 or not all(isinstance(v, (int, float)) for v in com):
            raise TrialFormatError(
                f"{where}: 'truth' must have a positive 'mass' and a 'com' of three numbers"
            )
        truth = {"mass": float(mass), "com": np.asarray(com, dtype=float)}
    paths = [(path.parent / name).resolve() for name in names]
    trials = [read_trial(p) for p in paths]
    return Probe(paths, trials, widths, data.get("object"), truth)


def _width(entry, k: int, n: int, where: str) -> Width:
    here = f"{where}: 'widths'[{k}]"
    if not isinstance(entry, dict):
        raise TrialFormatError(f"{here}: must be an object with 'trials', 'width' and 'sd'")
    pair, width, sd = entry.get("trials"), entry.get("width"), entry.get("sd", 0.0)
    if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(i, int) for i in pair)):
        raise TrialFormatError(f"{here}: 'trials' must be two trial indexes")
    if not all(0 <= i < n for i in pair) or pair[0] == pair[1]:
        raise TrialFormatError(f"{here}: 'trials' {pair} must be two different indexes < {n}")
    for name, value in (("width", width), ("sd", sd)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TrialFormatError(f"{here}: '{name}' must be a number (m)")
        if not math.isfinite(value) or value < 0 or (name == "width" and value == 0):
            rule = "positive" if name == "width" else "non-negative"
            raise TrialFormatError(f"{here}: '{name}' must be {rule} (m)")
    return Width(pair[0], pair[1], float(width), float(sd))


def write_probe(
    trials: list[Trial],
    path: str | os.PathLike,
    widths: list[Width] = (),
    object_name: str | None = None,
    truth: dict | None = None,
) -> Path:
    """Write trial_K.csv/.json beside PROBE.json and the PROBE.json listing them (each file
    written atomically)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [write_trial(t, path.parent / f"trial_{k}")[0].name for k, t in enumerate(trials)]
    return write_probe_index(path, names, widths, object_name, truth)


def write_probe_index(
    path: str | os.PathLike,
    names: list[str],
    widths: list[Width] = (),
    object_name: str | None = None,
    truth: dict | None = None,
) -> Path:
    """Write PROBE.json alone (atomically), listing trial CSVs already written beside it by
    name: for a run that writes each trial as soon as it is in."""
    path = Path(path)
    data: dict = {
        "format": FORMAT,
        "trials": list(names),
        "widths": [{"trials": [w.i, w.j], "width": w.width, "sd": w.sd} for w in widths],
    }
    if object_name is not None:
        data["object"] = object_name
    if truth is not None:
        data["truth"] = {"mass": truth["mass"], "com": [float(v) for v in truth["com"]]}
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")
    return path
