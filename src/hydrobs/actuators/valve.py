"""Servo-valve orifice flow, eq. 3.8 (spool dynamics neglected, x_v = k_u u).

Equations
---------
    Q_1 = k_q k_u u [ s(u) r(P_s - P_1) + s(-u) r(P_1 - P_r) ]      (3.8)
    Q_2 = k_q k_u u [ s(u) r(P_2 - P_r) + s(-u) r(P_s - P_2) ]
    s(x) = 1 if x >= 0 else 0                                          (3.9)

Q_1 is the flow into chamber 1 (cap side) and Q_2 the flow out of chamber 2 (rod side), as in
eq. 3.6. u > 0 connects chamber 1 to supply and chamber 2 to return (extends the cylinder).

The square root, never of a negative number
-------------------------------------------
The thesis writes r(x) = sqrt(x). A pressure difference can turn negative in a simulation
(a chamber compressed above P_s by the load, or expanded below P_r). hydrobs uses the
physical turbulent-orifice law r(x) = sgn(x) sqrt(|x|): the flow through an open port reverses
when the pressure difference does (a chamber above supply pressure pushes oil back into the
supply line). This equals sqrt(x) wherever the thesis's law is defined (x >= 0), never takes
the root of a negative number, and pulls the pressures back into [P_r, P_s] instead of letting
them drift. With ``dp_smooth`` = delta > 0, r is the regularised law
r(x) = x / (x^2 + delta^2)^(1/4), C-infinity and of finite slope 1/sqrt(delta) at x = 0 (a
laminar region), relative deviation from sgn(x) sqrt|x| below delta^2 / (4 x^2) for
|x| >> delta. Default delta = 0 (exact thesis law).

For the control-oriented gains R_1, R_2 of eq. 3.11 (controllers), see
:func:`hydrobs.actuators.hydraulics.control_terms`, which clamps the differences at 0 instead
(R must stay >= 0 there).

The law itself is :func:`hydrobs.actuators.laws.valve_flows` (with
:func:`~hydrobs.actuators.laws.signed_root`) over the valve's record
(:meth:`ServoValve.record`, a :class:`~hydrobs.actuators.laws.ValveParams`); the array
methods here apply it entry by entry.

Properties (tested): Q(0) = 0; sgn Q = sgn u when the pressures lie inside [P_r, P_s];
non-decreasing in u; odd under the mirror symmetry u -> -u, P_1 -> P_s + P_r - P_1,
P_2 -> P_s + P_r - P_2; finite for any finite pressures.

Symbols
-------
======  ========  ===================================================
thesis  code      meaning [unit]
======  ========  ===================================================
k_q     k_q       hydraulic (flow) coefficient [m^2 / (s sqrt(Pa))]
k_u     k_u       spool gain, x_v = k_u u [m/V]
P_s     P_s       supply pressure [Pa]
P_r     P_r       return (tank) pressure [Pa]
u       u         valve voltage [V], |u| <= u_max
Q_1     Q1        flow into chamber 1 [m^3/s]
Q_2     Q2        flow out of chamber 2 [m^3/s]
======  ========  ===================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validation import check_nonnegative, check_positive
from ..errors import ParameterError
from . import laws
from ._arrays import elementwise


def check_pressure(name: str, value, *, lo: float = 1e5, hi: float = 1e8) -> float:
    """A supply-level pressure [Pa] in [lo, hi], with unit hints for bar/MPa passed as Pa."""
    v = check_positive(name, value, "Pa")
    if not (lo <= v <= hi):
        hint = ""
        if 10.0 <= v <= 1000.0:
            hint = (" It looks like bar passed as Pa: multiply by hydrobs.units.BAR (1e5), "
                    "e.g. 160 * BAR.")
        elif 0.1 <= v < 10.0:
            hint = " It looks like MPa passed as Pa: multiply by hydrobs.units.MPA (1e6)."
        elif v > hi:
            hint = " Is it in Pa? 1e8 Pa = 1000 bar is the upper end of hydraulics."
        raise ParameterError(f"{name} = {v:g} Pa is outside the valid range [{lo:g}, {hi:g}] Pa "
                             f"({lo / 1e5:g} to {hi / 1e5:g} bar).{hint}")
    return v


def signed_sqrt(x, delta: float = 0.0):
    """r(x) = sgn(x) sqrt(|x|) (delta = 0) or x / (x^2 + delta^2)^(1/4) (delta > 0);
    numpy arrays or scalars; never the root of a negative number."""
    return elementwise(laws.signed_root, x, float(delta))


@dataclass(frozen=True)
class ServoValve:
    """Critically centred 4-way servo valve with the orifice law of eq. 3.8.

    Parameters
    ----------
    k_q : float
        Hydraulic coefficient k_q [m^2 / (s sqrt(Pa))] (Table 3-2: 4.65e-4).
    k_u : float
        Spool gain k_u [m/V] (Table 3-2: 3e-6).
    P_s : float
        Supply pressure [Pa] (Table 3-2: 160 bar = 1.6e7 Pa).
    P_r : float
        Return pressure [Pa] (Table 3-2: 3 bar = 3e5 Pa), 0 <= P_r < P_s.
    u_max : float
        Voltage limit [V]: inputs saturate at +-u_max (eq. 3.46: 12 V).
    dp_smooth : float
        Regularisation pressure delta [Pa] of the signed root (0 = exact law), see the module
        docstring.
    """

    k_q: float
    k_u: float
    P_s: float
    P_r: float
    u_max: float = 12.0
    dp_smooth: float = 0.0

    def __post_init__(self) -> None:
        k_q = check_positive("k_q", self.k_q, "m^2/(s sqrt(Pa))")
        k_u = check_positive("k_u", self.k_u, "m/V")
        P_s = check_pressure("P_s", self.P_s)
        P_r = check_nonnegative("P_r", self.P_r, "Pa")
        if P_r >= P_s:
            raise ParameterError(f"P_r = {P_r:g} Pa must be below P_s = {P_s:g} Pa (return "
                                 f"pressure below supply pressure); did you swap them?")
        if P_r > 1e7:
            raise ParameterError(f"P_r = {P_r:g} Pa (> 100 bar) is outside the plausible range "
                                 f"[0, 1e7] Pa for a return (tank) pressure")
        u_max = check_positive("u_max", self.u_max, "V")
        if u_max > 1000.0:
            raise ParameterError(f"u_max = {u_max:g} V is outside (0, 1000] V; servo valves take "
                                 f"+-10 V or +-12 V (or mA) commands")
        check_nonnegative("dp_smooth", self.dp_smooth, "Pa")
        q_max = k_q * k_u * u_max * math.sqrt(P_s)
        if q_max > 0.1:
            raise ParameterError(
                f"k_q*k_u = {k_q * k_u:g} gives a maximum flow of {q_max:g} m^3/s "
                f"({q_max / (1e-3 / 60):.3g} L/min) at u_max and P_s, outside the plausible range "
                f"(0, 0.1] m^3/s. It looks like the Table 4-2 misprint k = 1.395e-4; the product "
                f"k_q*k_u of Table 3-2 is 1.395e-9 m^3/(s V sqrt(Pa)).")
        object.__setattr__(self, "_record", laws.ValveParams(
            k=k_q * k_u, P_s=P_s, P_r=P_r, u_max=u_max, dp_smooth=float(self.dp_smooth)))

    def record(self) -> laws.ValveParams:
        """The valve as the laws' record (k = k_q k_u, P_s, P_r, u_max, dp_smooth)."""
        return self._record

    @property
    def k(self) -> float:
        """Valve coefficient k = k_q k_u [m^3 / (s V sqrt(Pa))] (Table 4-2 "k_ii")."""
        return self.k_q * self.k_u

    def flows(self, u, P1, P2):
        """(Q_1, Q_2) [m^3/s] of eq. 3.8 for voltage u [V] and chamber pressures P1, P2 [Pa]
        (scalars or broadcastable arrays); u is used as given (saturate it first)."""
        rec = self._record
        return elementwise(lambda u_, P1_, P2_: laws.valve_flows(rec, u_, P1_, P2_), u, P1, P2,
                           nout=2)

    def saturate(self, u):
        """u clipped to [-u_max, u_max] [V] (eq. 3.46)."""
        return elementwise(laws.saturate, u, self.u_max)

    def to_dict(self) -> dict:
        return {"k_q": self.k_q, "k_u": self.k_u, "P_s": self.P_s, "P_r": self.P_r,
                "u_max": self.u_max, "dp_smooth": self.dp_smooth}


__all__ = ["ServoValve", "signed_sqrt", "check_pressure"]
