"""Mass and 3-D CoM from pushes on several faces: one joint fit, no planar-CoM prior (pure).

One push fixes only two moments about its pivot edge, A = m d and B = m z_c (estimate.py,
`moments`), with d the horizontal distance from the edge to the CoM. Each edge is a line
in W with its own push direction u, so d = (P - c) . u and z_c = c_z - P_z are linear in the
CoM c = (c_x, c_y, c_z): the moments of all trials are bilinear in (m, c). Two opposite
edges give m d1 + m d2 = m W, hence m; every push gives m z_c, hence c_z; a push on a
perpendicular face gives the other planar coordinate. The joint fit is weighted least
squares on every trial's (A, B), whitened by their covariance.

A measured width W between two opposite edges places the second edge W behind the first
along the first's push (what a ruler gives; the second sidecar's own position of it is then not
used), and W's SD joins the covariance through the fit's sensitivity to it. A planar
direction no push moves along is not observable: its coordinate is reported as None.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from tipdrake.estimation.estimate import Estimate, estimate
from tipdrake.estimation.fit import Z95
from tipdrake.probe import Probe, Width

MIN_PUSH_COMPONENT = 0.2  # a planar axis is observed by a push at least this much along it
PARALLEL_TOLERANCE = np.deg2rad(5.0)  # opposite edges: push directions this close to opposite
CONSISTENCY_SES = 2.0  # a push's z_c this many SEs from the joint one is a warning


@dataclass
class ProbeEstimate:
    status: str
    reason: str = ""
    mass: float = float("nan")
    mass_ci95: tuple[float, float] | None = None
    com: list[float | None] = field(default_factory=lambda: [None, None, None])
    com_ci95: list[list[float] | None] = field(default_factory=lambda: [None, None, None])
    cov: np.ndarray | None = None  # (4, 4) of (m, c_x, c_y, c_z); NaN rows unobserved
    trials: list[dict] = field(default_factory=list)
    consistency: dict = field(default_factory=dict)
    truth: dict | None = None
    warnings: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    estimates: list[Estimate] = field(default_factory=list, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def errors(self) -> dict | None:
        """Relative for m, metres for each observed CoM coordinate."""
        if self.truth is None or not self.ok:
            return None
        com = [
            None if c is None else float(c - t)
            for c, t in zip(self.com, self.truth["com"], strict=True)
        ]
        return {"mass": (self.mass - self.truth["mass"]) / self.truth["mass"], "com": com}

    def to_json(self) -> dict:
        out: dict = {"status": self.status}
        if not self.ok:
            out["reason"] = self.reason
        out.update(
            {
                "mass": float(self.mass) if np.isfinite(self.mass) else None,
                "mass_ci95": None if self.mass_ci95 is None else list(self.mass_ci95),
                "com": self.com,
                "com_ci95": self.com_ci95,
                "trials": self.trials,
                "consistency": self.consistency,
            }
        )
        if self.truth is not None:
            out["truth"] = {"mass": self.truth["mass"], "com": list(map(float, self.truth["com"]))}
            errors = self.errors()
            if errors is not None:
                out["errors"] = errors
        out["warnings"] = self.warnings
        if self.notes:
            out["notes"] = self.notes
        return out


@dataclass(frozen=True)
class _Edge:
    pivot: np.ndarray  # (3,) a point on the edge, W
    u: np.ndarray  # (3,) horizontal push direction, unit
    moments: np.ndarray  # (2,) m d, m z_c
    whiten: np.ndarray  # (2, 2) inverse Cholesky factor of their covariance


def estimate_probe(probe: Probe) -> ProbeEstimate:
    """The joint estimate of a probe set. Never raises on bad data: status 'refused'."""
    estimates = [estimate(trial) for trial in probe.trials]
    out = ProbeEstimate(status="refused", truth=probe.truth, estimates=estimates)
    out.trials = [
        _trial_json(path, trial, e)
        for path, trial, e in zip(probe.paths, probe.trials, estimates, strict=True)
    ]
    refused = [f"trial {k} ({e.reason})" for k, e in enumerate(estimates) if not e.ok]
    if refused:
        out.reason = "a trial was refused: " + "; ".join(refused)
        return out
    try:
        pivots = _pivots(probe)
    except ValueError as e:
        out.reason = str(e)
        return out
    edges = [
        _edge(trial, e, p) for trial, e, p in zip(probe.trials, estimates, pivots, strict=True)
    ]
    observed = _observed(edges)
    x, cov = _solve(edges, observed)
    if not np.all(np.isfinite(cov[np.ix_(*[np.array([True, *observed])] * 2)])):
        out.reason = (
            "the pushes do not fix the mass apart from the CoM: tip the object about two "
            "opposite edges (and give their width)"
        )
        return out
    for w in probe.widths:
        if w.sd > 0:
            step = max(1e-4, w.sd)
            moved = _pivots(probe, {w: w.width + step})
            shifted = [
                _edge(t, e, p) for t, e, p in zip(probe.trials, estimates, moved, strict=True)
            ]
            sens = (_solve(shifted, observed, x)[0] - x) / step
            cov = cov + np.outer(sens, sens) * w.sd**2
    out.status, out.mass, out.cov = "ok", float(x[0]), cov
    sd = np.sqrt(np.diag(cov))
    out.mass_ci95 = (float(x[0] - Z95 * sd[0]), float(x[0] + Z95 * sd[0]))
    for k in range(3):
        if observed[k]:
            out.com[k] = float(x[1 + k])
            out.com_ci95[k] = [float(x[1 + k] - Z95 * sd[1 + k]), float(x[1 + k] + Z95 * sd[1 + k])]
    unseen = [name for name, seen in zip("xy", observed[:2], strict=True) if not seen]
    if unseen:
        out.notes.append(
            f"no push moved along {', '.join(unseen)}: that CoM coordinate is not observed "
            "(push a perpendicular face)"
        )
    out.consistency = _consistency(edges, x, sd, out)
    return out


def _trial_json(path, trial, e: Estimate) -> dict:
    g = trial.meta.geometry()
    c = e.combined
    return {
        "path": str(path),
        "status": e.status,
        "edge": {"point": [float(v) for v in g.pivot_point], "axis": [float(v) for v in g.axis]},
        "theta_star": None if c is None else float(c.theta_star),
        "theta_star_ci95": None if c is None else [float(v) for v in c.theta_star_ci95],
    }


def _pivots(probe: Probe, widths: dict[Width, float] | None = None) -> list[np.ndarray]:
    """Each trial's pivot point; a width places the second edge of its pair W behind the
    first along the first's push."""
    pivots = [np.asarray(t.meta.pivot_point, dtype=float).copy() for t in probe.trials]
    for w in probe.widths:
        u_i = probe.trials[w.i].meta.geometry().push_direction
        u_j = probe.trials[w.j].meta.geometry().push_direction
        if float(u_i @ u_j) > -np.cos(PARALLEL_TOLERANCE):
            raise ValueError(
                f"widths: trials {w.i} and {w.j} do not tip about opposite parallel edges "
                f"(their pushes are {np.rad2deg(np.arccos(np.clip(u_i @ u_j, -1, 1))):.0f} deg "
                "apart, not 180)"
            )
        width = w.width if widths is None else widths.get(w, w.width)
        # i's edge is the far one of its push, so j's lies W behind it along u_i.
        along = float((pivots[w.j] - pivots[w.i]) @ u_i)
        pivots[w.j] = pivots[w.j] - (width + along) * u_i
    return pivots


def _edge(trial, e: Estimate, pivot: np.ndarray) -> _Edge:
    """The trial's moments about its edge and their whitening (estimate.py's covariance at
    the declared d, which is what the moments carry)."""
    c = e.combined
    d = c.d
    J = np.array([[d, 0.0], [c.z_c, c.mass]])  # (m d, m z) over (m, z)
    cov = J @ c.cov_fixed_d @ J.T
    L = np.linalg.cholesky(cov + 1e-18 * np.eye(2))
    moments = np.array([c.mass * d, c.mass * c.z_c])
    return _Edge(pivot, trial.meta.geometry().push_direction, moments, np.linalg.inv(L))


def _observed(edges: list[_Edge]) -> list[bool]:
    """Which of c_x, c_y, c_z the pushes observe (c_z always: every push gives m z_c)."""
    return [
        any(abs(e.u[0]) > MIN_PUSH_COMPONENT for e in edges),
        any(abs(e.u[1]) > MIN_PUSH_COMPONENT for e in edges),
        True,
    ]


def _predict(x: np.ndarray, edge: _Edge) -> np.ndarray:
    m, c = x[0], x[1:]
    d = float((edge.pivot - c) @ edge.u)
    return np.array([m * d, m * (c[2] - edge.pivot[2])])


def _solve(edges: list[_Edge], observed: list[bool], x0: np.ndarray | None = None):
    """Weighted least squares for (m, c); unobserved planar coordinates stay at the mean of
    the pivots (they do not enter any moment). Returns (x, covariance) with NaN on them."""
    free = np.array([True, *observed])
    mean_pivot = np.mean([e.pivot for e in edges], axis=0)
    if x0 is None:
        z = np.mean([e.moments[1] for e in edges])
        m0 = _mass_guess(edges)
        x0 = np.array([m0, *mean_pivot[:2], mean_pivot[2] + z / m0])
    fixed = x0.copy()

    def full(v):
        x = fixed.copy()
        x[free] = v
        return x

    def residuals(v):
        x = full(v)
        return np.concatenate([e.whiten @ (e.moments - _predict(x, e)) for e in edges])

    sol = least_squares(residuals, x0[free], method="lm", xtol=1e-12, ftol=1e-12)
    cov = np.full((4, 4), np.nan)
    singular = np.linalg.svd(sol.jac, compute_uv=False)
    if singular[-1] > 1e-9 * singular[0]:  # else (m, c) are not all fixed: leave NaN
        cov[np.ix_(free, free)] = np.linalg.inv(sol.jac.T @ sol.jac)
    return full(sol.x), cov


def _mass_guess(edges: list[_Edge]) -> float:
    """From the first opposite pair: (m d1 + m d2) / the distance between their edges."""
    for a in edges:
        for b in edges:
            if float(a.u @ b.u) < -np.cos(PARALLEL_TOLERANCE):
                width = float((a.pivot - b.pivot) @ a.u)
                if width > 0:
                    return float((a.moments[0] + b.moments[0]) / width)
    return float(np.mean([e.moments[0] for e in edges]) / 0.05)


def _consistency(edges: list[_Edge], x: np.ndarray, sd: np.ndarray, out: ProbeEstimate) -> dict:
    """Each push's own CoM height (its m z_c over the joint m, in W) against the joint."""
    joint, per_push = float(x[3]), []
    for k, e in enumerate(edges):
        c_z = e.pivot[2] + e.moments[1] / x[0]
        se_push = float(np.linalg.norm(np.linalg.inv(e.whiten)[1])) / x[0]
        se = float(np.hypot(se_push, sd[3]))
        per_push.append({"trial": k, "com_z": float(c_z), "se": se_push})
        if abs(c_z - joint) > CONSISTENCY_SES * se:
            out.warnings.append(
                {
                    "code": "inconsistent_z_c",
                    "message": f"trial {k}'s CoM height {1e3 * c_z:.1f} mm differs from the "
                    f"joint {1e3 * joint:.1f} mm by {abs(c_z - joint) / se:.1f} SEs: the pushes "
                    "do not agree on one rigid body",
                }
            )
    return {"com_z": joint, "per_push": per_push}
