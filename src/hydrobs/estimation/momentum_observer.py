"""Generalized momentum observer (De Luca), the standard contact-force / disturbance estimator
the thesis discusses as the alternative to its ESO-type observers; a baseline here.

References: A. De Luca, R. Mattone, "Sensorless robot collision detection and hybrid
force/motion control", ICRA 2005; S. Haddadin, A. De Luca, A. Albu-Schaeffer, "Robot collisions:
a survey on detection, isolation, and identification", IEEE T-RO 33(6), 2017.

Derivation. With the generalized momentum ``p = M(q) v`` and ``M_dot = C + C^T`` (Pinocchio's
Coriolis matrix, ``robot.C``), the dynamics (2.1) ``M v' + C v + G = u + tau_d`` give::

    p' = M_dot v + M v' = (C + C^T) v + u + tau_d - C v - G = u + C^T v - G + tau_d

The observer integrates the known part and injects the residual r::

    p_hat' = u + C^T(q, v) v - G(q) + r,     r = K_O (p - p_hat)

so that ``r' = K_O (tau_d - r)``: each joint's r is a first-order low-pass estimate of tau_d
with bandwidth K_O (1/s). Integral form: ``r(t) = K_O [p(t) - p(0) - int_0^t (u + C^T v - G + r)]``.
It needs the velocity v (measured, or estimated: a Levant differentiator or an observer) and
no joint acceleration. Here ``tau_d_hat = r`` and ``d_hat = M(q)^-1 r`` (a linear solve with the
symmetric positive-definite M, no inverse).

Discretization (explicit Euler on the integral, u held over the period): at sample k with q_k,
v_k, u_k::

    r_k       = K_O (M(q_k) v_k - p_hat_k)
    p_hat_k+1 = p_hat_k + dt (u_k + C^T(q_k, v_k) v_k - G(q_k) + r_k)

The residual error obeys ``r_tilde_{k+1} = (1 - K_O dt) r_tilde_k`` (plus O(dt) terms): stable
for ``K_O dt < 2`` (checked, ParameterError with the largest stable gain).
Timing: unlike the ESO family, the residual r_k depends on the current sample (q_k, v_k); update
returns the estimate *for the sample time of its inputs*.

The contract (:class:`hydrobs.contracts.Observer`): the measurement is
``y = JointMeasurement(q, v)`` (or any pair ``(q, v)``), the known input ``u`` the applied
torque; the pure law :func:`momentum_observer_step` ``(state, y, u, params)`` takes the
momentum ``y = p = M(q) v`` and the known momentum rate ``u = tau - beta``.

Symbols
-------
=========  ================  ================================================
symbol     code              meaning
=========  ================  ================================================
p          ``p``             generalized momentum M(q) v [N m s]
p_hat      ``p_hat``         observer state [N m s]
r          ``r``             residual, estimate of tau_d [N m]
K_O        ``K_O``           observer gain per joint [1/s]
beta       ``beta``          G(q) - C^T(q, v) v [N m]
=========  ================  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._validation import as_vector, numeric_array
from ..contracts.observer import Observer
from ..contracts.signals import Signal
from ..errors import ParameterError
from .base import Estimate, check_joint_space_robot, joint_torque
from .discretization import check_dt, check_stable_bandwidth

__all__ = ["MomentumState", "MomentumObserverState", "MomentumObserverParams",
           "MomentumObserver", "momentum_observer_step"]


class MomentumState(NamedTuple):
    """p_hat (the integrated momentum) and the latest residual r."""

    p_hat: np.ndarray
    r: np.ndarray


class MomentumObserverState(NamedTuple):
    """Explicit state of :class:`MomentumObserver`: the law's :class:`MomentumState` ``x`` and
    the latest measurement ``q`` [rad], ``v`` [rad/s] (where the estimate is evaluated)."""

    x: MomentumState
    q: np.ndarray
    v: np.ndarray


def momentum_observer_step(state: MomentumState, y, u,
                           params: "MomentumObserverParams") -> MomentumState:
    """One period (pure function): ``y = p = M(q) v`` the generalized momentum of the sample
    [N m s], ``u = tau - beta = tau + C^T v - G`` the known momentum rate held over the period
    [N m], ``params`` a :class:`MomentumObserverParams` (``K_O``, ``dt``)::

        r = K_O (p - p_hat),   p_hat+ = p_hat + dt (u + r)

    returns (p_hat+, r)."""
    r = np.asarray(params.K_O, dtype=float) * (np.asarray(y, dtype=float) - state.p_hat)
    return MomentumState(state.p_hat + params.dt * (np.asarray(u, dtype=float) + r), r)


@dataclass(frozen=True)
class MomentumObserverParams:
    """Parameters of the momentum observer.

    Attributes
    ----------
    K_O : tuple[float, ...]
        gain per joint [1/s], each > 0 (a scalar is expanded to all joints).
    dt : float
        controller period [s], > 0.
    """

    K_O: tuple
    dt: float

    def __post_init__(self) -> None:
        k = np.atleast_1d(numeric_array("K_O", self.K_O, "1/s"))
        if k.ndim != 1 or not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise ParameterError(f"K_O = {self.K_O!r} is not valid: every gain must be a "
                                 "finite number > 0 [1/s] (the residual bandwidth)")
        object.__setattr__(self, "K_O", tuple(k.tolist()))
        object.__setattr__(self, "dt", check_dt(self.dt))
        for ki in k:
            check_stable_bandwidth(float(ki), self.dt, "euler", lambda w: np.array([[-w]]),
                                   "momentum observer", " (residual dynamics, gain K_O)")


class MomentumObserver(Observer):
    """De Luca's generalized momentum observer on a manipulator model.

    ``MomentumObserver(robot, *, K_O, dt)``; the observer contract
    (:class:`hydrobs.contracts.Observer`) with ``y = JointMeasurement(q, v)`` (or a pair
    ``(q, v)``) and ``u = tau``: ``init((q0, v0), d0=None)``, ``step(state, (q, v), tau)``,
    ``estimate(state) -> Estimate`` with ``tau_d_hat = r``, ``d_hat = M(q)^-1 r``,
    ``v_hat = v`` (the velocity it was given) and ``q_hat = q``; class form
    ``reset((q0, v0))``, ``update((q, v), tau)``, ``current``.
    """

    law = "momentum observer"
    estimates = (
        Signal("q_hat", ("n",), "rad", "q", "the measured joint angles"),
        Signal("v_hat", ("n",), "rad/s", "\\dot{q}", "the velocity given in y"),
        Signal("d_hat", ("n",), "rad/s^2", "M^{-1} r", "acceleration-level disturbance"),
        Signal("tau_d_hat", ("n",), "N m", "r", "the residual, estimate of tau_d",
               role="disturbance_estimate"),
    )

    def __init__(self, robot, *, K_O, dt: float) -> None:
        self.n = check_joint_space_robot(robot, self.law)
        self.robot = robot
        self.params = MomentumObserverParams(K_O=K_O, dt=dt)
        if len(self.params.K_O) not in (1, self.n):
            raise ParameterError(f"K_O has {len(self.params.K_O)} entries; give 1 or "
                                 f"{self.n} (one per joint)")
        self._K = np.broadcast_to(np.asarray(self.params.K_O), (self.n,)).copy()
        self.dt = self.params.dt
        self.state = None

    def _measurement(self, y, name: str):
        try:
            q, v = y
        except (TypeError, ValueError):
            raise ParameterError(f"{self.law}: {name} must be a JointMeasurement(q, v) (or a "
                                 f"pair (q, v)) of joint angles and velocities, got "
                                 f"{type(y).__name__}") from None
        return (as_vector(f"{name}.q", q, self.n).copy(),
                as_vector(f"{name}.v", v, self.n).copy())

    def _momentum_terms(self, q, v):
        """M, p = M v and beta = G - C^T v (Pinocchio on the robot's own data)."""
        r = self.robot
        M = r.M(q)
        C = r.C(q, v)
        G = r.G(q)
        return M, M @ v, G - C.T @ v

    def init(self, y0, *, d0=None) -> MomentumObserverState:
        """Start the integral at p(0) = M(q0) v0 (the residual starts at 0, or M(q0) d0):
        ``y0 = (q0, v0)``."""
        q0, v0 = self._measurement(y0, "y0")
        M, p, _ = self._momentum_terms(q0, v0)
        r0 = np.zeros(self.n) if d0 is None else M @ as_vector("d0", d0, self.n)
        # choose p_hat(0) so that the first residual equals r0
        return MomentumObserverState(MomentumState(p - r0 / self._K, r0), q0, v0)

    def step(self, state: MomentumObserverState, y, u=None) -> MomentumObserverState:
        """One period with ``y = (q, v)`` of this sample and the applied torque ``u``."""
        self._check_state(state, MomentumObserverState)
        q, v = self._measurement(y, "y")
        tau = joint_torque(self.law, u, self.n)
        M, p, beta = self._momentum_terms(q, v)
        x = momentum_observer_step(state.x, p, tau - beta, self.params)
        return MomentumObserverState(x, q, v)

    def estimate(self, state: MomentumObserverState) -> Estimate:
        """``Estimate(q, v, M(q)^-1 r, r)`` at the state's sample (a linear solve, no
        inverse)."""
        self._check_state(state, MomentumObserverState)
        r = state.x.r
        d_hat = np.linalg.solve(self.robot.M(state.q), r)
        return Estimate(q_hat=state.q.copy(), v_hat=state.v.copy(), d_hat=d_hat,
                        tau_d_hat=r.copy())

    def reset(self, y0, *, d0=None) -> Estimate:
        """Start the class form at ``y0 = (q0, v0)``; returns :attr:`current`."""
        return super().reset(y0, d0=d0)

    def update(self, y, u=None) -> Estimate:
        """One period with ``y = (q, v)`` and ``u = tau``; the estimate for this sample."""
        return super().update(y, u)
