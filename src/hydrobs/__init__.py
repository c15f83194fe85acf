"""hydrobs: observer-based control of robot manipulators, hydraulic ones first.

The layers (see ``docs/ARCHITECTURE.md``): errors and units; the rigid body (:func:`load_robot`,
:class:`Manipulator`, through Pinocchio); hydraulic actuators; plants; estimation; control;
simulation; scenarios; report, viz and the ``hydrobs`` command. ``import hydrobs`` stays light:
matplotlib and meshcat are imported only by the report and viz layers, when used.
"""

from __future__ import annotations

from . import units
from .errors import (HydrobsError, ModelError, NonFiniteError, ParameterError, ShapeError,
                     SimulationDivergedError, SimulationError)

__version__ = "0.1.0"


#: the layers reached lazily as attributes (``hydrobs.sim``, ...)
_LAZY_MODULES = ("actuators", "plants", "estimation", "control", "sim", "scenarios", "report",
                 "viz", "sweep", "runner")


def __getattr__(name):
    # Lazy access to the heavier layers so that `import hydrobs` does not pull in Pinocchio
    # (or anything optional) until it is needed.
    import importlib
    if name in ("load_robot", "Manipulator"):
        from . import robot
        return getattr(robot, name)
    if name in _LAZY_MODULES:
        return importlib.import_module(f".{name}", __name__)
    if name == "simulate":
        from .sim import simulate
        return simulate
    raise AttributeError(f"module 'hydrobs' has no attribute {name!r}")


__all__ = ["units", "HydrobsError", "ModelError", "NonFiniteError", "ParameterError",
           "ShapeError", "SimulationError", "SimulationDivergedError", "load_robot", "Manipulator", "simulate",
           "__version__"]


def __dir__():
    """The eager names and the lazy ones (``dir(hydrobs)`` lists what ``hydrobs.<name>``
    gives)."""
    return sorted(set(globals()) | set(__all__) | set(_LAZY_MODULES))
