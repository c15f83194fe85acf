"""Sliding mode observer (SMO), thesis eq. 2.24-2.25, with its disturbance estimate formed as
the low-pass-filtered equivalent injection.

Observer (eq. 2.24; the thesis's "f(x1) u" is f1(x1) u), e = x1 - s1::

    s1' = s2 + v
    s2' = f1(x1) u + f2(x1, s2) + omega v
    v   = eta e / ||e||   (||e|| != 0; 0 otherwise)          (eq. 2.25, norm over the joints)

Error dynamics (eq. 2.26): ``s1_tilde' = s2_tilde - v``, ``s2_tilde' = f_tilde + d - omega v``.
After the finite-time reaching (eq. 2.27-2.28, needs ``||s2_tilde|| <= eta - eta_0``) the
equivalent switching is ``v_eq = s2_tilde`` and (eq. 2.29) ``s2_tilde' = f_tilde + d - omega
s2_tilde``: the velocity estimate s2 converges to a neighbourhood of x2 of size about
``||d||/omega``. The SMO has no disturbance state: s2 is *biased* by ``(d + f_tilde)/omega`` in
quasi-steady state, the price of needing only a bounded d (not a bounded d', thesis 2.6).

Disturbance estimate (the thesis does not spell it out; our choice): in quasi-steady sliding
``omega v_eq = omega s2_tilde = d + f_tilde``, i.e. the equivalent injection into the s2 equation
is the lumped disturbance. v itself switches between +-eta each sample, so its equivalent value
is recovered by a first-order low-pass filter::

    tau_f d_hat' = omega v - d_hat

discretized exactly for the held v (``d_hat+ = d_hat + (1 - exp(-dt/tau_f)) (omega v - d_hat)``,
stable for every tau_f). Default ``tau_f = 1/omega``: the filter adds a second pole at -omega to
the first-order velocity-error dynamics (2.29), so d_hat responds like the ESMO's reduced
dynamics (double pole at -omega) and the switching ripple ``omega eta`` is attenuated by
``dt/tau_f``. d_hat estimates ``d + f_tilde`` (f_tilde from the biased s2).

Discretization of (s1, s2): explicit Euler only (discontinuous switching); stability check on the
reduced dynamics (2.29), ``omega dt < 2``.

Symbols
-------
=========  ================  ================================================
thesis     code              meaning [unit, joint-space use]
=========  ================  ================================================
s1         ``s1``            estimate of the measured angles [rad]
s2         ``s2``            velocity estimate [rad/s]
--         ``d_hat``         filtered equivalent injection omega v_eq [rad/s^2]
v          ``v``             switching term [rad/s]
eta        ``eta``           switching gain [rad/s]
omega      ``omega``         observer gain [1/s]
--         ``tau_f``         time constant of the equivalent-injection filter [s]
f1 u + f2  ``a_known``       known part of the acceleration at s2 [rad/s^2]
=========  ================  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._validation import check_positive
from ..contracts.signals import Signal
from .base import JointObserver
from .discretization import SWITCHING_METHODS, check_dt, check_method, check_stable_bandwidth
from .esmo import switching_term

__all__ = ["SMOState", "SMOParams", "SMO", "smo_step", "smo_error_matrix"]


class SMOState(NamedTuple):
    """Explicit state of the SMO: s1, s2 and the filtered equivalent injection d_hat."""

    s1: np.ndarray
    s2: np.ndarray
    d_hat: np.ndarray


def smo_step(state: SMOState, y, u, params: "SMOParams") -> SMOState:
    """One controller period of the SMO (Euler for s1, s2; exact first-order filter for d_hat);
    ``y`` the measured x1, ``u = a_known`` the known acceleration at s2 [rad/s^2], held over
    the period; ``params`` an :class:`SMOParams` (``omega``, ``eta``, ``dt``, ``tau_f``)."""
    omega, dt = params.omega, params.dt
    v = switching_term(np.asarray(y, dtype=float) - state.s1, params.eta)
    g = -np.expm1(-dt / params.tau_f)
    return SMOState(state.s1 + dt * (state.s2 + v),
                    state.s2 + dt * (np.asarray(u, dtype=float) + omega * v),
                    state.d_hat + g * (omega * v - state.d_hat))


def smo_error_matrix(omega: float) -> np.ndarray:
    """Reduced error dynamics (2.29) of one channel, ``[[-omega]]``."""
    return np.array([[-float(omega)]])


@dataclass(frozen=True)
class SMOParams:
    """Parameters of the SMO.

    Attributes
    ----------
    omega : float
        observer gain [1/s], > 0.
    eta : float
        switching gain [rad/s], > 0; must exceed the velocity estimation error.
    dt : float
        controller period [s], > 0.
    tau_f : float | None
        time constant [s] of the equivalent-injection filter, > 0 (None: 1/omega).
    method : str
        discretization, "euler" only.
    """

    omega: float
    eta: float
    dt: float
    tau_f: float | None = None
    method: str = "euler"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", check_positive("omega", self.omega, "1/s",
                                                         "the SMO gain must be positive"))
        object.__setattr__(self, "eta", check_positive("eta", self.eta, "rad/s",
                                                       "the switching gain must be positive"))
        object.__setattr__(self, "dt", check_dt(self.dt))
        tau_f = 1.0 / self.omega if self.tau_f is None else check_positive(
            "tau_f", self.tau_f, "s", "the filter time constant must be positive")
        object.__setattr__(self, "tau_f", tau_f)
        check_method(self.method, SWITCHING_METHODS, "SMO")
        check_stable_bandwidth(self.omega, self.dt, self.method, smo_error_matrix, "SMO",
                               " (reduced dynamics 2.29)")


class SMO(JointObserver):
    """SMO of eq. 2.24-2.25 on a manipulator model; d_hat = low-pass filtered omega v.

    ``SMO(robot, *, omega, eta, dt, tau_f=None, method="euler")``; the observer contract of
    :mod:`hydrobs.estimation.base` (``init`` / ``step(state, q, tau)`` / ``estimate``, class
    form ``reset`` / ``update(q, tau)`` / ``current``) with ``v_hat = s2``.
    """

    law = "SMO"
    estimates = (
        Signal("q_hat", ("n",), "rad", "s_1", "estimated joint angles"),
        Signal("v_hat", ("n",), "rad/s", "s_2", "estimated joint velocities (biased by d/omega)",
               role="joint_velocity_estimate"),
        Signal("d_hat", ("n",), "rad/s^2", "\\hat{d}", "filtered equivalent injection omega v"),
        Signal("tau_d_hat", ("n",), "N m", "\\hat{\\tau}_d", "torque-level M(q) d_hat",
               role="disturbance_estimate"),
    )

    def __init__(self, robot, *, omega: float, eta: float, dt: float, tau_f: float | None = None,
                 method: str = "euler") -> None:
        self.params = SMOParams(omega=omega, eta=eta, dt=dt, tau_f=tau_f, method=method)
        super().__init__(robot, dt=self.params.dt)

    def _law_init(self, q0, v0, d0) -> SMOState:
        return SMOState(q0, v0, d0)

    def _law_step(self, x: SMOState, q, tau) -> SMOState:
        return smo_step(x, q, self.known_acceleration(q, x.s2, tau), self.params)

    def _parts(self, x: SMOState):
        return x.s1, x.s2, x.d_hat
