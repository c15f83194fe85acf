"""Velocity from sampled angles by a low-pass filtered backward difference.

The "derivative approximation" the thesis gives DCC and PD-CCC (sec. 5.5.2) instead of an
observer: the backward difference of the sampled angle, smoothed by a first-order low-pass of
bandwidth omega discretized exactly (zero-order hold on the difference):

    v_raw[k] = (q[k] - q[k-1]) / dt
    v_f[k]   = a v_f[k-1] + (1 - a) v_raw[k],      a = exp(-omega dt)

``omega = inf`` gives the raw difference. Symbols: q ``q``, q[k-1] ``q_prev``, v_f ``v_f``,
omega ``omega`` [rad/s], dt ``dt`` [s].
"""

from __future__ import annotations

import math

import numpy as np


def filtered_difference_step(v_f: np.ndarray, q: np.ndarray, q_prev: np.ndarray, dt: float,
                             omega: float) -> np.ndarray:
    """One sample of the filtered backward difference; returns the new ``v_f``."""
    v_raw = (q - q_prev) / dt
    if math.isinf(omega):
        return v_raw
    a = math.exp(-omega * dt)
    return a * v_f + (1.0 - a) * v_raw


__all__ = ["filtered_difference_step"]
