"""Friction laws for cylinders and joints: tanh Coulomb + viscous (chapter 3) and the
Simscape Stribeck law (chapter 4).

Equations
---------
Chapter 3 (Assumption 1, eqs. 3.2, 3.3):
    F = d_v v + d_c tanh(v / v_s)

The thesis writes D_c tanh(J_a q_dot) and B_c tanh(q_dot), i.e. v_s = 1 in SI units
(1 m/s for cylinders, 1 rad/s for joints); the chapter-3 presets use that literal reading.
A smaller v_s (a sharper Coulomb step) is a separate, named choice.

Chapter 4 ("as presented in the MATLAB Simscape library"; values in MODEL_DATA.md sec. 1):
    F = sqrt(2 e) (F_brk - F_C) exp(-(v / v_St)^2) v / v_St + F_C tanh(v / v_Coul) + f_v v
    v_St = v_brk sqrt(2),   v_Coul = v_brk / 10

The Stribeck term peaks at v = v_brk with value F_brk - F_C, so F(v_brk) = F_brk + f_v v_brk
(up to tanh(10) = 1 - 4e-9; tested).

Both laws are odd in v and give the force that *opposes* the motion as a positive number for
positive v: the plant subtracts it. ``force(v)`` works on arrays; ``force_scalar(v)`` is the
same law on one float with the math module (the plants' hot path); tests prove them equal.

Symbols
-------
========  ========  ==============================================
thesis    code      meaning [unit]
========  ========  ==============================================
d_c, B_c  d_c       Coulomb level [N] or [N m]
d_v, B_v  d_v       viscous coefficient [N s/m] or [N m s/rad]
          v_s       tanh velocity scale [m/s] or [rad/s]
F_brk     F_brk     breakaway friction [N]
F_C       F_c       Coulomb friction [N]
f_v       f_v       viscous coefficient [N s/m]
v_brk     v_brk     breakaway velocity [m/s]
========  ========  ==============================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validation import check_nonnegative, check_positive
from ..errors import ParameterError


@dataclass(frozen=True)
class TanhViscousFriction:
    """F = d_v v + d_c tanh(v / v_s) (chapter 3).

    Parameters
    ----------
    d_c : float
        Coulomb level [N] (cylinder) or [N m] (joint), >= 0.
    d_v : float
        Viscous coefficient [N s/m] or [N m s/rad], >= 0.
    v_s : float
        Velocity scale of the tanh [m/s] or [rad/s], > 0 (thesis literal: 1).
    """

    d_c: float
    d_v: float
    v_s: float = 1.0

    def __post_init__(self) -> None:
        check_nonnegative("d_c", self.d_c, "N")
        check_nonnegative("d_v", self.d_v, "N s/m")
        check_positive("v_s", self.v_s, "m/s")

    def force(self, v):
        """Friction force [N] (or torque [N m]) at velocity v (array or scalar)."""
        v = np.asarray(v, dtype=float)
        return self.d_v * v + self.d_c * np.tanh(v / self.v_s)

    def force_scalar(self, v: float) -> float:
        """Same as :meth:`force` for one float (hot path)."""
        return self.d_v * v + self.d_c * math.tanh(v / self.v_s)

    def to_dict(self) -> dict:
        return {"type": "TanhViscousFriction", "d_c": self.d_c, "d_v": self.d_v, "v_s": self.v_s}


_SQRT_2E = math.sqrt(2.0 * math.e)


@dataclass(frozen=True)
class SimscapeFriction:
    """Simscape translational friction (Stribeck + Coulomb + viscous), chapter 4.

    Parameters
    ----------
    F_brk : float
        Breakaway friction force [N], >= F_c.
    F_c : float
        Coulomb friction force [N], >= 0.
    f_v : float
        Viscous friction coefficient [N s/m], >= 0.
    v_brk : float
        Breakaway friction velocity [m/s], > 0.
    """

    F_brk: float
    F_c: float
    f_v: float
    v_brk: float

    def __post_init__(self) -> None:
        F_brk = check_nonnegative("F_brk", self.F_brk, "N")
        F_c = check_nonnegative("F_c", self.F_c, "N")
        if F_brk < F_c:
            raise ParameterError(f"F_brk = {F_brk:g} N < F_c = {F_c:g} N: the breakaway force "
                                 f"must be >= the Coulomb force (did you swap them?)")
        check_nonnegative("f_v", self.f_v, "N s/m")
        v_brk = check_positive("v_brk", self.v_brk, "m/s")
        if v_brk > 10.0:
            raise ParameterError(f"v_brk = {v_brk:g} m/s is outside the plausible range (0, 10] "
                                 f"m/s; it looks like mm/s passed as m/s: multiply by 1e-3")

    @property
    def v_St(self) -> float:
        """Stribeck velocity threshold v_brk sqrt(2) [m/s]."""
        return self.v_brk * math.sqrt(2.0)

    @property
    def v_Coul(self) -> float:
        """Coulomb velocity threshold v_brk / 10 [m/s]."""
        return self.v_brk / 10.0

    def force(self, v):
        """Friction force [N] at velocity v [m/s] (array or scalar)."""
        v = np.asarray(v, dtype=float)
        x = v / self.v_St
        return (_SQRT_2E * (self.F_brk - self.F_c) * np.exp(-x * x) * x
                + self.F_c * np.tanh(v / self.v_Coul) + self.f_v * v)

    def force_scalar(self, v: float) -> float:
        """Same as :meth:`force` for one float (hot path)."""
        x = v / self.v_St
        return (_SQRT_2E * (self.F_brk - self.F_c) * math.exp(-x * x) * x
                + self.F_c * math.tanh(v / self.v_Coul) + self.f_v * v)

    def to_dict(self) -> dict:
        return {"type": "SimscapeFriction", "F_brk": self.F_brk, "F_c": self.F_c,
                "f_v": self.f_v, "v_brk": self.v_brk}


__all__ = ["TanhViscousFriction", "SimscapeFriction"]
