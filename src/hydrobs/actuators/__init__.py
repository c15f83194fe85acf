"""Hydraulic actuator layer: cylinders, mounting kinematics, servo valves, leakage, friction,
pressure dynamics and the control-oriented terms f_1, f_2, f_3 (thesis eqs. 3.5-3.11, 4.3-4.4,
5.7), plus the parameter presets of the thesis's robots.

Each law is written once, as a scalar function over a named record, in :mod:`.laws` (compiled
kernels call those functions); the classes and array functions here give every parameter
object its record (``record()``) and apply the laws entry by entry to arrays."""

from __future__ import annotations

from . import laws, presets
from .cylinder import Cylinder
from .friction import FrictionLaw, SimscapeFriction, TanhViscousFriction
from .hydraulics import Fluid, HydraulicActuators, control_terms, pressure_rates
from .leakage import internal_leakage
from .excavator_laws import ExcavatorLinkage
from .mounting import HyQLegMounting, TriangleMount
from .presets import (EXCAVATOR_FORCE_LIMITS, HYQ_C0, excavator_linkage, hyl_rough_friction,
                      hyq_actuators, hyq_cylinder, hyq_cylinder_friction, hyq_fluid,
                      hyq_joint_friction, hyq_mounting, hyq_valve)
from .valve import ServoValve, signed_sqrt

__all__ = ["laws", "Cylinder", "TanhViscousFriction", "SimscapeFriction", "FrictionLaw", "Fluid", "HydraulicActuators",
           "control_terms", "pressure_rates", "internal_leakage",
           "ExcavatorLinkage", "HyQLegMounting", "TriangleMount", "ServoValve", "signed_sqrt",
           "presets", "EXCAVATOR_FORCE_LIMITS", "HYQ_C0", "excavator_linkage",
           "hyl_rough_friction", "hyq_actuators", "hyq_cylinder", "hyq_cylinder_friction",
           "hyq_fluid", "hyq_joint_friction", "hyq_mounting", "hyq_valve"]
