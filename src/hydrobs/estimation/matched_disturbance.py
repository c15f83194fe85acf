"""Matched disturbance observer: the second-order extended-state observer of thesis eq. 3.22
(chapter 3, hydraulic force channel) and eq. 4.11 (chapter 4), generic in its model functions.

Channel model (eq. 3.16 / 4.10): a *measured* quantity x3 (the load force, from the chamber
pressures) with a known rate and a lumped matched disturbance x5::

    x3' = f1(x1) u - f2(x1, x2) + x5
    x5' = h2

Observer (eq. 3.22 with L_e2 = [2 omega I, omega^2 I]^T, written out as eq. 4.11)::

    x3_hat' = b_known + x5_hat + 2 omega (x3 - x3_hat)
    x5_hat' = omega^2 (x3 - x3_hat)

with ``b_known = f1(x1) u - f2(x1, x2_bar)`` evaluated by the caller (x2_bar the velocity from
Levant's differentiator in chapter 3, x2_hat from the ESMO in chapter 4) or by the optional
``known_rate`` callable of :class:`MatchedDisturbanceObserver`. Error dynamics per channel:
``A = [[-2 omega, 1], [-omega^2, 0]]`` (double pole at -omega): a constant h2 leaves
``x5_tilde = 2 h2 / omega`` and ``x3_tilde = h2 / omega^2``; an error ``delta`` in the velocity
used in f2 appears fully in x5_hat (``df2/dx2 * delta``), see THESIS_NOTES.md chapter 3.

Discretization: Euler (default, ``omega dt < 2``), RK4 (``< 2.785``) or exact ZOH, as the ESO
(:mod:`hydrobs.estimation.discretization`; the known rate is held over the period). The law is
:func:`~hydrobs.estimation.discretization.chain_observer_update` with r = 2 (jitable: the
compiled chapter-3 tick calls it per channel, :func:`matched_disturbance_step` with arrays).

Symbols
-------
=========  ================  ================================================
thesis     code              meaning [unit in the hydraulic use]
=========  ================  ================================================
x3_hat     ``x3_hat``        estimate of the measured quantity [N]
x5_hat     ``x5_hat``        matched lumped disturbance [N/s]
x3         ``y``             measurement [N]
f1 u - f2  ``b_known``       known rate [N/s]
omega      ``omega``         bandwidth omega_e2 (omega_2 in 4.11) [rad/s]
h2         --                rate of the disturbance [N/s^2]
=========  ================  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from .._validation import as_vector, check_positive
from ..contracts.observer import Observer
from ..contracts.signals import Signal
from ..errors import ParameterError
from .discretization import (METHODS, binomial_gains, chain_error_matrix, chain_observer_step,
                             check_dt, check_method, check_stable_bandwidth)

__all__ = ["MatchedState", "MatchedDisturbanceParams", "MatchedDisturbanceObserver",
           "matched_disturbance_step", "matched_error_matrix"]


class MatchedState(NamedTuple):
    """Explicit state: the measured quantity's estimate and the disturbance estimate."""

    x3_hat: np.ndarray
    x5_hat: np.ndarray


def matched_error_matrix(omega: float) -> np.ndarray:
    """``[[-2 omega, 1], [-omega^2, 0]]``."""
    return chain_error_matrix(binomial_gains(2, omega))


def matched_disturbance_step(state: MatchedState, y, u,
                             params: "MatchedDisturbanceParams") -> MatchedState:
    """One controller period of eq. 3.22 / 4.11 (pure function): ``y`` the measured x3 and
    ``u = b_known = f1 u - f2`` the known rate [N/s in the hydraulic use], both held over the
    period; ``params`` a :class:`MatchedDisturbanceParams` (``omega``, ``dt``, ``method``)."""
    return MatchedState(*chain_observer_step(tuple(state), y, u, params.omega, params.dt,
                                             params.method))


@dataclass(frozen=True)
class MatchedDisturbanceParams:
    """Parameters of the matched disturbance observer.

    Attributes
    ----------
    omega : float
        bandwidth [rad/s], > 0.
    dt : float
        controller period [s], > 0.
    method : str
        "euler" (default), "rk4" or "zoh".
    """

    omega: float
    dt: float
    method: str = "euler"

    def __post_init__(self) -> None:
        object.__setattr__(self, "omega", check_positive("omega", self.omega, "rad/s",
                                                         "the bandwidth must be positive"))
        object.__setattr__(self, "dt", check_dt(self.dt))
        check_method(self.method, METHODS, "matched-disturbance observer")
        check_stable_bandwidth(self.omega, self.dt, self.method, matched_error_matrix,
                               "matched-disturbance observer")


class MatchedDisturbanceObserver(Observer):
    """Eq. 3.22 / 4.11 on n channels.

    ``MatchedDisturbanceObserver(*, omega, dt, n, known_rate=None, method="euler")``; the
    observer contract (:class:`hydrobs.contracts.Observer`) with ``y = x3`` (n,) the measured
    quantity and ``u`` the known rate: ``init(y0, x5_0=None)``, ``step(state, y, u)``,
    ``estimate(state) -> MatchedState`` (the state for the next sample); class form
    ``reset(y0)``, ``update(y, u)``, ``current``. ``u`` is ``b_known`` (the known rate
    f1 u - f2, shape (n,)), or, for an observer built with ``known_rate``, the argument of
    ``known_rate``: ``b_known = known_rate(*u)`` for a tuple ``u`` (for example
    ``(q, v_bar, u)``), ``known_rate(u)`` otherwise.
    """

    law = "matched-disturbance observer"
    estimates = (
        Signal("x3_hat", ("n",), "N", "\\hat{x}_3",
               "estimate of the measured quantity (the load force in chapters 3-4)"),
        Signal("x5_hat", ("n",), "N/s", "\\hat{x}_5", "matched lumped disturbance",
               role="disturbance_estimate"),
    )

    def __init__(self, *, omega: float, dt: float, n: int,
                 known_rate: Callable[..., np.ndarray] | None = None,
                 method: str = "euler") -> None:
        self.params = MatchedDisturbanceParams(omega=omega, dt=dt, method=method)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"n = {n!r} is not valid: the number of channels must be an "
                                 "integer >= 1")
        if known_rate is not None and not callable(known_rate):
            raise ParameterError("known_rate must be a callable returning f1 u - f2, or None")
        self.n = int(n)
        self.known_rate = known_rate
        self.dt = self.params.dt
        self.state = None

    def init(self, y0, *, x5_0=None) -> MatchedState:
        """x3_hat = y0, x5_hat = x5_0 (default 0)."""
        y0 = as_vector("y0", y0, self.n).copy()
        x5 = np.zeros(self.n) if x5_0 is None else as_vector("x5_0", x5_0, self.n).copy()
        return MatchedState(y0, x5)

    def step(self, state: MatchedState, y, u=None) -> MatchedState:
        """One period with the measured ``y`` and the known rate (or ``known_rate``'s
        argument) ``u``."""
        self._check_state(state, MatchedState)
        y = as_vector("y", y, self.n)
        if self.known_rate is not None:
            b_known = self.known_rate(*u) if isinstance(u, tuple) else self.known_rate(u)
        elif u is None:
            raise ParameterError(f"{self.law}: pass the known rate b_known = f1 u - f2 "
                                 f"({self.n},) as u (update(y, b_known)), or construct the "
                                 "observer with known_rate=")
        else:
            b_known = u
        b = as_vector("b_known", b_known, self.n)
        return matched_disturbance_step(state, y, b, self.params)

    def estimate(self, state: MatchedState) -> MatchedState:
        """The estimate is the state itself (copied): x3_hat, x5_hat."""
        self._check_state(state, MatchedState)
        return MatchedState(np.array(state.x3_hat, dtype=float),
                            np.array(state.x5_hat, dtype=float))

    def reset(self, y0, *, x5_0=None) -> MatchedState:
        """Start the class form at ``x3_hat = y0``; returns :attr:`current`."""
        return super().reset(y0, x5_0=x5_0)

    def update(self, y, u=None) -> MatchedState:
        """One period with the measured ``y`` and the known rate ``u``; returns
        :attr:`current` (the state for the next sample)."""
        return super().update(y, u)
