"""Kalman-filter baselines for the joint observers: the estimator a user would pick instead of an
ESO when the sensor noise is known.

Model (per joint, the same split as the ESO's, :mod:`hydrobs.estimation.base`): the measured
angle q, its rate v and an acceleration-level disturbance d driven by white noise (a random
walk), under the known acceleration ``a = M^-1 (u - C v - G)`` held over the period::

    q' = v,   v' = a + d,   d' = w,   E[w(t) w(s)] = q_d delta(t - s)
    y_k = q_k + n_k,                   E[n_k^2] = r = sigma^2 + step^2 / 12

Discretized exactly over one period ``dt`` (inputs held)::

    x_{k+1} = F x_k + B a_k + w_k,   F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],
    B = [dt^2/2, dt, 0],   Q = q_d [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2],
                                    [dt^3/6, dt^2/2, dt]]

Tuning from the sensors (:meth:`KalmanParams.from_sensor`): ``sigma`` the sensor's noise
standard deviation [rad], ``step`` its quantization step [rad] (quantization as uniform noise of
variance step^2/12), ``q_d`` [rad^2/s^5] the rate at which the disturbance may wander: the one
tuning knob, larger follows faster steps and passes more noise.

Three forms, one recursion (:func:`kalman_step` ``(state, y, u, params)``: update with y_k,
then predict to k+1 with ``u = a_known``, the same timing as the ESO's ``update``):

* :class:`KalmanObserver` with ``steady=True``: the steady-state gain of the discrete
  algebraic Riccati equation (:func:`steady_state_gain`, SciPy's ``solve_discrete_are``),
  identical on every joint (the linear model is decoupled);
* ``steady=False``: the time-varying filter from ``P0``;
* :class:`ExtendedKalmanObserver`: the EKF on the manipulator model, ``v' = ABA(q, v, u) + d``,
  linearised with Pinocchio's ABA derivatives (``computeABADerivatives``) at every period. Its
  mean is propagated with the same exact triple-integrator map and the covariance with
  ``Phi = expm(A dt)``, so on a plant whose forward dynamics do not depend on q and v it is the
  time-varying Kalman filter above, step for step.

Symbols: ``x_hat`` (n, 3) rows [q_hat, v_hat, d_hat] per joint; ``P`` (n, 3, 3) per joint
(KF) or (3n, 3n) (EKF); ``K`` (3,) the gain.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._validation import check_flag, check_nonnegative, check_positive, numeric_array
from ..errors import ParameterError
from .base import JointObserver
from .discretization import check_dt

__all__ = ["KalmanParams", "KalmanState", "KalmanObserver", "ExtendedKalmanObserver",
           "triple_integrator", "random_walk_covariance", "kalman_step", "steady_state_gain"]


def triple_integrator(dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F, B, H)`` of the per-joint model over one period (module docstring)."""
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([0.5 * dt * dt, dt, 0.0])
    H = np.array([[1.0, 0.0, 0.0]])
    return F, B, H


def random_walk_covariance(dt: float, q_d: float) -> np.ndarray:
    """Process covariance Q (3, 3) of a random-walk disturbance of intensity ``q_d``
    [rad^2/s^5] over one period, exact for the triple integrator."""
    d2, d3 = dt * dt, dt ** 3
    return q_d * np.array([[d2 * d3 / 20.0, d2 * d2 / 8.0, d3 / 6.0],
                           [d2 * d2 / 8.0, d3 / 3.0, d2 / 2.0],
                           [d3 / 6.0, d2 / 2.0, dt]])


def steady_state_gain(F, H, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)``: the steady-state Kalman gain and prior covariance, from the discrete
    algebraic Riccati equation ``P = F P F^T - F P H^T (H P H^T + R)^-1 H P F^T + Q``
    (``scipy.linalg.solve_discrete_are`` on the dual system); ``K = P H^T (H P H^T + R)^-1``."""
    from scipy.linalg import solve_discrete_are
    F, H = np.atleast_2d(F), np.atleast_2d(H)
    R = np.atleast_2d(R)
    P = solve_discrete_are(F.T, H.T, Q, R)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    return K, P


class KalmanState(NamedTuple):
    """The prior estimate for the present sample: ``x_hat`` (n, 3) and, for the time-varying
    filter, its covariance ``P`` (n, 3, 3) (None for the steady-state filter)."""

    x_hat: np.ndarray
    P: np.ndarray | None


def kalman_step(state: KalmanState, y, u, params: "KalmanParams") -> KalmanState:
    """One period (pure function), per joint: update the prior with the measured angles ``y``
    (n,), then predict with the held known acceleration ``u = a_known`` (n,) [rad/s^2];
    ``params`` a :class:`KalmanParams` (its :attr:`~KalmanParams.matrices` and, with
    ``steady=True``, its steady-state gain :attr:`~KalmanParams.K`)::

        K_k = P H^T (H P H^T + R)^-1        (or the steady-state K)
        x   = x^- + K_k (y - H x^-),        P = (I - K_k H) P^- (I - K_k H)^T + K_k R K_k^T
        x^-_{k+1} = F x + B a,              P^-_{k+1} = F P F^T + Q

    (the Joseph form keeps P symmetric positive semi-definite). Returns the prior for the next
    sample."""
    F, B, H, Q, R = params.matrices()
    K = params.K if params.steady else None
    x = np.asarray(state.x_hat, dtype=float)
    y = np.asarray(y, dtype=float)
    a = np.asarray(u, dtype=float)
    h = H[0]
    innov = y - x @ h                                           # (n,)
    if K is None:
        P = state.P
        S = np.einsum("i,nij,j->n", h, P, h) + float(np.squeeze(R))
        Kn = np.einsum("nij,j->ni", P, h) / S[:, None]          # (n, 3)
        x_post = x + Kn * innov[:, None]
        IKH = np.eye(3)[None] - Kn[:, :, None] * h[None, None, :]
        P_post = (IKH @ P @ np.swapaxes(IKH, 1, 2)
                  + float(np.squeeze(R)) * Kn[:, :, None] * Kn[:, None, :])
        P_next = F[None] @ P_post @ F.T[None] + Q[None]
    else:
        x_post = x + np.asarray(K, dtype=float).reshape(1, 3) * innov[:, None]
        P_next = None
    x_next = x_post @ F.T + a[:, None] * B[None, :]
    return KalmanState(x_next, P_next)


@dataclass(frozen=True)
class KalmanParams:
    """Settings of the Kalman baselines (module docstring).

    Attributes
    ----------
    dt : float
        Period [s].
    noise_std : float
        Standard deviation of the angle measurement noise [rad], >= 0.
    q_d : float
        Intensity of the disturbance random walk [rad^2/s^5], > 0.
    quant_step : float
        Quantization step of the angle sensor [rad], >= 0 (adds step^2/12 to the noise
        variance).
    steady : bool
        True: the steady-state gain :attr:`K` (DARE); False: the time-varying filter
        (the state carries the covariance P).
    """

    dt: float
    noise_std: float
    q_d: float
    quant_step: float = 0.0
    steady: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "dt", check_dt(self.dt))
        object.__setattr__(self, "noise_std", check_nonnegative("noise_std", self.noise_std,
                                                                "rad"))
        object.__setattr__(self, "q_d", check_positive("q_d", self.q_d, "rad^2/s^5",
                                                       "it sets how fast d_hat may change"))
        object.__setattr__(self, "quant_step", check_nonnegative("quant_step",
                                                                 self.quant_step, "rad"))
        object.__setattr__(self, "steady", check_flag("steady", self.steady))
        if self.R <= 0.0:
            raise ParameterError("noise_std = 0 and quant_step = 0 give a noiseless sensor "
                                 "(R = 0): a Kalman filter needs R > 0; give the sensor's "
                                 "noise_std or quant_step")

    @property
    def R(self) -> float:
        """Measurement noise variance [rad^2]: sigma^2 + step^2 / 12."""
        return self.noise_std ** 2 + self.quant_step ** 2 / 12.0

    @classmethod
    def from_sensor(cls, sensor, dt: float, q_d: float, steady: bool = True) -> "KalmanParams":
        """From a :class:`hydrobs.sim.Sensor` of the joint angles (its noise and step)."""
        return cls(dt=dt, noise_std=sensor.noise_std, q_d=q_d, quant_step=sensor.step,
                   steady=steady)

    def matrices(self):
        """``(F, B, H, Q, R)`` of one joint (computed once, then read-only)."""
        return self._cache["matrices"]

    @property
    def K(self) -> np.ndarray:
        """Steady-state Kalman gain (3,) of one joint (:func:`steady_state_gain`)."""
        return self._cache["K"]

    @property
    def P_ss(self) -> np.ndarray:
        """Steady-state prior covariance (3, 3) of one joint."""
        return self._cache["P_ss"]

    @functools.cached_property
    def _cache(self) -> dict:
        F, B, H = triple_integrator(self.dt)
        mats = (F, B, H, random_walk_covariance(self.dt, self.q_d), np.array([[self.R]]))
        K, P_ss = steady_state_gain(mats[0], mats[2], mats[3], mats[4])
        out = {"matrices": mats, "K": K[:, 0], "P_ss": P_ss}
        for a in (*mats, out["K"], P_ss):
            a.flags.writeable = False
        return out


class KalmanObserver(JointObserver):
    """Kalman filter on the decoupled per-joint model with a random-walk disturbance, the
    known acceleration from the nominal model (ABA), as the ESO uses it.

    ``KalmanObserver(robot, *, dt, noise_std, q_d, quant_step=0.0, steady=True, P0=None)``;
    the observer contract of :mod:`hydrobs.estimation.base` (``init(q0, v0=None, d0=None)``,
    ``step(state, q, tau)``, ``estimate``; class form ``reset`` / ``update(q, tau)`` /
    ``current``); each step calls :func:`kalman_step` with ``u = a_known`` (ABA).
    ``steady``: the steady-state gain (:attr:`K`, :attr:`P_ss`); else the time-varying filter
    from ``P0`` (3, 3) per joint (default: the steady-state prior covariance times 100).
    """

    law = "Kalman"

    def __init__(self, robot, *, dt: float, noise_std: float, q_d: float,
                 quant_step: float = 0.0, steady: bool = True, P0=None) -> None:
        self.params = KalmanParams(dt=dt, noise_std=noise_std, q_d=q_d, quant_step=quant_step,
                                   steady=steady)
        super().__init__(robot, dt=self.params.dt)
        self.F, self.B, self.H, self.Q, self.R = self.params.matrices()
        self.K, self.P_ss = self.params.K, self.params.P_ss
        self.steady = self.params.steady
        self.P0 = 100.0 * self.P_ss if P0 is None else numeric_array("P0", P0)
        if self.P0.shape != (3, 3):
            raise ParameterError(f"P0 must have shape (3, 3), got {self.P0.shape}; give the "
                                 "prior covariance of one joint's [q, v, d]")

    def _law_init(self, q0, v0, d0) -> KalmanState:
        P = None if self.steady else np.repeat(self.P0[None], self.n, axis=0)
        return KalmanState(np.stack([q0, v0, d0], axis=1), P)

    def _law_step(self, x: KalmanState, q, tau) -> KalmanState:
        a = self.known_acceleration(q, x.x_hat[:, 1], tau)
        return kalman_step(x, q, a, self.params)

    def _parts(self, x: KalmanState):
        z = x.x_hat
        return z[:, 0], z[:, 1], z[:, 2]


class ExtendedKalmanObserver(JointObserver):
    """EKF on the manipulator model (module docstring): state [q, v, d] (3n), ``v' = ABA(q, v,
    u) + d``, Jacobian from ``pinocchio.computeABADerivatives``, covariance propagated with
    ``expm(A dt)`` and the per-joint random-walk Q; measurement q.

    ``ExtendedKalmanObserver(robot, *, dt, noise_std, q_d, quant_step=0.0, P0=None)``
    (``P0`` (3, 3) per joint, default 100 times the linear filter's steady-state prior); the
    observer contract of :mod:`hydrobs.estimation.base`. Its pure form is :meth:`step` (it
    needs the model's ABA derivatives, so there is no free ``*_step`` function).
    """

    law = "EKF"

    def __init__(self, robot, *, dt: float, noise_std: float, q_d: float,
                 quant_step: float = 0.0, P0=None) -> None:
        import pinocchio as pin
        self._pin = pin
        self.params = KalmanParams(dt=dt, noise_std=noise_std, q_d=q_d, quant_step=quant_step,
                                   steady=False)
        super().__init__(robot, dt=self.params.dt)          # checks nq == nv
        n, dt = self.n, self.params.dt
        F1, B1, H1, Q1, R1 = self.params.matrices()
        P_ss = self.params.P_ss
        P0 = 100.0 * P_ss if P0 is None else numeric_array("P0", P0)
        if P0.shape != (3, 3):
            raise ParameterError(f"P0 must have shape (3, 3), got {P0.shape}; give the prior "
                                 "covariance of one joint's [q, v, d]")
        # joint-major blocks ([q_i, v_i, d_i] for each joint) -> the (3n) layout [q, v, d]
        self._perm = np.array([3 * i + k for k in range(3) for i in range(n)])
        self.P0 = self._blocks(P0)
        self.Q = self._blocks(Q1)
        self.R = R1[0, 0] * np.eye(n)
        self.H = np.hstack([np.eye(n), np.zeros((n, 2 * n))])
        self._data = robot.model.createData()      # scratch of the ABA derivatives, no state
        self._dt = dt

    def _blocks(self, M3: np.ndarray) -> np.ndarray:
        n = self.n
        big = np.kron(np.eye(n), M3)                    # joint-major
        return big[np.ix_(self._perm, self._perm)]

    def _law_init(self, q0, v0, d0) -> KalmanState:
        return KalmanState(np.concatenate([q0, v0, d0]), self.P0.copy())

    def _law_step(self, x: KalmanState, q, tau) -> KalmanState:
        from scipy.linalg import expm
        pin, n, dt = self._pin, self.n, self._dt
        z, P = x.x_hat, x.P
        # update with the measured q
        S = self.H @ P @ self.H.T + self.R
        K = np.linalg.solve(S, self.H @ P).T                 # P H^T S^-1 (S symmetric)
        z = z + K @ (q - z[:n])
        IKH = np.eye(3 * n) - K @ self.H
        P = IKH @ P @ IKH.T + K @ self.R @ K.T
        qh, vh, dh = z[:n], z[n:2 * n], z[2 * n:]
        # predict: mean by the triple-integrator map, covariance by expm(A dt)
        pin.computeABADerivatives(self.robot.model, self._data, qh, vh, np.asarray(tau, float))
        a = np.array(self._data.ddq, dtype=float)
        A = np.zeros((3 * n, 3 * n))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = self._data.ddq_dq
        A[n:2 * n, n:2 * n] = self._data.ddq_dv
        A[n:2 * n, 2 * n:] = np.eye(n)
        Phi = expm(A * dt)
        acc = a + dh
        z_next = np.concatenate([qh + dt * vh + 0.5 * dt * dt * acc, vh + dt * acc, dh])
        return KalmanState(z_next, Phi @ P @ Phi.T + self.Q)

    def _parts(self, x: KalmanState):
        z, n = x.x_hat, self.n
        return z[:n], z[n:2 * n], z[2 * n:]
