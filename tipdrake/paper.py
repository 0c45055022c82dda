"""The numbers the paper reports, as data, so the reproduction report can set them beside ours.

Transcribed from "Before the Tipping Point" (/work/shared/reference/
paper-before-the-tipping-point.tex): Table I (box at eta = 0.1, per phase), Table II (ground
truth per object) and Table III (fit time and push-retract cycle time per object and eta).
The paper shows the other objects' estimation errors only as box-plot figures, without
numbers; what its text states about them is kept as `ERROR_CLAIMS`.

Units are the paper's (kg, cm, deg, ms, s) because these are quotations, not quantities
computed with: the report converts our SI results to the same units before comparing.
`None` marks a cell the paper leaves empty (the flashlight at eta = 0.1 gave no estimate).
"""

from __future__ import annotations

from dataclasses import dataclass

OBJECTS = ("box", "heart", "flashlight", "monitor")
ETAS = (0.1, 0.5, 0.65)
CYCLE_SPEED_M_S = 0.005  # the paper pushes and retracts at a constant 5 mm/s
FIT_CPU = "Intel Core i7-13700H"


@dataclass(frozen=True)
class Params:
    """(m, z_c, theta*) in the paper's units: kg, cm, deg."""

    mass_kg: float
    z_c_cm: float
    theta_star_deg: float


# Table II: ground truths for each object.
GROUND_TRUTH: dict[str, Params] = {
    "box": Params(0.658, 14.624, 17.532),
    "heart": Params(0.219, 9.800, 23.984),
    "flashlight": Params(0.336, 9.656, 15.126),
    "monitor": Params(5.040, 23.201, 14.748),
}

# Table I: experimental estimate for the box at eta = 0.1. "mean" is the mean of the push and
# retract estimates (the paper's combination); the errors are the paper's own rows, which were
# computed before rounding, so they differ in the last digit from mean - truth.
BOX_ETA = 0.1
BOX_PHASES: dict[str, Params] = {
    "push": Params(0.622, 14.71, 17.435),
    "retract": Params(0.660, 14.48, 17.700),
    "mean": Params(0.641, 14.594, 17.566),
}
BOX_ABS_ERROR = Params(-0.017, -0.030, 0.034)
BOX_REL_ERROR_PERCENT = Params(2.618, 0.205, 0.195)


@dataclass(frozen=True)
class Timing:
    """One Table III cell pair: the fit's duration and the push-retract cycle's."""

    fit_ms: float | None
    cycle_s: float | None


# Table III: fit time and push-retract completion time per object and safety margin.
TIMES: dict[tuple[str, float], Timing] = {
    ("box", 0.1): Timing(12.08, 22.583),
    ("box", 0.5): Timing(6.91, 12.739),
    ("box", 0.65): Timing(5.83, 8.829),
    ("heart", 0.1): Timing(11.74, 19.225),
    ("heart", 0.5): Timing(6.84, 6.632),
    ("heart", 0.65): Timing(4.90, 6.434),
    ("flashlight", 0.1): Timing(None, None),
    ("flashlight", 0.5): Timing(5.14, 7.084),
    ("flashlight", 0.65): Timing(4.81, 5.217),
    ("monitor", 0.1): Timing(14.51, 31.566),
    ("monitor", 0.5): Timing(9.06, 19.931),
    ("monitor", 0.65): Timing(8.20, 15.624),
}

# What the paper says about the estimation errors it shows only as figures (Figs. 8 and 9).
ERROR_CLAIMS: dict[tuple[str, float], str] = {
    ("flashlight", 0.1): "no valid estimate (curved base: yaw, shifting contact)",
}
ERROR_CLAIM_DEFAULT = "figure only (text: below ~5 %)"


def timing(obj: str, eta: float) -> Timing | None:
    """Table III's cell for (object, eta), or None when the paper did not run that pair."""
    for (name, e), value in TIMES.items():
        if name == obj and abs(e - eta) < 1e-9:
            return value
    return None


def error_claim(obj: str, eta: float) -> str | None:
    """What the paper reports about the errors at (object, eta); None outside its sweep."""
    if obj not in OBJECTS or not any(abs(e - eta) < 1e-9 for e in ETAS):
        return None
    for (name, e), text in ERROR_CLAIMS.items():
        if name == obj and abs(e - eta) < 1e-9:
            return text
    return ERROR_CLAIM_DEFAULT
