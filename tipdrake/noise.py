"""Sensor noise models shared by the synthetic trial generator and the simulated sensors.

The numbers come from real rigs (DESIGN.md, "Sensor noise model"): systematic errors (bias
left after a tare, slow drift, a tag zero offset) dominate the white noise, so both are
modelled, and both the synthetic trials and the Drake sensors draw from the same code.
Pure numpy: no Drake here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class WrenchNoiseConfig:
    """Force/torque sensor errors after a tare, per axis."""

    force_sd: float = 0.03  # N, white, at the sensor rate
    torque_sd: float = 1e-3  # N m, white
    bias: float = 0.05  # N, residual bias after tare: uniform in [-bias, bias] per axis
    torque_bias: float = 2e-3  # N m, same for torques
    drift: float = 0.002  # N/s, linear drift rate: uniform in [-drift, drift] per axis
    drift_wander: float = 0.002  # N, amplitude of a slow (period 20-60 s) wander


class WrenchNoise:
    """One sensor's error realisation: bias + drift(t) + white noise, torque first then force.

    The bias, drift rate and wander phase are drawn once (per sensor), the white noise at
    every sample, so a trial sees the same systematic error before, during and after contact.
    """

    def __init__(self, config: WrenchNoiseConfig, rng: np.random.Generator):
        self.config = config
        self._rng = rng
        c = config
        self.bias = np.concatenate(
            [rng.uniform(-c.torque_bias, c.torque_bias, 3), rng.uniform(-c.bias, c.bias, 3)]
        )
        self.drift_rate = np.concatenate([np.zeros(3), rng.uniform(-c.drift, c.drift, 3)])
        self._wander_w = 2 * np.pi / rng.uniform(20.0, 60.0, 3)
        self._wander_phase = rng.uniform(0, 2 * np.pi, 3)
        self._sd = np.array([c.torque_sd] * 3 + [c.force_sd] * 3)

    def systematic(self, t: np.ndarray | float) -> np.ndarray:
        """Bias + drift at time(s) t: shape (6,) or (len(t), 6)."""
        t = np.asarray(t, dtype=float)
        tt = t[..., None]
        out = self.bias + self.drift_rate * tt
        wander = self.config.drift_wander * np.sin(self._wander_w * tt + self._wander_phase)
        out = out + np.concatenate([np.zeros(t.shape + (3,)), wander], axis=-1)
        return out

    def sample(self, t: np.ndarray | float) -> np.ndarray:
        """Total error at time(s) t: systematic part plus fresh white noise."""
        if np.ndim(t) == 0:
            return self._sample_one(float(t))
        sys_part = self.systematic(t)
        return sys_part + self._rng.standard_normal(sys_part.shape) * self._sd

    def _sample_one(self, t: float) -> np.ndarray:
        """sample() at one time, the same numbers and random draws without the broadcasting
        (the simulated sensor calls it at every 2 ms sample)."""
        out = self.bias + self.drift_rate * t
        out[3:] += self.config.drift_wander * np.sin(self._wander_w * t + self._wander_phase)
        return out + self._rng.standard_normal(6) * self._sd


@dataclass
class TiltNoiseConfig:
    """AprilTag tilt measurement errors (a camera frame every 1/rate_hz, held between)."""

    rate_hz: float = 30.0
    sd_deg: float = 0.2  # white, per frame
    zero_offset_deg: float = 0.3  # tag zero offset: uniform in [-x, x], removed by rest zeroing
    latency_s: float = 0.03  # frame age when it becomes available
    drop_prob: float = 0.01  # a frame is lost (tag not visible)
    flip_prob: float = 0.01  # a frame's quaternion has its sign flipped (same rotation)
