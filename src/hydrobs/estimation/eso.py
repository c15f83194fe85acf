"""Extended state observer (ESO), thesis eq. 2.4 (same law as eq. 3.19 and eq. 5.11-5.12).

Model (eq. 2.2), extended with the lumped disturbance as a third state (x3 = d, x3' = h)::

    x1' = x2
    x2' = f1(x1) u + f2(x1, x2) + x3
    x3' = h

Observer (eq. 2.4), gains 3 omega, 3 omega^2, omega^3 (all three poles at -omega)::

    x1_hat' = x2_hat + 3 omega (x1 - x1_hat)
    x2_hat' = f1(x1) u + f2(x1, x2_hat) + x3_hat + 3 omega^2 (x1 - x1_hat)
    x3_hat' = omega^3 (x1 - x1_hat)

Error dynamics (eq. 2.5), x_tilde = x - x_hat, f2_tilde = f2(x1, x2) - f2(x1, x2_hat)::

    x1_tilde' = x2_tilde - 3 omega x1_tilde
    x2_tilde' = f2_tilde + x3_tilde - 3 omega^2 x1_tilde
    x3_tilde' = h - omega^3 x1_tilde

Linear part per channel: ``A = [[-3w, 1, 0], [-3w^2, 0, 1], [-w^3, 0, 0]]`` (triple eigenvalue
-w). Consequences used by the tests (double integrator, f2_tilde = 0):

* disturbance step d: ``x3_tilde(t) = d (1 + w t + (w t)^2 / 2) exp(-w t)``, below 0.1 % of d
  from ``w t = 11.23`` on (0.052 % at ``w t = 12``);
* constant rate h (ramp disturbance): steady errors ``x1 = h/w^3, x2 = 3h/w^2, x3 = 3h/w``, i.e.
  exponents -2 (velocity) and -1 (disturbance). The Lyapunov bound eq. 2.11 gives
  ``delta_h w^-3/2`` and ``delta_h w^-1/2``: correct but conservative by ``w^(1/2)`` (Young's
  inequality in eq. 2.10 loses it).

The known acceleration ``a_known = f1(x1) u + f2(x1, x2_hat)`` is computed by the caller (for a
manipulator: ABA ``forward_dynamics(q, v_hat, u)``), which is what makes the core reusable on other
models (the chapter-5 excavator, eq. 5.10-5.12, passes ``M^-1 (J_a^T u - C q_dot_hat - G)``).
The law is written once: :func:`~hydrobs.estimation.discretization.chain_observer_rates`
(continuous, :func:`eso_deriv`) and
:func:`~hydrobs.estimation.discretization.chain_observer_update` (one period,
:func:`eso_step`) with r = 3, jitable, so compiled controller ticks (chapter 3) run the very
functions these pure forms call. Discretization at the controller period: see
:mod:`hydrobs.estimation.discretization` (Euler by default; ``omega * dt < 2`` required for
Euler, ``< 2.785`` for RK4; ``"zoh"`` always stable).

Symbols
-------
=========  ================  ================================================
thesis     code              meaning [unit, joint-space use]
=========  ================  ================================================
x1_hat     ``x1_hat``        estimate of the measured output [rad]
x2_hat     ``x2_hat``        estimate of its derivative (velocity) [rad/s]
x3_hat     ``x3_hat``        extended state, lumped disturbance d [rad/s^2]
x1         ``y``             measurement [rad]
f1 u + f2  ``a_known``       known part of the acceleration [rad/s^2]
omega      ``omega``         observer bandwidth [rad/s]
h          --                rate of the disturbance, d' [rad/s^3]
=========  ================  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._validation import check_positive
from .base import JointObserver
from .discretization import (METHODS, binomial_gains, chain_error_matrix,
                             chain_observer_rates, chain_observer_step, check_dt, check_method,
                             check_stable_bandwidth, largest_stable_bandwidth)

__all__ = ["ESOState", "ESOParams", "ESO", "eso_gains", "eso_error_matrix", "eso_deriv",
           "eso_step", "eso_max_stable_omega"]


class ESOState(NamedTuple):
    """Explicit state of the ESO: arrays of one common (any) shape."""

    x1_hat: np.ndarray
    x2_hat: np.ndarray
    x3_hat: np.ndarray


def eso_gains(omega: float) -> np.ndarray:
    """(3 omega, 3 omega^2, omega^3), eq. 2.4."""
    return binomial_gains(3, omega)


def eso_error_matrix(omega: float) -> np.ndarray:
    """Continuous error-dynamics matrix of one channel, eq. 2.5 with f2_tilde = 0."""
    return chain_error_matrix(eso_gains(omega))


def eso_deriv(state: ESOState, y, a_known, omega: float) -> ESOState:
    """Right-hand side of eq. 2.4 (the continuous law)."""
    out = [None] * 3
    chain_observer_rates(tuple(state), np.asarray(y, dtype=float),
                         np.asarray(a_known, dtype=float), eso_gains(omega), out)
    return ESOState(*out)


def eso_step(state: ESOState, y, u, params: "ESOParams") -> ESOState:
    """One controller period of the ESO (pure function; no checks, no allocation beyond the
    result): ``y`` the measured output x1 and ``u = a_known`` the known part of the
    acceleration ``f1(x1) u + f2(x1, x2_hat)`` [rad/s^2], both held over the period;
    ``params`` an :class:`ESOParams` (``omega``, ``dt``, ``method``). See the module
    docstring."""
    return ESOState(*chain_observer_step(tuple(state), y, u, params.omega, params.dt,
                                         params.method))


def eso_max_stable_omega(dt: float, method: str = "euler") -> float:
    """Largest bandwidth [rad/s] whose discretized error dynamics are stable at period ``dt``
    (spectral radius < 1): 2/dt for Euler, about 2.785/dt for RK4, inf for ZOH."""
    return largest_stable_bandwidth(eso_error_matrix, check_dt(dt), check_method(method))


@dataclass(frozen=True)
class ESOParams:
    """Parameters of the ESO.

    Attributes
    ----------
    omega : float
        observer bandwidth [rad/s], > 0; stability of the discretization bounds it from above.
    dt : float
        controller (sample) period [s], > 0.
    method : str
        discretization: "euler" (default), "rk4" or "zoh".
    """

    omega: float
    dt: float
    method: str = "euler"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", check_positive(
            "omega", self.omega, "rad/s", "the ESO bandwidth must be positive (e.g. 150)"))
        object.__setattr__(self, "dt", check_dt(self.dt))
        check_method(self.method, METHODS, "ESO")
        check_stable_bandwidth(self.omega, self.dt, self.method, eso_error_matrix, "ESO")


class ESO(JointObserver):
    """ESO of eq. 2.4 on a manipulator model (``hydrobs.load_robot``).

    ``ESO(robot, *, omega, dt, method="euler")``; the observer contract
    (:mod:`hydrobs.estimation.base`): ``init(q0, v0=None, d0=None)``, ``step(state, q, tau)``,
    ``estimate(state) -> Estimate``, and the class form ``reset`` / ``update(q, tau)`` /
    ``current``. The law state is :class:`ESOState`; each step calls :func:`eso_step` with
    ``u = a_known = robot.forward_dynamics(q, x2_hat, tau)`` (ABA).
    """

    law = "ESO"

    def __init__(self, robot, *, omega: float, dt: float, method: str = "euler") -> None:
        self.params = ESOParams(omega=omega, dt=dt, method=method)
        super().__init__(robot, dt=self.params.dt)

    def _law_init(self, q0, v0, d0) -> ESOState:
        return ESOState(q0, v0, d0)

    def _law_step(self, x: ESOState, q, tau) -> ESOState:
        return eso_step(x, q, self.known_acceleration(q, x.x2_hat, tau), self.params)

    def _parts(self, x: ESOState):
        return x.x1_hat, x.x2_hat, x.x3_hat
