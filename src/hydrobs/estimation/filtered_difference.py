"""Velocity from sampled angles by a low-pass filtered backward difference.

The "derivative approximation" the thesis gives DCC and PD-CCC (sec. 5.5.2) instead of an
observer: the backward difference of the sampled angle, smoothed by a first-order low-pass of
bandwidth omega discretized exactly (zero-order hold on the difference):

    v_raw[k] = (q[k] - q[k-1]) / dt
    v_f[k]   = a v_f[k-1] + (1 - a) v_raw[k],      a = exp(-omega dt)

``omega = inf`` gives the raw difference. Symbols: q ``q``, q[k-1] ``q_prev``, v_f ``v_f``,
omega ``omega`` [rad/s], dt ``dt`` [s].

The law is :func:`filtered_difference_gain` (the pole ``a``) and :func:`filtered_difference`
(one sample of one channel), jitable (:mod:`hydrobs._jit`); :func:`filtered_difference_step`
applies it to arrays, the compiled chapter-5 controller ticks per channel.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jitable


@jitable
def filtered_difference_gain(omega, dt):
    """The pole a = exp(-omega dt) of the discretized low-pass (0 for omega = inf)."""
    if math.isinf(omega):
        return 0.0
    return math.exp(-omega * dt)


@jitable
def filtered_difference(v_f, q, q_prev, dt, a):
    """One sample of one channel: a v_f + (1 - a) (q - q_prev) / dt; a = 0 returns the raw
    difference itself."""
    v_raw = (q - q_prev) / dt
    if a == 0.0:
        return v_raw
    return a * v_f + (1.0 - a) * v_raw


def filtered_difference_step(v_f: np.ndarray, q: np.ndarray, q_prev: np.ndarray, dt: float,
                             omega: float) -> np.ndarray:
    """One sample of the filtered backward difference (arrays); returns the new ``v_f``."""
    a = filtered_difference_gain(float(omega), float(dt))
    v_f = np.broadcast_to(np.asarray(v_f, dtype=float), np.shape(q))
    q = np.asarray(q, dtype=float)
    q_prev = np.asarray(q_prev, dtype=float)
    return np.array([filtered_difference(float(v_f[i]), float(q[i]), float(q_prev[i]),
                                         float(dt), a) for i in range(q.shape[0])])


__all__ = ["filtered_difference_gain", "filtered_difference", "filtered_difference_step"]
