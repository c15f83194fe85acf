"""Contact-force estimate from an acceleration-level disturbance estimate, thesis eq. 4.12.

From (4.7), ``x4 = M(x1)^-1 (-tau_d + J^T F_c)``: with the other lumped terms neglected
(Remark 2 of chapter 4: the estimate carries them, unavoidably)::

    F_c_hat = J(x1)^-T M(x1) x4_hat                                   (4.12)

i.e. ``F_c_hat`` solves ``J^T F_c_hat = M x4_hat`` (= the torque-level estimate tau_hat).
``J`` is (m, n), m task coordinates, n joints:

* m = n, J nonsingular: the exact solve ``J^T F = tau_hat`` (eq. 4.12 as printed);
* m < n (e.g. a 3-D point on a 6-joint arm): ``J^T F = tau_hat`` is overdetermined; the
  least-squares solution ``F = (J J^T)^-1 J tau_hat = pinv(J^T) tau_hat`` (the force whose joint
  torques are closest to tau_hat; exact when tau_hat is really of the form J^T F);
* m > n, or J rank deficient (a singular pose): the minimum-norm least-squares solution,
  ``pinv(J^T) tau_hat`` via SVD with cut-off ``rcond`` (directions the joints cannot feel are
  reported as 0).

Sign convention: the force acting *on* the robot at the task point, the same as
``Manipulator.forward_dynamics(..., f_ext)`` (applied as ``J^T f_ext``), so for a plant driven by
``f_ext`` and an exact disturbance estimate, ``F_c_hat = f_ext``.

Symbols
-------
=========  ================  ================================================
thesis     code              meaning
=========  ================  ================================================
F_c_hat    return value      estimated contact force (task coordinates) [N]
J          ``J``             task Jacobian (m, n) [m/rad]
M          ``M``             joint-space inertia (n, n) [kg m^2]
x4_hat     ``d_hat``         acceleration-level disturbance estimate [rad/s^2]
=========  ================  ================================================
"""

from __future__ import annotations

import numpy as np

from .._validation import as_matrix, as_vector
from ..errors import ShapeError

__all__ = ["contact_force_from_torque", "contact_force", "estimate_contact_force"]


def contact_force_from_torque(J, tau_hat, rcond: float = 1e-10) -> np.ndarray:
    """Solve ``J^T F = tau_hat`` (exactly if J is square and nonsingular, otherwise in the
    least-squares / minimum-norm sense, see the module docstring)."""
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        raise ShapeError(f"J must be a matrix (m, n), got shape {J.shape}")
    m, n = J.shape
    J = as_matrix("J", J, (m, n))
    tau_hat = as_vector("tau_hat", tau_hat, n)
    if m == n:
        s = np.linalg.svd(J, compute_uv=False)
        if s[-1] > rcond * s[0]:
            return np.linalg.solve(J.T, tau_hat)
    return np.linalg.lstsq(J.T, tau_hat, rcond=rcond)[0]


def contact_force(J, M, d_hat, rcond: float = 1e-10) -> np.ndarray:
    """Eq. 4.12: ``F_c_hat = J^-T M d_hat`` (generalized inverse when J is not square)."""
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        raise ShapeError(f"J must be a matrix (m, n), got shape {J.shape}")
    n = J.shape[1]
    M = as_matrix("M", M, (n, n))
    d_hat = as_vector("d_hat", d_hat, n)
    return contact_force_from_torque(J, M @ d_hat, rcond)


def estimate_contact_force(robot, q, d_hat, rcond: float = 1e-10) -> np.ndarray:
    """Eq. 4.12 on a manipulator: the robot's task Jacobian and inertia at ``q``."""
    return contact_force(robot.task_jacobian(q), robot.M(q), d_hat, rcond)
