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


def high_gain_step(state: HighGainState, y, u, params: "HighGainParams") -> HighGainState:
    """One period (pure function) of the law in the module docstring, ``y`` the measured x1 and
    ``u = a_known`` the known acceleration [rad/s^2] held: ``x_{k+1} = Phi x_k + g_y y_k +
    g_a u_k`` with ``Phi`` of the method (the matrices are computed once per (omega, dt,
    method)); ``params`` a :class:`HighGainParams`."""
    Phi, g_y, g_a = _high_gain_matrices(float(params.omega), float(params.dt), params.method)
    x = np.stack([np.asarray(state.x1_hat, float), np.asarray(state.x2_hat, float)])
    xn = Phi @ x + np.outer(g_y, np.asarray(y, float)) + np.outer(g_a, np.asarray(u, float))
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
    """``HighGainObserver(robot, *, omega, dt, method="euler")``; the observer contract of
    :mod:`hydrobs.estimation.base` (``init(q0, v0=None)`` / ``step(state, q, tau)`` /
    ``estimate``, class form ``reset`` / ``update(q, tau)`` / ``current``); ``d_hat`` is 0:
    this observer has no disturbance state (a ``d0`` given to ``init`` is ignored)."""

    law = "high-gain observer"

    def __init__(self, robot, *, omega: float, dt: float, method: str = "euler") -> None:
        self.params = HighGainParams(omega=omega, dt=dt, method=method)
        super().__init__(robot, dt=self.params.dt)

    def _law_init(self, q0, v0, d0) -> HighGainState:
        return HighGainState(q0, v0)

    def _law_step(self, x: HighGainState, q, tau) -> HighGainState:
        return high_gain_step(x, q, self.known_acceleration(q, x.x2_hat, tau), self.params)

    def _parts(self, x: HighGainState):
        return x.x1_hat, x.x2_hat, np.zeros(self.n)
