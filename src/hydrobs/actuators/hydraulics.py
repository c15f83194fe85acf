"""Pressure dynamics (eq. 3.6) and the control-oriented terms f_1, f_2, f_3 (eqs. 3.10-3.11,
4.3-4.4), one implementation shared by plants, observers and controllers.

Equations (per cylinder i; all arrays broadcast over the cylinders)
------------------------------------------------------------------
    P1_dot = beta_e / V_1 (-A_1 c_dot - q_L + Q_1) + w_1                       (3.6)
    P2_dot = beta_e / V_2 ( A_2 c_dot + q_L - Q_2) + w_2
    c_dot = J_a q_dot,  V_1 = V_01 + A_1 y,  V_2 = V_02 - A_2 y                (cylinder.py)

With x_3 = A_1 P_1 - A_2 P_2 (load force, eq. 3.5) this gives eq. 3.10's third row,
    x3_dot = f_1 u - f_2 - f_3 C_t + f,           f = A_1 w_1 - A_2 w_2
    f_1 = (A_1 beta_e / V_1) k R_1 + (A_2 beta_e / V_2) k R_2                  (3.11)
    f_2 = (A_1 beta_e / V_1)(A_1 c_dot + C_0 dP) + (A_2 beta_e / V_2)(A_2 c_dot + C_0 dP)
    f_3 = (A_1 beta_e / V_1 + A_2 beta_e / V_2) sqrt(|dP|) sgn(dP)
    R_1 = s(u) sqrt(P_s - P_1) + s(-u) sqrt(P_1 - P_r)
    R_2 = s(u) sqrt(P_2 - P_r) + s(-u) sqrt(P_s - P_2),      dP = P_1 - P_2, k = k_q k_u.

(The thesis writes J_a x_2 for c_dot; for the HyQ leg J_a is diagonal.) The identity
x3_dot = A_1 P1_dot - A_2 P2_dot = f_1 u - f_2 - f_3 C_t + f is exact wherever the pressures
lie in [P_r, P_s] (tested). In R_1, R_2 the differences are clamped at 0 (documented choice:
R is a non-negative gain; a measured pressure a little above P_s gives R = 0, not NaN); the
plant's orifice law uses the signed root instead (valve.py), identical inside the range.

The laws are written once, as scalar functions in :mod:`hydrobs.actuators.laws`
(:func:`~.laws.pressure_rates`, :func:`~.laws.control_terms`, :func:`~.laws.valve_flows`,
:func:`~.laws.internal_leakage`, :func:`~.laws.chamber_volumes`, :func:`~.laws.load_force`);
the functions and methods here apply them entry by entry to arrays (one cylinder per entry).

Units: f_1 [N/(s V)], f_2 [N/s], f_3 [N/(s m^3/(s sqrt(Pa)))] = [N sqrt(Pa) / m^3],
f and x3_dot [N/s]; u [V]; P [Pa]; V [m^3]; A [m^2]; q_dot [rad/s]; J_a [m/rad]; w [Pa/s].

Symbols
-------
=========  ============  ================================================
thesis     code          meaning [unit]
=========  ============  ================================================
beta_e     beta_e        effective bulk modulus [Pa]
P_1, P_2   P1, P2        chamber pressures [Pa]
Q_1, Q_2   Q1, Q2        valve flows (in to 1, out of 2) [m^3/s]
q_L        q_L           internal leakage 1 -> 2 [m^3/s]
w_1, w_2   w1, w2        pressure-rate modelling errors [Pa/s]
x_3        x3            load force A_1 P_1 - A_2 P_2 [N]
f_1..f_3   f1, f2, f3    control-oriented terms (units above)
C_t        C_t           leakage fault coefficient [m^3/(s sqrt(Pa))]
=========  ============  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import ParameterError
from . import laws
from ._arrays import elementwise
from .cylinder import Cylinder
from .valve import ServoValve


@dataclass(frozen=True)
class Fluid:
    """Hydraulic fluid.

    Parameters
    ----------
    beta_e : float
        Effective bulk modulus [Pa] (Table 3-2: 1.25 GPa = 1.25e9 Pa), in [1e7, 1e10].
    """

    beta_e: float

    def __post_init__(self) -> None:
        v = check_positive("beta_e", self.beta_e, "Pa")
        if not (1e7 <= v <= 1e10):
            hint = ""
            if 100.0 <= v <= 1e4:
                hint = (" It looks like MPa passed as Pa: multiply by hydrobs.units.MPA, e.g. "
                        "1250 * MPA = 1.25e9 Pa.")
            elif 0.01 <= v < 100.0:
                hint = (" It looks like GPa passed as Pa: multiply by hydrobs.units.GPA, e.g. "
                        "1.25 * GPA.")
            elif 1e4 < v < 1e7:
                hint = " It looks like bar or kPa passed as Pa."
            raise ParameterError(f"beta_e = {v:g} Pa is outside the valid range [1e+07, 1e+10] Pa "
                                 f"(0.01 to 10 GPa; mineral oil with entrained air is 0.7-1.8 "
                                 f"GPa).{hint}")

    def to_dict(self) -> dict:
        return {"beta_e": self.beta_e}


def pressure_rates(P1, P2, V1, V2, A1, A2, c_dot, Q1, Q2, q_L, beta_e, w1=0.0, w2=0.0):
    """Chamber pressure rates (P1_dot, P2_dot) [Pa/s] of eq. 3.6.

    Parameters (SI, broadcastable arrays or scalars): pressures P1, P2 [Pa]; volumes V1, V2
    [m^3]; areas A1, A2 [m^2]; cylinder velocity c_dot = J_a q_dot [m/s]; valve flows Q1 (into
    chamber 1), Q2 (out of chamber 2) [m^3/s]; leakage q_L (1 -> 2) [m^3/s]; bulk modulus beta_e
    [Pa]; modelling errors w1, w2 [Pa/s]. P1, P2 enter only through Q and q_L; they are
    arguments so the signature reads as the equation does.
    """
    del P1, P2
    return elementwise(laws.pressure_rates, beta_e, V1, V2, A1, A2, c_dot, Q1, Q2, q_L, w1, w2,
                       nout=2)


def control_terms(u, P1, P2, c_dot, V1, V2, A1, A2, beta_e, k, P_s, P_r, C0):
    """The terms (f_1, f_2, f_3) of eq. 3.11 (broadcastable arrays).

    u [V] (only its sign matters: it selects the valve ports, s(u) = 1 for u >= 0); P1, P2
    [Pa]; c_dot = J_a q_dot [m/s]; V1, V2 [m^3]; A1, A2 [m^2]; beta_e [Pa]; k = k_q k_u
    [m^3/(s V sqrt(Pa))]; P_s, P_r [Pa]; C0 [m^3/(s Pa)]. Returns f_1 [N/(s V)], f_2 [N/s],
    f_3 [N sqrt(Pa)/m^3] with x3_dot = f_1 u - f_2 - f_3 C_t + f.
    """
    return elementwise(laws.control_terms, u, beta_e, V1, V2, A1, A2, c_dot, P1, P2, k, P_s,
                       P_r, C0, nout=3)


def _per_cylinder(name, value, n, cls):
    if isinstance(value, cls):
        return (value,) * n
    value = tuple(value)
    if len(value) != n:
        raise ParameterError(f"{name} must be one {cls.__name__} or {n} of them (one per "
                             f"cylinder), got {len(value)}")
    for v in value:
        if not isinstance(v, cls):
            raise ParameterError(f"{name} entries must be {cls.__name__}, got {type(v).__name__}")
    return value


@dataclass(frozen=True)
class HydraulicActuators:
    """n valve-controlled cylinders on a mounting with a diagonal J_a: the nominal (or true)
    actuator model that plants and controllers share.

    Parameters
    ----------
    cylinders : Cylinder or tuple of Cylinder
        One per joint (a single one is used for all).
    valves : ServoValve or tuple of ServoValve
        One per joint.
    fluid : Fluid
        Bulk modulus.
    mounting : object
        Kinematics with ``lengths(q)`` [m], ``jacobian(q)`` (diagonal entries (n,) [m/rad])
        and ``c_min`` (n,) [m] (e.g. :class:`~hydrobs.actuators.mounting.HyQLegMounting`).
    C0 : float or tuple
        Nominal laminar leakage coefficient(s) C_0 [m^3/(s Pa)] (Table 3-2: 1e-15).
    n : int
        Number of joints/cylinders.
    """

    cylinders: object
    valves: object
    fluid: Fluid
    mounting: object
    C0: object = 1e-15
    n: int = 2

    def __post_init__(self) -> None:
        n = self.n
        cyl = _per_cylinder("cylinders", self.cylinders, n, Cylinder)
        val = _per_cylinder("valves", self.valves, n, ServoValve)
        object.__setattr__(self, "cylinders", cyl)
        object.__setattr__(self, "valves", val)
        if not isinstance(self.fluid, Fluid):
            raise ParameterError(f"fluid must be a Fluid, got {type(self.fluid).__name__}")
        for attr in ("lengths", "jacobian", "c_min"):
            if not hasattr(self.mounting, attr):
                raise ParameterError(f"mounting must provide {attr!r} (lengths(q), jacobian(q), "
                                     f"c_min), got {type(self.mounting).__name__}")
        C0 = np.broadcast_to(np.asarray(self.C0, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(C0)) or np.any(C0 < 0) or np.any(C0 > 1e-9):
            raise ParameterError(f"C0 = {C0.tolist()} m^3/(s Pa) must lie in [0, 1e-9] "
                                 f"(Table 3-2: 1e-15)")
        object.__setattr__(self, "C0", tuple(C0.tolist()))
        object.__setattr__(self, "_cyl_records", tuple(c.record() for c in cyl))
        arr = {
            "A1": [c.A1 for c in cyl], "A2": [c.A2 for c in cyl], "V01": [c.V01 for c in cyl],
            "V02": [c.V02 for c in cyl], "x_ref": [c.x_ref for c in cyl],
            "stroke": [c.stroke for c in cyl], "k": [v.k for v in val],
            "P_s": [v.P_s for v in val], "P_r": [v.P_r for v in val],
            "u_max": [v.u_max for v in val], "C0_": C0.tolist(),
        }
        for key, vals in arr.items():
            a = np.array(vals, dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, "_" + key.rstrip("_"), a)

    # -- arrays (read-only views) --------------------------------------------------------------
    @property
    def A1(self) -> np.ndarray:
        """Cap-side areas (n,) [m^2]."""
        return self._A1

    @property
    def A2(self) -> np.ndarray:
        """Rod-side areas (n,) [m^2]."""
        return self._A2

    @property
    def beta_e(self) -> float:
        """Bulk modulus [Pa]."""
        return self.fluid.beta_e

    @property
    def P_s(self) -> np.ndarray:
        """Supply pressures (n,) [Pa]."""
        return self._P_s

    @property
    def P_r(self) -> np.ndarray:
        """Return pressures (n,) [Pa]."""
        return self._P_r

    @property
    def k(self) -> np.ndarray:
        """Valve coefficients k = k_q k_u (n,) [m^3/(s V sqrt(Pa))]."""
        return self._k

    @property
    def u_max(self) -> np.ndarray:
        """Voltage limits (n,) [V]."""
        return self._u_max

    def _vec(self, name, x) -> np.ndarray:
        return as_vector(name, x, self.n)

    # -- kinematics ------------------------------------------------------------------------------
    def piston_positions(self, q) -> np.ndarray:
        """x_p = c(q) - c_min (n,) [m]."""
        return np.asarray(self.mounting.lengths(q)) - np.asarray(self.mounting.c_min)

    def jacobian(self, q) -> np.ndarray:
        """Diagonal entries of J_a (n,) [m/rad]."""
        J = np.asarray(self.mounting.jacobian(q), dtype=float)
        return np.diag(J).copy() if J.ndim == 2 else J

    def volumes(self, q):
        """Chamber volumes (V_1, V_2), each (n,) [m^3] at joint angles q [rad]."""
        x_p = np.broadcast_to(np.asarray(self.piston_positions(q), dtype=float), (self.n,))
        V = [laws.chamber_volumes(c, x) for c, x in zip(self._cyl_records, x_p.tolist())]
        return np.array([a for a, _ in V]), np.array([b for _, b in V])

    def load_force(self, P1, P2) -> np.ndarray:
        """x_3 = A_1 P_1 - A_2 P_2 (n,) [N] (eq. 3.5)."""
        return elementwise(laws.load_force, self._A1, self._A2, P1, P2)

    def joint_torque(self, q, F) -> np.ndarray:
        """tau = J_a^T F (n,) [N m] for cylinder forces F (n,) [N] (positive extends)."""
        return self.jacobian(q) * np.asarray(F, dtype=float)

    # -- hydraulics ------------------------------------------------------------------------------
    def flows(self, u, P1, P2):
        """Valve flows (Q_1, Q_2), each (n,) [m^3/s], eq. 3.8 (signed root, see valve.py)."""
        u = self._vec("u", u)
        P1 = self._vec("P1", P1)
        P2 = self._vec("P2", P2)
        Q = [laws.valve_flows(v.record(), a, b, c)
             for v, a, b, c in zip(self.valves, u.tolist(), P1.tolist(), P2.tolist())]
        return np.array([a for a, _ in Q]), np.array([b for _, b in Q])

    def leakage(self, P1, P2, C_t=0.0) -> np.ndarray:
        """Internal leakage q_L (n,) [m^3/s], eq. 3.7 (C_t [m^3/(s sqrt(Pa))])."""
        return elementwise(laws.internal_leakage, self._C0, C_t, P1, P2)

    def pressure_rates(self, q, q_dot, P1, P2, u, C_t=0.0, w1=0.0, w2=0.0):
        """(P1_dot, P2_dot), each (n,) [Pa/s], eq. 3.6 with the orifice law of eq. 3.8 and the
        leakage of eq. 3.7 (C_t [m^3/(s sqrt(Pa))], w1, w2 [Pa/s])."""
        q = self._vec("q", q)
        q_dot = self._vec("q_dot", q_dot)
        P1 = self._vec("P1", P1)
        P2 = self._vec("P2", P2)
        V1, V2 = self.volumes(q)
        c_dot = self.jacobian(q) * q_dot
        Q1, Q2 = self.flows(u, P1, P2)
        q_L = self.leakage(P1, P2, C_t)
        return pressure_rates(P1, P2, V1, V2, self._A1, self._A2, c_dot, Q1, Q2, q_L,
                              self.beta_e, w1, w2)

    def control_terms(self, q, q_dot, P1, P2, u):
        """(f_1, f_2, f_3), each (n,), of eq. 3.11 at joint angles q [rad], velocities q_dot
        [rad/s], pressures P1, P2 [Pa] and valve command u [V] (only sgn u is used).
        The laws are written once, as scalar functions in :mod:`hydrobs.actuators.laws`
(:func:`~.laws.pressure_rates`, :func:`~.laws.control_terms`, :func:`~.laws.valve_flows`,
:func:`~.laws.internal_leakage`, :func:`~.laws.chamber_volumes`, :func:`~.laws.load_force`);
the functions and methods here apply them entry by entry to arrays (one cylinder per entry).

Units: f_1 [N/(s V)], f_2 [N/s], f_3 [N sqrt(Pa)/m^3]."""
        q = self._vec("q", q)
        q_dot = self._vec("q_dot", q_dot)
        P1 = self._vec("P1", P1)
        P2 = self._vec("P2", P2)
        u = self._vec("u", u)
        V1, V2 = self.volumes(q)
        c_dot = self.jacobian(q) * q_dot
        return control_terms(u, P1, P2, c_dot, V1, V2, self._A1, self._A2, self.beta_e,
                             self._k, self._P_s, self._P_r, self._C0)

    def matched_disturbance(self, w1, w2) -> np.ndarray:
        """f = A_1 w_1 - A_2 w_2 (n,) [N/s] for pressure-rate errors w1, w2 [Pa/s]."""
        return elementwise(laws.load_force, self._A1, self._A2, w1, w2)

    def records(self) -> tuple:
        """Per cylinder i, the laws' records ``(CylinderParams, ValveParams)``."""
        return tuple((c.record(), v.record()) for c, v in zip(self.cylinders, self.valves))

    def to_dict(self) -> dict:
        return {"cylinders": [c.to_dict() for c in self.cylinders],
                "valves": [v.to_dict() for v in self.valves], "fluid": self.fluid.to_dict(),
                "mounting": self.mounting.to_dict() if hasattr(self.mounting, "to_dict") else
                type(self.mounting).__name__, "C0": list(self.C0), "n": self.n}


__all__ = ["Fluid", "pressure_rates", "control_terms", "HydraulicActuators"]
