"""Contact environments at a robot's task point: a spring wall (chapter 4, case 2).

Spring wall
-----------
A straight wall in the thesis plane through the point p_w with unit normal n pointing from
the wall into free space. With the foot (task point) at p and velocity p_dot:

    penetration       delta = (p_w - p) . n          (> 0 when the foot is inside the wall)
    contact force     F_c = max(k delta - d (p_dot . n), 0) n    if delta > 0,   else 0

i.e. a unilateral spring (stiffness k, thesis case 2: 10 000 N/m) with an optional damper
d that only acts while penetrating and never pulls (d = 0 by default, the pure spring of the
thesis). F_c is the force *acting on the robot*, in thesis-plane coordinates (x forward, y up).

The law is :func:`hydrobs.actuators.laws.spring_wall` over the wall's record
(:meth:`SpringWall.record`, a :class:`~hydrobs.actuators.laws.SpringWallParams`); the plants
call it in their compiled kernels, ``force_scalar`` calls it on floats. :class:`ContactLaw`
wraps a user's own contact law ``fn(params, p_x, p_y, v_x, v_y) -> (F_x, F_y, delta)`` in the
same form.

Example: a floor at height y_w under the foot is ``SpringWall(stiffness=1e4, point=(0, y_w),
normal=(0, 1))``; a vertical wall in front of the leg at x_w is ``point=(x_w, 0),
normal=(-1, 0)``.

Symbols
-------
=======  ==========  ==========================================
thesis   code        meaning [unit]
=======  ==========  ==========================================
k        stiffness   wall stiffness [N/m]
         damping     wall damping while penetrating [N s/m]
         point       a point p_w of the wall surface [m] (2,)
         normal      unit normal n into free space (2,)
F_c      force       contact force on the robot [N] (2,)
=======  ==========  ==========================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._validation import as_vector, check_nonnegative, check_positive
from ..actuators import laws
from ..actuators._user_law import UserLaw
from ..errors import ParameterError


@dataclass(frozen=True)
class SpringWall:
    """Unilateral spring(-damper) wall in the thesis plane.

    Parameters
    ----------
    stiffness : float
        Wall stiffness k [N/m] (> 0; chapter 4 case 2: 1e4).
    point : tuple of 2 floats
        A point p_w on the wall surface [m], thesis-plane coordinates (x, y).
    normal : tuple of 2 floats
        Normal n pointing from the wall into free space (normalised here; non-zero).
    damping : float
        Damping d [N s/m] while penetrating (>= 0, default 0).
    """

    stiffness: float
    point: tuple[float, float]
    normal: tuple[float, float] = (0.0, 1.0)
    damping: float = 0.0

    def __post_init__(self) -> None:
        k = check_positive("stiffness", self.stiffness, "N/m")
        d = check_nonnegative("damping", self.damping, "N s/m")
        p = as_vector("point", self.point, 2)
        n = as_vector("normal", self.normal, 2)
        norm = math.hypot(n[0], n[1])
        if norm < 1e-12:
            raise ParameterError(f"normal = {n.tolist()} has zero length; give the direction "
                                 f"from the wall into free space, e.g. (0, 1) for a floor")
        object.__setattr__(self, "point", (float(p[0]), float(p[1])))
        object.__setattr__(self, "normal", (float(n[0] / norm), float(n[1] / norm)))
        object.__setattr__(self, "_record", laws.SpringWallParams(
            self.point[0], self.point[1], self.normal[0], self.normal[1], k, d))

    #: the law, ``law(record, p_x, p_y, v_x, v_y)`` (:func:`hydrobs.actuators.laws.spring_wall`)
    law = staticmethod(laws.spring_wall)

    def record(self) -> laws.SpringWallParams:
        """The wall as the law's record."""
        return self._record

    def penetration(self, p) -> float:
        """delta = (p_w - p) . n [m] (positive inside the wall) for a point p (2,) [m]."""
        p = as_vector("p", p, 2)
        return laws.spring_wall(self._record, float(p[0]), float(p[1]), 0.0, 0.0)[2]

    def force(self, p, p_dot=(0.0, 0.0)) -> np.ndarray:
        """Contact force F_c (2,) [N] on the robot at position p (2,) [m], velocity p_dot
        (2,) [m/s]."""
        p = as_vector("p", p, 2)
        v = as_vector("p_dot", p_dot, 2)
        fx, fy, _ = self.force_scalar(p[0], p[1], v[0], v[1])
        return np.array([fx, fy])

    def force_scalar(self, px: float, py: float, vx: float, vy: float):
        """(F_x, F_y, delta) for one point, plain floats: the law."""
        return laws.spring_wall(self._record, px, py, vx, vy)

    def to_dict(self) -> dict:
        return {"type": "SpringWall", "stiffness": self.stiffness, "point": list(self.point),
                "normal": list(self.normal), "damping": self.damping}


@dataclass(frozen=True)
class ContactLaw(UserLaw):
    """A user's own contact environment in the form of :class:`SpringWall` (checks, ``law``,
    ``record()``, ``force_scalar(p_x, p_y, v_x, v_y)`` and ``to_dict()`` of
    :class:`hydrobs.actuators._user_law.UserLaw`).

    Parameters
    ----------
    fn : callable
        ``fn(params, p_x, p_y, v_x, v_y) -> (F_x, F_y, delta)``: the force [N] on the robot at
        the task point (p_x, p_y) [m] moving at (v_x, v_y) [m/s], and a penetration [m] to
        record (truth). Written with the ``math`` module on floats, numba compiles it into
        the plants' kernels when it can.
    params : NamedTuple
        Its parameters, a ``typing.NamedTuple`` of floats.
    """

    SIGNATURE: ClassVar[str] = "fn(params, p_x, p_y, v_x, v_y) -> (F_x, F_y, delta)"

    def force(self, p, p_dot=(0.0, 0.0)) -> np.ndarray:
        """Contact force F_c (2,) [N] at position p (2,) [m], velocity p_dot (2,) [m/s];
        ``force_scalar(p_x, p_y, v_x, v_y)`` is the law on floats."""
        p = as_vector("p", p, 2)
        v = as_vector("p_dot", p_dot, 2)
        fx, fy, _ = self.force_scalar(float(p[0]), float(p[1]), float(v[0]), float(v[1]))
        return np.array([fx, fy])


__all__ = ["SpringWall", "ContactLaw"]
