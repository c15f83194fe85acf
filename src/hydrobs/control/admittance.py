"""Force-sensorless admittance control of a hydraulic manipulator, thesis chapter 4
(eqs. 4.12-4.15), with the proposed controller, ESOLCC and ESOC as configurations.

Structure (Fig. 4-1)
--------------------
1. **Mismatched observer** on the mechanical channel (eqs. 4.7-4.8; the joint-space observer
   laws bound in :mod:`hydrobs.estimation.esmo_force`): joint velocity estimate ``x2_hat`` and
   lumped acceleration ``x4_hat = M^-1 (-tau_d + J^T F_c)``. The driving torque is
   ``J_a^T F`` with the load-cell force ``F`` (proposed, ESOLCC) or ``J_a^T x3`` from the
   pressures (ESOC).
2. **Contact-force estimate** (eq. 4.12): ``F_c_hat = J^-T M x4_hat``.
3. **Outer admittance loop** (eqs. 4.13-4.14, :mod:`hydrobs.control.admittance_filter`):
   ``M_d e_d'' + C_d e_d' + K_d e_d = F_c_hat``, ``p_c = p_d + e_d``.
4. **Matched disturbance observer** (eq. 4.11) on the force channel:
   ``x3_hat' = f1 u - f2(x1, x2_hat) + x5_hat + 2 w2 (x3 - x3_hat)``,
   ``x5_hat' = w2^2 (x3 - x3_hat)``.
5. **Inner backstepping loops** (eq. 4.15) down to the valve voltage::

       z1 = p - p_c,                      alpha1 = p_c' - k1 z1
       z2 = p_dot_hat - alpha1,           p_dot_hat = J x2_hat
       alpha1' = p_c'' - k1 (p_dot_hat - p_c')
       q_ddot_c = J^-1 (alpha1' - k2 z2 - J_dot(x1, x2_hat) x2_hat)
       alpha2 = (x3 - F) + J_a^-T [ M (q_ddot_c - x4_hat) + V(x1, x2_hat) + G(x1) ]
       z3 = x3 - alpha2
       u = (f2(x1, x2_hat) - x5_hat + alpha2' - k3 z3) / f1(x1)

   THESIS_NOTES: J^-1 applies to the whole task acceleration command minus J_dot q_dot (the
   typeset (4.15) puts a bracket around J^-1 (J_dot x2_hat) only). The thesis's law has no
   ``-z1`` term in alpha2 (its proof keeps ``z1^T z2`` and bounds it with Young's inequality);
   we follow the thesis. ``x3 - F`` is the cylinder friction measured by the load cell
   (eq. 4.2: F = x3 - F_a); without load cells (ESOC) it is absent and the friction is part of
   the lumped disturbance x4. ``V + G = nle(x1, x2_hat)`` (Pinocchio).

Derivatives that the law needs (the thesis does not say how it obtains them)
---------------------------------------------------------------------------
* ``p_c''`` is exact: ``p_d''`` from the reference plus ``e_d''`` of eq. 4.13 at the sample.
* ``alpha2'`` is the chain-rule derivative of ``alpha2`` along the controller's own state
  ``s = (x1, x2_hat, x4_hat, e_d, e_d', t)`` with the derivative
  ``s' = (x2_hat, x2_hat', x4_hat', e_d', e_d'', 1)`` where ``x2_hat'`` and ``x4_hat'`` are the
  observer's own right-hand side at the sample (what the Euler update uses) and ``e_d''`` is
  eq. 4.13; it is evaluated as a central directional difference
  ``(alpha2(s + h s') - alpha2(s - h s')) / (2 h)`` with ``h = 1e-5 s`` (exact to O(h^2), no
  measured signal is differentiated). The rate of the measured friction ``x3 - F`` is unknown
  and taken as 0 (documented gap: at a velocity reversal the Coulomb part jumps).
  Only what changes along the direction is evaluated at ``s +- h s'``: the rigid-body terms
  (M, C v + G, J, p, J_dot v at the perturbed angles and velocities) and the reference. (The
  exact derivative would need dM/dt, d(C v + G)/dt, dJ/dt and the third-order kinematics
  d(J_dot v)/dt of the task point: four more Pinocchio algorithms, RNEA and kinematics
  derivatives, each dearer than the two extra evaluations of four calls.)
* The known acceleration of the observer at the sample, ``M^-1 (J_a^T F - C v_hat - G)``, is
  solved from the same M and C v_hat + G as the inner loop (no separate ABA); sub-steps after
  the first (``observer_substeps > 1``) call ABA at their own angle and velocity.
* ``f1`` depends on the sign of ``u`` (valve ports); since ``f1 > 0`` on both branches,
  ``sgn u = sgn(numerator)``, so f1 is evaluated at the numerator's sign.
* ``u`` is clipped to the valve limit (+-12 V) inside the controller so that the matched
  observer sees the applied input.

Timing (one controller period, :meth:`AdmittanceController.step`)
------------------------------------------------------------------
At ``t_k``: read the estimates for ``t_k`` (made from data up to ``t_{k-1}``, explicit Euler),
compute ``F_c_hat``, ``p_c``, ``u_k``; then advance the observers with ``(q_k, F_k, x3_k, u_k)``
and the admittance filter with ``F_c_hat`` held over the period (exact ZOH).

Laws and hot path
-----------------
Each equation is a jitable function (:mod:`hydrobs._jit`): :func:`smoothed_ramp` and
:func:`piecewise_linear_sample` (the references), :func:`inner_loop_law` (4.12-4.15 up to
alpha2, with :func:`~hydrobs.control.admittance_filter.admittance_accel_law` for 4.13),
:func:`directional_difference` (alpha2'), :func:`valve_terms` (f1, f2 of eq. 4.4 through
:func:`hydrobs.actuators.laws.control_terms`), the observers of
:mod:`hydrobs.estimation.esmo_force` and :mod:`hydrobs.estimation.discretization` (4.8, 4.11)
and the filter update. The pure functions :func:`inner_loop`,
:func:`alpha2_directional_derivative` and :func:`valve_command` call them with the robot's
checked API. One controller period (:meth:`AdmittanceController.step`) is three rigid-body
evaluations of four Pinocchio calls each (``computeAllTerms``, ``updateFramePlacement``,
``getFrameJacobian``, ``getFrameClassicalAcceleration`` on three ``pin.Data`` of the
controller: at the sample and at ``s +- h s'``), two compiled kernels
(:func:`admittance_direction`, :func:`admittance_tick`) and, per further observer sub-step,
one ``pin.aba`` and :func:`admittance_substep`; the kernels' ``py_func`` are their uncompiled
references.

Configurations (section 4.4.2)
------------------------------
``proposed``  ESMO (4.8) with smoothed switching (4.9), load cells, omega_e1 = 20, eta = 1,
              eps = 1e-3.
``ESOLCC``    the same with a linear ESO (gains 3w, 3w^2, w^3), load cells, omega_e1 = 20.
``ESOC``      the ESO driven by x3 from the pressures (no load cells), omega_e1 = 20.
All: M_d = diag(2, 2), C_d = diag(40, 40), K_d = diag(100, 100), k1 = k2 = k3 = 200,
omega_e2 = 200. Case 2 raises omega_e1 to 1500 (see :mod:`hydrobs.scenarios.ch4` for the
discrete-stability consequence and the sub-stepping choice).

Symbols
-------
==============  ==================  ===============================================
thesis          code                meaning [unit]
==============  ==================  ===============================================
x1, q           ``q``               joint angles [rad]
x2_hat          ``v_hat``           estimated joint velocities [rad/s]
x3              ``x3``              load force A1 P1 - A2 P2 [N]
F               ``F``               load-cell cylinder force [N]
x4_hat          ``x4_hat``          lumped acceleration disturbance [rad/s^2]
x5_hat          ``x5_hat``          matched disturbance estimate [N/s]
p, p_c, p_d     ``p, p_c, p_d``     foot, commanded, reference position [m]
e_d             ``e_d``             commanded deflection [m]
F_c_hat         ``F_c_hat``         contact-force estimate [N]
z1, z2, z3      ``z1, z2, z3``      backstepping errors [m, m/s, N]
alpha1, alpha2  ``alpha1, alpha2``  virtual controls [m/s, N]
k1, k2, k3      ``k1, k2, k3``      backstepping gains [1/s]
omega_e1        ``omega_e1``        mismatched (force) observer bandwidth [rad/s]
omega_e2        ``omega_e2``        matched observer bandwidth [rad/s]
J, J_a          ``J, Ja``           task Jacobian [m/rad], actuator Jacobian [m/rad]
==============  ==================  ===============================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, NamedTuple

import numpy as np
import pinocchio as pin

from .._jit import entry_point, jitable, kernel
from .._validation import as_vector, check_positive
from ..actuators.laws import (CylinderParams, TriangleMountParams, chamber_volumes,
                              control_terms, load_force, saturate, triangle_mount)
from ..errors import ParameterError
from ..estimation.discretization import chain_matrices, chain_observer_update
from ..estimation.esmo_force import LAW_CODES, force_channel_rates, force_channel_update
from ..contracts import Controller, Signal
from ..contracts.controller import RowState, assign_state
from ._kernels import Rebound, TaskTerms, matvec_into, solve_square_into, task_coordinates
from .admittance_filter import (AdmittanceFilter, AdmittanceParams, admittance_accel_law,
                               admittance_filter_update)

__all__ = ["BacksteppingGains", "AdmittanceControllerParams", "ConstantReference",
           "PiecewiseLinearReference", "InnerLoop", "inner_loop", "alpha2_directional_derivative",
           "valve_command", "AdmittanceController", "CONFIG_NAMES", "smoothed_ramp",
           "piecewise_linear_sample", "inner_loop_law", "directional_difference", "valve_terms",
           "AdmittanceState", "admittance_log_signals"]

#: how alpha2' is formed: along the observer's own right-hand side ("observer") or along the
#: nominal model with the estimates taken as exact and x4 as constant ("model")
ALPHA2_DOT_MODES = ("observer", "model")

#: the thesis's controller names, in table order
CONFIG_NAMES = ("Proposed", "ESOLCC", "ESOC")


# ------------------------------------------------------------------------------ parameters
@dataclass(frozen=True)
class BacksteppingGains:
    """Inner-loop gains of eq. 4.15.

    Attributes
    ----------
    k1 : float
        position-loop gain [1/s], > 0.
    k2 : float
        velocity-loop gain [1/s], > 0.
    k3 : float
        force-loop gain [1/s], > 0.
    """

    k1: float = 200.0
    k2: float = 200.0
    k3: float = 200.0

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3"):
            object.__setattr__(self, name, check_positive(
                name, getattr(self, name), "1/s", "section 4.4 uses k1 = k2 = k3 = 200"))


@dataclass(frozen=True)
class AdmittanceControllerParams:
    """All settings of one chapter-4 controller configuration.

    Attributes
    ----------
    name : str
        configuration name (the thesis's: "Proposed", "ESOLCC", "ESOC", or a named variant).
    observer : str
        mismatched observer law: "esmo" (eq. 4.8 with eq. 4.9) or "eso" (linear ESO).
    load_cells : bool
        True: the observer and alpha2 use the load-cell force F; False: x3 from the pressures.
    omega_e1 : float
        mismatched observer bandwidth [rad/s].
    omega_e2 : float
        matched disturbance observer bandwidth [rad/s].
    eta : float
        ESMO switching gain [rad/s] (eq. 4.8), used by "esmo" only.
    eps : float
        ESMO smoothing constant [rad] (eq. 4.9), used by "esmo" only; 0 gives the pure switching
        of eq. 4.8.
    admittance : AdmittanceParams
        M_d, C_d, K_d of eq. 4.13.
    gains : BacksteppingGains
        k1, k2, k3 of eq. 4.15.
    dt : float
        controller period [s].
    observer_substeps : int
        explicit-Euler sub-steps of the mismatched observer per controller period (load-cell
        force held); 1 = plain Euler at the controller rate.
    observer_hold : str
        measured angle inside the sub-steps: "foh" (linear extrapolation from the last two
        samples, default) or "zoh" (held); see :mod:`hydrobs.estimation.esmo_force`.
    alpha2_dot : str
        "observer" (default): alpha2' along the observer's own right-hand side; "model": along
        the nominal model with x2_hat' = F1 + F2 F + x4_hat and x4_hat' = 0.
    admittance_method : str
        admittance-filter discretization, "zoh" (exact for the held force) or "euler".
    derivative_step : float
        time step h [s] of the central directional difference that gives alpha2' (see module
        docstring).
    """

    name: str
    observer: str
    load_cells: bool
    omega_e1: float = 20.0
    omega_e2: float = 200.0
    eta: float = 1.0
    eps: float = 1e-3
    admittance: AdmittanceParams = field(default_factory=AdmittanceParams.thesis)
    gains: BacksteppingGains = field(default_factory=BacksteppingGains)
    dt: float = 1e-3
    observer_substeps: int = 1
    admittance_method: str = "zoh"
    derivative_step: float = 1e-5
    alpha2_dot: str = "observer"
    observer_hold: str = "foh"

    def __post_init__(self) -> None:
        if self.alpha2_dot not in ALPHA2_DOT_MODES:
            raise ParameterError(f"alpha2_dot = {self.alpha2_dot!r} is not valid: choose one of "
                                 f"{list(ALPHA2_DOT_MODES)}")
        if self.observer not in ("esmo", "eso"):
            raise ParameterError(f"observer = {self.observer!r} is not valid: choose 'esmo' "
                                 f"(eq. 4.8, the proposed controller) or 'eso' (ESOLCC, ESOC)")
        if not isinstance(self.load_cells, bool):
            raise ParameterError(f"load_cells must be True or False, got {self.load_cells!r}")
        check_positive("omega_e1", self.omega_e1, "rad/s", "section 4.4 uses 20 (case 2: 1500)")
        check_positive("omega_e2", self.omega_e2, "rad/s", "section 4.4 uses 200")
        check_positive("eta", self.eta, "rad/s", "section 4.4 uses eta = 1")
        if not (np.isfinite(self.eps) and self.eps >= 0.0):
            raise ParameterError(f"eps = {self.eps!r} rad must be a finite number >= 0 "
                                 f"(section 4.4 uses 0.001)")
        check_positive("dt", self.dt, "s", "the thesis's controllers run at 1 kHz: 1e-3")
        if not isinstance(self.observer_substeps, int) or self.observer_substeps < 1:
            raise ParameterError(f"observer_substeps = {self.observer_substeps!r} must be an "
                                 f"integer >= 1")
        if not isinstance(self.admittance, AdmittanceParams):
            raise ParameterError("admittance must be an AdmittanceParams")
        if not isinstance(self.gains, BacksteppingGains):
            raise ParameterError("gains must be a BacksteppingGains")
        check_positive("derivative_step", self.derivative_step, "s", "e.g. 1e-5")

    # the three configurations of section 4.4.2 ------------------------------------------------
    @classmethod
    def proposed(cls, **kw) -> "AdmittanceControllerParams":
        """ESMO with load cells (section 4.4.2)."""
        kw.setdefault("name", "Proposed")
        return cls(observer="esmo", load_cells=True, **kw)

    @classmethod
    def esolcc(cls, **kw) -> "AdmittanceControllerParams":
        """Linear ESO with load cells (section 4.4.2)."""
        kw.setdefault("name", "ESOLCC")
        kw.pop("eta", None)
        kw.pop("eps", None)
        return cls(observer="eso", load_cells=True, **kw)

    @classmethod
    def esoc(cls, **kw) -> "AdmittanceControllerParams":
        """Linear ESO on the pressures, no load cells (section 4.4.2)."""
        kw.setdefault("name", "ESOC")
        kw.pop("eta", None)
        kw.pop("eps", None)
        return cls(observer="eso", load_cells=False, **kw)

    @classmethod
    def by_name(cls, config: str, **kw) -> "AdmittanceControllerParams":
        """The configuration ``config`` ("Proposed", "ESOLCC", "ESOC"); keywords override
        (``name=`` relabels it)."""
        table = {"Proposed": cls.proposed, "ESOLCC": cls.esolcc, "ESOC": cls.esoc}
        if config not in table:
            raise ParameterError(f"controller {config!r} is not one of {list(table)}")
        return table[config](**kw)

    def as_dict(self) -> dict:
        return {"name": self.name, "observer": self.observer, "load_cells": self.load_cells,
                "omega_e1": self.omega_e1, "omega_e2": self.omega_e2, "eta": self.eta,
                "eps": self.eps, "admittance": self.admittance.as_dict(),
                "gains": {"k1": self.gains.k1, "k2": self.gains.k2, "k3": self.gains.k3},
                "dt": self.dt, "observer_substeps": self.observer_substeps,
                "admittance_method": self.admittance_method,
                "derivative_step": self.derivative_step, "alpha2_dot": self.alpha2_dot,
                "observer_hold": self.observer_hold}


# ------------------------------------------------------------------------------ references
@jitable
def smoothed_ramp(s, b):
    """(R, R', R'') of the unit ramp with its kink at s = 0 rounded by the C^2 blend of width
    b (see :class:`PiecewiseLinearReference`); b = 0 is the sharp ramp."""
    if b == 0.0 or s >= 0.5 * b:
        return (max(s, 0.0), 1.0 if s > 0.0 else 0.0, 0.0)
    if s <= -0.5 * b:
        return (0.0, 0.0, 0.0)
    x = (s + 0.5 * b) / b
    # powers as products (the same rounding compiled and in Python; ``x ** k`` is pow there)
    x2 = x * x
    x3 = x2 * x
    x4 = x2 * x2
    x5 = x4 * x
    x6 = x3 * x3
    R = b * (x6 - 3.0 * x5 + 2.5 * x4)
    Rd = 6.0 * x5 - 15.0 * x4 + 10.0 * x3
    Rdd = (30.0 * x4 - 60.0 * x3 + 30.0 * x2) / b
    return (R, Rd, Rdd)


@jitable
def piecewise_linear_sample(t, p0, times, dv, blend):
    """The rows (p, p', p'') at t of ``p_0 + sum_i dv_i R_b(t - t_i)``, one (3, n) array
    (float arrays: p0 (n,), times (k,), dv (k, n); no kink: the constant p0)."""
    n = p0.shape[0]
    out = np.zeros((3, n))              # one allocation: the rows p, p', p''
    p, v, a = out[0], out[1], out[2]
    for j in range(n):
        p[j] = p0[j]
    for i in range(times.shape[0]):
        R, Rd, Rdd = smoothed_ramp(t - times[i], blend)
        if R or Rd or Rdd:
            for j in range(n):
                p[j] = p[j] + dv[i, j] * R
                v[j] = v[j] + dv[i, j] * Rd
                a[j] = a[j] + dv[i, j] * Rdd
    return out


class ConstantReference:
    """p_d(t) = p0 (case 1)."""

    def __init__(self, p0) -> None:
        self.p0 = as_vector("p0", p0)

    def law_arrays(self):
        """(p0, times, dv, blend) of :func:`piecewise_linear_sample` (no kink)."""
        n = self.p0.shape[0]
        return self.p0, np.zeros(0), np.zeros((0, n)), 0.0

    def __call__(self, t: float):
        """(p_d, p_d', p_d'') at t."""
        return tuple(piecewise_linear_sample(float(t), *self.law_arrays()))

    def as_dict(self) -> dict:
        return {"kind": "constant", "p0": self.p0.tolist()}


class PiecewiseLinearReference:
    """p_d(t) through ``points[i]`` at ``times[i]``, linear in between, constant before the
    first and after the last point (the moving reference of case 2).

    ``blend`` [s] > 0 rounds every kink with a C^2 blend of that width centred on it: the
    velocity changes along the quintic smoothstep S(x) = 10x^3 - 15x^4 + 6x^5, so the
    acceleration and jerk stay finite (eq. 4.15 needs p_c'' and, through alpha2', its rate).
    With ``blend = 0`` the velocity jumps at the kinks and the acceleration is an impulse the
    law cannot represent (the alpha2' of a sharp kink is a one-sample spike that saturates the
    valves). Position: ``p(t) = p_0 + sum_i dv_i R_b(t - t_i)`` with dv_i the velocity change
    at kink i and R_b the smoothed ramp ``R_b(s) = b I((s + b/2)/b)``, ``I(x) = x^6 - 3x^5 +
    2.5x^4`` on [0, 1] (:func:`smoothed_ramp`, :func:`piecewise_linear_sample`).
    """

    def __init__(self, times, points, blend: float = 0.0) -> None:
        self.times = as_vector("times", times)
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[0] != self.times.shape[0]:
            raise ParameterError(f"points must have one row per time ({self.times.shape[0]}), "
                                 f"got shape {pts.shape}")
        if np.any(np.diff(self.times) <= 0):
            raise ParameterError(f"times = {self.times.tolist()} must be strictly increasing")
        if not (np.isfinite(blend) and blend >= 0.0):
            raise ParameterError(f"blend = {blend!r} s must be a finite number >= 0")
        if blend > 0.0 and np.any(np.diff(self.times) < blend):
            raise ParameterError(f"blend = {blend:g} s is longer than a segment "
                                 f"({np.diff(self.times).min():g} s): shorten it")
        self.points = pts
        self.blend = float(blend)
        slopes = np.diff(pts, axis=0) / np.diff(self.times)[:, None]
        n = pts.shape[1]
        v = np.vstack((np.zeros(n), slopes, np.zeros(n)))
        self._dv = np.ascontiguousarray(np.diff(v, axis=0))   # velocity change at each kink

    @staticmethod
    def _ramp(s: float, b: float):
        """(R, R', R'') of the smoothed unit ramp at s (kink at s = 0)."""
        return smoothed_ramp(float(s), float(b))

    def law_arrays(self):
        """(p0, times, dv, blend) of :func:`piecewise_linear_sample`."""
        return np.ascontiguousarray(self.points[0]), self.times, self._dv, self.blend

    def __call__(self, t: float):
        """(p_d, p_d', p_d'') at t."""
        return tuple(piecewise_linear_sample(float(t), *self.law_arrays()))

    def as_dict(self) -> dict:
        return {"kind": "piecewise_linear", "times": self.times.tolist(),
                "points": self.points.tolist(), "blend_s": self.blend}


# ------------------------------------------------------------------------------ pure laws
def _mounts(actuators):
    """The triangle mounts of the actuators' mounting, one per joint."""
    m = actuators.mounting
    mounts = getattr(m, "mounts", None)
    if mounts is None:
        mounts = tuple(getattr(m, k) for k in ("hfe", "kfe") if hasattr(m, k))
    if len(mounts) != actuators.n or not all(
            all(hasattr(t, k) for k in ("a", "b", "theta0", "sign", "c_min")) for t in mounts):
        raise ParameterError(f"the chapter-4 controller needs one triangle mount per joint "
                             f"(a HyQLegMounting), got {type(m).__name__}")
    return tuple(mounts)


def _mount_record(mount) -> TriangleMountParams:
    return TriangleMountParams(float(mount.a), float(mount.b), float(mount.theta0),
                               float(mount.sign), float(mount.c_min))


def _hydraulic_table(actuators) -> np.ndarray:
    """Per joint: a, b, theta0, sign, c_min (mount), A1, A2, V01, V02, x_ref (cylinder),
    k, P_s, P_r, u_max, C0 (valve, leakage), shape (n, 15)."""
    rows = []
    for i, m in enumerate(_mounts(actuators)):
        c = actuators.cylinders[i]
        rows.append(tuple(_mount_record(m)) + (c.A1, c.A2, c.V01, c.V02, c.x_ref)
                    + (actuators.k[i], actuators.P_s[i], actuators.P_r[i], actuators.u_max[i],
                       actuators.C0[i]))
    return np.array(rows, dtype=float)


@jitable
def _mount(H, i):
    return TriangleMountParams(H[i, 0], H[i, 1], H[i, 2], H[i, 3], H[i, 4])


@jitable
def actuator_jacobian_law(H, q):
    """Diagonal J_a (n,) of the triangle mounts of table H at q (:func:`triangle_mount`)."""
    n = q.shape[0]
    Ja = np.empty(n)
    for i in range(n):
        Ja[i] = triangle_mount(_mount(H, i), q[i])[1]
    return Ja


@jitable
def valve_terms(H, i, sign_u, q_i, v_i, P1_i, P2_i, beta_e):
    """(f1, f2) of eq. 4.4 for joint i of table H (:func:`hydrobs.actuators.laws.control_terms`
    at c_dot = J_a v and the chamber volumes at the mount's piston position)."""
    m = _mount(H, i)
    c, Ja, _ = triangle_mount(m, q_i)
    cyl = CylinderParams(H[i, 5], H[i, 6], H[i, 7], H[i, 8], H[i, 9], 0.0, 0.0, 0.0)
    V1, V2 = chamber_volumes(cyl, c - m.c_min)
    f1, f2, _ = control_terms(sign_u, beta_e, V1, V2, cyl.A1, cyl.A2, Ja * v_i, P1_i, P2_i,
                              H[i, 10], H[i, 11], H[i, 12], H[i, 14])
    return f1, f2


@jitable
def inner_loop_law(M, nle, J, p, Jdv, Ja, v_hat, x4_hat, e_d, e_d_dot, p_d, p_d_dot, p_d_ddot,
                   M_d, C_d, K_d, k1, k2):
    """Eqs. 4.12-4.15 up to alpha2 (without the measured friction) on float arrays, from the
    rigid-body terms at (q, v_hat): returns the rows (alpha2_model, p_dot_hat, p_c, p_c_dot,
    p_c_ddot, z1, z2, alpha1, F_c_hat, e_d_ddot) of one (10, n) array."""
    n = v_hat.shape[0]
    out = np.empty((10, n))
    alpha2_model, p_dot_hat, p_c, p_c_dot, p_c_ddot = out[0], out[1], out[2], out[3], out[4]
    z1, z2, alpha1, F_c_hat = out[5], out[6], out[7], out[8]
    tmp = np.empty(n)
    matvec_into(M, x4_hat, tmp)
    solve_square_into(J.T, tmp, F_c_hat)                                  # (4.12)
    e_dd = admittance_accel_law(M_d, C_d, K_d, F_c_hat, e_d, e_d_dot)     # (4.13)
    matvec_into(J, v_hat, p_dot_hat)
    for i in range(n):
        out[9, i] = e_dd[i]
        p_c[i] = p_d[i] + e_d[i]                                          # (4.14)
        p_c_dot[i] = p_d_dot[i] + e_d_dot[i]
        p_c_ddot[i] = p_d_ddot[i] + e_dd[i]
        z1[i] = p[i] - p_c[i]                                             # (4.15)
        alpha1[i] = p_c_dot[i] - k1 * z1[i]
        z2[i] = p_dot_hat[i] - alpha1[i]
        alpha1_dot = p_c_ddot[i] - k1 * (p_dot_hat[i] - p_c_dot[i])
        tmp[i] = alpha1_dot - k2 * z2[i] - Jdv[i]
    solve_square_into(J, tmp, tmp)                                        # q_ddot_c
    for i in range(n):
        tmp[i] = tmp[i] - x4_hat[i]
    matvec_into(M, tmp, alpha2_model)
    for i in range(n):
        alpha2_model[i] = (alpha2_model[i] + nle[i]) / Ja[i]   # J_a diagonal: J_a^-T tau
    return out


@jitable
def directional_difference(f_plus, f_minus, h):
    """(f(s + h s') - f(s - h s')) / (2 h): the central directional difference [per s]."""
    n = f_plus.shape[0]
    out = np.empty(n)
    for i in range(n):
        out[i] = (f_plus[i] - f_minus[i]) / (2.0 * h)
    return out


def _actuator_jacobian(actuators, q):
    """Diagonal entries of J_a at q (the mounting's closed form, no validation)."""
    J = np.asarray(actuators.mounting.jacobian(q), dtype=float)
    return np.diag(J).copy() if J.ndim == 2 else J


class InnerLoop(NamedTuple):
    """Signals of eq. 4.15 at one sample (alpha2 without the measured-friction term)."""

    alpha2_model: np.ndarray   # J_a^-T [M (q_ddot_c - x4_hat) + V + G]  [N]
    p: np.ndarray              # foot position [m]
    p_dot_hat: np.ndarray      # J x2_hat [m/s]
    p_c: np.ndarray            # commanded position [m]
    p_c_dot: np.ndarray
    p_c_ddot: np.ndarray
    z1: np.ndarray             # p - p_c [m]
    z2: np.ndarray             # p_dot_hat - alpha1 [m/s]
    alpha1: np.ndarray         # [m/s]
    F_c_hat: np.ndarray        # contact-force estimate eq. 4.12 [N]
    e_d_ddot: np.ndarray       # eq. 4.13 [m/s^2]


def inner_loop(robot, actuators, adm: AdmittanceParams, gains: BacksteppingGains,
               reference, t: float, q, v_hat, x4_hat, e_d, e_d_dot) -> InnerLoop:
    """Eqs. 4.12-4.15 up to alpha2 (without the measured friction x3 - F), a pure function of
    the controller state ``(t, q, v_hat, x4_hat, e_d, e_d_dot)`` (:func:`inner_loop_law` with
    the robot's checked API)."""
    f = np.ascontiguousarray
    q, v_hat, x4_hat = (f(a, dtype=float) for a in (q, v_hat, x4_hat))
    e_d, e_d_dot = f(e_d, dtype=float), f(e_d_dot, dtype=float)
    M = robot.M(q)
    J = robot.task_jacobian(q)
    p = robot.task_pose(q)
    Jdv = robot.task_jacobian_dot_v(q, v_hat)
    nle = robot.nle(q, v_hat)
    Ja = f(_actuator_jacobian(actuators, q))
    p_d, p_d_dot, p_d_ddot = (f(a, dtype=float) for a in reference(t))
    r = inner_loop_law(M, nle, J, p, Jdv, Ja, v_hat, x4_hat, e_d, e_d_dot, p_d, p_d_dot,
                       p_d_ddot, f(adm.M_d), f(adm.C_d), f(adm.K_d), float(gains.k1),
                       float(gains.k2))
    alpha2_model, p_dot_hat, p_c, p_c_dot, p_c_ddot, z1, z2, alpha1, F_c_hat, e_dd = r
    return InnerLoop(alpha2_model, p, p_dot_hat, p_c, p_c_dot, p_c_ddot, z1, z2, alpha1,
                     F_c_hat, e_dd)


def alpha2_directional_derivative(robot, actuators, adm, gains, reference, t, state, state_dot,
                                  h: float) -> np.ndarray:
    """d/dt alpha2_model along ``state' = state_dot`` by a central difference of step ``h`` [s].

    ``state = (q, v_hat, x4_hat, e_d, e_d_dot)``, ``state_dot`` the same tuple of derivatives.
    """
    plus = [s + h * sd for s, sd in zip(state, state_dot)]
    minus = [s - h * sd for s, sd in zip(state, state_dot)]
    a_p = inner_loop(robot, actuators, adm, gains, reference, t + h, *plus).alpha2_model
    a_m = inner_loop(robot, actuators, adm, gains, reference, t - h, *minus).alpha2_model
    return directional_difference(a_p, a_m, float(h))


def valve_command(numerator, q, v_hat, P1, P2, actuators):
    """u = numerator / f1(x1) with f1 evaluated on the valve branch of sgn(numerator)
    (f1 > 0 on both branches, so sgn u = sgn numerator); also returns f1 and f2(x1, x2_hat)."""
    H = _hydraulic_table(actuators)
    n = actuators.n
    num, q, v_hat, P1, P2 = (as_vector(k, a, n) for k, a in (
        ("numerator", numerator), ("q", q), ("v_hat", v_hat), ("P1", P1), ("P2", P2)))
    f1, f2 = np.empty(n), np.empty(n)
    for i in range(n):
        f1[i], f2[i] = valve_terms(H, i, float(num[i]), float(q[i]), float(v_hat[i]),
                                   float(P1[i]), float(P2[i]), float(actuators.beta_e))
    f1_safe = np.maximum(f1, 1e-12 * np.max(np.abs(f1)) + 1e-30)
    return num / f1_safe, f1, f2


# ------------------------------------------------------------------------------ the tick
class AdmittanceTickConstants(NamedTuple):
    """The settings of the compiled tick, unpacked by :func:`tick_constants` from one float
    vector C (scalars, then vectors) and one stack of matrices CM (slices are views)."""

    n: int
    law: float                 # LAW_CODES of the mismatched observer
    load_cells: float          # 1.0: F from the load cells, 0.0: x3
    model_direction: float     # 1.0: alpha2_dot="model"
    omega1: float              # mismatched observer bandwidth [rad/s]
    eta: float
    eps: float
    substeps: int
    foh: float                 # 1.0: extrapolate the angle over the sub-steps
    dt: float                  # controller period [s]
    k1: float
    k2: float
    k3: float
    h: float                   # step of the directional difference [s]
    beta_e: float
    omega2: float
    ref_law: float             # 1.0: evaluate the reference law in the kernel
    blend: float
    gains: np.ndarray          # ESO gains (3,)
    O_ga: np.ndarray           # ESO Euler vectors at dt / substeps
    O_gy: np.ndarray
    D_ga: np.ndarray           # matched observer Euler vectors at dt
    D_gy: np.ndarray
    p0: np.ndarray             # reference law: start point and kink times
    times: np.ndarray
    H: np.ndarray              # (n, 15) hydraulic table (_hydraulic_table)
    M_d: np.ndarray
    C_d: np.ndarray
    K_d: np.ndarray
    F_Phi: np.ndarray          # (2n, 2n) admittance filter
    F_Gam: np.ndarray          # (2n, n)
    O_Phi: np.ndarray          # (3, 3)
    D_Phi: np.ndarray          # (2, 2)
    dv: np.ndarray             # (k, n) velocity changes at the kinks


_N_SCALARS = 19


@jitable
def tick_constants(C, CM):
    """The :class:`AdmittanceTickConstants` of the packed C and CM (layout of
    ``AdmittanceController._pack``)."""
    n = int(C[0])
    k = int(C[1])
    o = _N_SCALARS
    return AdmittanceTickConstants(
        n, C[2], C[3], C[4], C[5], C[6], C[7], int(C[8]), C[9], C[10], C[11], C[12], C[13],
        C[14], C[15], C[16], C[17], C[18], C[o:o + 3], C[o + 3:o + 6], C[o + 6:o + 9],
        C[o + 9:o + 11], C[o + 11:o + 13], C[o + 13:o + 13 + n],
        C[o + 13 + n:o + 13 + n + k], CM[0, :n, :15], CM[1, :n, :n], CM[2, :n, :n],
        CM[3, :n, :n], CM[4, :2 * n, :2 * n], CM[5, :2 * n, :n], CM[6, :3, :3], CM[7, :2, :2],
        CM[8, :k, :n])


#: controller state S (n entries each): mismatched observer x1_hat, x2_hat, x4_hat; q_prev;
#: matched observer x3_hat, x5_hat; admittance e_d, e_d_dot
_S_X1, _S_X2, _S_X4, _S_QP, _S_X3, _S_X5, _S_E, _S_ED = range(8)
#: work rows W (n entries each): tau_drive, q+, v+, q-, v-, sub-step angle, a_known, v_dot,
#: x4_dot, e_dd, alpha2_model, F_c_hat, p, p_c, z1, z2, slope
(_W_TAU, _W_QP, _W_VP, _W_QM, _W_VM, _W_Y, _W_A, _W_VD, _W_X4D, _W_EDD, _W_A2, _W_FC, _W_P,
 _W_PC, _W_Z1, _W_Z2, _W_SL) = range(17)
_W_ROWS = 17
#: output rows: u, then the logs in the order of _LOG_KEYS
_LOG_KEYS = ("p", "p_c", "p_d", "e_d", "F_c_hat", "v_hat", "x4_hat", "x5_hat", "z1", "z2", "z3",
             "alpha2", "alpha2_dot", "u_raw", "friction_meas")


def admittance_log_signals(n: int) -> tuple[Signal, ...]:
    """The declarations of the logs of :class:`AdmittanceController` (``n`` joints = task
    dimension), in the order of the output rows."""
    def sig(name, unit, symbol, doc, role=None):
        return Signal(name, (n,), unit, symbol, doc, role)
    return (
        sig("p", "m", "p", "foot position from the measured angles (thesis plane)"),
        sig("p_c", "m", "p_c", "commanded position p_d + e_d (4.14)"),
        sig("p_d", "m", "p_d", "position reference", "task_reference"),
        sig("e_d", "m", "e_d", "admittance deflection (4.13)"),
        sig("F_c_hat", "N", "\\hat{F}_c", "contact-force estimate J^-T M x4_hat (4.12)",
            "contact_force_estimate"),
        sig("v_hat", "rad/s", "\\hat{x}_2", "estimated joint velocities",
            "joint_velocity_estimate"),
        sig("x4_hat", "rad/s^2", "\\hat{x}_4", "lumped acceleration disturbance estimate",
            "disturbance_estimate"),
        sig("x5_hat", "N/s", "\\hat{x}_5", "matched disturbance estimate (4.11)"),
        sig("z1", "m", "z_1", "position error p - p_c (4.15)"),
        sig("z2", "m/s", "z_2", "velocity error J x2_hat - alpha_1 (4.15)"),
        sig("z3", "N", "z_3", "force error x_3 - alpha_2 (4.15)"),
        sig("alpha2", "N", "\\alpha_2", "second virtual control (4.15)"),
        sig("alpha2_dot", "N/s", "\\dot{\\alpha}_2", "directional rate of alpha_2"),
        sig("u_raw", "V", "u", "valve command before the clip to the valve limit"),
        sig("friction_meas", "N", "x_3 - F", "cylinder friction measured by the load cell "
            "(0 without load cells)"),
    )


class AdmittanceState(RowState):
    """State of :class:`AdmittanceController`: ``data`` (8, n), rows x1_hat [rad], x2_hat
    [rad/s], x4_hat [rad/s^2] (mismatched observer), q_prev [rad] (the last angle, for the
    sub-steps' first-order hold), x3_hat [N], x5_hat [N/s] (matched observer), e_d [m], e_d_dot
    [m/s] (admittance filter)."""

    FIELDS = (("x1_hat", 0), ("x2_hat", 1), ("x4_hat", 2), ("q_prev", 3), ("x3_hat", 4),
              ("x5_hat", 5), ("e_d", 6), ("e_d_dot", 7))


@jitable
def _drive_force(c, P1, P2, F, i):
    """(x3, the force driving the observer) of joint i: F (load cells) or x3."""
    x3 = load_force(c.H[i, 5], c.H[i, 6], P1[i], P2[i])
    return x3, (F[i] if c.load_cells != 0.0 else x3)


@jitable
def _reference(c, t, R, j):
    """Rows (p_d, p_d', p_d'') at t: the law (ref_law) or the given samples R[j] (j = 0: t,
    1: t + h, 2: t - h)."""
    if c.ref_law != 0.0:
        return piecewise_linear_sample(t, c.p0, c.times, c.dv, c.blend)
    return R[j]


@kernel
def admittance_direction(t, q, P1, P2, F, M, nle, J6, p6, acc6, task_map, phi0, S_map, S, W,
                         C, CM, R):
    """First kernel of a period: from the rigid-body terms at (q, v_hat), the centre of the
    inner loop and the direction s' of the difference; writes the rows of W (perturbed q, v
    for the two further rigid-body evaluations, the centre's values). Returns False when the
    observers' state is not finite."""
    c = tick_constants(C, CM)
    n = c.n
    x1, v_hat, x4 = S[_S_X1], S[_S_X2], S[_S_X4]
    for i in range(n):
        if not (math.isfinite(v_hat[i]) and math.isfinite(x4[i])
                and math.isfinite(S[_S_X5, i])):
            return False
    Ja = actuator_jacobian_law(c.H, q)
    tau, a_known = W[_W_TAU], W[_W_A]
    for i in range(n):
        tau[i] = Ja[i] * _drive_force(c, P1, P2, F, i)[1]
        a_known[i] = tau[i] - nle[i]
    solve_square_into(M, a_known, a_known)          # M^-1 (J_a^T F - C v_hat - G)
    T = task_coordinates(J6, p6, acc6, q, task_map, phi0, S_map)
    ref = _reference(c, t, R, 0)
    r = inner_loop_law(M, nle, T[0], T[1], T[2], Ja, v_hat, x4, S[_S_E], S[_S_ED], ref[0],
                       ref[1], ref[2], c.M_d, c.C_d, c.K_d, c.k1, c.k2)
    v_dot, x4_dot = W[_W_VD], W[_W_X4D]
    if c.model_direction != 0.0:
        for i in range(n):
            v_dot[i] = a_known[i] + x4[i]
            x4_dot[i] = 0.0
    else:
        d = force_channel_rates(c.law, x1, v_hat, x4, q, a_known, c.omega1, c.eta, c.eps,
                                c.gains)
        for i in range(n):
            v_dot[i] = d[1, i]
            x4_dot[i] = d[2, i]
    h = c.h
    for i in range(n):
        W[_W_QP, i] = q[i] + h * v_hat[i]
        W[_W_VP, i] = v_hat[i] + h * v_dot[i]
        W[_W_QM, i] = q[i] - h * v_hat[i]
        W[_W_VM, i] = v_hat[i] - h * v_dot[i]
        W[_W_EDD, i] = r[9, i]
        W[_W_A2, i] = r[0, i]
        W[_W_FC, i] = r[8, i]
        W[_W_P, i] = T[1][i]
        W[_W_PC, i] = r[2, i]
        W[_W_Z1, i] = r[5, i]
        W[_W_Z2, i] = r[6, i]
    return True


@jitable
def _alpha2_at(c, t, sign, M, nle, J6, p6, acc6, task_map, phi0, S_map, S, W, R):
    """alpha2_model at s + sign h s' (time t + sign h) from the rigid-body terms there."""
    n = c.n
    h = sign * c.h
    o = _W_QP if sign > 0.0 else _W_QM
    qs, vs = W[o], W[o + 1]
    X = np.empty((3, n))                  # x4, e_d, e_d' at the perturbed state
    for i in range(n):
        X[0, i] = S[_S_X4, i] + h * W[_W_X4D, i]
        X[1, i] = S[_S_E, i] + h * S[_S_ED, i]
        X[2, i] = S[_S_ED, i] + h * W[_W_EDD, i]
    T = task_coordinates(J6, p6, acc6, qs, task_map, phi0, S_map)
    Ja = actuator_jacobian_law(c.H, qs)
    ref = _reference(c, t + h, R, 1 if sign > 0.0 else 2)
    return inner_loop_law(M, nle, T[0], T[1], T[2], Ja, vs, X[0], X[1], X[2], ref[0],
                          ref[1], ref[2], c.M_d, c.C_d, c.K_d, c.k1, c.k2)[0]


@kernel
def admittance_tick(t, q, P1, P2, F, Mp, nlep, J6p, p6p, acc6p, Mm, nlem, J6m, p6m, acc6m,
                    task_map, phi0, S_map, S, W, C, CM, R, out):
    """Second kernel of a period: alpha2' from the rigid-body terms at s +- h s', the valve
    command u (out row 0, the logs in the rows after it), and the state advanced over the
    period: matched observer (4.11), the mismatched observer's first sub-step, the admittance
    filter. Returns 0 (state kept) when the command is not finite, 1 when all is well, 2 when
    the observer's x2_hat became non-finite in its first sub-step (skip the others)."""
    c = tick_constants(C, CM)
    n = c.n
    a_p = _alpha2_at(c, t, 1.0, Mp, nlep, J6p, p6p, acc6p, task_map, phi0, S_map, S, W, R)
    a_m = _alpha2_at(c, t, -1.0, Mm, nlem, J6m, p6m, acc6m, task_map, phi0, S_map, S, W, R)
    v_hat = S[_S_X2]
    u, z3, alpha2, alpha2_dot, u_raw, fric = out[0], out[11], out[12], out[13], out[14], out[15]
    a2d = directional_difference(a_p, a_m, c.h)
    X = np.empty((4, n))                  # x3, num, f1, f2
    for i in range(n):
        x3i, Fi = _drive_force(c, P1, P2, F, i)
        X[0, i] = x3i
        alpha2_dot[i] = a2d[i]
        fric[i] = x3i - Fi                   # measured cylinder friction (0 without cells)
        alpha2[i] = fric[i] + W[_W_A2, i]
        z3[i] = x3i - alpha2[i]
        X[3, i] = valve_terms(c.H, i, 1.0, q[i], v_hat[i], P1[i], P2[i], c.beta_e)[1]
        X[1, i] = -S[_S_X5, i] + alpha2_dot[i] - c.k3 * z3[i] + X[3, i]
        if not math.isfinite(X[1, i]):
            return 0
    for i in range(n):
        X[2, i] = max(valve_terms(c.H, i, X[1, i], q[i], v_hat[i], P1[i], P2[i], c.beta_e)[0],
                      1e-30)
        u_raw[i] = X[1, i] / X[2, i]
        u[i] = saturate(u_raw[i], c.H[i, 13])
        # the logs of the state at t_k (rows of _LOG_KEYS after u)
        out[1, i] = W[_W_P, i]
        out[2, i] = W[_W_PC, i]
        out[3, i] = W[_W_PC, i] - S[_S_E, i]
        out[4, i] = S[_S_E, i]
        out[5, i] = W[_W_FC, i]
        out[6, i] = v_hat[i]
        out[7, i] = S[_S_X4, i]
        out[8, i] = S[_S_X5, i]
        out[9, i] = W[_W_Z1, i]
        out[10, i] = W[_W_Z2, i]
    # ---- advance over [t_k, t_k+1) ----
    o = np.empty(2)
    for i in range(n):                             # matched observer, eq. 4.11
        a_md = X[2, i] * u[i] - X[3, i]
        chain_observer_update((S[_S_X3, i], S[_S_X5, i]), X[0, i], a_md, c.D_Phi, c.D_ga,
                              c.D_gy, o)
        S[_S_X3, i] = o[0]
        S[_S_X5, i] = o[1]
    ns = c.substeps
    for i in range(n):
        W[_W_SL, i] = ((q[i] - S[_S_QP, i]) / ns if (c.foh != 0.0 and ns > 1) else 0.0 * q[i])
        S[_S_QP, i] = q[i]
    ok = _observer_substep(c, q, W[_W_A], S, W, 0)
    e = admittance_filter_update(c.F_Phi, c.F_Gam, S[_S_E], S[_S_ED], W[_W_FC])
    for i in range(n):
        S[_S_E, i] = e[0, i]
        S[_S_ED, i] = e[1, i]
    return 1 if ok else 2


@jitable
def _observer_substep(c, q, a_known, S, W, i):
    """Sub-step i of the mismatched observer at the angle q + i slope (explicit Euler, step
    dt / substeps); writes the next sub-step's angle into W. False if x2_hat is not finite."""
    n = c.n
    y = W[_W_Y]
    for j in range(n):
        y[j] = q[j] + i * W[_W_SL, j]
    x = force_channel_update(c.law, S[_S_X1], S[_S_X2], S[_S_X4], y, a_known, c.omega1, c.eta,
                             c.eps, c.gains, c.dt / c.substeps, c.O_Phi, c.O_ga, c.O_gy)
    ok = True
    for j in range(n):
        S[_S_X1, j] = x[0, j]
        S[_S_X2, j] = x[1, j]
        S[_S_X4, j] = x[2, j]
        y[j] = q[j] + (i + 1) * W[_W_SL, j]
        ok = ok and math.isfinite(x[1, j])
    return ok


@kernel
def admittance_substep(i, q, a_known, S, W, C, CM):
    """Sub-step i >= 1 of the mismatched observer, with a_known = ABA at the sub-step's angle
    (W's row y) and the current x2_hat (computed by the caller). False if x2_hat is not
    finite."""
    return _observer_substep(tick_constants(C, CM), q, a_known, S, W, i)


# ------------------------------------------------------------------------------ controller
class AdmittanceController(Rebound, Controller):
    """The chapter-4 admittance controller as a sampled :class:`hydrobs.sim.Controller`.

    ``AdmittanceController(robot, actuators, params, reference)``: ``robot`` the nominal rigid
    body (``hydrobs.load_robot("hyq_leg")``), ``actuators`` the nominal
    :class:`~hydrobs.actuators.hydraulics.HydraulicActuators` (``hyq_actuators(chapter=4)``),
    ``params`` an :class:`AdmittanceControllerParams`, ``reference`` a callable
    ``t -> (p_d, p_d', p_d'')`` (a :class:`ConstantReference` or
    :class:`PiecewiseLinearReference` is evaluated inside the compiled tick, any other callable
    in Python). Measurements used: ``q``, ``P1``, ``P2`` and (load-cell configurations) ``F``.
    Output: valve voltages (n,), clipped to the valve limit.

    ``observer`` is the configured :class:`~hydrobs.estimation.esmo_force.ForceChannelObserver`
    (its parameters, stability check and spectral radius); the controller runs its laws on its
    own state, :attr:`state` (named views).
    """

    def __init__(self, robot, actuators, params: AdmittanceControllerParams, reference) -> None:
        from ..estimation.esmo_force import ForceChannelObserver

        if not isinstance(params, AdmittanceControllerParams):
            raise ParameterError(f"params must be an AdmittanceControllerParams, got "
                                 f"{type(params).__name__}")
        if not callable(reference):
            raise ParameterError("reference must be a callable t -> (p_d, p_d_dot, p_d_ddot)")
        self.robot = robot
        self.actuators = actuators
        self.config = params
        self.reference = reference
        self.dt = params.dt
        self.n = robot.nv
        if params.admittance.n != robot.task_dim:
            raise ParameterError(f"the admittance matrices are {params.admittance.n}x"
                                 f"{params.admittance.n} but the robot's task dimension is "
                                 f"{robot.task_dim}")
        if robot.task_dim != robot.nv:
            raise ParameterError(f"eq. 4.15 needs a square task Jacobian (J^-1): the robot has "
                                 f"{robot.nv} joints and a {robot.task_dim}-D task")
        self.filter = AdmittanceFilter(params.admittance, params.dt, params.admittance_method)
        self.observer = ForceChannelObserver(
            robot, actuators, law=params.observer, omega=params.omega_e1, dt=params.dt,
            eta=params.eta, eps=params.eps, substeps=params.observer_substeps,
            hold=params.observer_hold)
        n = self.n
        self._terms = tuple(TaskTerms(robot) for _ in range(3))   # at s, s + h s', s - h s'
        self._S = np.zeros((8, n))
        self._W = np.zeros((_W_ROWS, n))
        self._fid = self._terms[0].frame_id
        self._ref_law = hasattr(reference, "law_arrays")
        self._R = np.zeros((3, 3, n))
        self._C, self._CM = self._pack()
        self._shape = (n,)
        self._ready = False
        self._bind()

    _UNBOUND = ("_v_hat", "_qp", "_vp", "_qm", "_vm", "_y_sub", "_tau", "_sub_data", "_tail",
                "_k_dir", "_k_tick", "_k_sub")

    def _bind(self) -> None:
        """Views of the state and work rows handed to Pinocchio, the sub-steps' Data, the
        kernels' fixed arguments and (once compiled) their entry points."""
        S, W = self._S, self._W
        self._v_hat = S[_S_X2]
        self._qp, self._vp, self._qm, self._vm = W[_W_QP], W[_W_VP], W[_W_QM], W[_W_VM]
        self._y_sub, self._tau = W[_W_Y], W[_W_TAU]
        self._sub_data = self.robot.model.createData()
        t0 = self._terms[0]
        self._tail = (t0.task_map, t0.phi0, t0.S, S, W, self._C, self._CM, self._R)
        if self._ready:
            self._prepare()

    def _pack(self):
        """The constants of the kernels: the vector C and the matrix stack CM (layout of
        :func:`tick_constants`)."""
        p, n = self.config, self.n
        if self._ref_law:
            p0, times, dv, blend = self.reference.law_arrays()
        else:
            p0, times, dv, blend = np.zeros(n), np.zeros(0), np.zeros((0, n)), 0.0
        obs = self.observer
        O_Phi, O_ga, O_gy = obs.step_matrices
        D_Phi, D_ga, D_gy = chain_matrices(2, p.omega_e2, p.dt, "euler")
        scal = (n, len(times), LAW_CODES[p.observer], float(p.load_cells),
                float(p.alpha2_dot == "model"), p.omega_e1, p.eta, p.eps, p.observer_substeps,
                float(p.observer_hold == "foh"), p.dt, p.gains.k1, p.gains.k2, p.gains.k3,
                p.derivative_step, float(self.actuators.beta_e), p.omega_e2,
                float(self._ref_law), float(blend))
        assert len(scal) == _N_SCALARS
        C = np.concatenate([np.asarray(x, dtype=float).ravel() for x in (
            scal, obs.gains, O_ga, O_gy, D_ga, D_gy, p0, times)])
        a = p.admittance
        mats = (_hydraulic_table(self.actuators), a.M_d, a.C_d, a.K_d, self.filter.Phi,
                self.filter.Gamma, O_Phi, D_Phi, np.asarray(dv, dtype=float))
        rows = max(m.shape[0] for m in mats)
        cols = max(m.shape[1] for m in mats)
        CM = np.zeros((len(mats), max(rows, 1), cols))
        for i, m in enumerate(mats):
            CM[i, :m.shape[0], :m.shape[1]] = m
        return C, CM

    @property
    def state(self) -> AdmittanceState:
        """The live state (:class:`AdmittanceState`, named views of the array the kernels
        advance; zeros before :meth:`reset`). ``copy.deepcopy`` it to keep a checkpoint;
        assign one to restore it (copied in)."""
        return AdmittanceState(self._S)

    @state.setter
    def state(self, value: AdmittanceState) -> None:
        assign_state(self, self._S, value, AdmittanceState)

    @property
    def log_signals(self) -> tuple[Signal, ...]:
        """The declarations of the logs (:func:`admittance_log_signals`)."""
        return admittance_log_signals(self.n)

    def params(self) -> Mapping[str, object]:
        """The configuration (``self.config``) and the reference, JSON-serialisable."""
        d = self.config.as_dict()
        d["reference"] = getattr(self.reference, "as_dict", lambda: repr(self.reference))()
        return d

    def _prepare(self) -> None:
        """Compile (or load from the cache) the kernels for this controller's argument types
        (each runs once on example arguments; the state is restored)."""
        n = self.n
        S0, W0 = self._S.copy(), self._W.copy()
        t0 = self._terms[0]
        q0 = np.array(S0[_S_QP])
        z = np.zeros(n)
        tc = t0.evaluate(q0, self._v_hat)
        tail = self._tail
        self._k_dir = entry_point(admittance_direction, *((0.0, q0, z, z, z) + tc + tail))
        out = np.empty((16, n))
        self._k_tick = entry_point(admittance_tick, *((0.0, q0, z, z, z) + tc + tc + tail
                                                      + (out,)))
        self._k_sub = entry_point(admittance_substep, 1, q0, z, self._S, self._W, self._C,
                                  self._CM)
        self._S[:], self._W[:] = S0, W0
        self._ready = True

    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        n = self.n
        q0 = as_vector("y0['q']", y0["q"], n)
        P1 = as_vector("y0['P1']", y0["P1"], n)
        P2 = as_vector("y0['P2']", y0["P2"], n)
        if self.config.load_cells:
            as_vector("y0['F']", y0["F"], n)
        S = self._S
        S[:] = 0.0
        S[_S_X1] = q0
        S[_S_QP] = q0
        S[_S_X3] = self.actuators.load_force(P1, P2)   # eq. 4.11 state (x3_hat, x5_hat = 0)
        if not self._ready:
            self._prepare()

    def _measured(self, y):
        """(q, P1, P2, F) as float64 vectors of the joint count (checked: the kernels read
        them as such)."""
        n = self.n
        out = []
        for k in ("q", "P1", "P2", "F") if self.config.load_cells else ("q", "P1", "P2"):
            out.append(np.ascontiguousarray(as_vector(f"y[{k!r}]", y[k], n)))
        if not self.config.load_cells:
            out.append(out[1])
        return out

    def step(self, t: float, y: Mapping[str, np.ndarray]):
        q, P1, P2 = y["q"], y["P1"], y["P2"]
        F = y["F"] if self.config.load_cells else P1
        sh = self._shape
        if not (type(q) is _ND and q.dtype is _F8 and q.shape == sh and q.flags.c_contiguous
                and type(P1) is _ND and P1.dtype is _F8 and P1.shape == sh
                and P1.flags.c_contiguous and type(P2) is _ND and P2.dtype is _F8
                and P2.shape == sh and P2.flags.c_contiguous and type(F) is _ND
                and F.dtype is _F8 and F.shape == sh and F.flags.c_contiguous):
            q, P1, P2, F = self._measured(y)
        S, W, C, CM, R = self._S, self._W, self._C, self._CM, self._R
        if not self._ref_law:
            h = self.config.derivative_step
            for j, tt in enumerate((t, t + h, t - h)):
                R[j] = self.reference(tt)
        t = float(t)
        # the rigid-body terms at s, then at s +- h s' (TaskTerms.evaluate, written out: four
        # Pinocchio calls each on the three Data of the controller)
        model, fid = self.robot.model, self._fid
        t0, tp, tm = self._terms
        d = t0.data
        _cat(model, d, q, self._v_hat)
        _ufp(model, d, fid)
        J6c = _gfj(model, d, fid, _LWA)
        accc = _gca(model, d, fid, _LWA).vector
        tail = self._tail
        if not self._k_dir(t, q, P1, P2, F, t0.M, t0.nle, J6c, t0.p, accc, *tail):
            # an observer has diverged: a non-finite input makes the simulator stop with a
            # controller divergence carrying the partial result
            return np.full(self.n, np.nan), {}
        d = tp.data
        _cat(model, d, self._qp, self._vp)
        _ufp(model, d, fid)
        J6p = _gfj(model, d, fid, _LWA)
        accp = _gca(model, d, fid, _LWA).vector
        d = tm.data
        _cat(model, d, self._qm, self._vm)
        _ufp(model, d, fid)
        J6m = _gfj(model, d, fid, _LWA)
        accm = _gca(model, d, fid, _LWA).vector
        out = np.empty((16, self.n))
        status = self._k_tick(t, q, P1, P2, F, tp.M, tp.nle, J6p, tp.p, accp, tm.M, tm.nle, J6m,
                              tm.p, accm, *tail, out)
        if status == 0:
            # the law has broken down (e.g. a singular J): hand the simulator a non-finite
            # input, which it reports as a controller divergence with the partial result
            return np.full(self.n, np.nan), {}
        ns = self.config.observer_substeps
        if ns > 1 and status == 1:
            model, data, sub = self.robot.model, self._sub_data, self._k_sub
            y_sub, v_hat, tau = self._y_sub, self._v_hat, self._tau
            for i in range(1, ns):
                a = pin.aba(model, data, y_sub, v_hat, tau)
                if not sub(i, q, a, S, W, C, CM):
                    break
        return out[0], dict(zip(_LOG_KEYS, out[1:]))


_ND = np.ndarray
_F8 = np.dtype(np.float64)
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_cat, _ufp = pin.computeAllTerms, pin.updateFramePlacement
_gfj, _gca = pin.getFrameJacobian, pin.getFrameClassicalAcceleration
