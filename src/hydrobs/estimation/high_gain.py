"""Linear high-gain observer of the joint velocities: the ESO without the disturbance state, a
baseline that shows what the extended state buys.

Law (per joint, e = y - x1_hat, both poles at -omega)::

    x1_hat' = x2_hat + 2 omega e
    x2_hat' = a_known + omega^2 e          a_known = M^-1 (u - C x2_hat - G) (ABA)

discretized like the ESO (:mod:`hydrobs.estimation.discretization`: ``"euler"``, ``"rk4"`` or
``"zoh"``, inputs held over the period). A constant acceleration disturbance d [rad/s^2]
leaves a steady-state error of ``d / omega^2`` in angle and ``2 d / omega`` in velocity
(``-A^-1 e_2 d``): the price of not estimating d. Stability of the discrete error dynamics is
checked at construction (Euler: ``omega dt < 2``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from .._validation import check_positive
from .base import JointObserver
from .discretization import (METHODS, binomial_gains, chain_error_matrix, check_dt,
                             check_method, check_stable_bandwidth, transition_matrix)

__all__ = ["HighGainParams", "HighGainState", "HighGainObserver", "high_gain_step",
           "high_gain_error_matrix"]


def high_gain_error_matrix(omega: float) -> np.ndarray:
    """Continuous error dynamics of one channel: ``[[-2 omega, 1], [-omega^2, 0]]``."""
    return chain_error_matrix(binomial_gains(2, omega))


class HighGainState(NamedTuple):
    x1_hat: np.ndarray
    x2_hat: np.ndarray


@lru_cache(maxsize=256)
def _high_gain_matrices(omega: float, dt: float, method: str):
    """``(Phi, g_y, g_a)`` of one period: ``x' = A x + l y + e_2 a`` with held inputs; the
    forced response is ``Gamma = (Phi - I) A^-1`` (exact for zoh; for the explicit methods the
    same polynomial in A that Phi is), ``g_y = Gamma l``, ``g_a = Gamma e_2``."""
    A = high_gain_error_matrix(omega)
    Phi = transition_matrix(A, dt, method)
    Gamma = (Phi - np.eye(2)) @ np.linalg.inv(A)
    return Phi, Gamma @ binomial_gains(2, omega), Gamma[:, 1].copy()


def high_gain_step(state: HighGainState, y, a_known, omega: float, dt: float,
                   method: str = "euler") -> HighGainState:
    """One period (pure function) of the law in the module docstring, ``a_known`` and ``y``
    held: ``x_{k+1} = Phi x_k + g_y y_k + g_a a_k`` with ``Phi`` of the method (the matrices
    are computed once per (omega, dt, method))."""
    Phi, g_y, g_a = _high_gain_matrices(float(omega), float(dt), method)
    x = np.stack([np.asarray(state.x1_hat, float), np.asarray(state.x2_hat, float)])
    xn = Phi @ x + np.outer(g_y, np.asarray(y, float)) + np.outer(g_a, np.asarray(a_known, float))
    return HighGainState(xn[0], xn[1])


@dataclass(frozen=True)
class HighGainParams:
    """``omega`` [rad/s] (both poles at -omega), ``dt`` [s], ``method``."""

    omega: float
    dt: float
    method: str = "euler"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", check_positive("omega", self.omega, "rad/s"))
        object.__setattr__(self, "dt", check_dt(self.dt))
        check_method(self.method, METHODS, "high-gain observer")
        check_stable_bandwidth(self.omega, self.dt, self.method, high_gain_error_matrix,
                               "high-gain observer")


class HighGainObserver(JointObserver):
    """``HighGainObserver(robot, *, omega, dt, method="euler")``; ``reset(q0, v0=None)``;
    ``update(q, tau) -> Estimate`` (``d_hat`` is 0: this observer has no disturbance state)."""

    law = "high-gain observer"

    def __init__(self, robot, *, omega: float, dt: float, method: str = "euler") -> None:
        self.params = HighGainParams(omega=omega, dt=dt, method=method)
        super().__init__(robot, self.params.dt)

    def _reset_state(self, q0, v0, d0):
        self.state = HighGainState(q0.copy(), v0.copy())

    def _advance(self, q, tau):
        p = self.params
        a = self.known_acceleration(q, self.state.x2_hat, tau)
        self.state = high_gain_step(self.state, q, a, p.omega, p.dt, p.method)

    def _parts(self):
        return self.state.x1_hat, self.state.x2_hat, np.zeros(self.n)
