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

Timing convention of ``update``: at sample ``t_k`` the controller reads the current estimate
(:attr:`JointObserver.estimate`, the prediction for ``t_k`` made from data up to ``t_{k-1}``),
computes and applies ``u_k``, then calls ``update(q_k, u_k)``, which advances the explicit state
over ``[t_k, t_{k+1})`` and returns the :class:`Estimate` for ``t_{k+1}``. With explicit Euler
the estimate at ``t_k`` does not depend on ``q_k`` anyway, so nothing is lost.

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

import numpy as np

from .._validation import as_vector
from ..errors import ModelError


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


class JointObserver:
    """Base class: holds the robot model, the period and the explicit state; subclasses set
    :attr:`law` and implement ``_reset_state``, ``_advance`` and ``_d_hat`` / ``_v_hat``."""

    law = "observer"

    def __init__(self, robot, dt: float) -> None:
        self.robot = robot
        self.n = check_joint_space_robot(robot, self.law)
        self.dt = float(dt)
        self.state = None
        self._q_last = None

    # -- to be provided by subclasses --------------------------------------------------------
    def _reset_state(self, q0, v0, d0):  # pragma: no cover - abstract
        raise NotImplementedError

    def _advance(self, q, tau):  # pragma: no cover - abstract
        raise NotImplementedError

    def _parts(self):  # pragma: no cover - abstract
        """(q_hat, v_hat, d_hat) of the current state."""
        raise NotImplementedError

    # -- public interface --------------------------------------------------------------------
    def reset(self, q0, v0=None, d0=None) -> Estimate:
        """Initialise the state: x1_hat = q0, x2_hat = v0 (default 0), d_hat = d0 (default 0)."""
        q0 = as_vector("q0", q0, self.n)
        v0 = np.zeros(self.n) if v0 is None else as_vector("v0", v0, self.n)
        d0 = np.zeros(self.n) if d0 is None else as_vector("d0", d0, self.n)
        self._q_last = q0.copy()
        self._reset_state(q0, v0, d0)
        return self.estimate

    def update(self, q, tau) -> Estimate:
        """Advance the explicit state by one period with the measured ``q`` and the applied
        torque ``tau`` of this period; return the estimate for the next sample time."""
        if self.state is None:
            raise RuntimeError(f"{self.law}: call reset(q0) before update()")
        q = as_vector("q", q, self.n)
        tau = as_vector("tau", tau, self.n)
        self._advance(q, tau)
        self._q_last = q
        return self.estimate

    @property
    def estimate(self) -> Estimate:
        """The current estimate (for the present sample time)."""
        if self.state is None:
            raise RuntimeError(f"{self.law}: call reset(q0) first")
        q_hat, v_hat, d_hat = self._parts()
        tau_d_hat = self.robot.M(self._q_last) @ d_hat
        return Estimate(q_hat=np.array(q_hat, dtype=float), v_hat=np.array(v_hat, dtype=float),
                        d_hat=np.array(d_hat, dtype=float), tau_d_hat=tau_d_hat)

    def known_acceleration(self, q, v_hat, tau) -> np.ndarray:
        """f1(q) tau + f2(q, v_hat) = M^-1 (tau - C v_hat - G) by ABA."""
        return self.robot.forward_dynamics(q, v_hat, tau)
