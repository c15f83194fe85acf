"""Proposed ESO-based contouring controller with a barrier Lyapunov function (eqs. 5.15-5.33).

Normal (contouring) channel, ``eps_n_ddot = u_3n + d_n`` (5.17), prescribed bound
``|eps_n(t)| < k_n(t)`` (5.18) with ``k_n(t) = (k_0 - k_inf) exp(-rate t) + k_inf``:

    u_3n     = alpha_dot - w eps_n / (k_n^2 - eps_n^2) + k_2 z              (5.19)
    z        = alpha - eps_n_dot
    alpha    = -(k_1 + lambda_n(t)) eps_n                                    (5.22)
    lambda_n = sqrt( (k_n_dot / k_n)^2 + beta )

``alpha_dot = -lambda_n_dot eps_n - (k_1 + lambda_n) eps_n_dot`` with ``lambda_n_dot =
(k_n_dot/k_n) d/dt(k_n_dot/k_n) / lambda_n``, ``d/dt(k_n_dot/k_n) = (k_n_ddot k_n -
k_n_dot^2)/k_n^2`` (analytic; ``eps_n_dot`` from the ESO velocities).

Barrier weight ``w`` [m^2/s^2]: the term ``eps_n/(k_n^2 - eps_n^2)`` has units 1/m, it is added to
an acceleration; the thesis writes no weight, i.e. ``w = 1 m^2/s^2`` in SI (default). Guard
(:class:`BarrierTerm`): ``"none"`` evaluates (5.19) literally (outside the bound the term changes
sign and pushes the error outward, as the continuous-time proof never needs to consider);
``"clip"`` evaluates the term at ``clip(eps_n, -rho k_n, rho k_n)``, so it stays finite, its
incremental gain is capped at ``w (1 + rho^2) / (k_n^2 (1 - rho^2)^2)`` and it always points
inward. ``"clip"`` is a named variant, not the thesis's law.

Tangential and orientation channels (5.32-5.33): ``u_3i = -k_di eps_i_dot - k_pi eps_i``,
``i = t, phi``.

Cylinder forces from ``u3`` by the decoupled law (5.15) of :mod:`hydrobs.control.task_frame`,
with ``v_hat`` and ``tau_f_hat = -M(q) x3_hat`` from the ESO of eqs. 5.10-5.12 (the core
:func:`hydrobs.estimation.eso.eso_step`, Euler at the controller period, known acceleration
``M^-1 (J_a^T u_sat - C(q, v_hat) v_hat - G(q))``; ``u_sat`` = the commanded force clipped at
the known limits of eq. 5.39, the force the plant will apply).

Order inside one controller period ``t_k``: estimates ``(v_hat_k, x3_hat_k)`` are the ESO state
predicted at the previous period (Euler step from ``t_{k-1}``); compute ``u_k``; then advance the
ESO with ``(q_k, u_sat_k)``.

Laws and hot path: (5.18)-(5.19) are the jitable scalar laws :func:`prescribed_bound`,
:func:`barrier_value` and :func:`blf_normal_terms` (:class:`PrescribedBound`,
:class:`BarrierTerm` and :func:`blf_normal_law` call them), (5.33) is
:func:`tangential_angular_pd`. One controller period (:meth:`TaskFrameContouringController.step`)
is four Pinocchio calls on the controller's own data at ``(q, v_hat)`` (``computeAllTerms``,
the tip's placement, frame Jacobian and drift acceleration: M, C v + G, J, r, J_dot v;
:class:`hydrobs.control._kernels.TaskTerms`) and one compiled kernel, :func:`contouring_tick`,
which evaluates the reference generator (:func:`~hydrobs.control.surface_flattening.surface_flattening_sample`),
the errors (5.13), the normal law, (5.33), the decoupled law (5.15), the saturation and the
ESO step with these laws; DCC first updates its filtered difference
(:func:`~hydrobs.estimation.filtered_difference.filtered_difference`) in a small kernel, since
Pinocchio needs its velocity. ``contouring_tick.py_func`` is the uncompiled reference.

Symbols
-------
==============  ====================  ============================================
thesis          code                  meaning [unit]
==============  ====================  ============================================
k_n(t)          ``PrescribedBound``   contouring bound [m]
k_1, k_2        ``k1``, ``k2``        backstepping gains [1/s]
beta (beta_1)   ``beta``              constant of lambda_n [1/s^2] (Table 5-3: 0.1)
lambda_n        ``lambda_n``          [1/s]
alpha, z        ``alpha``, ``z``      virtual control and its error [m/s]
k_pt, k_dt      ``k_pt``, ``k_dt``    tangential PD [1/s^2, 1/s]
k_pphi, k_dphi  ``k_pphi``, ``k_dphi``  orientation PD [1/s^2, 1/s]
omega_e         ``omega_e``           ESO bandwidth [rad/s] (Table 5-3: 200)
==============  ====================  ============================================
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Mapping, NamedTuple

import numpy as np
import pinocchio as pin

from .._jit import entry_point, jitable, kernel
from .._validation import as_vector, check_positive, check_range
from ..actuators.excavator_laws import ExcavatorLinkageParams, linkage_jacobian_diagonal
from ..errors import ParameterError
from ..estimation.discretization import (METHODS, chain_matrices, chain_observer_update,
                                         check_method, check_stable_bandwidth)
from ..estimation.eso import eso_error_matrix
from ..estimation.filtered_difference import filtered_difference, filtered_difference_gain
from ..contracts import Controller, LogRows, Signal
from ..contracts.controller import RowState, assign_state
from ._kernels import Rebound, TaskTerms, matvec, solve_square, task_coordinates
from .surface_flattening import SurfaceFlatteningReference, surface_flattening_sample
from .task_frame import TaskFrame, decoupled_input_law

#: Cylinder force limits of eq. 5.39 / Table 5-2 text [N]: boom, arm, bucket.
THESIS_FORCE_LIMITS = (50e3, 50e3, 40e3)


# ----------------------------------------------------------------------------- laws
@jitable
def prescribed_bound(t, k_0, k_inf, rate):
    """(k_n, k_n_dot, k_n_ddot) of ``k_n(t) = (k_0 - k_inf) exp(-rate t) + k_inf`` (5.18)."""
    e = (k_0 - k_inf) * math.exp(-rate * t)
    return e + k_inf, -rate * e, rate ** 2 * e


@jitable
def barrier_value(eps_n, k_n, weight, clip, rho):
    """The barrier term ``w eps_n / (k_n^2 - eps_n^2)`` of (5.19); ``clip`` (1.0) evaluates it
    at eps_n clipped to +-rho k_n (see :class:`BarrierTerm`); +-inf on the bound itself."""
    e = eps_n
    if clip != 0.0:
        lim = rho * k_n
        e = min(max(e, -lim), lim)
    den = k_n * k_n - e * e
    if den == 0.0:
        return math.copysign(math.inf, e) * weight
    return weight * e / den


@jitable
def blf_normal_terms(t, eps_n, eps_n_dot, k_0, k_inf, rate, k1, k2, beta, weight, clip, rho):
    """(u3n, alpha, alpha_dot, z, barrier, lambda_n, k_n) of the contouring law (5.19)."""
    k, kd, kdd = prescribed_bound(t, k_0, k_inf, rate)
    rho_k = kd / k
    rho_k_dot = (kdd * k - kd * kd) / (k * k)
    lam = math.sqrt(rho_k * rho_k + beta)
    lam_dot = rho_k * rho_k_dot / lam
    alpha = -(k1 + lam) * eps_n
    alpha_dot = -lam_dot * eps_n - (k1 + lam) * eps_n_dot
    z = alpha - eps_n_dot
    b = barrier_value(eps_n, k, weight, clip, rho)
    return alpha_dot - b + k2 * z, alpha, alpha_dot, z, b, lam, k


@jitable
def tangential_angular_pd(eps_i, eps_i_dot, k_p, k_d):
    """``u_3i = -k_di eps_i_dot - k_pi eps_i`` (5.33)."""
    return -k_d * eps_i_dot - k_p * eps_i


# ----------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class PrescribedBound:
    """``k_n(t) = (k_0 - k_inf) exp(-rate t) + k_inf`` (Table 5-3).

    Attributes
    ----------
    k_0 : float
        Bound at t = 0 [m] (0.2).
    k_inf : float
        Final bound [m] (0.005).
    rate : float
        Decay rate [1/s] (5).
    """

    k_0: float = 0.2
    k_inf: float = 0.005
    rate: float = 5.0

    def __post_init__(self) -> None:
        check_positive("k_inf", self.k_inf, "m")
        check_positive("k_0", self.k_0, "m")
        check_positive("rate", self.rate, "1/s")
        if self.k_0 < self.k_inf:
            raise ParameterError(f"k_0 = {self.k_0:g} m must be >= k_inf = {self.k_inf:g} m "
                                 "(the bound shrinks)")

    def value(self, t):
        """k_n(t) [m] (t a number or an array)."""
        ta = np.asarray(t, dtype=float)
        out = np.array([prescribed_bound(float(x), self.k_0, self.k_inf, self.rate)[0]
                        for x in ta.ravel()])
        return out.reshape(ta.shape) if ta.ndim else out[0]

    def derivatives(self, t: float) -> tuple[float, float, float]:
        """(k_n, k_n_dot, k_n_ddot) at t."""
        return prescribed_bound(float(t), self.k_0, self.k_inf, self.rate)


@dataclass(frozen=True)
class ContouringGains:
    """Gains of the decoupled contouring controllers (Table 5-3, same for DCC, ESO-DCC and the
    proposed controller).

    Attributes
    ----------
    k1, k2 : float
        Backstepping gains of the normal channel [1/s] (120, 150).
    k_pt, k_dt : float
        Tangential PD [1/s^2], [1/s] (5000, 500).
    k_pphi, k_dphi : float
        Orientation PD [1/s^2], [1/s] (15000, 2000).
    """

    k1: float = 120.0
    k2: float = 150.0
    k_pt: float = 5000.0
    k_dt: float = 500.0
    k_pphi: float = 15000.0
    k_dphi: float = 2000.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k_pt", "k_dt", "k_pphi", "k_dphi"):
            check_positive(name, getattr(self, name))


@dataclass(frozen=True)
class BarrierTerm:
    """How the barrier term ``w eps_n / (k_n^2 - eps_n^2)`` of (5.19) is evaluated.

    Attributes
    ----------
    weight : float
        ``w`` [m^2/s^2]; the thesis's law as printed in SI is ``w = 1``.
    guard : str
        ``"none"`` (literal 5.19) or ``"clip"`` (evaluate at ``eps_n`` clipped to
        ``+-rho k_n``).
    rho : float
        Clip ratio in (0, 1) for ``guard="clip"``.
    """

    weight: float = 1.0
    guard: str = "none"
    rho: float = 0.9

    def __post_init__(self) -> None:
        check_positive("weight", self.weight, "m^2/s^2")
        if self.guard not in ("none", "clip"):
            raise ParameterError(f"guard = {self.guard!r}; use 'none' (eq. 5.19 as printed) or "
                                 "'clip' (the term evaluated inside rho k_n)")
        check_range("rho", self.rho, 1e-6, 1.0 - 1e-9, hint="rho must lie in (0, 1)")

    @property
    def clip(self) -> float:
        """1.0 for ``guard="clip"``, else 0.0 (the laws' flag)."""
        return 1.0 if self.guard == "clip" else 0.0

    def __call__(self, eps_n: float, k_n: float) -> float:
        return barrier_value(float(eps_n), float(k_n), float(self.weight), self.clip,
                             float(self.rho))


# ----------------------------------------------------------------------------- pure laws
class BLFTerms(NamedTuple):
    """Terms of (5.19) at one sample."""

    u3n: float
    alpha: float
    alpha_dot: float
    z: float
    barrier: float
    lambda_n: float
    k_n: float


def blf_normal_law(t: float, eps_n: float, eps_n_dot: float, bound: PrescribedBound,
                   k1: float, k2: float, beta: float, barrier: BarrierTerm) -> BLFTerms:
    """The contouring law (5.19) at time ``t`` (pure function, see module docstring)."""
    return BLFTerms(*blf_normal_terms(float(t), float(eps_n), float(eps_n_dot), bound.k_0,
                                      bound.k_inf, bound.rate, float(k1), float(k2),
                                      float(beta), float(barrier.weight), barrier.clip,
                                      float(barrier.rho)))


# ----------------------------------------------------------------------------- the tick
#: normal-channel laws of :func:`contouring_tick`
LAW_BLF, LAW_BACKSTEPPING, LAW_GIVEN = 0.0, 1.0, 2.0


class ContouringConstants(NamedTuple):
    """The scalar settings of :func:`contouring_tick` (packed into one float array)."""

    dt: float                  # controller period [s]
    difference: float          # 1.0: velocities from the filtered difference (DCC)
    compensate: float          # 1.0: feed forward tau_f_hat = -M x3_hat
    law: float                 # LAW_BLF, LAW_BACKSTEPPING or LAW_GIVEN
    k1: float
    k2: float
    k_pt: float
    k_dt: float
    k_pphi: float
    k_dphi: float
    cross_weight: float        # the 1 of -eps_n in (5.41) [1/s^2]
    k_0: float                 # prescribed bound [m, m, 1/s]
    k_inf: float
    rate: float
    beta: float                # of lambda_n [1/s^2]
    weight: float              # barrier weight [m^2/s^2]
    clip: float                # 1.0: clipped barrier
    rho: float
    lim1: float                # force limits of eq. 5.39 [N]
    lim2: float
    lim3: float
    ref_law: float             # 1.0: evaluate the surface-flattening generator in the kernel
    u3n_given: float           # normal-channel input for LAW_GIVEN [m/s^2]
    errors_only: float         # 1.0: compute errors and logs only, keep the state


@jitable
def contouring_constants(C):
    """The :class:`ContouringConstants` record of its packed array."""
    return ContouringConstants(C[0], C[1], C[2], C[3], C[4], C[5], C[6], C[7], C[8], C[9],
                               C[10], C[11], C[12], C[13], C[14], C[15], C[16], C[17], C[18],
                               C[19], C[20], C[21], C[22], C[23])


@jitable
def _linkage(P):
    return ExcavatorLinkageParams(P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8], P[9],
                                  P[10], P[11], P[12], P[13], P[14])


#: layout of the controller state X: ESO x1_hat, x2_hat, x3_hat, then q_prev, v_f (3 each)
_X1, _X2, _X3, _QP, _VF = 0, 3, 6, 9, 12
#: output rows of :func:`contouring_tick`: the logged vectors of _VEC_KEYS, u, then
#: (k_n, margin, alpha), (z, barrier, lambda_n), (eps_n, eps_n_dot, 0)
_VEC_KEYS = ("eps", "eps_dot", "u3", "q_hat", "v_hat", "x3_hat", "tau_f_hat", "r_d", "q_d")
_SCALAR_KEYS = ("k_n", "margin", "alpha", "z", "barrier", "lambda_n")
_OUT_ROWS = 13
#: the logs as the parts of the tick's output rows (LogRows): the vectors, p_d (the first two
#: entries of r_d's row), the scalars (rows 10 and 11 in order)
_LOG_KEYS = _VEC_KEYS + ("p_d",) + _SCALAR_KEYS
_LOG_INDEX = tuple((j, slice(None)) for j in range(len(_VEC_KEYS))) + ((7, slice(0, 2)),) + \
    tuple((10 + j // 3, j % 3) for j in range(len(_SCALAR_KEYS)))

#: per-component units of the task-frame vectors (normal, tangential, orientation)
_TASK_UNIT = "(m, m, rad)"


def contouring_log_signals() -> tuple[Signal, ...]:
    """The declarations of the logs of :class:`TaskFrameContouringController` and its
    subclasses (a vector's unit in parentheses gives each component's)."""
    return (
        Signal("eps", (3,), _TASK_UNIT, "\\varepsilon", "task-frame errors (eps_n, eps_t, "
               "eps_phi) (5.13)", "contour_error"),
        Signal("eps_dot", (3,), "(m/s, m/s, rad/s)", "\\dot{\\varepsilon}",
               "rates of the task-frame errors"),
        Signal("u3", (3,), "(m/s^2, m/s^2, rad/s^2)", "u_3", "task-frame acceleration "
               "command (5.16)"),
        Signal("q_hat", (3,), "rad", "\\hat{x}_1", "ESO joint-angle estimate"),
        Signal("v_hat", (3,), "rad/s", "\\hat{x}_2", "joint velocities used (ESO or "
               "filtered difference)", "joint_velocity_estimate"),
        Signal("x3_hat", (3,), "rad/s^2", "\\hat{x}_3", "ESO lumped disturbance (5.11)"),
        Signal("tau_f_hat", (3,), "N m", "\\hat{\\tau}_f", "disturbance torque estimate "
               "-M x3_hat (5.12)", "disturbance_estimate"),
        Signal("r_d", (3,), _TASK_UNIT, "r_d", "task reference (x, y, phi)"),
        Signal("q_d", (3,), "rad", "q_d", "joint reference of the generator",
               "joint_reference"),
        Signal("p_d", (2,), "m", "p_d", "tip position reference (x, y), thesis plane",
               "task_reference"),
        Signal("k_n", (), "m", "k_n", "prescribed contouring bound (5.18)", "contour_bound"),
        Signal("margin", (), "m", "k_n - |eps_n|", "distance to the bound"),
        Signal("alpha", (), "m/s", "\\alpha", "virtual control of the normal channel"),
        Signal("z", (), "m/s", "z", "velocity error alpha - eps_n_dot"),
        Signal("barrier", (), "m/s^2", "w eps_n/(k_n^2 - eps_n^2)", "barrier term of (5.19) "
               "(0 without a barrier)"),
        Signal("lambda_n", (), "1/s", "\\lambda_n", "time-varying gain of (5.22) (0 "
               "without a barrier)"),
    )


class ContouringState(RowState):
    """State of :class:`TaskFrameContouringController`: ``data`` (15,), fields x1_hat [rad],
    x2_hat [rad/s], x3_hat [rad/s^2] (ESO), q_prev [rad] (last angle), v_f [rad/s] (filtered
    difference), 3 entries each."""

    FIELDS = (("x1_hat", slice(0, 3)), ("x2_hat", slice(3, 6)), ("x3_hat", slice(6, 9)),
              ("q_prev", slice(9, 12)), ("v_f", slice(12, 15)))


@kernel
def difference_estimates(q, X, a, dt):
    """DCC / PD-CCC velocity: v_f <- filtered difference of q (first-order low-pass pole a),
    q_prev <- q (state layout of :func:`contouring_tick`)."""
    for i in range(3):
        X[_VF + i] = filtered_difference(X[_VF + i], q[i], X[_QP + i], dt, a)
        X[_QP + i] = q[i]


@kernel
def contouring_tick(t, q, M, nle, J6, p, acc6, X, R, C, T, Phi, g_a, g_y, LP, R_law,
                    task_map, phi0, S, out):
    """One period of the task-frame contouring controllers (5.13-5.19, 5.33, 5.41, ESO
    5.10-5.12), see :class:`TaskFrameContouringController`. Inputs: t, the measured q, the
    rigid-body terms at (q, v_hat) (M, nle, the tip's frame Jacobian J6, position p and drift
    acceleration acc6), the state X (updated in place), the reference sample R (18,: written
    here when ``ref_law``, else given), constants C, T, the ESO matrices, the linkage record
    LP, the generator's constants R_law and the task map. Writes the output rows ``out``
    (13, 3) (u in row 9)."""
    c = contouring_constants(C)
    n = 3
    q_hat = np.empty(n)
    v_hat = np.empty(n)
    x3_hat = np.empty(n)
    for i in range(n):
        if c.difference != 0.0:
            q_hat[i] = q[i]
            v_hat[i] = X[_VF + i]
            x3_hat[i] = 0.0
        else:
            q_hat[i] = X[_X1 + i]
            v_hat[i] = X[_X2 + i]
            x3_hat[i] = X[_X3 + i]
    if c.ref_law != 0.0:
        surface_flattening_sample(t, R_law[0], R_law[1], R_law[2], R_law[3], R_law[4],
                                  R_law[5], R_law[6], R_law[7], R_law[8], R_law[9], R_law[10], R)
    J, r, jdv = task_coordinates(J6, p, acc6, q, task_map, phi0, S)
    e = np.empty(n)
    for i in range(n):
        e[i] = R[9 + i] - r[i]
    eps = matvec(T, e)
    Jv = matvec(J, v_hat)
    for i in range(n):
        e[i] = R[12 + i] - Jv[i]
    eps_dot = matvec(T, e)
    # the normal channel (5.19) or (5.41)
    k_n = prescribed_bound(t, c.k_0, c.k_inf, c.rate)[0]
    if c.law == LAW_BLF:
        u3n, alpha, _, z, bar, lam, _ = blf_normal_terms(
            t, eps[0], eps_dot[0], c.k_0, c.k_inf, c.rate, c.k1, c.k2, c.beta, c.weight,
            c.clip, c.rho)
    elif c.law == LAW_BACKSTEPPING:
        u3n, alpha, z = backstepping_normal_law(eps[0], eps_dot[0], c.k1, c.k2, c.cross_weight)
        bar, lam = 0.0, 0.0
    else:
        u3n, alpha, z, bar, lam = c.u3n_given, math.nan, math.nan, math.nan, math.nan
    u3 = np.empty(n)
    u3[0] = u3n
    u3[1] = tangential_angular_pd(eps[1], eps_dot[1], c.k_pt, c.k_dt)
    u3[2] = tangential_angular_pd(eps[2], eps_dot[2], c.k_pphi, c.k_dphi)
    tau_f_hat = np.zeros(n)
    if c.compensate != 0.0:
        Mx3 = matvec(M, x3_hat)
        for i in range(n):
            tau_f_hat[i] = -Mx3[i]
    ja = linkage_jacobian_diagonal(_linkage(LP), q[0], q[1], q[2])
    J_a = np.zeros((n, n))
    for i in range(n):
        J_a[i, i] = ja[i]
    rdd = np.empty(n)
    for i in range(n):
        rdd[i] = R[15 + i]
    u = decoupled_input_law(M, nle, tau_f_hat, J, jdv, T, u3, rdd, J_a)
    if c.errors_only == 0.0 and c.difference == 0.0:
        lim = (c.lim1, c.lim2, c.lim3)
        w = np.empty(n)
        for i in range(n):
            u_sat = min(max(u[i], -lim[i]), lim[i])
            w[i] = ja[i] * u_sat - nle[i]
        a_known = solve_square(M, w)           # M^-1 (J_a^T u_sat - C v_hat - G)
        o = np.empty(3)
        for i in range(n):
            chain_observer_update((X[_X1 + i], X[_X2 + i], X[_X3 + i]), q[i], a_known[i], Phi,
                                  g_a, g_y, o)
            X[_X1 + i] = o[0]
            X[_X2 + i] = o[1]
            X[_X3 + i] = o[2]
    for i in range(n):
        out[0, i] = eps[i]
        out[1, i] = eps_dot[i]
        out[2, i] = u3[i]
        out[3, i] = q_hat[i]
        out[4, i] = v_hat[i]
        out[5, i] = x3_hat[i]
        out[6, i] = tau_f_hat[i]
        out[7, i] = R[9 + i]           # r_d
        out[8, i] = R[i]               # q_d
        out[9, i] = u[i]
    out[10, 0] = k_n
    out[10, 1] = k_n - abs(eps[0])
    out[10, 2] = alpha
    out[11, 0] = z
    out[11, 1] = bar
    out[11, 2] = lam
    out[12, 0] = eps[0]
    out[12, 1] = eps_dot[0]
    out[12, 2] = 0.0


# ----------------------------------------------------------------------------- controllers
class TaskFrameContouringController(Rebound, Controller):
    """Common frame of DCC, ESO-DCC and the proposed controller: eqs. 5.13-5.16 with 5.33.

    Subclasses give the normal-channel law :meth:`normal_law` (the proposed controller's
    (5.19) and DCC's (5.41) run inside the compiled tick; any other law is called from Python
    between two kernel calls).

    Parameters
    ----------
    robot : Manipulator
        Nominal rigid-body model (``hydrobs.load_robot("mini_excavator")``), task (x, y, phi).
    linkage : ExcavatorLinkage
        Cylinder geometry (J_a of eq. 5.6).
    reference : callable t -> ReferenceSample
        The trajectory generator (:class:`~hydrobs.control.surface_flattening.SurfaceFlatteningReference`,
        evaluated inside the kernel; any other callable is evaluated in Python).
    theta : float
        Slope of the target surface [rad] (the frame of eq. 5.14).
    gains : ContouringGains
    dt : float
        Controller period [s].
    velocity : {"eso", "difference"}
        Source of the joint velocities: the ESO (5.11) or a first-order filtered backward
        difference (DCC).
    compensate : bool
        Feed forward ``tau_f_hat`` of the ESO (False: DCC, no disturbance compensation).
    omega_e : float
        ESO bandwidth [rad/s] (Table 5-3: 200).
    discretization : {"euler", "rk4", "zoh"}
        How the ESO (5.11) is run at the period ``dt``
        (:mod:`hydrobs.estimation.discretization`): explicit Euler (the default, a sampled
        controller's literal form, stable for ``omega_e dt < 2``) or the exact zero-order-hold
        transition ``"zoh"`` (stable at every bandwidth).
    velocity_filter : float
        Bandwidth [rad/s] of the filtered difference (``velocity="difference"``), or ``inf``
        for a plain backward difference.
    force_limits : (3,) [N]
        Saturation limits of eq. 5.39 the controller knows (for the ESO's input).
    bound : PrescribedBound
        The prescribed contouring bound k_n(t); logged (``k_n``, ``margin = k_n - |eps_n|``) for
        every controller so they can be compared against it; only the BLF law uses it.
    """

    name = "task-frame contouring"
    #: the normal law run inside the kernel (LAW_BLF, LAW_BACKSTEPPING) or LAW_GIVEN
    _law = LAW_GIVEN

    def __init__(self, robot, linkage, reference, theta: float, gains: ContouringGains | None = None,
                 *, dt: float = 1e-3, velocity: str = "eso", compensate: bool = True,
                 omega_e: float = 200.0, velocity_filter: float = 500.0,
                 force_limits=THESIS_FORCE_LIMITS, bound: PrescribedBound | None = None,
                 discretization: str = "euler") -> None:
        self.robot = robot
        self.bound = bound if bound is not None else PrescribedBound()
        self.linkage = linkage
        self.reference = reference
        self.frame = TaskFrame(theta)
        self.gains = gains if gains is not None else ContouringGains()
        self.dt = check_positive("dt", dt, "s")
        if velocity not in ("eso", "difference"):
            raise ParameterError(f"velocity = {velocity!r}; use 'eso' or 'difference'")
        if compensate and velocity != "eso":
            raise ParameterError("compensate=True needs the ESO (velocity='eso'): the lumped "
                                 "disturbance estimate comes from the ESO")
        self.velocity = velocity
        self.compensate = bool(compensate)
        self.omega_e = check_positive("omega_e", omega_e, "rad/s")
        self.discretization = check_method(discretization, METHODS, "ESO")
        if velocity == "eso":
            check_stable_bandwidth(self.omega_e, self.dt, self.discretization, eso_error_matrix,
                                   "ESO", " (omega_e of the contouring controller)")
        self.velocity_filter = float(velocity_filter)
        if not self.velocity_filter > 0:
            raise ParameterError(f"velocity_filter = {velocity_filter!r} rad/s must be > 0 "
                                 "(inf for a plain backward difference)")
        self.force_limits = as_vector("force_limits", force_limits, 3)
        if np.any(self.force_limits <= 0):
            raise ParameterError(f"force_limits = {self.force_limits.tolist()} N must be > 0")
        if getattr(robot, "nv", None) != 3 or getattr(robot, "task_dim", None) != 3:
            raise ParameterError(f"robot {getattr(robot, 'name', robot)!r} must have 3 joints and "
                                 "a (x, y, phi) task; use hydrobs.load_robot('mini_excavator')")
        self._terms = TaskTerms(robot)
        self._X = np.zeros(15)
        self._a_filter = filtered_difference_gain(self.velocity_filter, self.dt)
        self._Phi, self._g_a, self._g_y = chain_matrices(3, self.omega_e, self.dt,
                                                         self.discretization)
        self._LP = np.array(tuple(ExcavatorLinkageParams.from_linkage(linkage)))
        self._ref_law = isinstance(reference, SurfaceFlatteningReference)
        self._R_law = np.array(reference.law_constants() if self._ref_law else (0.0,) * 11)
        self._R = np.zeros(18)
        self._T = np.ascontiguousarray(self.frame.T)
        self._difference = velocity == "difference"
        # the kernel runs the normal law of the class that declares it (``_law``) unless a
        # subclass overrides normal_law: then that Python method is called (LAW_GIVEN)
        mro = type(self).__mro__
        law_owner = next(k for k in mro if "_law" in k.__dict__)
        method_owner = next(k for k in mro if "normal_law" in k.__dict__)
        self._law_code = self._law if law_owner is method_owner else LAW_GIVEN
        self._ready = False
        self._bind()

    _UNBOUND = ("_v_view", "_tail", "_tick", "_pre")

    def _bind(self) -> None:
        """The velocity view handed to Pinocchio, the kernel's fixed arguments and (once
        compiled) the entry points."""
        X = self._X
        self._v_view = X[_VF:_VF + 3] if self.velocity == "difference" else X[_X2:_X2 + 3]
        if self._ready:
            self._prepare(np.array(X[_QP:_QP + 3]))

    # -- state and declarations
    @property
    def state(self) -> ContouringState:
        """The live state (:class:`ContouringState`, views of the array the kernel advances;
        zeros before :meth:`reset`); ``copy.deepcopy`` it to keep a checkpoint, assign one to
        restore it (copied in)."""
        return ContouringState(self._X)

    @state.setter
    def state(self, value: ContouringState) -> None:
        assign_state(self, self._X, value, ContouringState)

    #: the declarations of the logs (:func:`contouring_log_signals`); a subclass whose
    #: :meth:`normal_law` logs other keys extends it
    log_signals = contouring_log_signals()

    # -- hooks
    def normal_law(self, t: float, eps_n: float, eps_n_dot: float) -> tuple[float, dict]:
        raise NotImplementedError

    def check_start(self, t0: float, eps: np.ndarray) -> None:
        """Hook: validate the first error (the BLF controller checks the barrier)."""

    def _normal_constants(self) -> dict:
        """The ContouringConstants entries of the normal law (subclasses)."""
        return {}

    # -- the compiled tick
    def _constants(self, law: float, u3n: float = 0.0, errors_only: bool = False) -> np.ndarray:
        g, b = self.gains, self.bound
        d = dict(dt=self.dt, difference=float(self.velocity == "difference"),
                 compensate=float(self.compensate), law=law, k1=g.k1, k2=g.k2, k_pt=g.k_pt,
                 k_dt=g.k_dt, k_pphi=g.k_pphi, k_dphi=g.k_dphi, cross_weight=1.0, k_0=b.k_0,
                 k_inf=b.k_inf, rate=b.rate, beta=0.0, weight=1.0, clip=0.0, rho=0.5,
                 lim1=self.force_limits[0], lim2=self.force_limits[1],
                 lim3=self.force_limits[2], ref_law=float(self._ref_law), u3n_given=u3n,
                 errors_only=float(errors_only))
        d.update(self._normal_constants())
        return np.array(ContouringConstants(**{k: float(v) for k, v in d.items()}))

    def _tick_args(self, t, q, M, nle, J6, p, acc6, C, out):
        tm = self._terms
        return (float(t), q, M, nle, J6, p, acc6, self._X, self._R, C, self._T, self._Phi,
                self._g_a, self._g_y, self._LP, self._R_law, tm.task_map, tm.phi0, tm.S, out)

    def _fixed_args(self) -> tuple:
        """The tick's arguments after (t, q, M, nle, J6, p, acc6) and before out: all fixed
        objects (arrays updated in place)."""
        tm = self._terms
        return (self._X, self._R, self._C, self._T, self._Phi, self._g_a, self._g_y, self._LP,
                self._R_law, tm.task_map, tm.phi0, tm.S)

    def _prepare(self, q0) -> None:
        """Compile (or load) the kernels for this controller's argument types."""
        self._C = self._constants(self._law_code)
        M, nle, J6, p, acc6 = self._terms.evaluate(q0, self._v_view)
        X_save = self._X.copy()
        self._tick = entry_point(contouring_tick, *self._tick_args(
            0.0, q0, M, nle, J6, p, acc6, self._C, np.empty((_OUT_ROWS, 3))))
        self._pre = entry_point(difference_estimates, q0, self._X, self._a_filter, self.dt)
        self._X[:] = X_save
        self._tail = self._fixed_args()
        self._ready = True

    # -- Controller API
    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        q0 = as_vector("y0['q']", y0["q"], 3)
        ref = self.reference(t0)
        eps = self.frame.T @ (ref.r - self.robot.task_pose(q0))
        self.check_start(t0, eps)
        self._X[:] = 0.0
        self._X[_X1:_X1 + 3] = q0
        self._X[_QP:_QP + 3] = q0
        if not self._ready:
            self._prepare(q0)

    def step(self, t: float, y: Mapping[str, np.ndarray]):
        q = y["q"]
        if not (type(q) is _ND and q.dtype is _F8 and q.shape == (3,) and q.flags.c_contiguous):
            q = np.ascontiguousarray(as_vector("y['q']", q, 3))
        X = self._X
        if self._difference:
            self._pre(q, X, self._a_filter, self.dt)
        if not self._ref_law:
            self._R[:] = np.concatenate([np.asarray(a, dtype=float) for a in _ref_parts(
                self.reference(t))])
        tm = self._terms
        # TaskTerms.evaluate written out: four Pinocchio calls on the controller's own Data
        model, d, fid = tm.model, tm.data, tm.frame_id
        _cat(model, d, q, self._v_view)
        _ufp(model, d, fid)
        J6 = _gfj(model, d, fid, _LWA)
        acc6 = _gca(model, d, fid, _LWA).vector
        M, nle, p = tm.M, tm.nle, tm.p
        out = np.empty((_OUT_ROWS, 3))
        if self._law_code == LAW_GIVEN:
            # errors first (state kept), the Python law, then the period with its u3n
            self._tick(*self._tick_args(t, q, M, nle, J6, p, acc6, self._constants(
                LAW_GIVEN, 0.0, True), out))
            u3n, nlog = self.normal_law(t, float(out[12, 0]), float(out[12, 1]))
            self._tick(*self._tick_args(t, q, M, nle, J6, p, acc6, self._constants(
                LAW_GIVEN, float(u3n)), out))
            logs = dict(LogRows(_LOG_KEYS, out, _LOG_INDEX))
            logs.update(nlog)
            return out[9], logs
        self._tick(t, q, M, nle, J6, p, acc6, *self._tail, out)
        return out[9], LogRows(_LOG_KEYS, out, _LOG_INDEX)

    def params(self) -> dict:
        return {"name": self.name, "theta": self.frame.theta, "gains": asdict(self.gains),
                "dt": self.dt, "velocity": self.velocity, "compensate": self.compensate,
                "omega_e": self.omega_e if self.velocity == "eso" else None,
                "discretization": self.discretization if self.velocity == "eso" else None,
                "velocity_filter": self.velocity_filter if self.velocity == "difference" else None,
                "force_limits": self.force_limits.tolist(), "bound": asdict(self.bound)}


_ND = np.ndarray
_F8 = np.dtype(np.float64)
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_cat, _ufp = pin.computeAllTerms, pin.updateFramePlacement
_gfj, _gca = pin.getFrameJacobian, pin.getFrameClassicalAcceleration


def _ref_parts(ref):
    """(q, qd, qdd, r, rd, rdd) of a reference sample."""
    return ref.q, ref.qd, ref.qdd, ref.r, ref.rd, ref.rdd


class BLFContouringController(TaskFrameContouringController):
    """The proposed controller: ESO + task frame + BLF contouring law (5.19) + PD (5.33).

    Extra parameters: ``bound`` (:class:`PrescribedBound`), ``beta`` (Table 5-3 beta_1 = 0.1)
    and ``barrier`` (:class:`BarrierTerm`, default the literal law with ``w = 1 m^2/s^2``).
    :meth:`reset` raises ParameterError when the start lies outside the barrier.
    """

    name = "Proposed controller"
    _law = LAW_BLF

    def __init__(self, robot, linkage, reference, theta: float, gains: ContouringGains | None = None,
                 *, bound: PrescribedBound | None = None, beta: float = 0.1,
                 barrier: BarrierTerm | None = None, dt: float = 1e-3, omega_e: float = 200.0,
                 force_limits=THESIS_FORCE_LIMITS, discretization: str = "euler") -> None:
        super().__init__(robot, linkage, reference, theta, gains, dt=dt, velocity="eso",
                         compensate=True, omega_e=omega_e, force_limits=force_limits, bound=bound,
                         discretization=discretization)
        self.beta = check_positive("beta", beta, "1/s^2")
        self.barrier = barrier if barrier is not None else BarrierTerm()

    def _normal_constants(self) -> dict:
        return {"beta": self.beta, "weight": self.barrier.weight, "clip": self.barrier.clip,
                "rho": self.barrier.rho}

    def check_start(self, t0: float, eps: np.ndarray) -> None:
        k0 = float(self.bound.value(t0))
        if not abs(eps[0]) < k0:
            raise ParameterError(
                f"the initial contouring error eps_n = {eps[0]:.6g} m lies outside the barrier "
                f"|eps_n| < k_n({t0:g}) = {k0:.6g} m of eq. 5.18; the BLF (5.20) is undefined "
                f"there. Start the bucket tip closer to the target line or enlarge k_0")

    def normal_law(self, t, eps_n, eps_n_dot):
        g = self.gains
        r = blf_normal_law(t, eps_n, eps_n_dot, self.bound, g.k1, g.k2, self.beta, self.barrier)
        return r.u3n, {"alpha": r.alpha, "z": r.z, "barrier": r.barrier, "lambda_n": r.lambda_n}

    def params(self):
        p = super().params()
        p.update({"beta": self.beta, "barrier": asdict(self.barrier)})
        return p


# the normal law (5.41) of DCC / ESO-DCC, which the compiled tick calls (dcc.py defines it
# before it imports this module, so either import order works)
from .dcc import backstepping_normal_law  # noqa: E402
