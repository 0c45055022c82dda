"""Find contact, the push and retract phases and the tipping part of each, from the data.

No hand-set indexes: contact is force above the noise floor (estimated from the data), the
push/retract split is the fingertip's motion reversal along the push direction, and the
tipping part of each phase is bounded by the force peaks (before the push peak the contact
is still loading at theta ~ 0; after the retract peak the object rests and the finger
unloads). The force baseline (bias + drift left after the tare) is fitted on the samples
out of contact, before and after, where the fingertip does not accelerate, and removed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d
from scipy.signal import savgol_filter

_MAD_TO_SD = 1.4826
# Out of contact the sensor still reads the tool's inertia, m_tool * a: 0.32 kg (the
# simulated sensor body and finger) at the MPC's 0.05 m/s^2 is 16 mN, a bias the baseline
# must not take in. Below this the inertial force is a few mN for any tool of < 1 kg.
STEADY_ACCEL = 0.005  # m/s^2


def median(x: np.ndarray) -> float:
    """The median of a 1-D array, as np.median gives it, by np.partition alone: np.median's
    checks and dispatch cost more than the selection on the estimator's short arrays, and
    one estimate takes some forty medians."""
    x = np.asarray(x, dtype=float).ravel()
    if x.size == 0 or np.isnan(x).any():
        return float("nan")
    k = x.size // 2
    if x.size % 2:
        return float(np.partition(x, k)[k])
    low, high = np.partition(x, [k - 1, k])[k - 1 : k + 1]
    return 0.5 * float(low + high)


def robust_sd(x: np.ndarray) -> float:
    """Median absolute deviation scaled to a Gaussian standard deviation."""
    x = np.asarray(x)
    return float(_MAD_TO_SD * median(np.abs(x - median(x))))


def white_noise_sd(x: np.ndarray) -> float:
    """SD of the white noise on a slowly varying signal, from second differences (which
    cancel the signal's local slope; var(x[i-1] - 2 x[i] + x[i+1]) = 6 sigma^2)."""
    return robust_sd(np.diff(x, 2)) / np.sqrt(6.0)


def _smoothing_window(t: np.ndarray, seconds: float) -> int:
    fs = (len(t) - 1) / (t[-1] - t[0])
    return max(3, int(round(seconds * fs)) | 1)


def force_noise_sd(force: np.ndarray) -> np.ndarray:
    """White-noise SD per force axis."""
    return np.array([white_noise_sd(force[:, i]) for i in range(force.shape[1])])


def contact_mask(
    t: np.ndarray,
    force: np.ndarray,
    baseline: np.ndarray | None = None,
    k_sigma: float = 6.0,
    noise_sd: np.ndarray | None = None,
) -> np.ndarray:
    """Samples where the force (over a 0.1 s mean) departs from the baseline by more than
    k_sigma times its smoothed noise.

    Without a baseline, the first pass draws a line through the medians of the log's first
    and last 0.2 s (a trial starts before contact and ends after it): bias and linear drift.
    """
    w = _smoothing_window(t, 0.1)
    smooth = uniform_filter1d(force, w, axis=0, mode="nearest")
    sd = (force_noise_sd(force) if noise_sd is None else noise_sd) / np.sqrt(w)
    if baseline is None:
        k = max(1, min(len(t) // 10, _smoothing_window(t, 0.2)))
        head, tail = np.median(smooth[:k], axis=0), np.median(smooth[-k:], axis=0)
        t_head, t_tail = np.median(t[:k]), np.median(t[-k:])
        frac = np.clip((t - t_head) / max(t_tail - t_head, 1e-9), 0.0, 1.0)
        baseline = head + np.outer(frac, tail - head)
    excess = np.linalg.norm(smooth - baseline, axis=1)
    threshold = k_sigma * float(np.linalg.norm(sd)) + 1e-3
    return excess > threshold


def _longest_run(mask: np.ndarray, bridge: int, s: np.ndarray, blip: int) -> tuple[int, int] | None:
    """[start, stop) of the longest contact in `mask` (True: force above the noise floor).

    Runs of True join across a gap of up to `bridge` samples, and across any gap the
    fingertip (travel s along the push) spends ahead of where the contact began: there it
    still presses the leaning object, so a force under the noise floor (a light object
    near F_safe, pushed slowly) is not the end of contact. Except after a blip (a contact
    so far shorter than `blip` samples) that the fingertip then moved on from, still
    advancing when the force came back: a force spike during the approach (a cable bump)
    is not a touch-down, however close to the real one.
    """
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return None
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks], [idx[-1]]]) + 1
    keep = [0]  # runs that start a new contact; the others continue the one before
    for j in range(1, len(starts)):
        first, gap = starts[keep[-1]], s[stops[j - 1] : starts[j]]
        joined = starts[j] - stops[j - 1] <= bridge or np.min(gap) > s[first]
        approached = stops[j - 1] - first < blip and s[starts[j]] >= np.max(gap)
        if approached or not joined:
            keep.append(j)
    ends = [*(np.array(keep[1:]) - 1), len(starts) - 1]
    starts, stops = starts[keep], stops[ends]
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


@dataclass
class Segmentation:
    """Index ranges into the trial's samples ([start, stop))."""

    contact: tuple[int, int]
    reversal: int  # first sample of the retract (fingertip furthest along the push)
    push: tuple[int, int]  # tipping part of the push: force peak -> reversal
    retract: tuple[int, int]  # tipping part of the retract: reversal -> force peak
    baseline: np.ndarray  # (N, 3) force bias + drift removed from the data
    baseline_se: np.ndarray  # (3,) standard error of that baseline in contact, N
    baseline_from: str  # "before+after", "before", "after" or "none"


def segment(t: np.ndarray, force: np.ndarray, p: np.ndarray, push_dir: np.ndarray) -> Segmentation:
    """Segment one push-retract trial (any sample rate; the estimator passes its decimated
    grid). Raises ValueError with a reason if it cannot."""
    n = len(t)
    w = _smoothing_window(t, 0.05)
    # Near the reversal of a light object at a small eta the force can dip under the noise
    # floor for a moment (finger friction flips): contact is one run, bridged over 1 s gaps.
    bridge = _smoothing_window(t, 1.0)
    noise = force_noise_sd(force)
    travel = p @ push_dir
    first = contact_mask(t, force, noise_sd=noise)
    blip = _smoothing_window(t, 0.5)
    run = _longest_run(first, bridge, travel, blip)
    if run is None:
        raise ValueError("no contact found: the force never rises above the noise floor")
    margin = _smoothing_window(t, 0.1)
    free = np.ones(n, bool)
    free[max(0, run[0] - margin) : min(n, run[1] + margin)] = False
    # Nor any other force above the noise floor (a spike that is not contact): the
    # baseline is the bias and drift alone.
    free &= ~maximum_filter1d(first, 2 * margin + 1)
    min_free = _smoothing_window(t, 0.2)
    steady = _steady(t, p, min_free)
    if (free & steady).sum() >= min_free:
        free &= steady
    before = free & (np.arange(n) < run[0])
    after = free & (np.arange(n) >= run[1])
    baseline, se, source = _fit_baseline(t, force, before, after, min_free)
    corrected = force - baseline
    again = contact_mask(t, corrected, baseline=np.zeros(3), noise_sd=noise)
    contact = _longest_run(again, bridge, travel, blip) or run

    s = (p - p[contact[0]]) @ push_dir
    s_smooth = uniform_filter1d(s, w, mode="nearest")
    c0, c1 = contact
    reversal = c0 + int(np.argmax(s_smooth[c0:c1]))
    if reversal <= c0 + 1 or reversal >= c1 - 2:
        raise ValueError(
            "no push-retract reversal inside the contact (the finger must push, then retract "
            "while still touching)"
        )
    # Tipping starts at the push's force peak and ends at the retract's, both in the first
    # half of the finger's travel (the retract's friction flip can make the force at the
    # reversal larger than at touch-down, so the peaks are looked for near theta ~ 0).
    mag = np.linalg.norm(uniform_filter1d(corrected, w, axis=0, mode="nearest"), axis=1)
    near = s_smooth < 0.5 * (s_smooth[c0] + s_smooth[reversal])
    push_near = np.flatnonzero(near[c0:reversal]) + c0
    retract_near = np.flatnonzero(near[reversal:c1]) + reversal
    if len(push_near) == 0 or len(retract_near) == 0:
        raise ValueError("the fingertip did not travel while in contact")
    push_peak = int(push_near[np.argmax(mag[push_near])])
    retract_peak = int(retract_near[np.argmax(mag[retract_near])])
    return Segmentation(
        contact=contact,
        reversal=reversal,
        push=(push_peak, reversal),
        retract=(reversal, retract_peak + 1),
        baseline=baseline,
        baseline_se=se,
        baseline_from=source,
    )


def _steady(t: np.ndarray, p: np.ndarray, window: int) -> np.ndarray:
    """Samples where the fingertip's acceleration (Savitzky-Golay over `window` samples)
    stays below STEADY_ACCEL: there the sensor reads no inertial force of the tool."""
    if len(t) <= window:
        return np.ones(len(t), bool)
    dt = (t[-1] - t[0]) / (len(t) - 1)
    a = savgol_filter(p, window, 2, deriv=2, delta=dt, axis=0, mode="nearest")
    return np.linalg.norm(a, axis=1) <= STEADY_ACCEL


def _fit_baseline(t, force, before, after, min_free):
    """Force bias + linear drift from the out-of-contact samples before and after contact.

    With samples on both sides a line per axis (bias and drift) is fitted; with one side a
    constant. The returned standard error of the baseline inside the contact has a white
    part (noise / sqrt(n)) and a slow part: the spread of 0.2 s means of the residuals, a
    measure of the wander a line cannot follow, which the contact sees too.
    """
    n_b, n_a = int(before.sum()), int(after.sum())
    if n_b >= min_free and n_a >= min_free:
        sel, source = before | after, "before+after"
        tt = t[sel]
        A = np.column_stack([np.ones_like(tt), tt - tt.mean()])
        coef, *_ = np.linalg.lstsq(A, force[sel], rcond=None)
        baseline = coef[0] + np.outer(t - tt.mean(), coef[1])
    elif n_b >= min_free or n_a >= min_free:
        sel = before if n_b >= min_free else after
        source = "before" if n_b >= min_free else "after"
        baseline = np.tile(force[sel].mean(0), (len(t), 1))
    else:
        return np.zeros_like(force), np.full(3, np.nan), "none"
    resid = force[sel] - baseline[sel]
    k = max(1, min_free)
    m = (len(resid) // k) * k
    chunk_means = resid[:m].reshape(-1, k, 3).mean(axis=1)
    slow = chunk_means.std(axis=0) if len(chunk_means) > 1 else np.zeros(3)
    se = np.sqrt(resid.var(axis=0) / len(resid) + slow**2)
    return baseline, se, source
