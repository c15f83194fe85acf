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

Laws (jitable, :mod:`hydrobs._jit`, over float vectors (n,)): :func:`switching_vector`
(eq. 2.13 / 4.9), :func:`esmo_rates` (eq. 2.12) and :func:`esmo_update` (one Euler step).
They are the one source of the ESMO: :func:`switching_term`, :func:`esmo_deriv` and
:func:`esmo_step` apply them to every joint vector of their arrays, and the chapter-4 force
channel (:mod:`hydrobs.estimation.esmo_force`, also inside the compiled chapter-4 tick) calls
them with its own known acceleration.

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

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import block_diag

from .._jit import jitable
from .._validation import check_nonnegative, check_positive
from .base import JointObserver
from .discretization import (SWITCHING_METHODS, check_dt, check_method, check_stable_bandwidth)

__all__ = ["ESMOState", "ESMOParams", "ESMO", "switching_term", "esmo_deriv", "esmo_step",
           "esmo_error_matrix", "switching_vector", "esmo_rates", "esmo_update"]


class ESMOState(NamedTuple):
    """Explicit state of the ESMO (arrays of one shape; norms over the last axis)."""

    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x3_hat: np.ndarray


@jitable
def switching_vector(e, eta, eps):
    """The switching of eq. 2.13 / 4.9 on one joint vector e (float array (n,)):
    ``v = eta e / (||e|| + eps)``, 0 where ``||e|| + eps = 0`` (e = 0 with eps = 0); the norm
    summed in index order."""
    n = e.shape[0]
    ss = 0.0
    for i in range(n):
        ss = ss + e[i] * e[i]
    den = math.sqrt(ss) + eps
    v = np.zeros(n)
    if den > 0.0:
        for i in range(n):
            v[i] = eta * e[i] / den
    return v


@jitable
def esmo_rates(x1_hat, x2_hat, x3_hat, y, a_known, omega, eta, eps):
    """Right-hand side of eq. 2.12 (eq. 4.8) with the switching of eq. 2.13 / 4.9 on float
    arrays (n,): (x1_hat', x2_hat', x3_hat') as the rows of one (3, n) array."""
    n = y.shape[0]
    v = switching_vector(y - x1_hat, eta, eps)
    d = np.empty((3, n))
    for i in range(n):
        d[0, i] = x2_hat[i] + v[i]
        d[1, i] = a_known[i] + x3_hat[i] + 2.0 * omega * v[i]
        d[2, i] = omega * omega * v[i]
    return d


@jitable
def esmo_update(x1_hat, x2_hat, x3_hat, y, a_known, omega, eta, eps, h):
    """One explicit-Euler step of length h [s] of :func:`esmo_rates`: the new
    (x1_hat, x2_hat, x3_hat) as the rows of one (3, n) array."""
    n = y.shape[0]
    x = esmo_rates(x1_hat, x2_hat, x3_hat, y, a_known, omega, eta, eps)
    for i in range(n):
        x[0, i] = x1_hat[i] + h * x[0, i]
        x[1, i] = x2_hat[i] + h * x[1, i]
        x[2, i] = x3_hat[i] + h * x[2, i]
    return x


def _by_vectors(law, arrays, consts, rows):
    """``law(*vectors, *consts)`` (a jitable law over joint vectors (n,) returning ``rows``
    rows, or one vector for ``rows = 0``) applied to arrays of any one shape: each vector
    along the last axis (a scalar is a vector of one)."""
    arrs = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    shape = arrs[0].shape
    if len(shape) == 1:
        return law(*(np.ascontiguousarray(a) for a in arrs), *consts)
    width = shape[-1] if shape else 1
    flat = [np.ascontiguousarray(a).reshape(-1, width) for a in arrs]
    lead = (rows,) if rows else ()
    out = np.empty(lead + flat[0].shape)
    for r in range(flat[0].shape[0]):
        out[..., r, :] = law(*(f[r] for f in flat), *consts)
    return out.reshape(lead + shape)


def switching_term(e, eta: float, eps: float = 0.0) -> np.ndarray:
    """``eta e / ||e||`` (eq. 2.13, 0 at e = 0) or ``eta e / (||e|| + eps)`` (eq. 4.9);
    the norm is taken over the last axis (the joint vector): :func:`switching_vector` on
    every vector."""
    return _by_vectors(switching_vector, (e,), (float(eta), float(eps)), 0)


def esmo_deriv(state: ESMOState, y, a_known, omega: float, eta: float,
               eps: float = 0.0) -> ESMOState:
    """Right-hand side of eq. 2.12 with the switching of eq. 2.13 / 4.9
    (:func:`esmo_rates` on every joint vector)."""
    return ESMOState(*_by_vectors(esmo_rates, (*state, y, a_known),
                                  (float(omega), float(eta), float(eps)), 3))


def esmo_step(state: ESMOState, y, u, params: "ESMOParams") -> ESMOState:
    """One controller period of the ESMO, explicit Euler (pure function;
    :func:`esmo_update` on every joint vector): ``y`` the measured x1 and ``u = a_known`` the
    known acceleration [rad/s^2], held over the period; ``params`` an :class:`ESMOParams`
    (``omega``, ``eta``, ``eps``, ``dt``; ``eps = 0`` the switching of eq. 2.13, ``> 0`` that
    of eq. 4.9)."""
    return ESMOState(*_by_vectors(esmo_update, (*state, y, u),
                                  (float(params.omega), float(params.eta), float(params.eps),
                                   float(params.dt)), 3))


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

    ``ESMO(robot, *, omega, eta, dt, eps=0.0, method="euler")``; the observer contract of
    :mod:`hydrobs.estimation.base` (``init`` / ``step(state, q, tau)`` / ``estimate``, class
    form ``reset`` / ``update(q, tau)`` / ``current``); each step calls :func:`esmo_step` with
    ``u = a_known = robot.forward_dynamics(q, x2_hat, tau)``.
    """

    law = "ESMO"

    def __init__(self, robot, *, omega: float, eta: float, dt: float, eps: float = 0.0,
                 method: str = "euler") -> None:
        self.params = ESMOParams(omega=omega, eta=eta, dt=dt, eps=eps, method=method)
        super().__init__(robot, dt=self.params.dt)

    def _law_init(self, q0, v0, d0) -> ESMOState:
        return ESMOState(q0, v0, d0)

    def _law_step(self, x: ESMOState, q, tau) -> ESMOState:
        return esmo_step(x, q, self.known_acceleration(q, x.x2_hat, tau), self.params)

    def _parts(self, x: ESMOState):
        return x.x1_hat, x.x2_hat, x.x3_hat
