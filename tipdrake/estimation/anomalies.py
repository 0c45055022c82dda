"""Sensor anomalies that an estimate survives but reports: F/T spikes and gaps in the tilt.

A fit survives short F/T spikes (its median filter and robust loss) and bridges a gap in
the tag's frames with the contact kinematics, so a trial with either can still be accurate.
Both are faults of the rig all the same (a loose cable, a lost tag, a stalled camera), and
an estimate that kept quiet about a short one would keep quiet about the cause of the next,
longer one. Each becomes an entry in the estimate's `warnings`; neither changes the numbers.
"""

from __future__ import annotations

import numpy as np

from tipdrake.estimation.pivot_check import EstimateWarning
from tipdrake.trial import Trial

# A spike leaves and comes back: a sample outside the range of the samples SPIKE_SPAN
# before and after it, by more than noise makes (SPIKE_SDS robust SDs of the sample-to-sample
# differences, and never below SPIKE_MIN_N, so a noiseless log flags nothing but a real
# spike). A step (the object landing on the table, a contact let go) stays inside that
# range, and the object's own force changes by far less over the span at any push speed.
SPIKE_SPAN = 6  # samples: spikes up to 10 ms long at 500 Hz
SPIKE_SDS = 8.0
SPIKE_MIN_N = 1.0  # N
# s without a fresh tag frame in contact, beyond the usual frame age: several times a
# frame period, so the odd run of dropped frames a real tracker has is not flagged
TILT_GAP_S = 0.25


def force_spikes(force: np.ndarray) -> EstimateWarning | None:
    """A warning when F/T samples leave the range of their neighbours beyond the threshold."""
    k = SPIKE_SPAN
    if len(force) < 2 * k + 1:
        return None
    before, mid, after = force[: -2 * k], force[k:-k], force[2 * k :]
    above = mid - np.maximum(before, after)
    below = np.minimum(before, after) - mid
    out = np.maximum(np.maximum(above, below), 0.0)
    noise = 1.4826 * np.median(np.abs(np.diff(force, axis=0)), axis=0)
    limit = np.maximum(SPIKE_SDS * noise, SPIKE_MIN_N)
    flagged = (out > limit).any(axis=1)
    if not flagged.any():
        return None
    spikes = int(np.count_nonzero(np.diff(flagged.astype(np.int8), prepend=0) == 1))
    largest = float(np.max(np.linalg.norm(out[flagged], axis=1)))
    return EstimateWarning(
        "force_spikes",
        f"{spikes} F/T spike{'s' if spikes > 1 else ''} of up to {largest:.1f} N (limit "
        f"{float(np.min(limit)):.2f} N): not a force on the object; check the sensor's cable "
        "and connector",
    )


def tilt_gap(trial: Trial, t_from: float, t_to: float) -> EstimateWarning | None:
    """A warning when the tilt went without a fresh frame for TILT_GAP_S in contact.

    With a logged tilt age the gap is its largest excess over its median (a stalled camera
    and a lost tag both age the frame); without one, the longest run of samples with the tag
    not visible (a stalled camera that still reports a tag cannot be told from a still one).
    """
    inside = (trial.t >= t_from) & (trial.t <= t_to)
    if np.count_nonzero(inside) < 2:
        return None
    if trial.tilt_age is not None:
        age = trial.tilt_age[inside]
        age = age[np.isfinite(age)]
        gap = float(np.max(age) - np.median(age)) if len(age) else 0.0
        what = "no fresh tag frame"
    else:
        lost = ~trial.fresh[inside]
        gap = _longest_run(lost) / trial.sample_rate
        what = "the tag was not seen"
    if gap <= TILT_GAP_S:
        return None
    return EstimateWarning(
        "tilt_gap",
        f"{what} for {gap:.2f} s in contact (limit {TILT_GAP_S:.2f} s): the kinematic tilt "
        "bridged it; check the tag's view and the camera",
    )


def _longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in mask."""
    if not mask.any():
        return 0
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int(np.max(ends - starts))


def sensor_anomalies(trial: Trial, t_from: float, t_to: float) -> list[EstimateWarning]:
    """The anomaly warnings of a trial whose contact lasts from t_from to t_to (s)."""
    found = (force_spikes(trial.force), tilt_gap(trial, t_from, t_to))
    return [w for w in found if w is not None]
