"""Proportional-derivative control with cross-coupled contouring compensation, PD-CCC (eq. 5.40).

    tau = K_p (q_ref - q) + K_D d(q_ref - q)/dt + K_p^CC eps_q               (5.40)
    u   = J_a(q)^-T tau

Choices where the thesis is silent (it cites [130] for eps_q):

* ``eps_q`` -- the joint-space image of the contouring error. With ``e = r_d - r`` and
  ``eps = T e`` (5.13), the normal part of the Cartesian error is ``T^-1 [eps_n, 0, 0]^T``
  (= ``eps_n n``); mapped to joint angles by the task Jacobian of eq. 5.1:
  ``eps_q = J(q)^-1 T^-1 [eps_n, 0, 0]^T`` [rad]. A positive gain drives the tip toward the line.
* Units: (5.40) is read as a joint-torque law [N m] (K_p [N m/rad], K_D [N m s/rad], K_p^CC
  [N m/rad]) mapped into cylinder forces by ``J_a^-T`` (5.5). Read as a cylinder-force law the
  sign of ``J_a22 = dc2/dq2 < 0`` (the arm cylinder shortens as the arm opens) would make the
  arm loop unstable, and the gains give joint damping ratios near 0.5-1.2 only as torques.
* PD-CCC uses no plant model (no gravity compensation), as the thesis says ("it does not get
  benefits from the plant information"); hence its steady error under gravity.
* ``d(q_ref - q)/dt`` = ``qdot_ref - v_f`` with ``qdot_ref`` from the generator and ``v_f`` the
  filtered backward difference of q (first order, 500 rad/s [A], as for DCC).

Gains (Table 5-3): K_p = diag(250000, 100000, 25000), K_D = diag(15000, 1500, 150),
K_p^CC = diag(50000, 0, 50000).

Symbols: K_p ``K_p``, K_D ``K_D``, K_p^CC ``K_cc``, eps_q ``eps_q``, q_ref ``q_d``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import ParameterError
from ..estimation.filtered_difference import filtered_difference_step
from ..sim.interfaces import Controller
from .contouring_blf import THESIS_FORCE_LIMITS, PrescribedBound
from .task_frame import TaskFrame


@dataclass(frozen=True)
class PDCCCGains:
    """Gains of (5.40) (Table 5-3), diagonals.

    Attributes
    ----------
    K_p : tuple [N m/rad]
    K_D : tuple [N m s/rad]
    K_cc : tuple [N m/rad]
    """

    K_p: tuple = (250000.0, 100000.0, 25000.0)
    K_D: tuple = (15000.0, 1500.0, 150.0)
    K_cc: tuple = (50000.0, 0.0, 50000.0)

    def __post_init__(self) -> None:
        for name in ("K_p", "K_D", "K_cc"):
            a = as_vector(name, getattr(self, name), 3)
            if np.any(a < 0):
                raise ParameterError(f"{name} = {a.tolist()} must be >= 0")
            object.__setattr__(self, name, tuple(float(v) for v in a))


def contouring_joint_error(eps_n: float, J: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``eps_q = J^-1 T^-1 [eps_n, 0, 0]^T`` [rad] (the definition documented above)."""
    return np.linalg.solve(J, T.T @ np.array([eps_n, 0.0, 0.0]))


def pd_ccc_torque(q_d, q, e_dot, eps_q, gains: PDCCCGains) -> np.ndarray:
    """tau of (5.40) [N m]."""
    return (np.asarray(gains.K_p) * (np.asarray(q_d) - np.asarray(q))
            + np.asarray(gains.K_D) * np.asarray(e_dot) + np.asarray(gains.K_cc) * eps_q)


class PDCCCController(Controller):
    """PD-CCC of (5.40) (see module docstring)."""

    name = "PD-CCC"

    def __init__(self, robot, linkage, reference, theta: float, gains: PDCCCGains | None = None,
                 *, dt: float = 1e-3, velocity_filter: float = 500.0,
                 force_limits=THESIS_FORCE_LIMITS, bound: PrescribedBound | None = None) -> None:
        self.robot = robot
        self.linkage = linkage
        self.reference = reference
        self.frame = TaskFrame(theta)
        self.gains = gains if gains is not None else PDCCCGains()
        self.dt = check_positive("dt", dt, "s")
        self.velocity_filter = check_positive("velocity_filter", velocity_filter, "rad/s")
        self.force_limits = as_vector("force_limits", force_limits, 3)
        self.bound = bound if bound is not None else PrescribedBound()
        self._q_prev = None
        self._v_f = None

    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        q0 = as_vector("y0['q']", y0["q"], 3)
        self._q_prev = q0.copy()
        self._v_f = np.zeros(3)

    def step(self, t, y):
        q = np.asarray(y["q"], dtype=float)
        self._v_f = filtered_difference_step(self._v_f, q, self._q_prev, self.dt,
                                             self.velocity_filter)
        self._q_prev = q.copy()
        ref = self.reference(t)
        T = self.frame.T
        J = self.robot.task_jacobian(q)
        eps = T @ (ref.r - self.robot.task_pose(q))
        eps_dot = T @ (ref.rd - J @ self._v_f)
        eps_q = contouring_joint_error(float(eps[0]), J, T)
        tau = pd_ccc_torque(ref.q, q, ref.qd - self._v_f, eps_q, self.gains)
        u = np.linalg.solve(self.linkage.jacobian(q).T, tau)
        k_n = float(self.bound.value(t))
        return u, {"eps": eps, "eps_dot": eps_dot, "eps_q": eps_q, "tau": tau,
                   "v_hat": self._v_f.copy(), "r_d": ref.r, "p_d": ref.r[:2], "q_d": ref.q, "k_n": k_n,
                   "margin": k_n - abs(eps[0])}

    def params(self):
        return {"name": self.name, "theta": self.frame.theta,
                "gains": {"K_p": list(self.gains.K_p), "K_D": list(self.gains.K_D),
                          "K_cc": list(self.gains.K_cc)},
                "dt": self.dt, "velocity_filter": self.velocity_filter,
                "eps_q": "J^-1 T^-1 [eps_n, 0, 0]", "law": "tau (5.40), u = J_a^-T tau"}
