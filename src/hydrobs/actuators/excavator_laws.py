"""Excavator cylinder linkage (chapter 5), eq. 5.7 with Table 5-2: cylinder lengths c(q) and
the actuator Jacobian J_a(q) = dc/dq, each written once as a scalar law.

Laws (one cylinder per function, jitable, :mod:`hydrobs._jit`)::

    c_1 = sqrt(a1^2 + b1^2 - 2 a1 b1 cos th_1),       th_1 = q1 + alpha1 + alpha2     (5.7)
    c_2 = sqrt(a2^2 + b2^2 - 2 a2 b2 cos th_2),       th_2 = pi - alpha3 - alpha4 - q2
    k_3 = sqrt(d3^2 + e3^2 - 2 d3 e3 cos th_3),       th_3 = pi - alpha5 - q3
    beta_1 = arccos(X_1),  X_1 = (d3^2 + k3^2 - e3^2) / (2 d3 k3)
    beta_2 = arccos(X_2),  X_2 = (b3^2 + k3^2 - f3^2) / (2 b3 k3)
    c_3 = sqrt(a3^2 + b3^2 - 2 a3 b3 cos(alpha6 - beta1 - beta2))

    dc_1/dq1 = a1 b1 sin th_1 / c_1,      dc_2/dq2 = -a2 b2 sin th_2 / c_2
    dk3/dq3 = -d3 e3 sin th_3 / k3,
    dX1/dk3 = (k3^2 - d3^2 + e3^2) / (2 d3 k3^2),  dbeta1/dk3 = -dX1/dk3 / sqrt(1 - X1^2),
    dX2/dk3 = (k3^2 - b3^2 + f3^2) / (2 b3 k3^2),  dbeta2/dk3 = -dX2/dk3 / sqrt(1 - X2^2),
    dc3/dq3 = -a3 b3 sin(alpha6 - beta1 - beta2) (dbeta1/dk3 + dbeta2/dk3) dk3/dq3 / c3.

c_i depends on q_i only, so J_a is diagonal. :func:`boom_cylinder`, :func:`arm_cylinder` and
:func:`bucket_cylinder` take an :class:`ExcavatorLinkageParams` record and return
``(c_i, dc_i/dq_i)``; :func:`linkage_jacobian_diagonal` returns the three diagonal entries.
:class:`ExcavatorLinkage` (the validated parameter object of the array API) calls these laws,
and so do the compiled plant (:mod:`hydrobs.plants.excavator`) and the chapter-5 controllers.
Where the bucket's four-bar cannot close (|X_1| >= 1 or |X_2| >= 1) the bucket law returns NaN
(a compiled caller then reports a divergence); :class:`ExcavatorLinkage` raises a
:class:`~hydrobs.errors.ParameterError` naming the smooth range instead.

Sign of the joint torque: tau = J_a^T F with J_a = dc/dq (virtual work; see
:mod:`hydrobs.actuators.mounting`).

Symbols
-------
=============  ==========  ================================================
thesis         code        meaning [unit]
=============  ==========  ================================================
c              c           pin-to-pin cylinder length [m]
J_a            J_a         dc/dq (diagonal) [m/rad]
a1..f3         a1..f3      linkage lengths (Table 5-2) [m]
alpha1..6      alpha       linkage angles (Table 5-2) [rad]
k3             k3          diagonal of the bucket four-bar [m]
beta1, beta2   beta1/2     four-bar angles [rad]
=============  ==========  ================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._jit import jitable
from .._validation import as_vector, check_finite_scalar, check_positive
from ..errors import ParameterError
from .mounting import _check_angle, _check_length

__all__ = ["ExcavatorLinkageParams", "boom_cylinder", "arm_cylinder", "bucket_cylinder",
           "linkage_jacobian_diagonal", "linkage_lengths", "ExcavatorLinkage"]


class ExcavatorLinkageParams(NamedTuple):
    """The numbers of eq. 5.7: lengths a1..f3 [m], angles alpha1..alpha6 [rad]."""

    a1: float
    a2: float
    a3: float
    b1: float
    b2: float
    b3: float
    d3: float
    e3: float
    f3: float
    alpha1: float
    alpha2: float
    alpha3: float
    alpha4: float
    alpha5: float
    alpha6: float

    @classmethod
    def from_linkage(cls, linkage) -> "ExcavatorLinkageParams":
        """The record of any object with attributes a1..f3 and alpha (6 angles)."""
        al = tuple(float(v) for v in linkage.alpha)
        return cls(*(float(getattr(linkage, k)) for k in
                     ("a1", "a2", "a3", "b1", "b2", "b3", "d3", "e3", "f3")), *al)


@jitable
def boom_cylinder(p, q1):
    """(c_1 [m], dc_1/dq_1 [m/rad]) of the boom cylinder at boom angle q1 [rad] (eq. 5.7)."""
    th1 = q1 + p.alpha1 + p.alpha2
    c1 = math.sqrt(p.a1 ** 2 + p.b1 ** 2 - 2 * p.a1 * p.b1 * math.cos(th1))
    return c1, p.a1 * p.b1 * math.sin(th1) / c1


@jitable
def arm_cylinder(p, q2):
    """(c_2 [m], dc_2/dq_2 [m/rad]) of the arm cylinder at arm angle q2 [rad] (eq. 5.7)."""
    th2 = math.pi - p.alpha3 - p.alpha4 - q2
    c2 = math.sqrt(p.a2 ** 2 + p.b2 ** 2 - 2 * p.a2 * p.b2 * math.cos(th2))
    return c2, -p.a2 * p.b2 * math.sin(th2) / c2


@jitable
def bucket_cylinder(p, q3):
    """(c_3 [m], dc_3/dq_3 [m/rad]) of the bucket cylinder through its four-bar at bucket
    angle q3 [rad] (eq. 5.7); (nan, nan) where the four-bar cannot close."""
    d3, e3, f3, a3, b3 = p.d3, p.e3, p.f3, p.a3, p.b3
    th3 = math.pi - p.alpha5 - q3
    k3 = math.sqrt(d3 * d3 + e3 * e3 - 2.0 * d3 * e3 * math.cos(th3))
    X1 = (d3 * d3 + k3 * k3 - e3 * e3) / (2.0 * d3 * k3)
    X2 = (b3 * b3 + k3 * k3 - f3 * f3) / (2.0 * b3 * k3)
    if not (-1.0 < X2 < 1.0) or not (-1.0 < X1 < 1.0):
        return math.nan, math.nan
    beta1 = math.acos(X1)
    beta2 = math.acos(X2)
    phi = p.alpha6 - beta1 - beta2
    c3 = math.sqrt(a3 * a3 + b3 * b3 - 2.0 * a3 * b3 * math.cos(phi))
    dk3 = -d3 * e3 * math.sin(th3) / k3
    dX1 = (k3 * k3 - d3 * d3 + e3 * e3) / (2.0 * d3 * k3 * k3)
    dX2 = (k3 * k3 - b3 * b3 + f3 * f3) / (2.0 * b3 * k3 * k3)
    dbeta1 = -dX1 / math.sqrt(1.0 - X1 * X1)
    dbeta2 = -dX2 / math.sqrt(1.0 - X2 * X2)
    dphi = -(dbeta1 + dbeta2) * dk3
    return c3, a3 * b3 * math.sin(phi) * dphi / c3


@jitable
def linkage_lengths(p, q1, q2, q3):
    """(c_1, c_2, c_3) [m] at joint angles q1, q2, q3 [rad] (eq. 5.7)."""
    return boom_cylinder(p, q1)[0], arm_cylinder(p, q2)[0], bucket_cylinder(p, q3)[0]


@jitable
def linkage_jacobian_diagonal(p, q1, q2, q3):
    """Diagonal (J_a11, J_a22, J_a33) [m/rad] of J_a = dc/dq at q1, q2, q3 [rad]."""
    return boom_cylinder(p, q1)[1], arm_cylinder(p, q2)[1], bucket_cylinder(p, q3)[1]


# ------------------------------------------------------------------------------ parameters
@dataclass(frozen=True)
class ExcavatorLinkage:
    """Excavator boom/arm/bucket cylinder linkage, eq. 5.7 (Table 5-2 symbols), SI units.

    Parameters
    ----------
    a1, a2, a3, b1, b2, b3, d3, e3, f3 : float
        Linkage lengths [m] (Table 5-2 gives them in mm).
    alpha : tuple of 6 floats
        alpha_1 .. alpha_6 [rad].

    ``params`` is the :class:`ExcavatorLinkageParams` record the scalar laws take.
    """

    a1: float
    a2: float
    a3: float
    b1: float
    b2: float
    b3: float
    d3: float
    e3: float
    f3: float
    alpha: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        for name in ("a1", "a2", "a3", "b1", "b2", "b3", "d3", "e3", "f3"):
            _check_length(name, getattr(self, name))
        alpha = tuple(self.alpha)
        if len(alpha) != 6:
            raise ParameterError(f"alpha must hold the 6 angles alpha_1..alpha_6, got {len(alpha)}")
        object.__setattr__(self, "alpha", tuple(_check_angle(f"alpha{i + 1}", v)
                                                for i, v in enumerate(alpha)))
        object.__setattr__(self, "params", ExcavatorLinkageParams.from_linkage(self))

    def _bucket(self, q3: float):
        """Four-bar of the bucket: (c3, dc3/dq3) at q3 [rad]; ParameterError where it cannot
        close."""
        c3, j3 = bucket_cylinder(self.params, q3)
        if math.isnan(c3) and not math.isnan(q3):
            d3, e3, f3, b3 = self.d3, self.e3, self.f3, self.b3
            k3 = math.sqrt(d3 * d3 + e3 * e3 - 2.0 * d3 * e3 * math.cos(math.pi - self.alpha[4]
                                                                         - q3))
            raise ParameterError(
                f"q3 = {q3:g} rad: the bucket four-bar of eq. 5.7 cannot close there (k3 = "
                f"{k3:g} m must lie strictly between |b3 - f3| = {abs(b3 - f3):g} m and "
                f"b3 + f3 = {b3 + f3:g} m); eq. 5.7 is smooth for q3 in "
                f"{[tuple(round(v, 3) for v in r) for r in self.q3_ranges()]} rad (mod 2 pi)")
        return c3, j3

    def q3_ranges(self, n: int = 4001) -> tuple[tuple[float, float], tuple[float, float]]:
        """The two q3 intervals [rad] on which eq. 5.7 is smooth, over one period
        q3 in [-alpha5, 2 pi - alpha5].

        k3 depends on cos(theta3), theta3 = pi - alpha5 - q3, so eq. 5.7 (with the principal
        arccos) describes the d3-e3 triangle in either orientation: theta3 in (0, pi)
        (q3 in (-alpha5, pi - alpha5)) or theta3 in (-pi, 0) (q3 in (pi - alpha5,
        2 pi - alpha5)). At theta3 = 0, pi the printed formula has a kink (J_a,33 changes sign)
        and near theta3 = 0 the b3-k3-f3 triangle cannot close (|X2| >= 1). Each interval is
        found on a grid of ``n`` points over the period, edges rounded inwards to the grid.
        The chapter-5 bucket poses (q3 about 110-260 deg, robots/urdf/mini_excavator) lie in
        the second interval.
        """
        d3, e3, f3, b3 = self.d3, self.e3, self.f3, self.b3
        al5 = self.alpha[4]
        out = []
        for lo0, hi0 in ((-al5, math.pi - al5), (math.pi - al5, 2 * math.pi - al5)):
            q = np.linspace(lo0, hi0, n)[1:-1]
            k3 = np.sqrt(d3 ** 2 + e3 ** 2 - 2 * d3 * e3 * np.cos(math.pi - al5 - q))
            X2 = (b3 ** 2 + k3 ** 2 - f3 ** 2) / (2 * b3 * k3)
            ok = np.flatnonzero(np.abs(X2) < 1.0)
            # |X2| < 1 fails only near theta3 = 0, an end of each interval: one block
            out.append((float(q[ok[0]]), float(q[ok[-1]])) if ok.size else (math.nan, math.nan))
        return out[0], out[1]

    def q3_range(self, q3: float = 0.0) -> tuple[float, float]:
        """The smooth interval of :meth:`q3_ranges` that contains q3 [rad] (taken modulo 2 pi
        into [-alpha5, 2 pi - alpha5)); (nan, nan) if q3 lies at a kink or fold."""
        al5 = self.alpha[4]
        qq = (q3 + al5) % (2 * math.pi) - al5
        for lo, hi in self.q3_ranges():
            if lo <= qq <= hi:
                shift = q3 - qq
                return lo + shift, hi + shift
        return (math.nan, math.nan)

    def lengths(self, q) -> np.ndarray:
        """Cylinder lengths c (3,) [m] at joint angles q (3,) [rad] (eq. 5.7)."""
        q = as_vector("q", q, 3)
        p = self.params
        c3, _ = self._bucket(float(q[2]))
        return np.array([boom_cylinder(p, float(q[0]))[0], arm_cylinder(p, float(q[1]))[0], c3])

    def jacobian_diagonal(self, q) -> np.ndarray:
        """Diagonal entries (3,) of J_a = dc/dq [m/rad] at joint angles q (3,) [rad]."""
        q = as_vector("q", q, 3)
        p = self.params
        _, j3 = self._bucket(float(q[2]))
        return np.array([boom_cylinder(p, float(q[0]))[1], arm_cylinder(p, float(q[1]))[1], j3])

    def jacobian(self, q) -> np.ndarray:
        """J_a = dc/dq (3, 3) [m/rad] (diagonal) at joint angles q (3,) [rad]."""
        return np.diag(self.jacobian_diagonal(q))

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("a1", "a2", "a3", "b1", "b2", "b3", "d3", "e3",
                                              "f3")} | {"alpha": list(self.alpha)}
