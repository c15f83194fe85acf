"""Extended sliding mode observer (ESMO), thesis eq. 2.12-2.13, with the smoothed switching of
eq. 4.9 as an option (eq. 4.8 is the same law on the hydraulic leg's mechanical model).

Observer (eq. 2.12), e = x1 - x1_hat::

    x1_hat' = x2_hat + v
    x2_hat' = f1(x1) u + f2(x1, x2_hat) + x3_hat + 2 omega v
    x3_hat' = omega^2 v

Switching (eq. 2.13) and its smoothed form (eq. 4.9, ``eps > 0``), norms over the joint vector
(the last axis of the arrays)::

    v = eta e / ||e||            (||e|| != 0; v = 0 otherwise)         eps = 0
    v = eta e / (||e|| + eps)                                          eps > 0

Error dynamics (eq. 2.14; the thesis's "i = 1, 2, 4" is read i = 1, 2, 3)::

    x1_tilde' = x2_tilde - v
    x2_tilde' = f2_tilde + x3_tilde - 2 omega v
    x3_tilde' = h - omega^2 v

Reaching (eq. 2.15-2.16): while ``||x2_tilde|| <= eta - eta_0``, ``V1 = ||x1_tilde||^2 / 2``
obeys ``V1' <= -eta_0 sqrt(2 V1)``, so ``||x1_tilde||`` reaches 0 before
``t_r = ||x1_tilde(0)|| / eta_0``. On the surface ``v_eq = x2_tilde`` and (eq. 2.17)
``x2_tilde' = f2_tilde + x3_tilde - 2 omega x2_tilde``, ``x3_tilde' = h - omega^2 x2_tilde``:
double pole at -omega; for a constant h the steady errors are ``x2 = h/omega^2``,
``x3 = 2h/omega`` (exponents -2, -1; eq. 2.23 bounds them by omega^-3/2, omega^-1/2).

Discretization: explicit Euler only (the switching is discontinuous). In discrete time the
surface is reached up to a boundary layer of ``||x1_tilde|| ~ eta dt`` and, with ``eps = 0``, ``v``
chatters between +-eta from sample to sample, which ``x3_hat`` integrates with gain
``omega^2``: chattering of about ``omega^2 eta dt`` per sample in the disturbance estimate.
``eps > 0`` removes it: for ``||e|| << eps`` the switching is the linear injection
``(eta/eps) e``, the observer becomes a linear one with gains (k, 2 omega k, omega^2 k),
``k = eta/eps``, whose characteristic polynomial ``s^3 + k s^2 + 2 omega k s + omega^2 k`` is
Hurwitz iff ``k > omega/2``. Stability check (ParameterError with the largest stable
bandwidth): the spectral radius of the Euler transition matrix of the reduced dynamics (2.17)
(``omega dt < 2``) and, with ``eps > 0``, of that linearization.

Symbols
-------
=========  ================  ================================================
thesis     code              meaning [unit, joint-space use]
=========  ================  ================================================
x1_hat     ``x1_hat``        estimate of the measured angles [rad]
x2_hat     ``x2_hat``        velocity estimate [rad/s]
x3_hat     ``x3_hat``        lumped disturbance estimate d (x4_hat in 4.8) [rad/s^2]
v          ``v``             switching term [rad/s]
eta        ``eta``           switching gain [rad/s]
eps        ``eps``           smoothing constant of eq. 4.9 [rad]
omega      ``omega``         bandwidth (omega_1 in 4.8) [rad/s]
f1 u + f2  ``a_known``       known part of the acceleration [rad/s^2]
=========  ================  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import block_diag

from .._validation import check_nonnegative, check_positive
from .base import JointObserver
from .discretization import (SWITCHING_METHODS, check_dt, check_method, check_stable_bandwidth)

__all__ = ["ESMOState", "ESMOParams", "ESMO", "switching_term", "esmo_deriv", "esmo_step",
           "esmo_error_matrix"]


class ESMOState(NamedTuple):
    """Explicit state of the ESMO (arrays of one shape; norms over the last axis)."""

    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x3_hat: np.ndarray


def switching_term(e, eta: float, eps: float = 0.0) -> np.ndarray:
    """``eta e / ||e||`` (eq. 2.13, 0 at e = 0) or ``eta e / (||e|| + eps)`` (eq. 4.9);
    the norm is taken over the last axis (the joint vector)."""
    e = np.asarray(e, dtype=float)
    nrm = np.linalg.norm(e, axis=-1, keepdims=True) if e.ndim else np.abs(e)
    den = nrm + eps
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(den > 0.0, eta * e / np.where(den > 0.0, den, 1.0), 0.0)
    return v


def esmo_deriv(state: ESMOState, y, a_known, omega: float, eta: float,
               eps: float = 0.0) -> ESMOState:
    """Right-hand side of eq. 2.12 with the switching of eq. 2.13 / 4.9."""
    v = switching_term(np.asarray(y, dtype=float) - state.x1_hat, eta, eps)
    return ESMOState(state.x2_hat + v,
                     np.asarray(a_known, dtype=float) + state.x3_hat + 2.0 * omega * v,
                     omega * omega * v)


def esmo_step(state: ESMOState, y, a_known, omega: float, eta: float, dt: float,
              eps: float = 0.0) -> ESMOState:
    """One controller period of the ESMO, explicit Euler (pure function)."""
    d = esmo_deriv(state, y, a_known, omega, eta, eps)
    return ESMOState(state.x1_hat + dt * d.x1_hat, state.x2_hat + dt * d.x2_hat,
                     state.x3_hat + dt * d.x3_hat)


def esmo_error_matrix(omega: float, eta: float = 1.0, eps: float = 0.0) -> np.ndarray:
    """Error-dynamics matrix used by the stability check: the reduced dynamics (2.17)
    ``[[-2w, 1], [-w^2, 0]]``, block-diagonal with the linearization at e = 0 of the smoothed law
    ``[[-k, 1, 0], [-2wk, 0, 1], [-w^2 k, 0, 0]]`` (k = eta/eps) when eps > 0."""
    A_r = np.array([[-2.0 * omega, 1.0], [-omega * omega, 0.0]])
    if eps <= 0.0:
        return A_r
    k = eta / eps
    A_l = np.array([[-k, 1.0, 0.0], [-2.0 * omega * k, 0.0, 1.0], [-omega * omega * k, 0, 0]])
    return block_diag(A_r, A_l)


@dataclass(frozen=True)
class ESMOParams:
    """Parameters of the ESMO.

    Attributes
    ----------
    omega : float
        bandwidth [rad/s], > 0.
    eta : float
        switching gain [rad/s], > 0; must exceed the initial velocity error for reaching.
    dt : float
        controller period [s], > 0.
    eps : float
        smoothing constant of eq. 4.9 [rad], >= 0 (0: the discontinuous eq. 2.13).
    method : str
        discretization, "euler" only.
    """

    omega: float
    eta: float
    dt: float
    eps: float = 0.0
    method: str = "euler"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", check_positive("omega", self.omega, "rad/s",
                                                         "the ESMO bandwidth must be positive"))
        object.__setattr__(self, "eta", check_positive(
            "eta", self.eta, "rad/s", "the switching gain must be positive (and exceed the "
            "velocity estimation error for the sliding surface to be reached)"))
        object.__setattr__(self, "dt", check_dt(self.dt))
        object.__setattr__(self, "eps", check_nonnegative(
            "eps", self.eps, "rad", "use 0 for the switching of eq. 2.13, > 0 for eq. 4.9"))
        check_method(self.method, SWITCHING_METHODS, "ESMO")
        detail = (f" (reduced dynamics 2.17 and, with eps > 0, the linearization with gain "
                  f"eta/eps = {self.eta / self.eps:g} 1/s)" if self.eps > 0 else
                  " (reduced dynamics 2.17)")
        check_stable_bandwidth(self.omega, self.dt, self.method,
                               lambda w: esmo_error_matrix(w, self.eta, self.eps), "ESMO",
                               detail)


class ESMO(JointObserver):
    """ESMO of eq. 2.12-2.13 (eq. 4.9 smoothing with ``eps > 0``) on a manipulator model.

    ``ESMO(robot, omega, eta, eps=0.0, dt=...)``; ``reset(q0, v0=None, d0=None)``;
    ``update(q, tau) -> Estimate``; each update calls :func:`esmo_step` with
    ``a_known = robot.forward_dynamics(q, v_hat, tau)``.
    """

    law = "ESMO"

    def __init__(self, robot, omega: float, eta: float, eps: float = 0.0, dt: float = None,
                 method: str = "euler") -> None:
        if dt is None:
            check_dt(dt)
        self.params = ESMOParams(omega=omega, eta=eta, dt=dt, eps=eps, method=method)
        super().__init__(robot, self.params.dt)

    def _reset_state(self, q0, v0, d0):
        self.state = ESMOState(q0.copy(), v0.copy(), d0.copy())

    def _advance(self, q, tau):
        p = self.params
        a = self.known_acceleration(q, self.state.x2_hat, tau)
        self.state = esmo_step(self.state, q, a, p.omega, p.eta, p.dt, p.eps)

    def _parts(self):
        return self.state.x1_hat, self.state.x2_hat, self.state.x3_hat
