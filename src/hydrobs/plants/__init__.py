"""The "true" systems the simulator integrates (subclasses of :class:`hydrobs.sim.Plant`).

* :class:`TorqueDrivenArm` (``arm.py``): any Manipulator under joint torques with a lumped
  disturbance (chapter 2).
* ``HydraulicLeg`` (``hydraulic_leg.py``): the valve-controlled HyQ leg (chapters 3-4), one
  compiled right-hand-side kernel over the laws of :mod:`hydrobs.actuators.laws`, the planar
  foot kinematics (``planar.py``) and a contact law (``contact.py``).
* ``ForceDrivenExcavator`` (``excavator.py``): the mini excavator under cylinder forces
  (chapter 5).

The hydraulic and excavator plants are resolved lazily from their modules, so each stays the
single place that defines them.
"""

from __future__ import annotations

import importlib

from .arm import (DisturbanceTerm, FunctionDisturbance, JointFriction, JointTorqueSignal,
                  TaskForce, TorqueDrivenArm)

_LAZY = {"HydraulicLeg": "hydraulic_leg", "ForceDrivenExcavator": "excavator"}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'hydrobs.plants' has no attribute {name!r}")


__all__ = ["TorqueDrivenArm", "DisturbanceTerm", "JointFriction", "TaskForce",
           "JointTorqueSignal", "FunctionDisturbance", "HydraulicLeg", "ForceDrivenExcavator"]
