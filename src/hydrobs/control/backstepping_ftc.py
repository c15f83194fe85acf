"""Active fault-tolerant backstepping control of a hydraulic manipulator (thesis eqs. 3.33-3.39),
with the two comparison controllers of section 3.5.2 as configurations of the same law.

State of the model (3.10): ``x_1 = q``, ``x_2 = q_dot``, ``x_3 = A_1 P_1 - A_2 P_2`` (cylinder forces).

Step 1 (3.34)-(3.35)
    z_1 = x_1 - x_d,                  alpha_1 = x_d_dot - k_1 z_1
Step 2 (3.36)-(3.37), read as THESIS_NOTES says ("- x4_hat", not "- d/dt x4_hat")
    z_2 = x2_bar - alpha_1
    alpha_2 = J_a^-T ( C(x_1, x2_bar) x2_bar + G(x_1) + M(x_1) beta ),
    beta    = alpha_1_dot - z_1 - k_2 z_2 - x4_hat
Step 3 (3.38)-(3.39)
    z_3 = x_3 - alpha_2
    u = f_1^-1 ( f_2(x_1, x2_bar) - (I - s) x5_hat + s f_3 C_t_hat + alpha_2_dot
                 - J_a M^-T z_2 - k_3 z_3 ),        saturated to |u| <= u_max (3.46)

``s`` is the switching term of eq. 3.33 (:mod:`hydrobs.estimation.fault_detection`), ``x4_hat`` the
mismatched disturbance from the third-order ESO (3.19) on ``q``, ``x5_hat`` the matched one from
the second-order observer (3.22) on ``x_3``, ``C_t_hat`` the identified leakage (3.25,
:mod:`hydrobs.estimation.leakage_identification`). The three controllers of section 3.5.2:

=========  ===================================================================================
``FTC``    proposed: ``s`` from the detector; identification runs where ``s_i = 1``
``BC2``    both observers, no identification: ``s = 0`` always
``BCA``    mismatched observer plus identification, no matched observer: ``s = 1`` always
=========  ===================================================================================

Derivatives of the virtual controls (the thesis does not say how; this is the choice)
------------------------------------------------------------------------------------------
They are computed analytically from the measured/estimated signals, never by numerical
differentiation of ``alpha``:

* ``alpha_1_dot = x_d_ddot - k_1 (x2_bar - x_d_dot)``.
* With ``tau_beta(q, v, beta) = M(q) beta + C(q, v) v + G(q)`` (Pinocchio's RNEA, same ``v`` in
  the Coriolis term as in (3.37)) and ``alpha_2 = J_a^-1 tau_beta`` (``J_a`` diagonal):

      alpha_2_dot = d/dt(J_a^-1) tau_beta
                    + J_a^-1 ( dtau/dq v + dtau/dv a + M beta_dot )
      d/dt(1/J_a,i) = -J_a,i' v_i / J_a,i^2      (J_a,i' = dJ_a,i/dq_i, exact for triangle
                                                   mounts, else a central difference)
      beta_dot = alpha_1_ddot - z_1_dot - k_2 z_2_dot - x4_hat_dot
      alpha_1_ddot = x_d_dddot - k_1 (a - x_d_ddot),  z_1_dot = v - x_d_dot,  z_2_dot = a - alpha_1_dot

  ``dtau/dq``, ``dtau/dv`` come from ``pinocchio.computeRNEADerivatives`` (exact).
* The acceleration ``a`` is the model's, with the observer's disturbance estimate (the right-hand
  side of (3.15)): ``a = M^-1 (J_a^T x_3 - C(q, x2_bar) x2_bar - G) + x4_hat`` (no lag, uses the
  measured pressures).
* ``x4_hat_dot`` is the ESO's own third-state rate ``omega_e1^3 (q - q_hat)``.

With exact inputs (``v``, ``a``, ``x4_hat_dot`` of a smooth trajectory) the formula is the
exact time derivative of ``alpha_2``; ``tests/test_backstepping_ftc.py`` checks it against a
central finite difference of :func:`virtual_controls` along such a trajectory.

Signals measured (Assumption 2): ``q``, ``P1``, ``P2``. The velocity ``x2_bar`` and the load-force
rate ``z = x3_bar`` come from Levant differentiators (Remark 1).

One tick, and where each law lives
----------------------------------
Every law of the tick is a jitable function (:mod:`hydrobs._jit`) written once and called
with floats (one actuator) by the compiled tick and with arrays by the free functions
:func:`virtual_controls` and :func:`control_input` (modules: ``levant``, ``fault_detection``,
``leakage_identification``, ``discretization`` of :mod:`hydrobs.estimation`; ``laws`` of
:mod:`hydrobs.actuators`):

====================================  =======================================================
law                                   function
====================================  =======================================================
Levant differentiators (Remark 1)     ``levant.levant_update``
detection (3.33), latched             ``fault_detection.detector_update``
J_a, J_a', V_1, V_2                   :func:`mount_terms` (``laws.triangle_mount``,
                                      ``laws.chamber_volumes``)
x_3; f_1 (both signs), f_2, f_3       ``laws.load_force``, ``laws.control_terms``
identification (3.25), Euler          ``leakage_identification.identification_rate``
steps 1-2 up to the rigid body        :func:`backstepping_errors`
alpha_2 and its derivative            :func:`tau_beta_rate`, :func:`beta_rate`,
                                      :func:`alpha_2_rate`
u (3.39), saturation (3.46)           :func:`control_numerator`, :func:`valve_command`
                                      (``laws.saturate``)
ESO (3.19), matched observer (3.22)   ``discretization.chain_observer_rates``,
                                      ``discretization.chain_observer_update``
====================================  =======================================================

Per :meth:`BacksteppingFTC.step`: the reference is called (Python); :func:`ftc_head` runs the
differentiators, the detector, the hydraulic terms, the identification and steps 1-2 up to
``beta``, and writes the inputs of the rigid-body calls; Pinocchio runs ``aba(q, x2_bar, J_a
x_3)`` and ``computeRNEADerivatives(q, x2_bar, beta)`` on the controller's own ``Data``;
:func:`ftc_tail` finishes alpha_2, its derivative, u, the saturation and the observer updates,
and writes the logs. Compiled, the three run as one call (:func:`ftc_tick`, Pinocchio through
the bridge :mod:`hydrobs._native`, bit-identical to its Python bindings); where the bridge is
not available, as two compiled calls around the bindings. ``compiled=False`` runs head and
tail uncompiled (``py_func``) around the bindings: the reference the tests compare with.

The controller's state is one record, :class:`FTCState`.

Symbols
-------
==================  ===================  ==========================================================
thesis              code                 meaning [unit]
==================  ===================  ==========================================================
x_1, x_2            ``q``, ``v``         joint angles [rad], velocities [rad/s]
x2_bar              ``v_bar``            Levant velocity [rad/s]
x_3                 ``x_3``              cylinder forces A_1 P_1 - A_2 P_2 [N]
x_d                 ``q_d``              reference [rad] (and its derivatives)
z_1, z_2, z_3       ``z1, z2, z3``       backstepping errors [rad], [rad/s], [N]
alpha_1, alpha_2    ``alpha1, alpha2``   virtual controls [rad/s], [N]
x_4                 ``x4_hat``           mismatched disturbance -M^-1 d [rad/s^2]
x_5                 ``x5_hat``           matched disturbance f - f_3 C_t [N/s]
J_a                 ``J_a``              diagonal of dc/dq [m/rad]
k_1, k_2, k_3       ``k_1, k_2, k_3``    backstepping gains [1/s]
omega_e1, omega_e2  ``omega_e1/2``       observer bandwidths [rad/s]
Gamma               ``Gamma``            identification gain (3.25)
rho_i               ``rho``              detection thresholds (3.33) [N/s]
s                   ``s``                switching term (3.33)
==================  ===================  ==========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
import pinocchio as pin

from .. import _native
from .._jit import entry_point, jitable, kernel, law, why_not_cached
from .._validation import as_vector, check_nonnegative, check_positive, one_or_each
from ..actuators.laws import (CylinderParams, TriangleMountParams, chamber_volumes,
                              control_terms, load_force, saturate, triangle_mount)
from ..errors import ParameterError, ShapeError
from ..estimation.discretization import (chain_matrices, chain_observer_rates,
                                         chain_observer_update)
from ..estimation.eso import eso_gains
from ..estimation.fault_detection import detector_update
from ..estimation.leakage_identification import identification_rate
from ..estimation.levant import LEVANT_LAMBDAS, levant_update
from ..contracts import Controller, LogRows, Signal, is_own_method
from ._kernels import gauss_solve_into

__all__ = ["BacksteppingFTC", "BacksteppingFTCGains", "DifferentiatorSettings", "VirtualControls",
           "FTCState", "virtual_controls", "control_input", "mounting_jacobian_prime", "MODES",
           "mount_terms", "backstepping_errors", "beta_rate", "tau_beta_rate", "alpha_2_rate",
           "control_numerator", "valve_command", "state_rows", "ftc_head",
           "ftc_tail", "LOG_KEYS", "ftc_log_signals"]

#: the three controllers of section 3.5.2
MODES = ("FTC", "BC2", "BCA")
#: the signals :meth:`BacksteppingFTC.step` logs, in the order of the rows ftc_tail writes
LOG_KEYS = ("q_d", "z1", "z2", "z3", "alpha1", "alpha2", "alpha2_dot", "v_bar", "x4_hat",
            "tau_d_hat", "x5_hat", "C_hat", "s", "z", "u_raw")


def ftc_log_signals(n: int) -> tuple[Signal, ...]:
    """The declarations of :data:`LOG_KEYS` for ``n`` actuators (each one value per joint)."""
    def sig(name, unit, symbol, doc, role=None):
        return Signal(name, (n,), unit, symbol, doc, role)
    return (
        sig("q_d", "rad", "x_d", "joint reference", "joint_reference"),
        sig("z1", "rad", "z_1", "joint tracking error x_1 - x_d (3.34)", "tracking_error"),
        sig("z2", "rad/s", "z_2", "velocity error x2_bar - alpha_1 (3.36)"),
        sig("z3", "N", "z_3", "force error x_3 - alpha_2 (3.38)"),
        sig("alpha1", "rad/s", "\\alpha_1", "first virtual control (3.35)"),
        sig("alpha2", "N", "\\alpha_2", "second virtual control (3.37)"),
        sig("alpha2_dot", "N/s", "\\dot{\\alpha}_2", "analytic rate of alpha_2"),
        sig("v_bar", "rad/s", "\\bar{x}_2", "Levant velocity estimate",
            "joint_velocity_estimate"),
        sig("x4_hat", "rad/s^2", "\\hat{x}_4", "mismatched disturbance estimate (ESO 3.19)"),
        sig("tau_d_hat", "N m", "\\hat{\\tau}_d", "joint disturbance torque estimate "
            "-M x4_hat", "disturbance_estimate"),
        sig("x5_hat", "N/s", "\\hat{x}_5", "matched disturbance estimate (3.22)"),
        sig("C_hat", "m^3/(s Pa^0.5)", "\\hat{C}_t", "identified leakage coefficient (3.25)",
            "leakage_estimate"),
        sig("s", "1", "s", "switching term of the detector (3.33), 0/1", "fault_detection"),
        sig("z", "N/s", "\\bar{x}_3", "Levant rate of the load force x_3"),
        sig("u_raw", "V", "u", "valve command before the saturation (3.46)"),
    )


@dataclass(frozen=True)
class BacksteppingFTCGains:
    """Gains of the chapter-3 controllers (section 3.5.2: identical for FTC, BC2, BCA).

    Attributes
    ----------
    k_1, k_2, k_3 : float
        Backstepping gains of (3.35), (3.37), (3.39) [1/s]; thesis 70, 70, 70.
    omega_e1 : float
        Bandwidth of the mismatched observer (3.19) [rad/s]; thesis 150.
    omega_e2 : float
        Bandwidth of the matched observer (3.22) [rad/s]; thesis 100.
    Gamma : float
        Identification gain of (3.25) [(m^3/(s sqrt(Pa)))^2 s / N^2]; thesis 1e-28.
    u_max : float
        Valve voltage limit of (3.46) [V]; thesis 12.
    """

    k_1: float = 70.0
    k_2: float = 70.0
    k_3: float = 70.0
    omega_e1: float = 150.0
    omega_e2: float = 100.0
    Gamma: float = 1e-28
    u_max: float = 12.0

    def __post_init__(self) -> None:
        for name in ("k_1", "k_2", "k_3", "omega_e1", "omega_e2", "Gamma", "u_max"):
            check_positive(name, getattr(self, name))


class VirtualControls(NamedTuple):
    """Backstepping signals of steps 1-2 at one instant (units in the module table)."""

    z_1: np.ndarray
    z_2: np.ndarray
    alpha_1: np.ndarray
    alpha_1_dot: np.ndarray
    alpha_2: np.ndarray
    alpha_2_dot: np.ndarray
    M: np.ndarray


# ----------------------------------------------------------------------------------- the laws
@jitable
def mount_terms(mount, cyl, q):
    """``(J_a, J_a', V_1, V_2)`` of one cylinder on a triangle mount at joint angle ``q`` [rad]
    (``mount``, ``cyl``: :class:`~hydrobs.actuators.laws.TriangleMountParams`,
    :class:`~hydrobs.actuators.laws.CylinderParams`)."""
    c, J, Jp = triangle_mount(mount, q)
    V1, V2 = chamber_volumes(cyl, c - mount.c_min)
    return J, Jp, V1, V2


@jitable
def backstepping_errors(q, v, x4_hat, q_d, q_d_dot, q_d_ddot, k_1, k_2):
    """Steps 1-2 up to the rigid-body terms, (3.34)-(3.37): returns ``(z_1, alpha_1, z_1_dot,
    alpha_1_dot, z_2, beta)`` with ``beta = alpha_1_dot - z_1 - k_2 z_2 - x4_hat``, so that
    ``alpha_2 = J_a^-1 (M beta + C v + G)``. Floats, or arrays elementwise."""
    z_1 = q - q_d
    alpha_1 = q_d_dot - k_1 * z_1
    z_1_dot = v - q_d_dot
    alpha_1_dot = q_d_ddot - k_1 * z_1_dot
    z_2 = v - alpha_1
    beta = alpha_1_dot - z_1 - k_2 * z_2 - x4_hat
    return z_1, alpha_1, z_1_dot, alpha_1_dot, z_2, beta


@jitable
def beta_rate(a, x4_hat_dot, q_d_ddot, q_d_dddot, z_1_dot, alpha_1_dot, k_1, k_2):
    """``beta_dot = alpha_1_ddot - z_1_dot - k_2 z_2_dot - x4_hat_dot`` with
    ``alpha_1_ddot = x_d_dddot - k_1 (a - x_d_ddot)``, ``z_2_dot = a - alpha_1_dot`` (module
    docstring). Floats, or arrays elementwise."""
    alpha_1_ddot = q_d_dddot - k_1 * (a - q_d_ddot)
    z_2_dot = a - alpha_1_dot
    return alpha_1_ddot - z_1_dot - k_2 * z_2_dot - x4_hat_dot


@jitable
def tau_beta_rate(dtau_dq, dtau_dv, M, v, a, beta_dot, out) -> None:
    """``out = dtau/dq v + dtau/dv a + M beta_dot``: the time derivative of
    ``tau_beta = M(q) beta + C(q, v) v + G(q)`` along ``(v, a, beta_dot)`` (n x n matrices from
    ``pinocchio.computeRNEADerivatives``)."""
    n = len(v)
    for i in range(n):
        s_q = 0.0
        s_v = 0.0
        s_m = 0.0
        for j in range(n):
            s_q += dtau_dq[i, j] * v[j]
            s_v += dtau_dv[i, j] * a[j]
            s_m += M[i, j] * beta_dot[j]
        out[i] = s_q + s_v + s_m


@jitable
def alpha_2_rate(tau_beta, tau_beta_dot, J_a, J_a_prime, v):
    """``alpha_2_dot = -J_a' v / J_a^2 tau_beta + tau_beta_dot / J_a`` for ``alpha_2 = tau_beta
    / J_a`` (diagonal ``J_a``; floats, or arrays elementwise)."""
    return -J_a_prime * v / (J_a * J_a) * tau_beta + tau_beta_dot / J_a


@jitable
def control_numerator(f_2, x5_hat, f_3, C_hat, s, alpha_2_dot, cross, k_3, z_3):
    """The bracket of (3.39), ``f_1 u = f_2 - (1 - s) x5_hat + s f_3 C_hat + alpha_2_dot - cross
    - k_3 z_3`` with ``cross = J_a M^-T z_2`` (floats, or arrays elementwise)."""
    return f_2 - (1.0 - s) * x5_hat + s * f_3 * C_hat + alpha_2_dot - cross - k_3 * z_3


@jitable
def valve_command(num, f_1_pos, f_1_neg, u_max):
    """``(u_raw, u, f_1 u)`` of one valve: (3.39) ``u_raw = num / f_1`` with the port gain of
    the sign of ``num`` (``f_1 > 0``, so ``sgn u = sgn num``), saturated (3.46), and the
    delivered ``f_1 u`` with the ports of the saturated ``u``. A zero port gain (pressures at
    the supply/return limits) gives ``u_raw = +-inf`` (NaN for ``num = 0``) as IEEE division
    does, so ``u`` saturates."""
    f_1 = f_1_pos if num >= 0.0 else f_1_neg
    if f_1 != 0.0:
        u_raw = num / f_1
    elif num != 0.0:
        u_raw = num * math.inf
    else:
        u_raw = math.nan
    u = saturate(u_raw, u_max)
    f_1_u = (f_1_pos if u >= 0.0 else f_1_neg) * u
    return u_raw, u, f_1_u


# ------------------------------------------------------------------------ the free functions
def virtual_controls(model: pin.Model, data: pin.Data, q, v, a, x4_hat, x4_hat_dot,
                     q_d, q_d_dot, q_d_ddot, q_d_dddot, J_a, J_a_prime,
                     k_1: float, k_2: float) -> VirtualControls:
    """Steps 1-2 of the backstepping design and the exact time derivatives of the virtual
    controls (module docstring). ``J_a`` and ``J_a_prime`` are the diagonals of ``dc/dq`` and
    ``d^2 c_i/dq_i^2``; ``v`` is the velocity used in the law (``x2_bar``), ``a`` the acceleration
    used for the derivatives.
    """
    q, v, a, x4_hat, x4_hat_dot, q_d, q_d_dot, q_d_ddot, q_d_dddot, J_a, J_a_prime = (
        np.asarray(x, dtype=float) for x in (q, v, a, x4_hat, x4_hat_dot, q_d, q_d_dot,
                                             q_d_ddot, q_d_dddot, J_a, J_a_prime))
    z_1, alpha_1, z_1_dot, alpha_1_dot, z_2, beta = backstepping_errors(
        q, v, x4_hat, q_d, q_d_dot, q_d_ddot, k_1, k_2)
    # tau_beta = M beta + C(q, v) v + G and its partial derivatives (exact, Pinocchio)
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q, v, beta)
    tau_beta = np.array(data.tau)
    alpha_2 = tau_beta / J_a
    beta_dot = beta_rate(a, x4_hat_dot, q_d_ddot, q_d_dddot, z_1_dot, alpha_1_dot, k_1, k_2)
    tau_beta_dot = np.empty(q.shape[0])
    tau_beta_rate(dtau_dq, dtau_dv, M, v, a, beta_dot, tau_beta_dot)
    alpha_2_dot = alpha_2_rate(tau_beta, tau_beta_dot, J_a, J_a_prime, v)
    return VirtualControls(z_1, z_2, alpha_1, alpha_1_dot, alpha_2, alpha_2_dot, np.array(M))


def control_input(f_1: Callable[[np.ndarray], np.ndarray], f_2, f_3, x_3, vc: VirtualControls,
                  J_a, x5_hat, C_hat, s, k_3: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 3, eq. (3.39), before saturation. Returns ``(u, z_3)``.

    ``f_1`` is a callable ``sign -> f_1`` (the valve gain of (3.11) depends on the sign of ``u``
    through ``s*(u)``; ``f_1 > 0``, so ``sign(u)`` is the sign of the bracket of (3.39)).
    ``J_a M^-T z_2`` uses the diagonal ``J_a`` (M symmetric).
    """
    f_2, f_3, x_3, J_a, x5_hat, C_hat, s = (np.asarray(x, dtype=float)
                                            for x in (f_2, f_3, x_3, J_a, x5_hat, C_hat, s))
    z_3 = x_3 - vc.alpha_2
    M_inv_z_2 = np.empty(vc.z_2.shape[0])
    gauss_solve_into(vc.M, vc.z_2, M_inv_z_2)
    num = control_numerator(f_2, x5_hat, f_3, C_hat, s, vc.alpha_2_dot, J_a * M_inv_z_2, k_3,
                            z_3)
    sign = np.where(num >= 0.0, 1.0, -1.0)
    return num / f_1(sign), z_3


def _triangle_mounts(mounting):
    """The mounting's triangle mounts as law records, or None if it has none (one per joint,
    ``hfe``/``kfe`` as :class:`~hydrobs.actuators.mounting.HyQLegMounting` names them)."""
    mounts = [getattr(mounting, name, None) for name in ("hfe", "kfe")]
    if not all(m is not None and hasattr(m, "theta0") for m in mounts):
        return None
    return tuple(TriangleMountParams(float(m.a), float(m.b), float(m.theta0), float(m.sign),
                                     float(m.c_min)) for m in mounts)


def mounting_jacobian_prime(mounting, q, h: float = 1e-6) -> np.ndarray:
    """Diagonal of ``d^2 c_i / dq_i^2`` [m/rad^2] for a mounting with diagonal ``J_a``.

    For a triangle mount (sides ``a``, ``b``, opening angle ``theta = theta0 + sign q``,
    ``c^2 = a^2 + b^2 - 2 a b cos theta``) it is exact: differentiating
    ``c c' = sign a b sin theta`` gives ``c'' = (a b cos theta - c'^2) / c``
    (:func:`hydrobs.actuators.laws.triangle_mount`). Any other mounting object with
    ``jacobian(q)`` uses a central difference with step ``h`` [rad] (truncation error O(h^2)).
    """
    q = np.asarray(q, dtype=float)
    tri = _triangle_mounts(mounting)
    if tri is not None:
        return np.array([triangle_mount(m, float(q[i]))[2] for i, m in enumerate(tri)])
    n = q.shape[0]
    out = np.empty(n)
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = h
        out[i] = (mounting.jacobian(q + dq)[i] - mounting.jacobian(q - dq)[i]) / (2 * h)
    return out


# ------------------------------------------------------------------------- the state record
@jitable
def state_rows(order_q, order_x3):
    """Row offsets of :class:`FTCState` ``data``: ``(lev_q, lev_x3, eso, mdo, C_hat, f1u_prev,
    s, t_detect, number of rows)`` for differentiators of orders ``order_q``, ``order_x3``."""
    lev_q = 0
    lev_x3 = lev_q + order_q + 1
    eso = lev_x3 + order_x3 + 1
    mdo = eso + 3
    c_hat = mdo + 2
    return lev_q, lev_x3, eso, mdo, c_hat, c_hat + 1, c_hat + 2, c_hat + 3, c_hat + 4


class FTCState:
    """Everything :class:`BacksteppingFTC` carries from one tick to the next, in one float
    array ``data`` of shape (rows, n) (n actuators); the fields are views of its rows:

    ============  =================  ======================================================
    field         rows               meaning [unit]
    ============  =================  ======================================================
    ``lev_q``     order_q + 1        Levant states on q: q, x2_bar, ... [rad, rad/s, ...]
    ``lev_x3``    order_x3 + 1       Levant states on x_3: x_3, z = x3_bar, ... [N, N/s, ...]
    ``eso``       3                  ESO (3.19): q_hat [rad], v_hat [rad/s], x4_hat [rad/s^2]
    ``mdo``       2                  matched observer (3.22): x3_hat [N], x5_hat [N/s]
    ``C_hat``     1                  identified leakage (3.25) [m^3/(s sqrt(Pa))]
    ``f1u_prev``  1                  f_1 u of the last period, input of (3.25) [N/s]
    ``s``         1                  switching term (3.33), latched (0 or 1)
    ``t_detect``  1                  time of the first detection [s], NaN before
    ============  =================  ======================================================

    The Levant and observer estimates are those for the next tick (each tick advances them).
    ``copy.deepcopy`` and :meth:`copy` give an independent state (a checkpoint);
    ``controller.state = checkpoint`` restores one.
    """

    __slots__ = ("data", "order_q", "order_x3")

    def __init__(self, data: np.ndarray, order_q: int, order_x3: int) -> None:
        self.order_q = int(order_q)
        self.order_x3 = int(order_x3)
        rows = state_rows(self.order_q, self.order_x3)[-1]
        data = np.ascontiguousarray(data, dtype=float)
        if data.ndim != 2 or data.shape[0] != rows:
            raise ShapeError(f"FTCState data has shape {data.shape}; differentiators of orders "
                             f"{order_q} and {order_x3} need ({rows}, n)")
        self.data = data

    @classmethod
    def initial(cls, q0, x3_0, order_q: int, order_x3: int, s0: float = 0.0) -> "FTCState":
        """The state after ``reset``: differentiators and observers at the first measurement
        with zero derivatives and disturbances, no identification, no detection."""
        q0 = np.asarray(q0, dtype=float)
        n = q0.shape[0]
        st = cls(np.zeros((state_rows(order_q, order_x3)[-1], n)), order_q, order_x3)
        st.lev_q[0] = q0
        st.lev_x3[0] = x3_0
        st.eso[0] = q0
        st.mdo[0] = x3_0
        st.s[:] = s0
        st.t_detect[:] = np.nan
        return st

    def _rows(self, k: int, size: int | None = None):
        r = state_rows(self.order_q, self.order_x3)[k]
        return self.data[r] if size is None else self.data[r:r + size]

    @property
    def n(self) -> int:
        """Number of actuators."""
        return self.data.shape[1]

    @property
    def lev_q(self) -> np.ndarray:
        return self._rows(0, self.order_q + 1)

    @property
    def lev_x3(self) -> np.ndarray:
        return self._rows(1, self.order_x3 + 1)

    @property
    def eso(self) -> np.ndarray:
        return self._rows(2, 3)

    @property
    def mdo(self) -> np.ndarray:
        return self._rows(3, 2)

    @property
    def C_hat(self) -> np.ndarray:
        return self._rows(4)

    @property
    def f1u_prev(self) -> np.ndarray:
        return self._rows(5)

    @property
    def s(self) -> np.ndarray:
        return self._rows(6)

    @property
    def t_detect(self) -> np.ndarray:
        return self._rows(7)

    FIELDS = ("lev_q", "lev_x3", "eso", "mdo", "C_hat", "f1u_prev", "s", "t_detect")

    def as_dict(self) -> dict[str, np.ndarray]:
        """The fields as copies."""
        return {k: getattr(self, k).copy() for k in self.FIELDS}

    def copy(self) -> "FTCState":
        return FTCState(self.data.copy(), self.order_q, self.order_x3)

    def __deepcopy__(self, memo) -> "FTCState":
        return self.copy()

    def __getstate__(self):
        return self.data, self.order_q, self.order_x3

    def __setstate__(self, state) -> None:
        self.data, self.order_q, self.order_x3 = state

    def __eq__(self, other) -> bool:
        return (isinstance(other, FTCState) and self.order_q == other.order_q
                and self.order_x3 == other.order_x3 and self.data.shape == other.data.shape
                and bool(np.array_equal(self.data, other.data, equal_nan=True)))

    __hash__ = None

    def __repr__(self) -> str:
        return (f"FTCState(n={self.n}, order_q={self.order_q}, order_x3={self.order_x3}, "
                f"C_hat={self.C_hat.tolist()}, s={self.s.tolist()})")


# ---------------------------------------------------------------- the compiled tick's layout
# K, the constants (1-D): scalars, then the Levant gains and the observers' matrices
(_K_1, _K_2, _K_3, _GAMMA, _DT, _L_Q, _L_X3, _T_ARM, _BETA_E, _MODE, _V_MEASURED, _TRIANGLE,
 _ORDER_Q, _ORDER_X3) = range(14)
_LAM_Q = 14                   # lambda_0..lambda_5 of the differentiator on q (6 slots)
_LAM_X3 = _LAM_Q + 6          # ... on x_3
_ESO_PHI = _LAM_X3 + 6        # ESO, r = 3: Phi (3 x 3, row-major), g_a, g_y, gains (3 each)
_ESO_GA = _ESO_PHI + 9
_ESO_GY = _ESO_GA + 3
_ESO_L = _ESO_GY + 3
_MDO_PHI = _ESO_L + 3         # matched observer, r = 2: Phi (2 x 2), g_a, g_y (2 each)
_MDO_GA = _MDO_PHI + 4
_MDO_GY = _MDO_GA + 2
_K_SIZE = _MDO_GY + 2
_MODE_CODE = {"FTC": 0.0, "BC2": 1.0, "BCA": 2.0}

# KC, the per-actuator constants (rows, n): the mount and cylinder records' fields in their
# order, then the valve coefficients, C_0, the voltage limit and the threshold
_MOUNT = 0                    # TriangleMountParams: a, b, theta0, sign, c_min
_CYL = 5                      # CylinderParams: A1, A2, V01, V02, x_ref, stroke, k_stop, d_stop
_VALVE_K, _P_S, _P_R, _C0, _U_MAX, _RHO = range(13, 19)
_KC_ROWS = 19

# W, the work rows (rows, n) from ftc_head to the rigid-body calls and ftc_tail
(_W_Q, _W_X3, _W_VBAR, _W_TAU, _W_BETA, _W_ZX3, _W_X5, _W_S, _W_J, _W_JP, _W_V1, _W_V2,
 _W_F1P, _W_F1N, _W_F2, _W_F3, _W_Z1, _W_Z1D, _W_A1, _W_A1D, _W_Z2, _W_X4, _W_QD, _W_QD2,
 _W_QD3, _W_A, _W_BD, _W_TBD, _W_MZ2, _W_TMP) = range(30)
_W_ROWS = _W_TMP + 6          # scratch: a differentiator's rates (order <= 5) or an observer

# rows of the log array ftc_tail fills, in the order of LOG_KEYS, then u
(_L_QD, _L_Z1, _L_Z2, _L_Z3, _L_A1, _L_A2, _L_A2D, _L_VBAR, _L_X4, _L_TAUD, _L_X5, _L_CHAT,
 _L_S, _L_Z, _L_URAW, _L_U) = range(16)
_LOG_ROWS = 16


@kernel
def ftc_head(t, q, P1, P2, v_in, q_d, q_d_dot, q_d_ddot, q_d_dddot, K, KC, S, W):
    """The tick up to the rigid-body terms, for every actuator: x_3, the Levant estimates at
    t_k and their advance with this sample, the switching term (3.33), J_a, J_a', V_1, V_2, the
    hydraulic terms (3.11) for both port signs, the identification step (3.25) and steps 1-2 up
    to ``beta``. Advances ``S`` (state rows: differentiators, detector, C_hat); writes ``W``,
    among them the inputs of ``aba(q, W[_W_VBAR], W[_W_TAU])`` and of
    ``computeRNEADerivatives(q, W[_W_VBAR], W[_W_BETA])``. ``v_in`` is read only when the
    velocity is measured; J_a, J_a', V_1, V_2 are read from ``W`` when the mounts are not
    triangles (the caller wrote them)."""
    n = q.shape[0]
    order_q = int(K[_ORDER_Q])
    order_x3 = int(K[_ORDER_X3])
    lq, lx, eso, mdo, ch, fu, sw, td, _rows = state_rows(order_q, order_x3)
    dt = K[_DT]
    lam_q = K[_LAM_Q:_LAM_Q + order_q + 1]
    lam_x3 = K[_LAM_X3:_LAM_X3 + order_x3 + 1]
    mode = K[_MODE]
    for j in range(n):
        A1 = KC[_CYL, j]
        A2 = KC[_CYL + 1, j]
        x_3 = load_force(A1, A2, P1[j], P2[j])
        # Levant estimates at t_k (from samples up to t_{k-1}); then advance with the sample
        v_bar = v_in[j] if K[_V_MEASURED] != 0.0 else S[lq + 1, j]
        z_x3 = S[lx + 1, j]                                      # z = x3_bar of (3.23)
        levant_update(S[lq:lq + order_q + 1, j], q[j], K[_L_Q], dt, lam_q, True,
                      W[_W_TMP:_W_TMP + order_q + 1, j])
        levant_update(S[lx:lx + order_x3 + 1, j], x_3, K[_L_X3], dt, lam_x3, True,
                      W[_W_TMP:_W_TMP + order_x3 + 1, j])
        # switching term (3.33) from the matched estimate at t_k
        x5_hat = S[mdo + 1, j]
        if mode == 1.0:                                          # BC2
            s = 0.0
        elif mode == 2.0:                                        # BCA
            s = 1.0
        else:                                                    # FTC: latched detector
            s, t_det = detector_update(t, x5_hat, KC[_RHO, j], K[_T_ARM], True, S[sw, j],
                                       S[td, j])
            S[td, j] = t_det
        S[sw, j] = s
        # hydraulic terms (3.11) at the measured q, P and the Levant velocity
        if K[_TRIANGLE] != 0.0:
            mount = TriangleMountParams(KC[_MOUNT, j], KC[_MOUNT + 1, j], KC[_MOUNT + 2, j],
                                        KC[_MOUNT + 3, j], KC[_MOUNT + 4, j])
            cyl = CylinderParams(A1, A2, KC[_CYL + 2, j], KC[_CYL + 3, j], KC[_CYL + 4, j],
                                 KC[_CYL + 5, j], KC[_CYL + 6, j], KC[_CYL + 7, j])
            J, Jp, V1, V2 = mount_terms(mount, cyl, q[j])
        else:
            J, Jp, V1, V2 = W[_W_J, j], W[_W_JP, j], W[_W_V1, j], W[_W_V2, j]
        c_dot = J * v_bar
        f1p, f2, f3 = control_terms(1.0, K[_BETA_E], V1, V2, A1, A2, c_dot, P1[j], P2[j],
                                    KC[_VALVE_K, j], KC[_P_S, j], KC[_P_R, j], KC[_C0, j])
        f1n = control_terms(-1.0, K[_BETA_E], V1, V2, A1, A2, c_dot, P1[j], P2[j],
                            KC[_VALVE_K, j], KC[_P_S, j], KC[_P_R, j], KC[_C0, j])[0]
        # identification (3.25), active where s = 1, with the input of the last period
        C_hat = S[ch, j]
        rate = identification_rate(C_hat, z_x3, S[fu, j], f2, f3, K[_GAMMA])
        S[ch, j] = C_hat + dt * (rate if s > 0.0 else 0.0)
        # steps 1-2 up to beta, with the mismatched estimate at t_k
        x4_hat = S[eso + 2, j]
        z_1, alpha_1, z_1_dot, alpha_1_dot, z_2, beta = backstepping_errors(
            q[j], v_bar, x4_hat, q_d[j], q_d_dot[j], q_d_ddot[j], K[_K_1], K[_K_2])
        W[_W_Q, j] = q[j]
        W[_W_X3, j] = x_3
        W[_W_VBAR, j] = v_bar
        W[_W_TAU, j] = J * x_3                                   # aba input: tau = J_a^T x_3
        W[_W_BETA, j] = beta
        W[_W_ZX3, j] = z_x3
        W[_W_X5, j] = x5_hat
        W[_W_S, j] = s
        W[_W_J, j] = J
        W[_W_JP, j] = Jp
        W[_W_V1, j] = V1
        W[_W_V2, j] = V2
        W[_W_F1P, j] = f1p
        W[_W_F1N, j] = f1n
        W[_W_F2, j] = f2
        W[_W_F3, j] = f3
        W[_W_Z1, j] = z_1
        W[_W_Z1D, j] = z_1_dot
        W[_W_A1, j] = alpha_1
        W[_W_A1D, j] = alpha_1_dot
        W[_W_Z2, j] = z_2
        W[_W_X4, j] = x4_hat
        W[_W_QD, j] = q_d[j]
        W[_W_QD2, j] = q_d_ddot[j]
        W[_W_QD3, j] = q_d_dddot[j]


@kernel
def ftc_tail(a_model, tau_beta, dtau_dq, dtau_dv, M, K, KC, S, W, out):
    """The tick after the rigid-body terms: ``a_model = aba(q, x2_bar, J_a x_3)``,
    ``tau_beta = M beta + C v + G`` with its partial derivatives and ``M``
    (``computeRNEADerivatives(q, x2_bar, beta)``). Computes alpha_2 and its derivative, u
    (3.39), the saturation (3.46) and f_1 u; advances the ESO (3.19) and the matched observer
    (3.22) over [t_k, t_k+1) (explicit Euler) and f1u_prev in ``S``; writes the logs (rows in
    the order of :data:`LOG_KEYS`) and u (last row) into ``out``."""
    n = a_model.shape[0]
    lq, lx, eso, mdo, ch, fu, sw, td, _rows = state_rows(int(K[_ORDER_Q]), int(K[_ORDER_X3]))
    k_1 = K[_K_1]
    k_2 = K[_K_2]
    k_3 = K[_K_3]
    eso_phi = K[_ESO_PHI:_ESO_PHI + 9].reshape((3, 3))
    eso_ga = K[_ESO_GA:_ESO_GA + 3]
    eso_gy = K[_ESO_GY:_ESO_GY + 3]
    eso_l = K[_ESO_L:_ESO_L + 3]
    mdo_phi = K[_MDO_PHI:_MDO_PHI + 4].reshape((2, 2))
    mdo_ga = K[_MDO_GA:_MDO_GA + 2]
    mdo_gy = K[_MDO_GY:_MDO_GY + 2]
    for j in range(n):
        # x4_hat_dot: the ESO's own third-state rate omega_e1^3 (q - q_hat)
        rates = W[_W_TMP:_W_TMP + 3, j]
        chain_observer_rates(S[eso:eso + 3, j], W[_W_Q, j], a_model[j], eso_l, rates)
        a = a_model[j] + W[_W_X4, j]
        W[_W_A, j] = a
        W[_W_BD, j] = beta_rate(a, rates[2], W[_W_QD2, j], W[_W_QD3, j], W[_W_Z1D, j],
                                W[_W_A1D, j], k_1, k_2)
    tau_beta_rate(dtau_dq, dtau_dv, M, W[_W_VBAR], W[_W_A], W[_W_BD], W[_W_TBD])
    gauss_solve_into(M, W[_W_Z2], W[_W_MZ2])                     # M^-1 z_2 (M symmetric)
    for j in range(n):
        J = W[_W_J, j]
        alpha_2 = tau_beta[j] / J
        alpha_2_dot = alpha_2_rate(tau_beta[j], W[_W_TBD, j], J, W[_W_JP, j], W[_W_VBAR, j])
        z_3 = W[_W_X3, j] - alpha_2
        num = control_numerator(W[_W_F2, j], W[_W_X5, j], W[_W_F3, j], S[ch, j], W[_W_S, j],
                                alpha_2_dot, J * W[_W_MZ2, j], k_3, z_3)
        u_raw, u, f_1_u = valve_command(num, W[_W_F1P, j], W[_W_F1N, j], KC[_U_MAX, j])
        tau_d_hat = 0.0
        for i in range(n):
            tau_d_hat += M[j, i] * W[_W_X4, i]
        # observer updates over [t_k, t_{k+1}) (explicit Euler)
        new = W[_W_TMP:_W_TMP + 3, j]
        chain_observer_update(S[eso:eso + 3, j], W[_W_Q, j], a_model[j], eso_phi, eso_ga,
                              eso_gy, new)
        S[eso:eso + 3, j] = new
        new = W[_W_TMP:_W_TMP + 2, j]
        chain_observer_update(S[mdo:mdo + 2, j], W[_W_X3, j], f_1_u - W[_W_F2, j], mdo_phi,
                              mdo_ga, mdo_gy, new)
        S[mdo:mdo + 2, j] = new
        S[fu, j] = f_1_u
        out[_L_QD, j] = W[_W_QD, j]
        out[_L_Z1, j] = W[_W_Z1, j]
        out[_L_Z2, j] = W[_W_Z2, j]
        out[_L_Z3, j] = z_3
        out[_L_A1, j] = W[_W_A1, j]
        out[_L_A2, j] = alpha_2
        out[_L_A2D, j] = alpha_2_dot
        out[_L_VBAR, j] = W[_W_VBAR, j]
        out[_L_X4, j] = W[_W_X4, j]
        out[_L_TAUD, j] = -tau_d_hat
        out[_L_X5, j] = W[_W_X5, j]
        out[_L_CHAT, j] = S[ch, j]
        out[_L_S, j] = W[_W_S, j]
        out[_L_Z, j] = W[_W_ZX3, j]
        out[_L_URAW, j] = u_raw
        out[_L_U, j] = u


@dataclass(frozen=True)
class DifferentiatorSettings:
    """Levant differentiators of Remark 1 (explicit Euler at the controller period).

    Attributes
    ----------
    order_q : int
        Order of the differentiator on the joint angles (2 estimates q, q_dot, q_ddot; the
        velocity error then scales with L tau^2 instead of L tau for order 1).
    L_q : float
        Bound of |q^(order_q + 1)| [rad/s^(order_q+1)].
    order_x3 : int
        Order of the differentiator on the load force x_3 = A_1 P_1 - A_2 P_2.
    L_x3 : float
        Bound of |x_3^(order_x3 + 1)| [N/s^(order_x3+1)].
    """

    order_q: int = 2
    L_q: float = 5000.0
    order_x3: int = 1
    L_x3: float = 1.0e7

    def __post_init__(self) -> None:
        for name in ("order_q", "order_x3"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or not 1 <= v <= 5:
                raise ParameterError(f"{name} = {v!r} must be an integer in [1, 5]")
        check_positive("L_q", self.L_q, "rad/s^(n+1)")
        check_positive("L_x3", self.L_x3, "N/s^(n+1)")


@jitable
def ftc_tick(h, t, q, P1, P2, v_in, R, K, KC, S, W, B, out):
    """One whole tick: :func:`ftc_head` (the reference's rows ``R`` (4, n)), ``aba`` and
    ``computeRNEADerivatives`` on the bridge model ``h`` (:mod:`hydrobs._native`) into the
    C-contiguous buffer ``B`` (a_model, tau_beta, then dtau_dq, dtau_dv, M as (n, n) blocks),
    then :func:`ftc_tail`."""
    n = q.shape[0]
    ftc_head(t, q, P1, P2, v_in, R[0], R[1], R[2], R[3], K, KC, S, W)
    a_model = B[0:n]
    tau_beta = B[n:2 * n]
    nn = n * n
    dtau_dq = B[2 * n:2 * n + nn].reshape((n, n))
    dtau_dv = B[2 * n + nn:2 * n + 2 * nn].reshape((n, n))
    M = B[2 * n + 2 * nn:2 * n + 3 * nn].reshape((n, n))
    _native.rb_aba(h, q, W[_W_VBAR], W[_W_TAU], a_model)
    _native.rb_rnea_derivatives(h, q, W[_W_VBAR], W[_W_BETA], tau_beta, dtau_dq, dtau_dv, M)
    ftc_tail(a_model, tau_beta, dtau_dq, dtau_dv, M, K, KC, S, W, out)


#: :func:`ftc_tick` compiled: the controller's one call per tick
ftc_tick_kernel = kernel(ftc_tick)


def make_ftc_step(ref):
    """:meth:`BacksteppingFTC.step` as one compiled call over a measurement row (the compiled
    tick loop's controller, :meth:`BacksteppingFTC.compiled_step`), for the reference's
    compiled rows ``ref(t, R, *ra)`` (a plain function numba compiles into it):
    ``ftc_step(t, y, out, iq, ip1, ip2, iv, ra, h, R, K, KC, S, W, B)`` writes the
    reference's rows at ``t`` into ``R``, takes q, P1, P2 (and the velocity when ``iv >= 0``)
    as the slices of ``y`` at these offsets, then runs :func:`ftc_tick` writing ``out`` (the
    log rows, then u)."""

    def ftc_step(t, y, out, iq, ip1, ip2, iv, ra, h, R, K, KC, S, W, B):
        n = R.shape[1]
        ref(t, R, *ra)
        q = y[iq:iq + n]
        v_in = y[iv:iv + n] if iv >= 0 else q
        ftc_tick(h, t, q, y[ip1:ip1 + n], y[ip2:ip2 + n], v_in, R, K, KC, S, W, B, out)

    return ftc_step


_STEPS: dict = {}


def ftc_step_kernel(ref):
    """The kernel of :func:`make_ftc_step` for the reference's function ``ref`` (a kernel or a
    plain function), built once per process; cached on disk when its code is hydrobs's own
    (:func:`hydrobs._jit.why_not_cached`)."""
    f = law(ref)
    k = _STEPS.get(f)
    if k is None:
        k = _STEPS[f] = kernel(make_ftc_step(f), cache=why_not_cached((f,)) is None)
    return k


class _Tick:
    """The run-time machinery of one controller: the two kernels (compiled entry points or
    their ``py_func``), the work rows, Pinocchio ``Data`` for each rigid-body call and views of
    the outputs. Rebuilt, never copied (see ``BacksteppingFTC.__getstate__``)."""

    def __init__(self, model, K, KC, n: int, compiled: bool, native: bool = True) -> None:
        self.triangle = bool(K[_TRIANGLE])
        self.measured_velocity = bool(K[_V_MEASURED])
        self.W = np.zeros((_W_ROWS, n))
        self.W[_W_J] = 1.0
        self.v_bar = self.W[_W_VBAR]
        self.R = np.zeros((4, n))             # the reference's rows, for references with into()
        self.R_rows = tuple(self.R)
        self.tau = self.W[_W_TAU]
        self.beta = self.W[_W_BETA]
        self.data_aba = model.createData()
        self.data_rnea = model.createData()
        d = self.data_rnea
        # views of the Data's own storage, which computeRNEADerivatives overwrites in place
        self.tau_beta, self.dtau_dq, self.dtau_dv, self.M = d.tau, d.dtau_dq, d.dtau_dv, d.M
        self.fused = None
        self.body = _native.rigid_body(model) if compiled and native else None
        if compiled:
            # the kernels are compiled for arrays of any layout ("A") where the caller's arrays
            # come in (measurements, reference, Pinocchio's column-major views)
            def vec():
                return np.zeros(2 * n)[::2]

            def mat(fill):
                m = np.zeros((n, 2 * n))[:, ::2]
                m[:] = fill
                return m
            S = FTCState.initial(np.zeros(n), np.zeros(n), int(K[_ORDER_Q]),
                                 int(K[_ORDER_X3])).data
            P = vec()
            P[:] = 1e6
            W = self.W.copy()
            W[_W_V1] = W[_W_V2] = 1e-5        # a valid example for mountings that are not triangles
            self.head = entry_point(ftc_head, 0.0, vec(), P, P, vec(), vec(), vec(), vec(),
                                    vec(), K, KC, S, W)
            self.tail = entry_point(ftc_tail, vec(), vec(), mat(0.0), mat(0.0), mat(np.eye(n)),
                                    K, KC, S, W, np.zeros((_LOG_ROWS, n)))
            if self.body is not None:
                # the whole tick in one call; its rigid-body outputs are its own arrays
                self.B = np.zeros(2 * n + 3 * n * n)
                self.fused = entry_point(ftc_tick_kernel, self.body.handle, 0.0, vec(), P, P, vec(),
                                         self.R.copy(), K, KC, S, W.copy(), self.B.copy(),
                                         np.zeros((_LOG_ROWS, n)))
        else:
            self.head = ftc_head.py_func if hasattr(ftc_head, "py_func") else ftc_head
            self.tail = ftc_tail.py_func if hasattr(ftc_tail, "py_func") else ftc_tail


class _ConvertedReference:
    """``reference(t)`` as four fresh float arrays (n,), for references that return other
    types (lists, scalars, integer arrays)."""

    def __init__(self, reference, n: int) -> None:
        self.reference = reference
        self.n = n

    def __call__(self, t):
        return tuple(np.broadcast_to(np.asarray(x, dtype=float), (self.n,)).copy()
                     for x in self.reference(t))


class BacksteppingFTC(Controller):
    """The chapter-3 controller (module docstring) as a sampled :class:`hydrobs.sim.Controller`.

    Parameters
    ----------
    robot : hydrobs.Manipulator
        Nominal rigid-body model (M, C, G through Pinocchio).
    actuators : hydrobs.actuators.hydraulics.HydraulicActuators
        Nominal actuator model (f_1, f_2, f_3 of eq. 3.11, J_a, chamber volumes): the same
        laws the plant uses.
    reference : callable
        ``reference(t) -> (q_d, q_d_dot, q_d_ddot, q_d_dddot)`` each (n,) [rad, rad/s, ...].
        A reference that also has ``into(t, out)``, writing the same four as the rows of
        ``out`` (4, n), is read through it (no allocation per tick).
    mode : {"FTC", "BC2", "BCA"}
        Which controller of section 3.5.2 (see :data:`MODES`).
    gains : BacksteppingFTCGains
        Thesis gains by default.
    rho : array (n,) or None
        Detection thresholds (3.33) [N/s]; required for ``mode="FTC"``.
    t_arm : float
        Detection armed from this time [s] (see :mod:`hydrobs.estimation.fault_detection`).
    differentiators : DifferentiatorSettings
        Levant differentiators of Remark 1.
    velocity_source : {"levant", "measured"}
        ``"levant"`` (thesis, Remark 1): x2_bar from the differentiator on q. ``"measured"`` is a
        diagnostic configuration that reads ``y["v"]`` (a plant that measures the velocity) to
        separate the differentiator's error from the law's.
    dt : float
        Controller period [s] (thesis setup: 1 kHz is our choice, the thesis's Simulink step is
        not given).
    compiled : bool
        True (default): the tick's two kernels run compiled (numba; without numba, or with
        ``HYDROBS_JIT=0``, they run as Python). False: their uncompiled ``py_func``, the same
        laws as Python (the reference the tests compare with; several times slower).
    native : bool
        True (default): a compiled tick calls Pinocchio through the bridge
        (:mod:`hydrobs._native`) and runs as one compiled call, when the bridge is available
        for this model; False (or no bridge): two compiled calls around Pinocchio's Python
        bindings. The numbers are the same bit for bit; :attr:`tick_path` says which runs.

    The state is :attr:`state` (:class:`FTCState`, built by :meth:`reset`, advanced by
    :meth:`step`). The controller can be copied with ``copy.deepcopy`` (state included) and
    pickled.
    """

    def __init__(self, robot, actuators, reference, *, mode: str = "FTC",
                 gains: BacksteppingFTCGains | None = None, rho=None, t_arm: float = 1.0,
                 differentiators: DifferentiatorSettings | None = None,
                 dt: float = 1e-3, name: str | None = None,
                 velocity_source: str = "levant", compiled: bool = True,
                 native: bool = True) -> None:
        if mode not in MODES:
            raise ParameterError(f"mode = {mode!r} is not valid: choose one of {list(MODES)} "
                                 "(FTC = proposed, BC2 = both observers, BCA = mismatched "
                                 "observer + identification)")
        self.robot = robot
        self.model = robot.model
        self.n = self.model.nv
        self.act = actuators
        if getattr(actuators, "n", self.n) != self.n:
            raise ParameterError(f"actuators.n = {actuators.n} but the robot has {self.n} joints")
        if not callable(reference):
            raise ParameterError("reference must be callable: reference(t) -> (q_d, q_d_dot, "
                                 "q_d_ddot, q_d_dddot)")
        self.reference = reference
        self.mode = mode
        self.gains = gains if gains is not None else BacksteppingFTCGains()
        if not isinstance(self.gains, BacksteppingFTCGains):
            raise ParameterError("gains must be a BacksteppingFTCGains")
        self.diff = differentiators if differentiators is not None else DifferentiatorSettings()
        if not isinstance(self.diff, DifferentiatorSettings):
            raise ParameterError("differentiators must be a DifferentiatorSettings")
        self.dt = check_positive("dt", dt, "s", "give the controller period, e.g. 1e-3")
        check_nonnegative("t_arm", t_arm, "s")
        for w, nm in ((self.gains.omega_e1, "omega_e1"), (self.gains.omega_e2, "omega_e2")):
            if w * self.dt >= 1.0:
                raise ParameterError(f"{nm} = {w:g} rad/s with dt = {self.dt:g} s: omega*dt = "
                                     f"{w * self.dt:.3g} must be < 1 for the Euler-discretized "
                                     "observer to track; lower the bandwidth or shorten dt")
        if mode == "FTC":
            if rho is None:
                raise ParameterError("mode 'FTC' needs the detection thresholds rho (N/s, one per "
                                     "actuator): derive them from a healthy run, see "
                                     "hydrobs.scenarios.ch3.calibrate_thresholds")
            rho = self._thresholds(rho)
            if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
                raise ParameterError(f"rho = {rho.tolist()} N/s: each threshold must be finite "
                                     "and > 0; derive them from a healthy run "
                                     "(hydrobs.scenarios.ch3.calibrate_thresholds)")
            rho.setflags(write=False)
        elif rho is not None:
            rho = self._thresholds(rho)
        self.rho = rho
        self.t_arm = float(t_arm)
        self.name = name or mode
        if velocity_source not in ("levant", "measured"):
            raise ParameterError(f"velocity_source = {velocity_source!r}: choose 'levant' "
                                 "(Remark 1) or 'measured' (diagnostic: needs y['v'] from the "
                                 "plant)")
        self.velocity_source = velocity_source
        self.compiled = bool(compiled)
        self.native = bool(native)
        self._K, self._KC = self._constants()
        self._state: FTCState | None = None
        self._ref_into = self._ref = None     # how step() reads the reference (set by reset)
        self._tick = _Tick(self.model, self._K, self._KC, self.n, self.compiled, self.native)

    @property
    def tick_path(self) -> str:
        """How a tick runs: ``"compiled, one call (Pinocchio bridge)"``, ``"compiled, around
        the Pinocchio bindings (<why>)"`` or ``"python"``."""
        tk = self._tick
        if tk.fused is not None:
            return "compiled, one call (Pinocchio bridge)"
        if tk.head is getattr(ftc_head, "py_func", ftc_head):
            return "python"
        why = "native=False" if not self.native else _native.refusal(self.model)
        return f"compiled, around the Pinocchio bindings ({why})"

    def compiled_step(self, layout):
        """This controller's step for the compiled tick loop (:mod:`hydrobs.sim.compiled_loop`):
        a :class:`~hydrobs.contracts.CompiledStep` over the measurement row of ``layout``
        (``(key, shape, offset, size)`` per key) running :func:`make_ftc_step`'s step for the
        reference's compiled rows, or a string saying why not (call it after :meth:`reset`: it
        holds the state of this run)."""
        from ..contracts import CompiledStep
        tk, n = self._tick, self.n
        if not is_own_method(self, "step", _OWN_STEP):
            return "step is not BacksteppingFTC's own (overridden or replaced)"
        if tk.fused is None:
            return f"the controller's tick is {self.tick_path}, not one compiled call"
        if not tk.triangle:
            return "the mounting's terms are computed in Python (not a triangle mount)"
        if self._state is None:
            return "the controller has not been reset"
        into = getattr(self.reference, "compiled_into", None)
        if into is None or self._ref_into is None:
            return (f"the reference {type(self.reference).__name__} has no compiled_into "
                    "(a kernel writing its rows, as its into(t, out) does)")
        where = {key: (off, shape) for key, shape, off, _ in layout}
        keys = ("q", "P1", "P2") + (("v",) if tk.measured_velocity else ())
        for key in keys:
            if key not in where or where[key][1] != (n,):
                return f"the measurement row has no {key!r} of shape ({n},)"
        off = [where[key][0] for key in keys] + ([] if tk.measured_velocity else [-1])
        ref_fn, ref_args = into
        ref_args = tuple(ref_args)
        args = (*off, ref_args, tk.body.handle, tk.R, self._K, self._KC, self._state.data,
                tk.W, tk.B)
        return CompiledStep(ftc_step_kernel(ref_fn), args, (_LOG_ROWS, n), _L_U, LOG_KEYS)

    def _thresholds(self, rho) -> np.ndarray:
        """rho as (n,) floats [N/s] (one value is used for every actuator)."""
        return one_or_each("rho", rho, self.n, "N/s", "actuator")

    # -- constants -----------------------------------------------------------------------------
    def _constants(self):
        """K (scalars, Levant gains, observer matrices) and KC (per-actuator records)."""
        g, d, act, n = self.gains, self.diff, self.act, self.n
        K = np.zeros(_K_SIZE)
        K[[_K_1, _K_2, _K_3, _GAMMA, _DT, _L_Q, _L_X3, _T_ARM, _BETA_E]] = (
            g.k_1, g.k_2, g.k_3, g.Gamma, self.dt, d.L_q, d.L_x3, self.t_arm, act.beta_e)
        K[_MODE] = _MODE_CODE[self.mode]
        K[_V_MEASURED] = float(self.velocity_source == "measured")
        K[_ORDER_Q], K[_ORDER_X3] = d.order_q, d.order_x3
        K[_LAM_Q:_LAM_Q + d.order_q + 1] = LEVANT_LAMBDAS[:d.order_q + 1]
        K[_LAM_X3:_LAM_X3 + d.order_x3 + 1] = LEVANT_LAMBDAS[:d.order_x3 + 1]
        for (phi0, ga0, gy0), r, w in (((_ESO_PHI, _ESO_GA, _ESO_GY), 3, g.omega_e1),
                                       ((_MDO_PHI, _MDO_GA, _MDO_GY), 2, g.omega_e2)):
            Phi, g_a, g_y = chain_matrices(r, w, self.dt, "euler")
            K[phi0:phi0 + r * r] = Phi.ravel()
            K[ga0:ga0 + r] = g_a
            K[gy0:gy0 + r] = g_y
        K[_ESO_L:_ESO_L + 3] = eso_gains(g.omega_e1)
        tri = _triangle_mounts(act.mounting) if hasattr(act, "cylinders") else None
        if tri is not None and len(tri) != n:
            tri = None
        K[_TRIANGLE] = float(tri is not None)
        KC = np.zeros((_KC_ROWS, n))
        KC[_CYL] = np.asarray(act.A1, float)
        KC[_CYL + 1] = np.asarray(act.A2, float)
        if tri is not None:
            for i, (m, c) in enumerate(zip(tri, act.cylinders)):
                KC[_MOUNT:_MOUNT + 5, i] = m
                KC[_CYL:_CYL + 8, i] = CylinderParams(
                    float(c.A1), float(c.A2), float(c.V01), float(c.V02), float(c.x_ref),
                    float(c.stroke), float(c.k_stop), float(c.d_stop))
        KC[_VALVE_K] = np.asarray(act.k, float)
        KC[_P_S] = np.asarray(act.P_s, float)
        KC[_P_R] = np.asarray(act.P_r, float)
        KC[_C0] = np.broadcast_to(np.asarray(act.C0, float), (n,))
        u_max = np.broadcast_to(np.asarray(act.u_max, float), (n,)) \
            if hasattr(act, "u_max") else np.full(n, g.u_max)
        KC[_U_MAX] = np.minimum(u_max, g.u_max)
        KC[_RHO] = self.rho if self.mode == "FTC" else np.inf
        for a in (K, KC):
            a.setflags(write=False)
        return K, KC

    def _mount_terms(self, q):
        """J_a, dJ_a/dq (diagonals), V_1, V_2 at q: :func:`mount_terms` over the triangle mounts
        when the mounting has them (the compiled tick's path), else the actuator object."""
        q = np.asarray(q, dtype=float)
        if self._K[_TRIANGLE] == 0.0:
            V_1, V_2 = self.act.volumes(q)
            return (np.asarray(self.act.jacobian(q), float),
                    mounting_jacobian_prime(self.act.mounting, q), V_1, V_2)
        KC = self._KC
        out = np.empty((4, self.n))
        for j in range(self.n):
            mount = TriangleMountParams(*KC[_MOUNT:_MOUNT + 5, j].tolist())
            cyl = CylinderParams(*KC[_CYL:_CYL + 8, j].tolist())
            out[:, j] = mount_terms(mount, cyl, float(q[j]))
        return out[0], out[1], out[2], out[3]

    @property
    def log_signals(self) -> tuple[Signal, ...]:
        """The declarations of the logs (:func:`ftc_log_signals`)."""
        return ftc_log_signals(self.n)

    # -- state ---------------------------------------------------------------------------------
    @property
    def state(self) -> FTCState | None:
        """The live state (None before :meth:`reset`); ``copy.deepcopy`` it to keep a
        checkpoint, assign one to restore it."""
        return self._state

    @state.setter
    def state(self, value: FTCState) -> None:
        d = self.diff
        if not isinstance(value, FTCState) or value.n != self.n or \
                (value.order_q, value.order_x3) != (d.order_q, d.order_x3):
            raise ParameterError(f"state must be an FTCState of this controller (n = {self.n}, "
                                 f"orders {d.order_q}, {d.order_x3}), got {value!r}; take it "
                                 "from controller.state after reset()")
        self._state = value.copy()

    def __getstate__(self):
        st = self.__dict__.copy()
        del st["_tick"]
        return st

    def __setstate__(self, st) -> None:
        self.__dict__.update(st)
        for a in (self._K, self._KC):         # copies come back writeable: same types as built
            a.setflags(write=False)
        self._tick = _Tick(self.model, self._K, self._KC, self.n, self.compiled, self.native)

    # -- the controller ------------------------------------------------------------------------
    def reset(self, t0: float, y0) -> None:
        n = self.n
        q0 = as_vector("y0['q']", y0["q"], n)
        P1 = as_vector("y0['P1']", y0["P1"], n)
        P2 = as_vector("y0['P2']", y0["P2"], n)
        if self.velocity_source == "measured":
            as_vector("y0['v']", y0["v"], n)
        x3 = load_force(self._KC[_CYL], self._KC[_CYL + 1], P1, P2)
        self._ref_into, self._ref = self._checked_reference(t0)
        self._state = FTCState.initial(q0, x3, self.diff.order_q, self.diff.order_x3,
                                       1.0 if self.mode == "BCA" else 0.0)

    def _checked_reference(self, t0: float):
        """How the tick reads the reference: ``(into, call)``. ``into`` is
        ``reference.into(t, out)`` if the reference has it (it writes q_d .. q_d_dddot as the
        rows of ``out`` (4, n), without allocating; checked equal to ``reference(t0)``), else
        None; ``call`` is the reference itself if it returns four float arrays (n,), else a
        wrapper that converts its output (the compiled tick reads the arrays as they are)."""
        r = self.reference(t0)
        into = getattr(self.reference, "into", None)
        if callable(into):
            R = np.full((4, self.n), np.nan)
            into(t0, R)
            try:
                same = np.array_equal(R, np.asarray(r, dtype=float))
            except (TypeError, ValueError):
                same = False
            if not same:
                raise ParameterError(f"reference.into({t0:g}, out) wrote {R.tolist()} but "
                                     f"reference({t0:g}) returns {r!r}: both forms must give "
                                     "the same (q_d, q_d_dot, q_d_ddot, q_d_dddot)")
            return into, self.reference
        try:
            ok = len(r) == 4 and all(isinstance(x, np.ndarray) and x.dtype == np.float64
                                     and x.shape == (self.n,) for x in r)
        except TypeError:
            ok = False
        if ok:
            return None, self.reference
        try:
            [as_vector(f"reference({t0:g})[{i}]", x, self.n) for i, x in enumerate(r)]
        except TypeError:
            raise ParameterError(f"reference({t0:g}) returned {r!r}: it must return "
                                 f"(q_d, q_d_dot, q_d_ddot, q_d_dddot), each of shape ({self.n},)")
        if len(r) != 4:
            raise ParameterError(f"reference({t0:g}) returned {len(r)} arrays: it must return "
                                 "(q_d, q_d_dot, q_d_ddot, q_d_dddot)")
        return None, _ConvertedReference(self.reference, self.n)

    def step(self, t: float, y):
        """One controller period at time ``t`` [s] with the measurement ``y`` (``q``, ``P1``,
        ``P2``; ``v`` for ``velocity_source="measured"``): returns ``(u, logs)``, u (n,) [V]
        saturated, logs the signals of :data:`LOG_KEYS` (module table). Both are new arrays
        at every call (rows of one array allocated per tick)."""
        st = self._state
        if st is None:
            raise ParameterError("BacksteppingFTC.step() was called before reset(): call "
                                 "controller.reset(t0, y0) with the first measurement first "
                                 "(hydrobs.sim.simulate does this)")
        tk = self._tick
        q = np.asarray(y["q"], dtype=float)
        P1 = np.asarray(y["P1"], dtype=float)
        P2 = np.asarray(y["P2"], dtype=float)
        v_in = np.asarray(y["v"], dtype=float) if tk.measured_velocity else q
        if self._ref_into is not None:
            self._ref_into(t, tk.R)
            q_d, q_d_dot, q_d_ddot, q_d_dddot = tk.R_rows
        else:
            q_d, q_d_dot, q_d_ddot, q_d_dddot = self._ref(t)
        if not tk.triangle:
            tk.W[_W_J], tk.W[_W_JP], tk.W[_W_V1], tk.W[_W_V2] = self._mount_terms(q)
        out = np.empty((_LOG_ROWS, self.n))
        if tk.fused is not None:
            if self._ref_into is None:
                tk.R[0], tk.R[1], tk.R[2], tk.R[3] = q_d, q_d_dot, q_d_ddot, q_d_dddot
            tk.fused(tk.body.handle, t, q, P1, P2, v_in, tk.R, self._K, self._KC, st.data,
                     tk.W, tk.B, out)
            return out[_L_U], LogRows(LOG_KEYS, out[:_L_U])
        tk.head(t, q, P1, P2, v_in, q_d, q_d_dot, q_d_ddot, q_d_dddot, self._K, self._KC,
                st.data, tk.W)
        a_model = pin.aba(self.model, tk.data_aba, q, tk.v_bar, tk.tau)
        pin.computeRNEADerivatives(self.model, tk.data_rnea, q, tk.v_bar, tk.beta)
        tk.tail(a_model, tk.tau_beta, tk.dtau_dq, tk.dtau_dv, tk.M, self._K, self._KC, st.data,
                tk.W, out)
        return out[_L_U], LogRows(LOG_KEYS, out[:_L_U])

    def params(self):
        g = self.gains
        return {"controller": "BacksteppingFTC", "name": self.name, "mode": self.mode,
                "k_1": g.k_1, "k_2": g.k_2, "k_3": g.k_3, "omega_e1": g.omega_e1,
                "omega_e2": g.omega_e2, "Gamma": g.Gamma, "u_max": g.u_max, "dt": self.dt,
                "rho": None if self.rho is None else self.rho.tolist(), "t_arm": self.t_arm,
                "levant": {"order_q": self.diff.order_q, "L_q": self.diff.L_q,
                           "order_x3": self.diff.order_x3, "L_x3": self.diff.L_x3},
                "discretization": "explicit Euler (observers, differentiators, identification)"}


#: the step that :meth:`BacksteppingFTC.compiled_step` compiles
_OWN_STEP = BacksteppingFTC.step
