"""Task coordinate frame of the contouring problem and the decoupled control law (eqs. 5.13-5.16).

The Cartesian tracking error of the bucket tip ``e = r_d - r`` (``r = [x, y, phi]`` of eq. 5.1)
is rotated into the frame of the target surface,

    eps = T e                                                        (5.13)

        [ -sin(theta)  cos(theta)  0 ]
    T = [  cos(theta)  sin(theta)  0 ]                                (5.14)
        [      0           0       1 ]

so that ``eps = [eps_n, eps_t, eps_phi]`` holds the normal (contouring) error, the tangential
error and the orientation error. ``T`` is symmetric and orthogonal (``T^-1 = T^T = T``); its
first row is the unit normal ``n = (-sin theta, cos theta)`` of the line (5.36) and its second
row the unit tangent ``t = (cos theta, sin theta)``.

The decoupled law (5.15) maps a virtual task-frame acceleration ``u3`` into cylinder forces,

    u  = J_a(q)^-T (u1 + u2)
    u1 = C(q, v_hat) v_hat + G(q) + tau_f_hat
    u2 = -M_x(q) Jdot(q, v_hat) v_hat - M_x(q) T^-1 u3 + M_x(q) rdd_d ,   M_x = M J^-1

and with the dynamics (5.9) ``M qdd + C v + G + tau_f = J_a^T u`` the closed loop is

    eps_ddot = u3 + d                                                 (5.16)

where ``d`` collects the velocity and disturbance estimation errors (zero with a perfect
model and perfect estimates). Note ``eps_ddot = T (rdd_d - rdd)`` because ``T`` is constant.

The law (5.15) is :func:`decoupled_input_law` (jitable, arrays of floats); the checked
:func:`decoupled_input` and the compiled chapter-5 controller ticks call it.

Symbols
-------
=============  =================  ==============================================
thesis         code               meaning [unit]
=============  =================  ==============================================
theta          ``theta``          slope angle of the target surface [rad]
T              ``T``              task transform (5.14)
e, eps         ``e``, ``eps``     Cartesian / task-frame error [m, m, rad]
M, C, G        robot model        nominal rigid-body terms
J, Jdot v      ``J``, ``Jdot_v``  task Jacobian of eq. 5.1 and its drift term
J_a            ``J_a``            linkage Jacobian dc/dq (5.6) [m/rad]
tau_f_hat      ``tau_f_hat``      estimated lumped disturbance of (5.9) [N m]
u3             ``u3``             virtual task-frame acceleration [m/s^2, m/s^2, rad/s^2]
u              ``u``              cylinder forces [N]
=============  =================  ==============================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._jit import jitable
from .._validation import as_matrix, as_vector, check_finite_scalar
from ._kernels import matvec, solve_square


def task_transform(theta: float) -> np.ndarray:
    """The transform ``T`` of eq. 5.14 for a target surface of slope ``theta`` [rad]."""
    th = check_finite_scalar("theta", theta)
    s, c = math.sin(th), math.cos(th)
    return np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class TaskFrame:
    """The task coordinate frame of a straight target surface (eqs. 5.13-5.14).

    Attributes
    ----------
    theta : float
        Slope angle of the target surface [rad], counter-clockwise from the x axis.
    """

    theta: float
    T: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "T", task_transform(self.theta))

    @property
    def normal(self) -> np.ndarray:
        """Unit normal of the surface in the plane, the first row of ``T`` (2,)."""
        return self.T[0, :2].copy()

    @property
    def tangent(self) -> np.ndarray:
        """Unit tangent of the surface in the plane, the second row of ``T`` (2,)."""
        return self.T[1, :2].copy()

    def errors(self, r_d, r) -> np.ndarray:
        """``eps = T (r_d - r)`` (eq. 5.13): [eps_n [m], eps_t [m], eps_phi [rad]]."""
        return self.T @ (as_vector("r_d", r_d, 3) - as_vector("r", r, 3))

    def to_cartesian(self, eps) -> np.ndarray:
        """Inverse of :meth:`errors`: the Cartesian error ``e = T^-1 eps``."""
        return self.T.T @ as_vector("eps", eps, 3)


def decoupled_input(M, nle_hat, tau_f_hat, J, Jdot_v_hat, T, u3, rdd_d, J_a) -> np.ndarray:
    """Cylinder forces of the decoupled law (eq. 5.15).

    Parameters
    ----------
    M : (3, 3) inertia matrix M(q) [kg m^2].
    nle_hat : (3,) ``C(q, v_hat) v_hat + G(q)`` [N m].
    tau_f_hat : (3,) estimated lumped disturbance (zeros for no compensation) [N m].
    J : (3, 3) task Jacobian of eq. 5.1 at q.
    Jdot_v_hat : (3,) ``Jdot(q, v_hat) v_hat``.
    T : (3, 3) the transform of eq. 5.14.
    u3 : (3,) virtual control [eps_n, eps_t, eps_phi accelerations].
    rdd_d : (3,) reference task acceleration.
    J_a : (3, 3) linkage Jacobian dc/dq [m/rad].

    Returns
    -------
    (3,) cylinder forces u [N] (before saturation).
    """
    f = np.ascontiguousarray
    return decoupled_input_law(f(M, dtype=float), f(nle_hat, dtype=float),
                               f(tau_f_hat, dtype=float), f(J, dtype=float),
                               f(Jdot_v_hat, dtype=float), f(T, dtype=float),
                               f(u3, dtype=float), f(rdd_d, dtype=float), f(J_a, dtype=float))


@jitable
def decoupled_input_law(M, nle_hat, tau_f_hat, J, Jdot_v_hat, T, u3, rdd_d, J_a):
    """Eq. 5.15 on float arrays (see :func:`decoupled_input`): u = J_a^-T (u1 + u2) with
    u1 = nle_hat + tau_f_hat and u2 = M J^-1 (rdd_d - Jdot_v_hat - T^T u3) (T^-1 = T^T)."""
    n = u3.shape[0]
    Tt_u3 = matvec(T.T, u3)
    a_task = np.empty(n)
    for i in range(n):
        a_task[i] = rdd_d[i] - Jdot_v_hat[i] - Tt_u3[i]
    u2 = matvec(M, solve_square(J, a_task))
    w = np.empty(n)
    for i in range(n):
        w[i] = (nle_hat[i] + tau_f_hat[i]) + u2[i]
    return solve_square(J_a.T, w)


def check_decoupled_args(M, J, J_a) -> None:
    """Shape/finiteness checks of the matrices of :func:`decoupled_input` (public entry)."""
    as_matrix("M", M, (3, 3))
    as_matrix("J", J, (3, 3))
    as_matrix("J_a", J_a, (3, 3))
