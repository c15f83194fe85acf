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
positive v: the plant subtracts it.

Each law is written once, in :mod:`hydrobs.actuators.laws` (:func:`~.laws.tanh_viscous_friction`,
:func:`~.laws.simscape_friction`), over a record. A friction object exposes that function as
``law`` and its parameters as ``record()``, so a compiled kernel calls ``law(record, v)``;
``force_scalar(v)`` is the same call on one float and ``force(v)`` applies it entry by entry to
arrays. :class:`FrictionLaw` wraps a user's own law ``fn(params, v)`` in the same form (the
plants compile it with numba when they can), and :func:`friction_law_params` gives the one
record type (:class:`~.laws.FrictionLawParams`) in which every built-in law fits.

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

from dataclasses import dataclass
from typing import ClassVar

from .._validation import check_nonnegative, check_positive
from ..errors import ParameterError
from . import laws
from ._arrays import elementwise
from ._user_law import UserLaw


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
        d_c = check_nonnegative("d_c", self.d_c, "N")
        d_v = check_nonnegative("d_v", self.d_v, "N s/m")
        v_s = check_positive("v_s", self.v_s, "m/s")
        object.__setattr__(self, "_record", laws.TanhViscousParams(d_c=d_c, d_v=d_v, v_s=v_s))

    #: the law, ``law(record, v)`` (:func:`hydrobs.actuators.laws.tanh_viscous_friction`)
    law = staticmethod(laws.tanh_viscous_friction)

    def record(self) -> laws.TanhViscousParams:
        """The parameters as the law's record."""
        return self._record

    def force(self, v):
        """Friction force [N] (or torque [N m]) at velocity v (array or scalar)."""
        return elementwise(self.force_scalar, v)

    def force_scalar(self, v: float) -> float:
        """The law at one velocity v (a float)."""
        return laws.tanh_viscous_friction(self._record, v)

    def to_dict(self) -> dict:
        return {"type": "TanhViscousFriction", "d_c": self.d_c, "d_v": self.d_v, "v_s": self.v_s}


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
        f_v = check_nonnegative("f_v", self.f_v, "N s/m")
        v_brk = check_positive("v_brk", self.v_brk, "m/s")
        if v_brk > 10.0:
            raise ParameterError(f"v_brk = {v_brk:g} m/s is outside the plausible range (0, 10] "
                                 f"m/s; it looks like mm/s passed as m/s: multiply by 1e-3")
        object.__setattr__(self, "_record", laws.SimscapeParams(F_brk=F_brk, F_c=F_c, f_v=f_v,
                                                                v_brk=v_brk))

    #: the law, ``law(record, v)`` (:func:`hydrobs.actuators.laws.simscape_friction`)
    law = staticmethod(laws.simscape_friction)

    def record(self) -> laws.SimscapeParams:
        """The parameters as the law's record."""
        return self._record

    @property
    def v_St(self) -> float:
        """Stribeck velocity threshold v_brk sqrt(2) [m/s]."""
        return self.v_brk * laws._SQRT_2

    @property
    def v_Coul(self) -> float:
        """Coulomb velocity threshold v_brk / 10 [m/s]."""
        return self.v_brk / 10.0

    def force(self, v):
        """Friction force [N] at velocity v [m/s] (array or scalar)."""
        return elementwise(self.force_scalar, v)

    def force_scalar(self, v: float) -> float:
        """The law at one velocity v [m/s] (a float)."""
        return laws.simscape_friction(self._record, v)

    def to_dict(self) -> dict:
        return {"type": "SimscapeFriction", "F_brk": self.F_brk, "F_c": self.F_c,
                "f_v": self.f_v, "v_brk": self.v_brk}


@dataclass(frozen=True)
class FrictionLaw(UserLaw):
    """A user's own friction law F = fn(params, v) [N or N m] in the form of the built-in ones
    (checks, ``law``, ``record()``, ``force_scalar(v)`` and ``to_dict()`` of
    :class:`~._user_law.UserLaw`).

    Parameters
    ----------
    fn : callable
        ``fn(params, v) -> force``, written with the ``math`` module on floats (numba compiles
        it into the plants' kernels when it can; mark it with :func:`hydrobs._jit.jitable` or
        leave it plain).
    params : NamedTuple
        Its parameters, a ``typing.NamedTuple`` of floats.
    """

    SIGNATURE: ClassVar[str] = "fn(params, v) -> force"

    def force(self, v):
        """Friction force at velocity v (array or scalar); ``force_scalar(v)`` on one
        float."""
        return elementwise(self.force_scalar, v)


def friction_law_params(law) -> laws.FrictionLawParams:
    """A built-in friction law (an object whose ``law`` is one of the built-in law functions,
    e.g. TanhViscousFriction or SimscapeFriction; None for no friction) as the one record
    type of :func:`hydrobs.actuators.laws.friction_law`."""
    tv = laws.TanhViscousParams(0.0, 0.0, 1.0)
    ss = laws.SimscapeParams(0.0, 0.0, 0.0, 1.0)
    if law is None:
        return laws.FrictionLawParams(laws.FRICTION_NONE, tv, ss)
    fn = getattr(law, "law", None)
    if fn is laws.tanh_viscous_friction:
        return laws.FrictionLawParams(laws.FRICTION_TANH_VISCOUS, law.record(), ss)
    if fn is laws.simscape_friction:
        return laws.FrictionLawParams(laws.FRICTION_SIMSCAPE, tv, law.record())
    raise ParameterError(f"{type(law).__name__} is not a built-in friction law; use "
                         f"TanhViscousFriction, SimscapeFriction or None")


__all__ = ["TanhViscousFriction", "SimscapeFriction", "FrictionLaw", "friction_law_params"]
