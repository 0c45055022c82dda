"""Signal conditioning: a median filter (spikes) then Savitzky-Golay (noise), as in the paper,
with windows chosen in seconds from the sample rate, so logs at any rate get the same
smoothing in time.

Quasistatic tipping at millimetres per second has no content above a few hertz, so after
the median filter the samples are averaged in blocks down to `fit_rate_hz` (an
anti-aliasing decimator) and Savitzky-Golay runs on that grid: the same smoothing as at the
full rate for a tenth of the work, which is what keeps a whole estimate near a millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.ndimage import convolve1d
from scipy.signal import savgol_coeffs


@dataclass(frozen=True)
class FilterSettings:
    median_s: float = 0.01  # spike rejection window
    savgol_s: float = 0.2  # smoothing window; tipping at 5 mm/s changes slowly over 0.2 s
    savgol_order: int = 2
    fit_rate_hz: float = 50.0  # the grid the fit runs on


def odd_window(seconds: float, fs: float, minimum: int = 3) -> int:
    return max(minimum, int(round(seconds * fs)) | 1)


def block_size(fs: float, settings: FilterSettings) -> int:
    return max(1, int(round(fs / settings.fit_rate_hz)))


def despike_decimate(x: np.ndarray, fs: float, settings: FilterSettings) -> np.ndarray:
    """Median over windows of settings.median_s, then means down to settings.fit_rate_hz.

    The median is evaluated once per window rather than at every sample (a decimating
    median filter): it rejects the same spikes, and the block mean that follows is the
    anti-aliasing step. Rows that do not fill a last block are dropped.
    """
    total = block_size(fs, settings)
    k = max(1, min(total, int(round(settings.median_s * fs))))
    while total % k:  # median windows must tile the block
        k -= 1
    n = (len(x) // total) * total
    y = x[:n].reshape(n // k, k, *x.shape[1:])
    med = np.median(y, axis=1) if k > 1 else y[:, 0]
    return block_mean(med, total // k)


def block_mean(x: np.ndarray, block: int) -> np.ndarray:
    """Means of consecutive blocks of `block` samples (a trailing partial block is dropped)."""
    n = (len(x) // block) * block
    return x[:n].reshape(len(x) // block, block, *x.shape[1:]).mean(axis=1)


def block_all(x: np.ndarray, block: int) -> np.ndarray:
    n = (len(x) // block) * block
    return x[:n].reshape(len(x) // block, block).all(axis=1)


@lru_cache(maxsize=32)
def _savgol(window: int, order: int) -> np.ndarray:
    return savgol_coeffs(window, order)


def smooth(x: np.ndarray, rate_hz: float, settings: FilterSettings) -> np.ndarray:
    """Savitzky-Golay along time on a grid at rate_hz (coefficients cached: the online
    estimator calls this at every update). Edges are padded with the end values; the ends
    of a trial are out of contact, where that does no harm."""
    k = odd_window(settings.savgol_s, rate_hz, minimum=settings.savgol_order + 2)
    k = min(k, len(x) - 1 + len(x) % 2)  # the longest odd window that fits
    if k <= settings.savgol_order:
        return x
    return convolve1d(x, _savgol(k, settings.savgol_order), axis=0, mode="nearest")


@lru_cache(maxsize=32)
def _savgol_deriv(window: int, order: int, deriv: int, delta: float) -> np.ndarray:
    return savgol_coeffs(window, order, deriv=deriv, delta=delta)


def smooth_derivative(
    x: np.ndarray, rate_hz: float, settings: FilterSettings, deriv: int = 1, seconds: float = 0.3
) -> np.ndarray:
    """The deriv-th time derivative by Savitzky-Golay (order deriv + 1) over `seconds`."""
    order = deriv + 1
    k = odd_window(seconds, rate_hz, minimum=order + 2)
    k = min(k, len(x) - 1 + len(x) % 2)
    if k <= order:
        return np.zeros_like(x)
    coeffs = _savgol_deriv(k, order, deriv, 1.0 / rate_hz)
    return convolve1d(x, coeffs, axis=0, mode="nearest")
