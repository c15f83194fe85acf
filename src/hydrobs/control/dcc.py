"""Decoupled contouring control without a barrier: DCC and ESO-DCC (eq. 5.41).

Both use the task frame and the decoupled law (5.15) of :mod:`hydrobs.control.task_frame`, the
tangential/orientation PD (5.33), and in the normal channel the plain backstepping law

    u_3n    = alpha_dot_* - eps_n + k_2 z_*                                  (5.41)
    z_*     = alpha_* - eps_n_dot
    alpha_* = -k_1 eps_n

Reading notes (``THESIS_NOTES.md``): the printed ``alpha_* = -k_1 eps_1`` is ``-k_1 eps_n`` and
the printed ``z_* = eps_n_dot - alpha_dot_*`` is ``z_* = alpha_* - eps_n_dot`` as in (5.19) (the
printed form does not even have the units of a velocity error). The ``-eps_n`` term is the
cross term of the quadratic Lyapunov function ``V = eps_n^2/2 + z^2/2`` (weight 1/s^2 in SI),
the counterpart of the barrier term of (5.19). ``alpha_dot_* = -k_1 eps_n_dot``.

* **DCC**: joint velocities from a first-order filtered backward difference of the measured
  angles (bandwidth ``velocity_filter``, default 500 rad/s [A]), no disturbance compensation
  (``tau_f_hat = 0``; gravity and Coriolis of the nominal model are still compensated by u1).
* **ESO-DCC**: velocities and ``tau_f_hat`` from the ESO (5.11-5.12), bandwidth 200 rad/s.

Gains (Table 5-3) identical to the proposed controller: k1 = 120, k2 = 150, k_pt = 5000,
k_dt = 500, k_pphi = 15000, k_dphi = 2000.

Symbols
-------
=========  ============  =====================================
thesis     code          meaning [unit]
=========  ============  =====================================
alpha_*    ``alpha``     virtual control [m/s]
z_*        ``z``         velocity error [m/s]
k_1, k_2   ``k1, k2``    gains [1/s]
=========  ============  =====================================
"""

from __future__ import annotations

from typing import NamedTuple

from .._jit import jitable


class BacksteppingTerms(NamedTuple):
    u3n: float
    alpha: float
    z: float


@jitable
def backstepping_normal_law(eps_n, eps_n_dot, k1, k2, cross_weight=1.0):
    """The normal-channel law (5.41); ``cross_weight`` [1/s^2] is the implicit 1 of ``-eps_n``.
    Returns :class:`BacksteppingTerms` (jitable: the compiled tick of
    :mod:`hydrobs.control.contouring_blf` calls it)."""
    alpha = -k1 * eps_n
    alpha_dot = -k1 * eps_n_dot
    z = alpha - eps_n_dot
    return BacksteppingTerms(alpha_dot - cross_weight * eps_n + k2 * z, alpha, z)


# imported after the law: contouring_blf imports backstepping_normal_law from here
from .contouring_blf import (LAW_BACKSTEPPING, THESIS_FORCE_LIMITS,  # noqa: E402
                             ContouringGains, TaskFrameContouringController)


class _BacksteppingContouring(TaskFrameContouringController):
    _law = LAW_BACKSTEPPING

    def normal_law(self, t, eps_n, eps_n_dot):
        g = self.gains
        r = backstepping_normal_law(eps_n, eps_n_dot, g.k1, g.k2)
        return r.u3n, {"alpha": r.alpha, "z": r.z, "barrier": 0.0, "lambda_n": 0.0}


class DCCController(_BacksteppingContouring):
    """DCC: (5.41) with filtered-difference velocities and no disturbance compensation."""

    name = "DCC"

    def __init__(self, robot, linkage, reference, theta: float, gains: ContouringGains | None = None,
                 *, dt: float = 1e-3, velocity_filter: float = 500.0,
                 force_limits=THESIS_FORCE_LIMITS, bound=None) -> None:
        super().__init__(robot, linkage, reference, theta, gains, dt=dt, velocity="difference",
                         compensate=False, velocity_filter=velocity_filter,
                         force_limits=force_limits, bound=bound)


class ESODCCController(_BacksteppingContouring):
    """ESO-DCC: (5.41) with the ESO's velocities and lumped-disturbance compensation."""

    name = "ESO-DCC"

    def __init__(self, robot, linkage, reference, theta: float, gains: ContouringGains | None = None,
                 *, dt: float = 1e-3, omega_e: float = 200.0, force_limits=THESIS_FORCE_LIMITS,
                 bound=None) -> None:
        super().__init__(robot, linkage, reference, theta, gains, dt=dt, velocity="eso",
                         compensate=True, omega_e=omega_e, force_limits=force_limits, bound=bound)
