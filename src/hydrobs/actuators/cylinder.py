"""Single-rod hydraulic cylinder: areas, chamber volumes, end stops (thesis eqs. 3.5, 3.6).

Equations
---------
- load (hydraulic power) force, eq. 3.5:   F = A_1 P_1 - A_2 P_2
- chamber volumes, eq. 3.6:                V_1 = V_01 + A_1 y,   V_2 = V_02 - A_2 y
  with y the piston displacement from the reference position ``x_ref`` at which the chamber
  volumes equal V_01, V_02: y = x_p - x_ref.

Piston position and the x_p origin
----------------------------------
hydrobs measures the piston position x_p from the fully retracted end stop, x_p in [0, stroke]
(for the HyQ mounting x_p = c - 0.281 m, MODEL_DATA.md sec. 1). The thesis writes
V_1 = V_01 + A_1 c, V_2 = V_02 - A_2 c (eq. 3.6) without saying where c = 0 is. With the
Table 3-2 values V_01 = 9.65 cm^3 = A_1 * 48 mm and V_02 = 5.88 cm^3 = A_2 * 48 mm, the origin
cannot be the retracted end (V_2 would be A_2 (48 - 80) mm < 0 at full extension); it is
consistent only with **y = 0 at mid-stroke** (x_ref = stroke / 2 = 40 mm): then
V_1 in A_1 [8, 88] mm and V_2 in A_2 [88, 8] mm, i.e. 8 mm of dead length per chamber.
So ``x_ref`` defaults to stroke / 2 [assumption, documented]. The constructor checks that
both volumes stay positive over the whole stroke.

Signs: positive F (cap-side pressure) extends the cylinder (increases x_p and c); chamber 1
(cap side) grows with x_p (dV_1/dt = A_1 x_p_dot), chamber 2 (rod side) shrinks.

End stops: outside [0, stroke] a stiff spring-damper pushes the piston back,
F_stop = -k_stop (x_p - x_end) - d_stop x_p_dot (only while beyond the stop and only pushing
back); it is an optional safety net of the plants, not part of the thesis model.

The laws are :func:`~hydrobs.actuators.laws.chamber_volumes`,
:func:`~hydrobs.actuators.laws.load_force` and :func:`~hydrobs.actuators.laws.end_stop_force`
over the cylinder's record (:meth:`Cylinder.record`, a
:class:`~hydrobs.actuators.laws.CylinderParams`); the methods here apply them entry by entry.

Symbols
-------
=========  ==========  ======================================
thesis     code        meaning [unit]
=========  ==========  ======================================
A_1        A1          cap-side (bore) area [m^2]
A_2        A2          rod-side (annulus) area [m^2]
V_01       V01         chamber-1 volume at x_ref [m^3]
V_02       V02         chamber-2 volume at x_ref [m^3]
L          stroke      stroke [m]
x_p        x_p         piston position from the retracted stop [m]
=========  ==========  ======================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validation import check_finite_scalar, check_nonnegative, check_positive
from ..errors import ParameterError
from . import laws
from ._arrays import elementwise


def _check_area(name: str, value) -> float:
    v = check_positive(name, value, "m^2")
    if not (1e-7 <= v <= 1.0):
        hint = ""
        if 1.0 < v < 1e4:
            hint = (" It looks like cm^2 or mm^2 passed as m^2: multiply by hydrobs.units.CM2 "
                    "(1e-4).")
        raise ParameterError(f"{name} = {v:g} m^2 is outside the plausible range [1e-07, 1] m^2 "
                             f"for a hydraulic cylinder.{hint}")
    return v


def _check_volume(name: str, value) -> float:
    v = check_positive(name, value, "m^3")
    if not (1e-9 <= v <= 1.0):
        hint = ""
        if v > 1.0:
            hint = " It looks like cm^3 passed as m^3: multiply by hydrobs.units.CM3 (1e-6)."
        raise ParameterError(f"{name} = {v:g} m^3 is outside the plausible range [1e-09, 1] m^3 "
                             f"for a cylinder chamber.{hint}")
    return v


@dataclass(frozen=True)
class Cylinder:
    """Single-rod hydraulic cylinder (thesis Table 3-2 symbols).

    Parameters
    ----------
    A1 : float
        Cap-side (bore) area A_1 [m^2].
    A2 : float
        Rod-side (annulus) area A_2 [m^2], A2 <= A1.
    V01 : float
        Chamber-1 volume at the reference position ``x_ref`` [m^3] (thesis "initial volume").
    V02 : float
        Chamber-2 volume at the reference position ``x_ref`` [m^3].
    stroke : float
        Stroke L [m]; the piston position x_p lies in [0, stroke].
    x_ref : float | None
        Piston position [m] at which V_1 = V01 and V_2 = V02; None means stroke / 2 (see the
        module docstring for why mid-stroke).
    k_stop : float
        End-stop stiffness [N/m] (plant safety net, not a thesis parameter).
    d_stop : float
        End-stop damping [N s/m].
    """

    A1: float
    A2: float
    V01: float
    V02: float
    stroke: float
    x_ref: float | None = None
    k_stop: float = 1.0e7
    d_stop: float = 1.0e4

    def __post_init__(self) -> None:
        A1 = _check_area("A1", self.A1)
        A2 = _check_area("A2", self.A2)
        if A2 > A1:
            raise ParameterError(f"A2 = {A2:g} m^2 > A1 = {A1:g} m^2: the rod-side (annulus) area "
                                 f"must not exceed the cap-side (bore) area; did you swap A1 and "
                                 f"A2?")
        V01 = _check_volume("V01", self.V01)
        V02 = _check_volume("V02", self.V02)
        stroke = check_positive("stroke", self.stroke, "m")
        if stroke > 10.0:
            raise ParameterError(f"stroke = {stroke:g} m is outside the plausible range (0, 10] m; "
                                 f"it looks like millimetres passed as metres: multiply by "
                                 f"hydrobs.units.MM (1e-3).")
        x_ref = stroke / 2.0 if self.x_ref is None else check_finite_scalar("x_ref", self.x_ref)
        if not (0.0 <= x_ref <= stroke):
            raise ParameterError(f"x_ref = {x_ref:g} m is outside the stroke [0, {stroke:g}] m")
        object.__setattr__(self, "x_ref", x_ref)
        V1_min = V01 - A1 * x_ref
        V2_min = V02 - A2 * (stroke - x_ref)
        if V1_min <= 0.0:
            raise ParameterError(
                f"V01 = {V01:g} m^3 is too small: at the retracted stop V_1 = V01 - A1*x_ref = "
                f"{V1_min:g} m^3 <= 0. V01 must exceed A1*x_ref = {A1 * x_ref:g} m^3 (is x_ref, "
                f"the position where V_1 = V01, at mid-stroke as the thesis's volumes need?)")
        if V2_min <= 0.0:
            raise ParameterError(
                f"V02 = {V02:g} m^3 is too small: at the extended stop V_2 = V02 - A2*(stroke - "
                f"x_ref) = {V2_min:g} m^3 <= 0. V02 must exceed {A2 * (stroke - x_ref):g} m^3 "
                f"(is x_ref, the position where V_2 = V02, at mid-stroke?)")
        k_stop = check_nonnegative("k_stop", self.k_stop, "N/m")
        d_stop = check_nonnegative("d_stop", self.d_stop, "N s/m")
        object.__setattr__(self, "_record", laws.CylinderParams(
            A1=A1, A2=A2, V01=V01, V02=V02, x_ref=x_ref, stroke=stroke, k_stop=k_stop,
            d_stop=d_stop))

    def record(self) -> laws.CylinderParams:
        """The cylinder as the laws' record."""
        return self._record

    @classmethod
    def from_bore_rod(cls, bore: float, rod: float, stroke: float, *, dead_length: float,
                      **kw) -> "Cylinder":
        """Cylinder from bore and rod diameters [m], stroke [m] and a dead length [m] per
        chamber (V01 = A1 (dead_length + x_ref), V02 = A2 (dead_length + stroke - x_ref))."""
        bore = check_positive("bore", bore, "m")
        rod = check_positive("rod", rod, "m")
        if rod >= bore:
            raise ParameterError(f"rod = {rod:g} m >= bore = {bore:g} m: the rod diameter must be "
                                 f"smaller than the bore diameter")
        A1 = math.pi * bore ** 2 / 4.0
        A2 = A1 - math.pi * rod ** 2 / 4.0
        x_ref = kw.pop("x_ref", None)
        x_ref = stroke / 2.0 if x_ref is None else x_ref
        dead_length = check_nonnegative("dead_length", dead_length, "m")
        return cls(A1=A1, A2=A2, V01=A1 * (dead_length + x_ref),
                   V02=A2 * (dead_length + stroke - x_ref), stroke=stroke, x_ref=x_ref, **kw)

    def volumes(self, x_p):
        """Chamber volumes (V_1, V_2) [m^3] at piston position x_p [m] (eq. 3.6; scalars or
        arrays)."""
        rec = self._record
        return elementwise(lambda x: laws.chamber_volumes(rec, x), x_p, nout=2)

    def force(self, P1, P2):
        """Hydraulic (load) force F = A_1 P_1 - A_2 P_2 [N] (eq. 3.5); positive extends."""
        return elementwise(laws.load_force, self.A1, self.A2, P1, P2)

    def end_stop_force(self, x_p: float, x_p_dot: float) -> float:
        """End-stop force [N] (positive extends): zero inside [0, stroke]; beyond a stop a
        spring-damper that only pushes back (x_p_dot = c_dot [m/s])."""
        return laws.end_stop_force(self._record, float(x_p), float(x_p_dot))

    def in_stroke(self, x_p) -> np.ndarray:
        """True where 0 <= x_p <= stroke."""
        x = np.asarray(x_p, dtype=float)
        return (x >= 0.0) & (x <= self.stroke)

    def to_dict(self) -> dict:
        return {"A1": self.A1, "A2": self.A2, "V01": self.V01, "V02": self.V02,
                "stroke": self.stroke, "x_ref": self.x_ref, "k_stop": self.k_stop,
                "d_stop": self.d_stop}
