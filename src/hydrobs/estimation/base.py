"""Shared parts of the joint-space observers: the :class:`Estimate` they return and the
:class:`JointObserver` base class that binds a pure law to a robot model.

Model (thesis eq. 2.1-2.2)::

    M(q) q'' + C(q, q') q' + G(q) = u + tau_d
    x1' = x2,   x2' = f1(x1) u + f2(x1, x2) + d,   d = M(x1)^-1 tau_d
    f1 = M^-1,  f2 = -M^-1 (C x2 + G)

The known acceleration ``a_known = f1(x1) u + f2(x1, x2_hat)`` is evaluated by the articulated-body
algorithm: ``a_known = robot.forward_dynamics(q, v_hat, u)`` (ABA; never a matrix inverse), at the
measured ``q`` and the observer's own velocity estimate, at the start of the period, and held over
it (see :mod:`hydrobs.estimation.discretization`).

The contract (:class:`hydrobs.contracts.Observer`): the measurement ``y`` is the joint angle
vector ``q`` (n,), the known input ``u`` the applied joint torque ``tau`` (n,) of the period::

    state = obs.init(q0, v0=None, d0=None)     # JointObserverState(x, q)
    state = obs.step(state, q, tau)            # a new state; the argument is not mutated
    est = obs.estimate(state)                  # Estimate(q_hat, v_hat, d_hat, tau_d_hat)

and the class form ``obs.reset(q0, v0=..., d0=...)``, ``obs.update(q, tau)``, ``obs.current``.
The state is the law's own record ``x`` (:class:`~hydrobs.estimation.eso.ESOState`, ...,
advanced by the law's pure ``*_step(x, y, u, params)`` with ``u = a_known``) and the latest
measured ``q``, at which ``tau_d_hat = M(q) d_hat`` is evaluated.

Timing convention of ``update``: at sample ``t_k`` the controller reads the current estimate
(:attr:`JointObserver.current`, the prediction for ``t_k`` made from data up to ``t_{k-1}``),
computes and applies ``u_k``, then calls ``update(q_k, u_k)``, which advances the explicit state
over ``[t_k, t_{k+1})`` and returns the :class:`Estimate` for ``t_{k+1}``. With explicit Euler
the estimate at ``t_k`` does not depend on ``q_k`` anyway, so nothing is lost.

Why a specialisation and not a merge: the joint-space observers (ESO, ESMO, SMO, high-gain,
Kalman, EKF) share the measurement, the input, the initial values, the estimate record and the
ABA known acceleration; :class:`JointObserver` writes those once, and a law adds only its own
``_law_init`` / ``_law_step`` / ``_parts``. Observers with another measurement (momentum
observer, Levant, matched, force channel) derive from :class:`~hydrobs.contracts.Observer`
directly.

Symbols
-------
=========  ===================  =================================================
symbol     name                 meaning
=========  ===================  =================================================
x1, q      ``q``                measured joint angles [rad]
x1_hat     ``q_hat``            estimated joint angles [rad]
x2_hat     ``v_hat``            estimated joint velocities [rad/s]
d_hat      ``d_hat``            acceleration-level lumped disturbance [rad/s^2]
tau_d_hat  ``tau_d_hat``        torque-level estimate M(q) d_hat [N m]
u          ``tau``              applied joint torque of the period [N m]
=========  ===================  =================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._validation import as_vector
from ..contracts.observer import Observer
from ..contracts.signals import Signal
from ..errors import ModelError, ParameterError

__all__ = ["Estimate", "JointObserver", "JointObserverState", "JointMeasurement",
           "JOINT_ESTIMATES"]


@dataclass(frozen=True)
class Estimate:
    """What a joint-space observer returns.

    Attributes
    ----------
    q_hat : ndarray (n,)
        estimated joint angles [rad]
    v_hat : ndarray (n,)
        estimated joint velocities [rad/s]
    d_hat : ndarray (n,)
        estimated acceleration-level lumped disturbance d = M^-1 tau_d [rad/s^2]
    tau_d_hat : ndarray (n,)
        torque-level estimate M(q) d_hat [N m], at the latest measured q
    """

    q_hat: np.ndarray
    v_hat: np.ndarray
    d_hat: np.ndarray
    tau_d_hat: np.ndarray


#: the declared fields of :class:`Estimate` (symbols of eq. 2.4; a law may override them)
JOINT_ESTIMATES = (
    Signal("q_hat", ("n",), "rad", "\\hat{x}_1", "estimated joint angles"),
    Signal("v_hat", ("n",), "rad/s", "\\hat{x}_2", "estimated joint velocities",
           role="joint_velocity_estimate"),
    Signal("d_hat", ("n",), "rad/s^2", "\\hat{x}_3",
           "acceleration-level lumped disturbance M^-1 tau_d"),
    Signal("tau_d_hat", ("n",), "N m", "\\hat{\\tau}_d",
           "torque-level disturbance M(q) d_hat", role="disturbance_estimate"),
)


class JointObserverState(NamedTuple):
    """Explicit state of a joint-space observer.

    Attributes
    ----------
    x : NamedTuple
        the law's state (:class:`~hydrobs.estimation.eso.ESOState`, ...), advanced by its pure
        ``*_step``
    q : ndarray (n,)
        the latest measured joint angles [rad] (``q0`` after ``init``)
    """

    x: Any
    q: np.ndarray


class JointMeasurement(NamedTuple):
    """The measurement ``y`` of an observer that needs angles and velocities (the momentum
    observer): ``q`` (n,) [rad] and ``v`` (n,) [rad/s] (measured, or estimated)."""

    q: np.ndarray
    v: np.ndarray


def check_joint_space_robot(robot, law: str) -> int:
    """The joint-space observers need x1' = x2, i.e. nq == nv (revolute/prismatic joints)."""
    for attr in ("nq", "nv", "forward_dynamics", "M"):
        if not hasattr(robot, attr):
            raise ModelError(f"{law}: robot must be a hydrobs Manipulator (from "
                             f"hydrobs.load_robot), got {type(robot).__name__} without .{attr}")
    if robot.nq != robot.nv:
        raise ModelError(f"{law}: robot {getattr(robot, 'name', '?')!r} has nq = {robot.nq} != "
                         f"nv = {robot.nv} (continuous or free-flyer joints); the joint-space "
                         "observers need q' = v, so use a model with revolute/prismatic joints "
                         "only")
    return int(robot.nv)


def joint_torque(law: str, tau, n: int) -> np.ndarray:
    """The known input ``u`` of a joint-space observer: the applied torque (n,) [N m]."""
    if tau is None:
        raise ParameterError(f"{law}: step(state, q, tau) needs the applied joint torque tau "
                             f"({n},) [N m] as u; pass update(q, tau)")
    return as_vector("tau", tau, n)


class JointObserver(Observer):
    """Joint-space specialisation of :class:`~hydrobs.contracts.Observer`: holds the robot
    model and the period; ``y = q`` (n,), ``u = tau`` (n,), state
    :class:`JointObserverState`, estimate :class:`Estimate`.

    ``JointObserver(robot, *, dt)``. A subclass sets :attr:`law` and implements
    ``_law_init(q0, v0, d0) -> x``, ``_law_step(x, q, tau) -> x`` (a new law state; pure) and
    ``_parts(x) -> (q_hat, v_hat, d_hat)``.
    """

    law = "observer"
    estimates = JOINT_ESTIMATES

    def __init__(self, robot, *, dt: float) -> None:
        self.robot = robot
        self.n = check_joint_space_robot(robot, self.law)
        self.dt = float(dt)
        self.state = None

    # -- to be provided by subclasses --------------------------------------------------------
    def _law_init(self, q0, v0, d0):  # pragma: no cover - abstract
        raise NotImplementedError

    def _law_step(self, x, q, tau):  # pragma: no cover - abstract
        raise NotImplementedError

    def _parts(self, x):  # pragma: no cover - abstract
        """(q_hat, v_hat, d_hat) of the law state ``x``."""
        raise NotImplementedError

    # -- the contract ------------------------------------------------------------------------
    def init(self, y0, *, v0=None, d0=None) -> JointObserverState:
        """The state at the first sample: x1_hat = q0 (``y0``), x2_hat = v0 (default 0),
        d_hat = d0 (default 0)."""
        q0 = as_vector("q0", y0, self.n).copy()
        v0 = np.zeros(self.n) if v0 is None else as_vector("v0", v0, self.n).copy()
        d0 = np.zeros(self.n) if d0 is None else as_vector("d0", d0, self.n).copy()
        return JointObserverState(self._law_init(q0, v0, d0), q0.copy())

    def step(self, state: JointObserverState, y, u=None) -> JointObserverState:
        """One period with the measured angles ``y = q`` and the applied torque ``u = tau`` of
        this period; a new state (the prediction for the next sample time)."""
        self._check_state(state, JointObserverState)
        q = as_vector("q", y, self.n).copy()
        tau = joint_torque(self.law, u, self.n)
        return JointObserverState(self._law_step(state.x, q, tau), q)

    def estimate(self, state: JointObserverState) -> Estimate:
        """The :class:`Estimate` of ``state``; ``tau_d_hat = M(q) d_hat`` at its measured q."""
        self._check_state(state, JointObserverState)
        q_hat, v_hat, d_hat = self._parts(state.x)
        tau_d_hat = self.robot.M(state.q) @ d_hat
        return Estimate(q_hat=np.array(q_hat, dtype=float), v_hat=np.array(v_hat, dtype=float),
                        d_hat=np.array(d_hat, dtype=float), tau_d_hat=tau_d_hat)

    def reset(self, y0, *, v0=None, d0=None) -> Estimate:
        """Start the class form at ``q0 = y0`` (``v0``, ``d0`` default 0); returns
        :attr:`current`."""
        return super().reset(y0, v0=v0, d0=d0)

    def update(self, y, u=None) -> Estimate:
        """Advance one period with the measured ``q = y`` and the applied torque ``tau = u``;
        returns the estimate for the next sample time."""
        return super().update(y, u)

    def known_acceleration(self, q, v_hat, tau) -> np.ndarray:
        """f1(q) tau + f2(q, v_hat) = M^-1 (tau - C v_hat - G) by ABA."""
        return self.robot.forward_dynamics(q, v_hat, tau)
