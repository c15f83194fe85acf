"""Internal (cross-piston) leakage, eq. 3.7, and the plausible range of its coefficients.

Equations
---------
    q_L = C_0 (P_1 - P_2) + C_t sqrt(|P_1 - P_2|) sgn(P_1 - P_2)            (3.7)

q_L [m^3/s] flows from chamber 1 to chamber 2 (it leaves chamber 1 in eq. 3.6 and enters
chamber 2). C_0 [m^3/(s Pa)] is the known laminar coefficient, C_t [m^3/(s sqrt(Pa))] the
unknown fault coefficient. The root is taken of |P_1 - P_2| so it never sees a negative
number (the thesis writes sqrt(P_1 - P_2) sgn(P_1 - P_2), the same law for P_1 >= P_2).

Chapter 4's matched uncertainty (eq. 4.21) is the same turbulent leakage with C_t = C_l =
1.5e-10: its contribution to x_3_dot is -f_3 C_l. Eq. 4.21 prints it with a + sign, which
would be a leakage that *increases* the pressure difference (an energy source); the plants
model the physical leakage of eq. 3.7 (flow from high to low pressure). The matched
observers estimate whatever sign it has.

Fault profile (chapter 3, sec. 3.5.1), an exponential onset of :mod:`hydrobs.timesignals`
(``Onset(C_final, t_on=t_onset, rate=0.5)``):
    C_t(t) = 0                                          t < t_onset
    C_t(t) = C_final (1 - exp(-rate (t - t_onset)))     t >= t_onset

Symbols
-------
======  ========  ====================================================
thesis  code      meaning [unit]
======  ========  ====================================================
C_0     C0        nominal laminar leakage coefficient [m^3/(s Pa)]
C_t     C_t       turbulent fault coefficient [m^3/(s sqrt(Pa))]
q_L     q_L       internal leakage flow, chamber 1 -> 2 [m^3/s]
======  ========  ====================================================
"""

from __future__ import annotations

from .._validation import check_nonnegative
from ..errors import ParameterError
from . import laws
from ._arrays import elementwise


def internal_leakage(C_t, P1, P2, C0=0.0):
    """Leakage flow q_L [m^3/s] from chamber 1 to chamber 2 (eq. 3.7) for coefficients
    C_t [m^3/(s sqrt(Pa))], C0 [m^3/(s Pa)] and pressures P1, P2 [Pa] (broadcastable): the law
    :func:`hydrobs.actuators.laws.internal_leakage` entry by entry."""
    return elementwise(laws.internal_leakage, C0, C_t, P1, P2)


def check_leakage_coefficient(name: str, value) -> float:
    """A turbulent leakage coefficient [m^3/(s sqrt(Pa))] in [0, 1e-5]."""
    v = check_nonnegative(name, value, "m^3/(s sqrt(Pa))")
    if v > 1e-5:
        raise ParameterError(f"{name} = {v:g} m^3/(s sqrt(Pa)) is outside the plausible range "
                             f"[0, 1e-5]: at 100 bar it would leak {v * 1e3:g} m^3/s. The thesis "
                             f"uses 0.7e-9 to 1.5e-9 (chapter 3) and 1.5e-10 (chapter 4).")
    return v


__all__ = ["internal_leakage", "check_leakage_coefficient"]
