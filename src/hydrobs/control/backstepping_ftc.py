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
      d/dt(1/J_a,i) = -J_a,i' v_i / J_a,i^2      (J_a,i' = dJ_a,i/dq_i, central difference of the
                                                   mounting Jacobian, step 1e-6 rad)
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

Symbols
-------
==================  ===================  ==========================================================
thesis              code                 meaning [unit]
==================  ===================  ==========================================================
x_1, x_2            ``q``, ``v``         joint angles [rad], velocities [rad/s]
x2_bar              ``v_bar``            Levant velocity [rad/s]
x_3                 ``x_3``              cylinder forces A_1 P_1 - A_2 P_2 [N]
x_d                 ``q_d``              reference [rad] (and its derivatives)
z_1, z_2, z_3       ``z_1, z_2, z_3``    backstepping errors [rad], [rad/s], [N]
alpha_1, alpha_2    ``alpha_1, alpha_2`` virtual controls [rad/s], [N]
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

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
import pinocchio as pin

from .._validation import check_nonnegative, check_positive
from ..errors import ParameterError
from ..actuators.hydraulics import control_terms
from ..estimation.discretization import chain_observer_step
from ..estimation.eso import ESOState, eso_step
from ..estimation.fault_detection import FaultDetector
from ..estimation.leakage_identification import leakage_identification_rate
from ..estimation.levant import levant_step
from ..sim.interfaces import Controller

__all__ = ["BacksteppingFTC", "BacksteppingFTCGains", "DifferentiatorSettings", "VirtualControls",
           "virtual_controls", "control_input", "mounting_jacobian_prime", "MODES"]

#: the three controllers of section 3.5.2
MODES = ("FTC", "BC2", "BCA")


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


def virtual_controls(model: pin.Model, data: pin.Data, q, v, a, x4_hat, x4_hat_dot,
                     q_d, q_d_dot, q_d_ddot, q_d_dddot, J_a, J_a_prime,
                     k_1: float, k_2: float) -> VirtualControls:
    """Steps 1-2 of the backstepping design and the exact time derivatives of the virtual
    controls (module docstring). ``J_a`` and ``J_a_prime`` are the diagonals of ``dc/dq`` and
    ``d^2 c_i/dq_i^2``; ``v`` is the velocity used in the law (``x2_bar``), ``a`` the acceleration
    used for the derivatives.
    """
    z_1 = q - q_d
    alpha_1 = q_d_dot - k_1 * z_1
    z_1_dot = v - q_d_dot
    alpha_1_dot = q_d_ddot - k_1 * z_1_dot
    z_2 = v - alpha_1
    beta = alpha_1_dot - z_1 - k_2 * z_2 - x4_hat
    # tau_beta = M beta + C(q, v) v + G and its partial derivatives (exact, Pinocchio)
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q, v, beta)
    tau_beta = np.array(data.tau)
    alpha_2 = tau_beta / J_a
    alpha_1_ddot = q_d_dddot - k_1 * (a - q_d_ddot)
    z_2_dot = a - alpha_1_dot
    beta_dot = alpha_1_ddot - z_1_dot - k_2 * z_2_dot - x4_hat_dot
    tau_beta_dot = dtau_dq @ v + dtau_dv @ a + M @ beta_dot
    alpha_2_dot = -J_a_prime * v / J_a**2 * tau_beta + tau_beta_dot / J_a
    return VirtualControls(z_1, z_2, alpha_1, alpha_1_dot, alpha_2, alpha_2_dot, np.array(M))


def control_input(f_1: Callable[[np.ndarray], np.ndarray], f_2, f_3, x_3, vc: VirtualControls,
                  J_a, x5_hat, C_hat, s, k_3: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 3, eq. (3.39), before saturation. Returns ``(u, z_3)``.

    ``f_1`` is a callable ``sign -> f_1`` (the valve gain of (3.11) depends on the sign of ``u``
    through ``s*(u)``; ``f_1 > 0``, so ``sign(u)`` is the sign of the bracket of (3.39)).
    ``J_a M^-T z_2`` uses the diagonal ``J_a`` (M symmetric).
    """
    z_3 = x_3 - vc.alpha_2
    cross = J_a * np.linalg.solve(vc.M, vc.z_2)
    num = (f_2 - (1.0 - s) * x5_hat + s * f_3 * C_hat + vc.alpha_2_dot - cross - k_3 * z_3)
    sign = np.where(num >= 0.0, 1.0, -1.0)
    return num / f_1(sign), z_3


def mounting_jacobian_prime(mounting, q, h: float = 1e-6) -> np.ndarray:
    """Diagonal of ``d^2 c_i / dq_i^2`` [m/rad^2] for a mounting with diagonal ``J_a``.

    For a triangle mount (sides ``a``, ``b``, opening angle ``theta = theta0 + sign q``,
    ``c^2 = a^2 + b^2 - 2 a b cos theta``) it is exact: differentiating ``c c' = sign a b sin theta``
    gives ``c'' = (a b cos theta - c'^2) / c``. Any other mounting object with ``jacobian(q)`` uses a
    central difference with step ``h`` [rad] (truncation error O(h^2)).
    """
    q = np.asarray(q, dtype=float)
    mounts = [getattr(mounting, name, None) for name in ("hfe", "kfe")]
    if all(m is not None and hasattr(m, "theta0") for m in mounts):
        out = np.empty(2)
        for i, m in enumerate(mounts):
            th = m.theta0 + m.sign * q[i]
            c = float(m.length(q[i]))
            jp = float(m.jacobian(q[i]))
            out[i] = (m.a * m.b * np.cos(th) - jp * jp) / c
        return out
    n = q.shape[0]
    out = np.empty(n)
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = h
        out[i] = (mounting.jacobian(q + dq)[i] - mounting.jacobian(q - dq)[i]) / (2 * h)
    return out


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


class BacksteppingFTC(Controller):
    """The chapter-3 controller (module docstring) as a sampled :class:`hydrobs.sim.Controller`.

    Parameters
    ----------
    robot : hydrobs.Manipulator
        Nominal rigid-body model (M, C, G through Pinocchio).
    actuators : hydrobs.actuators.hydraulics.HydraulicActuators
        Nominal actuator model (f_1, f_2, f_3 of eq. 3.11, J_a, chamber volumes): the same
        implementation the plant uses.
    reference : callable
        ``reference(t) -> (q_d, q_d_dot, q_d_ddot, q_d_dddot)`` each (n,) [rad, rad/s, ...].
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
    """

    def __init__(self, robot, actuators, reference, *, mode: str = "FTC",
                 gains: BacksteppingFTCGains | None = None, rho=None, t_arm: float = 1.0,
                 differentiators: DifferentiatorSettings | None = None,
                 dt: float = 1e-3, name: str | None = None,
                 velocity_source: str = "levant") -> None:
        if mode not in MODES:
            raise ParameterError(f"mode = {mode!r} is not valid: choose one of {list(MODES)} "
                                 "(FTC = proposed, BC2 = both observers, BCA = mismatched "
                                 "observer + identification)")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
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
            rho = np.broadcast_to(np.asarray(rho, float), (self.n,)).copy()
            self.detector = FaultDetector(rho, t_arm=t_arm, latch=True)
        else:
            self.detector = None
        self.rho = None if rho is None else np.broadcast_to(np.asarray(rho, float), (self.n,))
        self.t_arm = float(t_arm)
        self.name = name or mode
        if velocity_source not in ("levant", "measured"):
            raise ParameterError(f"velocity_source = {velocity_source!r}: choose 'levant' (Remark 1) "
                                 "or 'measured' (diagnostic: needs y['v'] from the plant)")
        self.velocity_source = velocity_source
        self._u_max = np.broadcast_to(np.asarray(actuators.u_max, float), (self.n,)) \
            if hasattr(actuators, "u_max") else np.full(self.n, self.gains.u_max)
        self._u_max = np.minimum(self._u_max, self.gains.u_max)
        self._signs = np.array([np.ones(self.n), -np.ones(self.n)])
        mounts = [getattr(actuators.mounting, nm, None) for nm in ("hfe", "kfe")]
        if self.n == 2 and all(m is not None and hasattr(m, "theta0") for m in mounts) and \
                hasattr(actuators, "cylinders"):
            self._tri = [(m.a ** 2 + m.b ** 2, m.a * m.b, m.theta0, float(m.sign)) for m in mounts]
            self._c_min = np.asarray(actuators.mounting.c_min, float)
            cyl = actuators.cylinders
            self._x_ref = np.array([c.x_ref for c in cyl], float)
            self._V01 = np.array([c.V01 for c in cyl], float)
            self._V02 = np.array([c.V02 for c in cyl], float)
        else:
            self._tri = None
        self._C0 = np.asarray(actuators.C0, dtype=float)
        self._state = None

    # -- helpers -------------------------------------------------------------------------------
    def _s(self, t: float, x5_hat) -> np.ndarray:
        if self.mode == "BC2":
            return np.zeros(self.n)
        if self.mode == "BCA":
            return np.ones(self.n)
        return self.detector.update(t, x5_hat)

    def _mount_terms(self, q):
        """J_a, dJ_a/dq (diagonals), V_1, V_2 at q: one pass over the triangle mounts when the
        mounting has them (same formulas as :mod:`hydrobs.actuators.mounting`, tested equal),
        else through the actuator object."""
        if self._tri is None:
            V_1, V_2 = self.act.volumes(q)
            return (self.act.jacobian(q), mounting_jacobian_prime(self.act.mounting, q), V_1, V_2)
        J = np.empty(self.n)
        Jp = np.empty(self.n)
        c = np.empty(self.n)
        for i, (a2b2, ab, th0, sg) in enumerate(self._tri):
            th = th0 + sg * q[i]
            ci = np.sqrt(a2b2 - 2.0 * ab * np.cos(th))
            J[i] = sg * ab * np.sin(th) / ci
            Jp[i] = (ab * np.cos(th) - J[i] * J[i]) / ci
            c[i] = ci
        y = c - self._c_min - self._x_ref
        return J, Jp, self._V01 + self.act.A1 * y, self._V02 - self.act.A2 * y

    def reset(self, t0: float, y0) -> None:
        q0 = np.asarray(y0["q"], float).copy()
        P1 = np.asarray(y0["P1"], float)
        P2 = np.asarray(y0["P2"], float)
        x3 = self.act.load_force(P1, P2)
        n = self.n
        z = np.zeros(n)
        self._lev_q = tuple([q0] + [z.copy() for _ in range(self.diff.order_q)])
        self._lev_x3 = tuple([x3] + [z.copy() for _ in range(self.diff.order_x3)])
        self._eso = ESOState(q0.copy(), z.copy(), z.copy())       # (q_hat, v_hat, x4_hat)
        self._mdo = (x3.copy(), z.copy())                          # (x3_hat, x5_hat)
        self._C_hat = z.copy()
        self._u_prev = z.copy()
        self._f1u_prev = z.copy()
        if self.detector is not None:
            self.detector.reset()
        self._state = True

    def step(self, t: float, y):
        if self._state is None:
            raise RuntimeError("BacksteppingFTC: call reset(t0, y0) before step()")
        g = self.gains
        q = np.asarray(y["q"], float)
        P1 = np.asarray(y["P1"], float)
        P2 = np.asarray(y["P2"], float)
        x_3 = self.act.load_force(P1, P2)
        # Levant estimates at t_k (from samples up to t_{k-1}); then advance with the sample
        v_bar = self._lev_q[1] if self.velocity_source == "levant" else np.asarray(y["v"], float)
        z_x3 = self._lev_x3[1]                                     # z = x3_bar of (3.23)
        self._lev_q = levant_step(self._lev_q, q, self.diff.L_q, self.dt)
        self._lev_x3 = levant_step(self._lev_x3, x_3, self.diff.L_x3, self.dt)
        # switching term (3.33) from the matched estimate at t_k
        x3_hat, x5_hat = self._mdo
        s = self._s(t, x5_hat)
        # hydraulic terms (3.11) at the measured q, P and the Levant velocity
        J_a, J_a_prime, V_1, V_2 = self._mount_terms(q)
        act = self.act
        # both valve-port signs at once (row 0: u >= 0, row 1: u < 0); same law as the plant's
        f_1_both, f_2, f_3 = control_terms(self._signs, P1, P2, J_a * v_bar, V_1, V_2, act.A1,
                                           act.A2, act.beta_e, act.k, act.P_s, act.P_r,
                                           self._C0)
        f_1_pos, f_1_neg = f_1_both[0], f_1_both[1]
        f_2 = np.asarray(f_2, float)                     # f_2, f_3 do not depend on sgn u
        f_3 = np.asarray(f_3, float)
        # identification (3.25), active where s = 1, with the input of the last period
        # (explicit Euler; leakage_identification_step is the checked form of this line)
        rate = leakage_identification_rate(self._C_hat, z_x3, self._f1u_prev, f_2, f_3, g.Gamma)
        self._C_hat = self._C_hat + self.dt * np.where(s > 0, rate, 0.0)
        # mismatched observer signals: model acceleration (ABA), x4_hat and its rate
        q_hat, v_hat, x4_hat = self._eso
        a_model = np.array(pin.aba(self.model, self.data, q, v_bar, J_a * x_3))
        x4_hat_dot = g.omega_e1 ** 3 * (q - q_hat)
        a = a_model + x4_hat
        q_d, q_d_dot, q_d_ddot, q_d_dddot = self.reference(t)
        vc = virtual_controls(self.model, self.data, q, v_bar, a, x4_hat, x4_hat_dot,
                              q_d, q_d_dot, q_d_ddot, q_d_dddot, J_a, J_a_prime, g.k_1, g.k_2)

        def f_1(sign):
            return np.where(sign > 0, f_1_pos, f_1_neg)

        u_raw, z_3 = control_input(f_1, f_2, f_3, x_3, vc, J_a, x5_hat, self._C_hat, s, g.k_3)
        u = np.minimum(np.maximum(u_raw, -self._u_max), self._u_max)
        f_1_u = np.where(u >= 0.0, f_1_pos, f_1_neg) * u
        # observer updates over [t_k, t_{k+1}) (explicit Euler)
        self._eso = eso_step(self._eso, q, a_model, g.omega_e1, self.dt)
        self._mdo = chain_observer_step(self._mdo, x_3, f_1_u - f_2, g.omega_e2, self.dt)
        self._u_prev = u
        self._f1u_prev = f_1_u
        logs = {
            "q_d": q_d, "z_1": vc.z_1, "z_2": vc.z_2, "z_3": z_3, "alpha_1": vc.alpha_1,
            "alpha_2": vc.alpha_2, "alpha_2_dot": vc.alpha_2_dot, "v_bar": v_bar,
            "x4_hat": x4_hat, "tau_d_hat": -(vc.M @ x4_hat), "x5_hat": x5_hat,
            "C_hat": self._C_hat.copy(), "s": s, "z": z_x3, "u_raw": u_raw,
        }
        return u, logs

    def params(self):
        g = self.gains
        return {"controller": "BacksteppingFTC", "name": self.name, "mode": self.mode,
                "k_1": g.k_1, "k_2": g.k_2, "k_3": g.k_3, "omega_e1": g.omega_e1,
                "omega_e2": g.omega_e2, "Gamma": g.Gamma, "u_max": g.u_max, "dt": self.dt,
                "rho": None if self.rho is None else self.rho.tolist(), "t_arm": self.t_arm,
                "levant": {"order_q": self.diff.order_q, "L_q": self.diff.L_q,
                           "order_x3": self.diff.order_x3, "L_x3": self.diff.L_x3},
                "discretization": "explicit Euler (observers, differentiators, identification)"}
