"""Force-sensorless admittance control of a hydraulic manipulator, thesis chapter 4
(eqs. 4.12-4.15), with the proposed controller, ESOLCC and ESOC as configurations.

Structure (Fig. 4-1)
--------------------
1. **Mismatched observer** on the mechanical channel (eqs. 4.7-4.8; estimation engineer's cores,
   bound in :mod:`hydrobs.estimation.esmo_force`): joint velocity estimate ``x2_hat`` and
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
* ``f1`` depends on the sign of ``u`` (valve ports); since ``f1 > 0`` on both branches,
  ``sgn u = sgn(numerator)``, so f1 is evaluated at the numerator's sign.
* ``u`` is clipped to the valve limit (+-12 V) inside the controller so that the matched
  observer sees the applied input.

Timing (one controller period, :meth:`AdmittanceController.step`)
------------------------------------------------------------------
At ``t_k``: read the estimates for ``t_k`` (made from data up to ``t_{k-1}``, explicit Euler),
compute ``F_c_hat``, ``p_c``, ``u_k``; then advance the observers with ``(q_k, F_k, x3_k, u_k)``
and the admittance filter with ``F_c_hat`` held over the period (exact ZOH).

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

from dataclasses import dataclass, field
from typing import Mapping, NamedTuple

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import ParameterError
from ..sim.interfaces import Controller
from ..estimation.matched_disturbance import MatchedState, matched_disturbance_step
from .admittance_filter import AdmittanceFilter, AdmittanceParams

__all__ = ["BacksteppingGains", "AdmittanceControllerParams", "ConstantReference",
           "PiecewiseLinearReference", "InnerLoop", "inner_loop", "alpha2_directional_derivative",
           "valve_command", "AdmittanceController", "CONFIG_NAMES"]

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
class ConstantReference:
    """p_d(t) = p0 (case 1)."""

    def __init__(self, p0) -> None:
        self.p0 = as_vector("p0", p0)

    def __call__(self, t: float):
        z = np.zeros_like(self.p0)
        return self.p0.copy(), z, z.copy()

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
    2.5x^4`` on [0, 1].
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
        self._dv = np.diff(v, axis=0)            # velocity change at each kink (one per time)

    @staticmethod
    def _ramp(s: float, b: float):
        """(R, R', R'') of the smoothed unit ramp at s (kink at s = 0)."""
        if b == 0.0 or s >= 0.5 * b:
            return (max(s, 0.0), 1.0 if s > 0.0 else 0.0, 0.0)
        if s <= -0.5 * b:
            return (0.0, 0.0, 0.0)
        x = (s + 0.5 * b) / b
        R = b * (x ** 6 - 3.0 * x ** 5 + 2.5 * x ** 4)
        Rd = 6.0 * x ** 5 - 15.0 * x ** 4 + 10.0 * x ** 3
        Rdd = (30.0 * x ** 4 - 60.0 * x ** 3 + 30.0 * x ** 2) / b
        return (R, Rd, Rdd)

    def __call__(self, t: float):
        p = self.points[0].copy()
        v = np.zeros_like(p)
        a = np.zeros_like(p)
        for ti, dv in zip(self.times, self._dv):
            R, Rd, Rdd = self._ramp(t - ti, self.blend)
            if R or Rd or Rdd:
                p += dv * R
                v += dv * Rd
                a += dv * Rdd
        return p, v, a

    def as_dict(self) -> dict:
        return {"kind": "piecewise_linear", "times": self.times.tolist(),
                "points": self.points.tolist(), "blend_s": self.blend}


# ------------------------------------------------------------------------------ pure laws
def _solve(A, b):
    """A^-1 b; closed form for 2x2 (the leg's hot path), LAPACK otherwise."""
    if A.shape == (2, 2):
        a, c, d, e = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
        det = a * e - c * d
        return np.array([(e * b[0] - c * b[1]) / det, (a * b[1] - d * b[0]) / det])
    return np.linalg.solve(A, b)


def _actuator_jacobian(actuators, q):
    """Diagonal entries of J_a at q (the mounting's closed form, no validation)."""
    J = np.asarray(actuators.mounting.jacobian(q), dtype=float)
    return np.diag(J).copy() if J.ndim == 2 else J


def _f1_f2(actuators, q, Ja, v_hat, P1, P2, u):
    """(f1, f2) of eq. 4.4 through the actuator engineer's pure ``control_terms``."""
    from ..actuators.hydraulics import control_terms
    V1, V2 = actuators.volumes(q)
    f1, f2, _ = control_terms(u, P1, P2, Ja * v_hat, V1, V2, actuators.A1, actuators.A2,
                              actuators.beta_e, actuators.k, actuators.P_s, actuators.P_r,
                              np.asarray(actuators.C0, dtype=float))
    return f1, f2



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
    the controller state ``(t, q, v_hat, x4_hat, e_d, e_d_dot)``."""
    M = robot.M(q)
    J = robot.task_jacobian(q)
    p = robot.task_pose(q)
    Jdv = robot.task_jacobian_dot_v(q, v_hat)
    nle = robot.nle(q, v_hat)
    Ja = _actuator_jacobian(actuators, q)
    # eq. 4.12: F_c_hat = J^-T M x4_hat (the estimation engineer's contact_force computes the
    # same with rank checks; a test proves them equal; this is the hot path)
    F_c_hat = _solve(J.T, M @ x4_hat)
    # eq. 4.13-4.14
    e_dd = _solve(adm.M_d, F_c_hat - adm.C_d @ e_d_dot - adm.K_d @ e_d)
    p_d, p_d_dot, p_d_ddot = reference(t)
    p_c = p_d + e_d
    p_c_dot = p_d_dot + e_d_dot
    p_c_ddot = p_d_ddot + e_dd
    # eq. 4.15
    p_dot_hat = J @ v_hat
    z1 = p - p_c
    alpha1 = p_c_dot - gains.k1 * z1
    z2 = p_dot_hat - alpha1
    alpha1_dot = p_c_ddot - gains.k1 * (p_dot_hat - p_c_dot)
    q_ddot_c = _solve(J, alpha1_dot - gains.k2 * z2 - Jdv)
    tau_c = M @ (q_ddot_c - x4_hat) + nle
    alpha2_model = tau_c / Ja          # J_a diagonal: J_a^-T tau = tau / diag(J_a)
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
    return (a_p - a_m) / (2.0 * h)


def valve_command(numerator, q, v_hat, P1, P2, actuators):
    """u = numerator / f1(x1) with f1 evaluated on the valve branch of sgn(numerator)
    (f1 > 0 on both branches, so sgn u = sgn numerator); also returns f1 and f2(x1, x2_hat)."""
    f1, f2 = _f1_f2(actuators, q, _actuator_jacobian(actuators, q), v_hat, P1, P2, numerator)
    f1_safe = np.maximum(f1, 1e-12 * np.max(np.abs(f1)) + 1e-30)
    return numerator / f1_safe, f1, f2


# ------------------------------------------------------------------------------ controller
class AdmittanceController(Controller):
    """The chapter-4 admittance controller as a sampled :class:`hydrobs.sim.Controller`.

    ``AdmittanceController(robot, actuators, params, reference)``: ``robot`` the nominal rigid
    body (``hydrobs.load_robot("hyq_leg")``), ``actuators`` the nominal
    :class:`~hydrobs.actuators.hydraulics.HydraulicActuators` (``hyq_actuators(chapter=4)``),
    ``params`` an :class:`AdmittanceControllerParams`, ``reference`` a callable
    ``t -> (p_d, p_d', p_d'')``. Measurements used: ``q``, ``P1``, ``P2`` and (load-cell
    configurations) ``F``. Output: valve voltages (2,), clipped to the valve limit.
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
        self.filter = AdmittanceFilter(params.admittance, params.dt, params.admittance_method)
        self.observer = ForceChannelObserver(
            robot, actuators, law=params.observer, omega=params.omega_e1, dt=params.dt,
            eta=params.eta, eps=params.eps, substeps=params.observer_substeps,
            hold=params.observer_hold)
        self._u_max = np.asarray(actuators.u_max, dtype=float)
        self._md = None
        self._adm = None

    def params(self) -> Mapping[str, object]:
        """The configuration (``self.config``) and the reference, JSON-serialisable."""
        d = self.config.as_dict()
        d["reference"] = getattr(self.reference, "as_dict", lambda: repr(self.reference))()
        return d

    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        q0 = as_vector("y0['q']", y0["q"], self.n)
        x3 = self.actuators.load_force(y0["P1"], y0["P2"])
        self.observer.reset(q0)
        self._md = MatchedState(x3.copy(), np.zeros(self.n))          # eq. 4.11 state
        self._adm = self.filter.initial_state()

    def _drive_force(self, y, x3):
        if self.config.load_cells:
            return as_vector("y['F']", y["F"], self.n)
        return x3

    def step(self, t: float, y: Mapping[str, np.ndarray]):
        p = self.config
        q = np.asarray(y["q"], dtype=float)
        P1 = np.asarray(y["P1"], dtype=float)
        P2 = np.asarray(y["P2"], dtype=float)
        x3 = self.actuators.load_force(P1, P2)
        F = self._drive_force(y, x3)
        friction_meas = x3 - F                   # measured cylinder friction (0 without cells)
        obs = self.observer
        v_hat = obs.v_hat.copy()
        x4_hat = obs.x4_hat.copy()
        if not (np.all(np.isfinite(v_hat)) and np.all(np.isfinite(x4_hat))
                and np.all(np.isfinite(self._md.x5_hat))):
            # an observer has diverged: a non-finite input makes the simulator stop with a
            # controller divergence carrying the partial result
            return np.full(self.n, np.nan), {}
        adm = self._adm
        il = inner_loop(self.robot, self.actuators, p.admittance, p.gains, self.reference, t,
                        q, v_hat, x4_hat, adm.e_d, adm.e_d_dot)
        alpha2 = friction_meas + il.alpha2_model
        z3 = x3 - alpha2
        # derivative of alpha2 along the controller state
        Ja = _actuator_jacobian(self.actuators, q)
        tau_drive = Ja * F
        if p.alpha2_dot == "observer":
            d_obs = obs.deriv(q, tau_drive)
            v_dot, x4_dot = d_obs.x2_hat, d_obs.x4_hat
        else:
            v_dot = self.robot.forward_dynamics(q, v_hat, tau_drive) + x4_hat
            x4_dot = np.zeros(self.n)
        state = (q, v_hat, x4_hat, adm.e_d, adm.e_d_dot)
        state_dot = (v_hat, v_dot, x4_dot, adm.e_d_dot, il.e_d_ddot)
        alpha2_dot = alpha2_directional_derivative(
            self.robot, self.actuators, p.admittance, p.gains, self.reference, t, state,
            state_dot, p.derivative_step)
        x3_hat, x5_hat = self._md
        num = -x5_hat + alpha2_dot - p.gains.k3 * z3
        # u = (f2 - x5_hat + alpha2_dot - k3 z3) / f1: f2 first (independent of the branch)
        _, f2 = _f1_f2(self.actuators, q, Ja, v_hat, P1, P2, np.ones(self.n))
        num = num + f2
        if not np.all(np.isfinite(num)):
            # the law has broken down (e.g. a singular J): hand the simulator a non-finite
            # input, which it reports as a controller divergence with the partial result
            return np.full(self.n, np.nan), {}
        f1, _ = _f1_f2(self.actuators, q, Ja, v_hat, P1, P2, num)
        f1 = np.maximum(f1, 1e-30)
        u_raw = num / f1
        u = np.clip(u_raw, -self._u_max, self._u_max)
        # ---- advance the states over [t_k, t_k+1) ----
        f1_u = f1           # clipping keeps the sign, so the branch (and f1) is the same
        a_known = f1_u * u - f2
        self._md = matched_disturbance_step(self._md, x3, a_known, p.omega_e2, p.dt, "euler")
        obs.update(q, tau_drive)
        self._adm = self.filter.step(adm, il.F_c_hat)
        logs = {"p": il.p, "p_c": il.p_c, "p_d": il.p_c - adm.e_d, "e_d": adm.e_d.copy(),
                "F_c_hat": il.F_c_hat, "v_hat": v_hat, "x4_hat": x4_hat, "x5_hat": x5_hat,
                "z1": il.z1, "z2": il.z2, "z3": z3, "alpha2": alpha2, "alpha2_dot": alpha2_dot,
                "u_raw": u_raw, "friction_meas": friction_meas}
        return u, logs
