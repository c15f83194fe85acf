"""Closed-form kinematics of a planar two-link chain (the HyQ leg in the thesis plane).

Model
-----
Both joint axes are normal to the plane; with the rotation R(a) by angle a,

    p(q) = p_h + R(s q_1) u_1 + R(s (q_1 + q_2)) u_2                 foot position [m]
    J(q) = dp/dq = [[-s (r_1y + r_2y), -s r_2y],                       task Jacobian [m/rad]
                    [ s (r_1x + r_2x),  s r_2x]]
    r_1 = R(s q_1) u_1,  r_2 = R(s (q_1 + q_2)) u_2

with p_h the hip position, u_1, u_2 the two links at q = 0 and s = +1 or -1 the sense of the
joint axes in the plane. :func:`planar_foot` is that law over a :class:`PlanarLegParams`
record (jitable: the plants' compiled kernels call it, and so does Python);
:func:`identify_planar_leg` reads the record off a robot's ``task_pose`` and checks it
against ``task_pose`` / ``task_jacobian`` (a robot that is not a planar two-link chain is a
:class:`~hydrobs.errors.ModelError`).

Symbols
-------
=========  ==================  ==========================================
thesis     code                meaning [unit]
=========  ==================  ==========================================
p          p_x, p_y            foot (task point) position [m]
J          J11 .. J22          task Jacobian dp/dq [m/rad]
=========  ==================  ==========================================
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import jitable
from ..errors import ModelError


class PlanarLegParams(NamedTuple):
    """A planar two-link chain: links u_1 = (u1_x, u1_y), u_2 = (u2_x, u2_y) [m] at q = 0,
    axis sense s (+1.0 or -1.0), hip position (hip_x, hip_y) [m]."""

    u1_x: float
    u1_y: float
    u2_x: float
    u2_y: float
    s: float
    hip_x: float
    hip_y: float


@jitable
def planar_foot(leg, q1, q2):
    """(p_x, p_y [m], J11, J12, J21, J22 [m/rad]): foot position and task Jacobian of the
    chain ``leg`` at joint angles q1, q2 [rad]."""
    s = leg.s
    a = s * q1
    cs = math.cos(a)
    sn = math.sin(a)
    r1x = cs * leg.u1_x - sn * leg.u1_y
    r1y = sn * leg.u1_x + cs * leg.u1_y
    a = s * (q1 + q2)
    cs = math.cos(a)
    sn = math.sin(a)
    r2x = cs * leg.u2_x - sn * leg.u2_y
    r2y = sn * leg.u2_x + cs * leg.u2_y
    return (leg.hip_x + r1x + r2x, leg.hip_y + r1y + r2y,
            -s * (r1y + r2y), -s * r2y, s * (r1x + r2x), s * r2x)


def identify_planar_leg(robot, *, n_checks: int = 5, tol: float = 1e-9) -> PlanarLegParams:
    """The :class:`PlanarLegParams` of a two-joint robot with a 2-D task point, from
    ``robot.task_pose`` at four poses, checked against ``task_pose`` and ``task_jacobian`` at
    ``n_checks`` random poses (ModelError if they differ by more than ``tol``)."""
    tp = robot.task_pose
    p00 = np.asarray(tp(np.array([0.0, 0.0])), dtype=float)
    p0pi = np.asarray(tp(np.array([0.0, math.pi])), dtype=float)
    ppi0 = np.asarray(tp(np.array([math.pi, 0.0])), dtype=float)
    ph = 0.5 * (p00 + ppi0)
    u1 = 0.5 * (p00 + p0pi) - ph
    u2 = 0.5 * (p00 - p0pi)
    p0h = np.asarray(tp(np.array([0.0, 0.5 * math.pi])), dtype=float) - ph - u1
    cross = u2[0] * p0h[1] - u2[1] * p0h[0]
    leg = PlanarLegParams(float(u1[0]), float(u1[1]), float(u2[0]), float(u2[1]),
                          1.0 if cross > 0 else -1.0, float(ph[0]), float(ph[1]))
    rng = np.random.default_rng(0)
    for _ in range(n_checks):
        q = rng.uniform(-math.pi, math.pi, 2)
        px, py, j11, j12, j21, j22 = planar_foot(leg, float(q[0]), float(q[1]))
        p_ref = np.asarray(tp(q), dtype=float)
        J_ref = np.asarray(robot.task_jacobian(q), dtype=float)
        if (np.max(np.abs(np.array([px, py]) - p_ref)) > tol
                or np.max(np.abs(np.array([[j11, j12], [j21, j22]]) - J_ref)) > tol):
            raise ModelError("HydraulicLeg needs a planar two-link leg (both joint axes "
                             "normal to the thesis plane); the robot's task_pose does not "
                             "match a planar 2R chain")
    return leg


__all__ = ["PlanarLegParams", "planar_foot", "identify_planar_leg"]
