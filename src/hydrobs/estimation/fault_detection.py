"""Threshold fault detection on the matched-disturbance estimate (thesis eq. 3.33).

    s_i = 0  if |x5_hat_i| <  rho_i
    s_i = 1  if |x5_hat_i| >= rho_i                                            (3.33)

``x5_hat`` is the matched lumped disturbance ``x_5 = f - f_3 C_t`` estimated by the matched
observer (3.22) [N/s]; ``rho_i`` is the per-actuator threshold (not given by the thesis: the
chapter-3 scenario derives it from a healthy run, see :mod:`hydrobs.scenarios.ch3`).

Latching (documented choice). Remark 3 says that when ``s_i`` switches to 1 the matched
observer of that actuator is deactivated: its estimate is then frozen above the threshold and
``s_i`` stays 1. We keep the observer running (the thesis shows its estimate after the fault in
Fig. 3-11 "only to check" it), so the equivalent behaviour is a latch: once set, ``s_i`` stays 1.
``latch=False`` gives the memoryless (3.33), which chatters each time the pressure difference
(and with it ``f_3 C_t``) crosses zero.

Arming (documented choice). The observers start from the first measurement and need a short
transient; detection is armed from ``t_arm`` on (the thesis's healthy window starts at 10 s).

The laws :func:`switching_term` and :func:`detector_update` (one actuator) are jitable
(:mod:`hydrobs._jit`): the compiled chapter-3 tick and :class:`FaultDetector` call the same
functions.

Symbols: ``x5_hat`` = hat x_5 [N/s], ``rho`` = rho_i [N/s], ``s`` = s_i (0 or 1).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import jitable
from ..errors import ParameterError

__all__ = ["fault_switch", "FaultDetector", "switching_term", "detector_update"]


@jitable
def switching_term(x5_hat, rho):
    """The law (3.33): 1.0 where ``|x5_hat| >= rho``, else 0.0 (floats, or arrays elementwise)."""
    return 1.0 * (abs(x5_hat) >= rho)


@jitable
def detector_update(t, x5_hat, rho, t_arm, latch, s, t_detect):
    """One actuator's detector at time ``t`` [s]: returns the new ``(s, t_detect)``.

    Before ``t_arm`` nothing changes. From ``t_arm`` on ``s`` is (3.33) at ``x5_hat``, kept at
    1 once set if ``latch``; ``t_detect`` (NaN until then) takes the time of the first
    detection and keeps it."""
    if t < t_arm:
        return s, t_detect
    s_new = switching_term(x5_hat, rho)
    if latch and s > s_new:
        s_new = s
    if s_new > 0.0 and s == 0.0 and math.isnan(t_detect):
        t_detect = t
    return s_new, t_detect


def fault_switch(x5_hat, rho) -> np.ndarray:
    """The memoryless switching term (3.33): 1.0 where ``|x5_hat| >= rho``, else 0.0."""
    return np.asarray(switching_term(np.asarray(x5_hat, float), np.asarray(rho, float)), float)


class FaultDetector:
    """Per-actuator detector: (3.33) with an optional latch and an arming time.

    Parameters
    ----------
    rho : array (n,)
        Thresholds rho_i [N/s], > 0.
    t_arm : float
        Time [s] from which detection is armed (>= 0).
    latch : bool
        Keep ``s_i = 1`` once set (see module docstring).

    Each :meth:`update` runs :func:`detector_update` per actuator.
    """

    def __init__(self, rho, *, t_arm: float = 0.0, latch: bool = True) -> None:
        rho = np.atleast_1d(np.asarray(rho, float))
        if rho.ndim != 1 or not np.all(np.isfinite(rho)) or np.any(rho <= 0):
            raise ParameterError(f"rho = {rho.tolist()} N/s: each threshold must be finite and "
                                 "> 0; derive them from a healthy run (hydrobs.scenarios.ch3)")
        if not np.isfinite(t_arm) or t_arm < 0:
            raise ParameterError(f"t_arm = {t_arm} s must be finite and >= 0")
        self.rho = rho
        self.t_arm = float(t_arm)
        self.latch = bool(latch)
        self.s = np.zeros_like(rho)
        self.t_detect = np.full(rho.shape, np.nan)

    def reset(self) -> None:
        self.s = np.zeros_like(self.rho)
        self.t_detect = np.full(self.rho.shape, np.nan)

    def update(self, t: float, x5_hat) -> np.ndarray:
        """Return the switching term ``s`` (copy) at time ``t`` [s]."""
        x5 = np.broadcast_to(np.asarray(x5_hat, float), self.rho.shape)
        t = float(t)
        for i in range(self.rho.shape[0]):
            self.s[i], self.t_detect[i] = detector_update(
                t, float(x5[i]), float(self.rho[i]), self.t_arm, self.latch, float(self.s[i]),
                float(self.t_detect[i]))
        return self.s.copy()
