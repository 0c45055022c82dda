"""Trial logs in the public "tipdrake-trial/1" format: NAME.csv + NAME.json (DESIGN.md).

Reading validates everything a fit relies on and raises TrialFormatError with one line that
names the file, the line and the column, so the CLI can print it and exit 2 instead of
showing a traceback. Writing is atomic (temporary files renamed into place) so an
interrupted run never leaves half a log.

Extension of the format (keeps old files valid): an optional `tag_visible` column (0/1).
Rows with tag_visible = 0 are dropped camera frames: their theta or quaternion is ignored
(a zero quaternion is allowed there) and they are marked stale instead of being fitted.
A second optional column, `tilt_age` (s, >= 0), is how old the row's tilt measurement is
(a camera's latency plus the time since its frame): the estimator dates each tag frame at
its capture time, t - tilt_age, instead of when it arrived.
Optional columns `tag_px, tag_py, tag_pz` (m) are the tag's position in W, with the
quaternion columns its whole pose: the pivot fit then locates the rotation centre
(tipdrake.estimation.pivot_check). They need the quaternion columns.
An optional sidecar key, `tool_mass` (kg, > 0), is the mass whose inertia the F/T reads
(everything between its measuring point and the fingertip). With it the fit removes the
tool's inertial force from the logged force and ties the object's inertia to its mass and
CoM; without it the inertia is a free parameter of the fit.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tipdrake.errors import TrialFormatError
from tipdrake.eta import validate_eta
from tipdrake.files import write_text_atomic
from tipdrake.mechanics import STANDARD_GRAVITY, PivotGeometry

FORMAT = "tipdrake-trial/1"
REQUIRED = ("t", "fx", "fy", "fz", "px", "py", "pz")
QUAT = ("qw", "qx", "qy", "qz")
TAG_P = ("tag_px", "tag_py", "tag_pz")
TORQUE = ("tx", "ty", "tz")
PHASES = ("approach", "push", "retract", "hold")
MIN_CONTACT_SAMPLES = 20
UNKNOWN_D = 1.0  # m, the stand-in for d when com_xy is not known (TrialMeta.geometry)


@dataclass
class TrialMeta:
    """The JSON sidecar: where the object pivots and what is known about it."""

    pivot_point: np.ndarray
    pivot_axis: np.ndarray
    com_xy: np.ndarray | None  # None: not known (the estimate then gives the moments only)
    gravity: float = STANDARD_GRAVITY
    eta: float | None = None
    object: str | None = None
    truth: dict | None = None  # {"mass": kg, "z_c": m}
    tool_mass: float | None = None  # kg beyond the F/T's measuring point
    com_xy_sd: float | None = None  # m, 1 SD of com_xy per horizontal axis
    pivot_sd: float | None = None  # m, 1 SD of pivot.point per axis
    extra: dict = field(default_factory=dict)  # unknown keys, kept for round trips

    def geometry(self) -> PivotGeometry:
        """The pivot geometry; without com_xy, a CoM UNKNOWN_D behind the pivot stands in,
        so that a fit's "mass" is m d / UNKNOWN_D and its "z_c" is z_c UNKNOWN_D / d: the
        moments, which are all one push can tell without d."""
        com_xy = self.com_xy
        if com_xy is None:
            axis = np.asarray(self.pivot_axis, dtype=float)
            u = np.cross(axis / np.linalg.norm(axis), [0.0, 0.0, 1.0])
            com_xy = np.asarray(self.pivot_point, dtype=float)[:2] - UNKNOWN_D * u[:2]
        return PivotGeometry(self.pivot_point, self.pivot_axis, com_xy, self.gravity)

    def to_json(self) -> dict:
        out = dict(self.extra)
        out.update(
            {
                "format": FORMAT,
                "gravity": self.gravity,
                "pivot": {
                    "point": [float(v) for v in self.pivot_point],
                    "axis": [float(v) for v in self.pivot_axis],
                },
            }
        )
        if self.com_xy is not None:
            out["com_xy"] = [float(v) for v in self.com_xy]
        if self.eta is not None:
            out["eta"] = self.eta
        if self.object is not None:
            out["object"] = self.object
        if self.truth is not None:
            out["truth"] = self.truth
        if self.tool_mass is not None:
            out["tool_mass"] = self.tool_mass
        for key in ("com_xy_sd", "pivot_sd"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass
class Trial:
    """One push-retract trial: samples in W, SI units, and its sidecar."""

    t: np.ndarray  # (N,) s
    force: np.ndarray  # (N, 3) N, finger -> object, W
    p: np.ndarray  # (N, 3) m, contact point (fingertip), W
    theta: np.ndarray  # (N,) rad, tilt about the pivot axis (NaN where stale)
    meta: TrialMeta
    tag_visible: np.ndarray | None = None  # (N,) bool; None: every sample fresh
    quat: np.ndarray | None = None  # (N, 4) wxyz, when the log carried orientation
    phase: np.ndarray | None = None  # (N,) str
    torque: np.ndarray | None = None  # (N, 3) N m, sensor torques
    tilt_age: np.ndarray | None = None  # (N,) s, age of each row's tilt; None: 0
    tag_p: np.ndarray | None = None  # (N, 3) m, the tag's position in W, with quat

    def __len__(self) -> int:
        return len(self.t)

    @property
    def fresh(self) -> np.ndarray:
        """Samples whose tilt is a real measurement (not a dropped camera frame)."""
        if self.tag_visible is None:
            return np.isfinite(self.theta)
        return self.tag_visible & np.isfinite(self.theta)

    @property
    def sample_rate(self) -> float:
        return float((len(self.t) - 1) / (self.t[-1] - self.t[0]))


def stem_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """NAME, NAME.csv or NAME.json -> (NAME.csv, NAME.json)."""
    p = Path(path)
    if p.suffix in (".csv", ".json"):
        p = p.with_suffix("")
    # Append, not with_suffix: a NAME with dots of its own (box_eta0.65) keeps them.
    return p.with_name(p.name + ".csv"), p.with_name(p.name + ".json")


def _vector(value, n: int, what: str, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TrialFormatError(f"{where}: {what} must be {n} numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise TrialFormatError(f"{where}: {what} must be {n} finite numbers")
    return arr


def load_json(path: Path, not_found: str) -> object:
    """A JSON file's content, or TrialFormatError naming the file (and the line of a
    syntax error); `not_found` is said when it does not exist."""
    where = str(path)
    if not path.is_file():
        raise TrialFormatError(f"{where}: {not_found}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise TrialFormatError(f"{where}: line {e.lineno}: invalid JSON: {e.msg}") from None


def read_meta(json_path: Path) -> TrialMeta:
    where = str(json_path)
    data = load_json(json_path, "sidecar not found (a trial is NAME.csv + NAME.json)")
    if not isinstance(data, dict):
        raise TrialFormatError(f"{where}: top level must be an object")
    if data.get("format") != FORMAT:
        raise TrialFormatError(
            f"{where}: 'format' must be \"{FORMAT}\", got {data.get('format')!r}"
        )
    pivot = data.get("pivot")
    if not isinstance(pivot, dict) or "point" not in pivot or "axis" not in pivot:
        raise TrialFormatError(f"{where}: 'pivot' must have 'point' and 'axis'")
    point = _vector(pivot["point"], 3, "'pivot.point'", where)
    axis = _vector(pivot["axis"], 3, "'pivot.axis'", where)
    if np.linalg.norm(axis) < 1e-9:
        raise TrialFormatError(f"{where}: 'pivot.axis' has zero length")
    if abs(axis[2]) > 1e-3 * np.linalg.norm(axis):
        raise TrialFormatError(f"{where}: 'pivot.axis' must be horizontal (z component 0)")
    com_xy = _vector(data["com_xy"], 2, "'com_xy'", where) if "com_xy" in data else None
    gravity = data.get("gravity", STANDARD_GRAVITY)
    if not isinstance(gravity, (int, float)) or not math.isfinite(gravity) or gravity <= 0:
        raise TrialFormatError(f"{where}: 'gravity' must be a positive number")
    eta = data.get("eta")
    if eta is not None:
        try:
            if not isinstance(eta, (int, float)):  # a JSON string is not a number here
                raise ValueError
            validate_eta(eta)
        except ValueError:
            raise TrialFormatError(f"{where}: 'eta' must be a number in (0, 1)") from None
    truth = data.get("truth")
    if truth is not None:
        if not isinstance(truth, dict) or not all(
            isinstance(truth.get(k), (int, float)) and truth[k] > 0 for k in ("mass", "z_c")
        ):
            raise TrialFormatError(f"{where}: 'truth' must have positive 'mass' and 'z_c'")
    tool_mass = data.get("tool_mass")
    if tool_mass is not None and (
        not isinstance(tool_mass, (int, float)) or not math.isfinite(tool_mass) or tool_mass <= 0
    ):
        raise TrialFormatError(f"{where}: 'tool_mass' must be a positive number (kg)")
    sds = {key: _prior_sd(data, key, where) for key in ("com_xy_sd", "pivot_sd")}
    known = {"format", "gravity", "pivot", "com_xy", "eta", "object", "truth", "tool_mass", *sds}
    meta = TrialMeta(
        pivot_point=point,
        pivot_axis=axis / np.linalg.norm(axis),
        com_xy=com_xy,
        gravity=float(gravity),
        eta=eta,
        object=data.get("object"),
        truth=truth,
        tool_mass=None if tool_mass is None else float(tool_mass),
        **sds,
        extra={k: v for k, v in data.items() if k not in known},
    )
    if com_xy is not None and meta.geometry().d <= 0:
        raise TrialFormatError(
            f"{where}: 'com_xy' lies on or beyond the pivot line along the push "
            "(d must be > 0: check the pivot axis orientation)"
        )
    return meta


def _prior_sd(data: dict, key: str, where: str) -> float | None:
    """An optional prior's 1 SD (m): a finite number >= 0, or absent."""
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        raise TrialFormatError(f"{where}: '{key}' must be a non-negative number (m, 1 SD)")
    if not math.isfinite(value):
        raise TrialFormatError(f"{where}: '{key}' must be a non-negative number (m, 1 SD)")
    return float(value)


def read_trial(path: str | os.PathLike) -> Trial:
    """Read and validate NAME.csv + NAME.json; raise TrialFormatError naming what is wrong."""
    csv_path, json_path = stem_paths(path)
    if not csv_path.exists():
        raise TrialFormatError(f"{csv_path}: file not found")
    meta = read_meta(json_path)
    where = str(csv_path)
    with csv_path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise TrialFormatError(f"{where}: empty file (expected a header row)")
    header = [h.strip() for h in rows[0]]
    col = {name: i for i, name in enumerate(header)}
    missing = [c for c in REQUIRED if c not in col]
    if missing:
        raise TrialFormatError(f"{where}: line 1: missing column(s) {', '.join(missing)}")
    has_theta = "theta" in col
    has_quat = all(q in col for q in QUAT)
    if not has_theta and not has_quat:
        raise TrialFormatError(f"{where}: line 1: need a 'theta' column or qw, qx, qy, qz")
    has_tag_p = any(c in col for c in TAG_P)
    if has_tag_p and not all(c in col for c in TAG_P):
        raise TrialFormatError(
            f"{where}: line 1: the tag position needs all of tag_px, tag_py, tag_pz"
        )
    if has_tag_p and not has_quat:
        raise TrialFormatError(
            f"{where}: line 1: tag_px, tag_py, tag_pz need the quaternion columns qw, qx, qy, qz "
            "(a position without its orientation locates no rotation centre)"
        )
    data_rows = rows[1:]
    if len(data_rows) < MIN_CONTACT_SAMPLES:
        raise TrialFormatError(f"{where}: only {len(data_rows)} samples")

    numeric = [c for c in header if c != "phase"]
    values = {}
    for name in numeric:
        j = col[name]
        arr = np.empty(len(data_rows))
        for i, row in enumerate(data_rows):
            try:
                v = float(row[j])
            except (IndexError, ValueError):
                cell = row[j] if j < len(row) else ""
                raise TrialFormatError(
                    f"{where}: line {i + 2}: column '{name}': not a number: {cell!r}"
                ) from None
            arr[i] = v
        values[name] = arr

    tag_visible = None
    if "tag_visible" in values:
        tv = values["tag_visible"]
        bad = ~np.isin(tv, (0.0, 1.0))
        if bad.any():
            i = int(np.argmax(bad))
            raise TrialFormatError(f"{where}: line {i + 2}: column 'tag_visible': must be 0 or 1")
        tag_visible = tv == 1.0
    tilt_cols = set(QUAT if has_quat else ()) | ({"theta"} if has_theta else set())
    tilt_cols |= set(TAG_P if has_tag_p else ())
    for name, arr in values.items():
        bad = ~np.isfinite(arr)
        if name in tilt_cols and tag_visible is not None:
            bad &= tag_visible
        if bad.any():
            i = int(np.argmax(bad))
            raise TrialFormatError(f"{where}: line {i + 2}: column '{name}': {arr[i]} (NaN/inf)")

    tilt_age = values.get("tilt_age")
    if tilt_age is not None and np.any(tilt_age < 0):
        i = int(np.argmax(tilt_age < 0))
        raise TrialFormatError(f"{where}: line {i + 2}: column 'tilt_age': negative age")
    t = values["t"]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise TrialFormatError(f"{where}: line {i + 2}: column 't': time does not increase")

    quat = None
    if has_quat:
        quat = np.column_stack([values[q] for q in QUAT])
        norms = np.linalg.norm(quat, axis=1)
        bad = norms < 1e-6
        if tag_visible is not None:
            bad &= tag_visible
        if bad.any():
            i = int(np.argmax(bad))
            raise TrialFormatError(f"{where}: line {i + 2}: columns qw..qz: zero-norm quaternion")
    if has_theta:
        theta = values["theta"].copy()
    else:
        from tipdrake.vision.tilt import theta_about_axis

        fresh = tag_visible if tag_visible is not None else np.ones(len(t), bool)
        theta = np.full(len(t), np.nan)
        try:
            theta[fresh] = theta_about_axis(quat[fresh], meta.pivot_axis)
        except ValueError as e:
            raise TrialFormatError(f"{where}: columns qw..qz: {e}") from None
    if tag_visible is not None:
        theta[~tag_visible] = np.nan

    phase = None
    if "phase" in col:
        j = col["phase"]
        phase = np.array([row[j].strip() if j < len(row) else "" for row in data_rows])
        bad = ~np.isin(phase, PHASES)
        if bad.any():
            i = int(np.argmax(bad))
            raise TrialFormatError(
                f"{where}: line {i + 2}: column 'phase': {phase[i]!r} is not one of "
                + "/".join(PHASES)
            )
    torque = None
    if all(c in values for c in TORQUE):
        torque = np.column_stack([values[c] for c in TORQUE])

    trial = Trial(
        t=t,
        force=np.column_stack([values["fx"], values["fy"], values["fz"]]),
        p=np.column_stack([values["px"], values["py"], values["pz"]]),
        theta=theta,
        meta=meta,
        tag_visible=tag_visible,
        quat=quat,
        phase=phase,
        torque=torque,
        tilt_age=tilt_age,
        tag_p=np.column_stack([values[c] for c in TAG_P]) if has_tag_p else None,
    )
    from tipdrake.estimation.segmentation import contact_mask

    n_contact = int(contact_mask(trial.t, trial.force).sum())
    if n_contact < MIN_CONTACT_SAMPLES:
        raise TrialFormatError(
            f"{where}: only {n_contact} samples in contact (force above the noise floor); "
            f"need at least {MIN_CONTACT_SAMPLES}"
        )
    return trial


def write_trial(trial: Trial, path: str | os.PathLike) -> tuple[Path, Path]:
    """Write NAME.csv + NAME.json; theta is always written, quaternions when present."""
    csv_path, json_path = stem_paths(path)
    columns = [("t", trial.t)]
    columns += [(n, trial.force[:, i]) for i, n in enumerate(("fx", "fy", "fz"))]
    columns += [(n, trial.p[:, i]) for i, n in enumerate(("px", "py", "pz"))]
    columns.append(("theta", np.where(np.isfinite(trial.theta), trial.theta, 0.0)))
    if trial.quat is not None:
        columns += [(n, trial.quat[:, i]) for i, n in enumerate(QUAT)]
    if trial.tag_p is not None:
        columns += [(n, trial.tag_p[:, i]) for i, n in enumerate(TAG_P)]
    if trial.torque is not None:
        columns += [(n, trial.torque[:, i]) for i, n in enumerate(TORQUE)]
    if trial.tag_visible is not None or not np.all(np.isfinite(trial.theta)):
        columns.append(("tag_visible", trial.fresh.astype(float)))
    if trial.tilt_age is not None:
        # Rows before the first frame have no measurement and so no age (inf online); they
        # are tag_visible = 0 rows, whose age the format ignores.
        seen = np.isfinite(trial.tilt_age)
        if not np.all(seen | ~trial.fresh):
            raise ValueError("tilt_age is not finite on a row with a fresh tilt")
        columns.append(("tilt_age", np.where(seen, trial.tilt_age, 0.0)))
    names = [c[0] for c in columns]
    table = np.column_stack([c[1] for c in columns])
    lines = [",".join(names + (["phase"] if trial.phase is not None else []))]
    for i, row in enumerate(table):
        cells = [f"{v:.9g}" for v in row]
        if trial.phase is not None:
            cells.append(str(trial.phase[i]))
        lines.append(",".join(cells))
    write_text_atomic(csv_path, "\n".join(lines) + "\n")
    write_text_atomic(json_path, json.dumps(trial.meta.to_json(), indent=2) + "\n")
    return csv_path, json_path
