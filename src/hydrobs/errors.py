"""Exception types of hydrobs.

Every error a user can trigger with bad input is a ``ValueError`` subclass that names the
offending value, the valid range and the likely fix, and is raised before any integration
starts. A simulation that fails part-way raises :class:`SimulationDivergedError`, which carries
the partial result so that nothing computed is lost.
"""

from __future__ import annotations

from typing import Any


class HydrobsError(Exception):
    """Base class of every exception raised by hydrobs."""


class ParameterError(HydrobsError, ValueError):
    """A parameter is out of its valid range, of the wrong unit, or inconsistent."""


class ModelError(HydrobsError, ValueError):
    """A robot description (URDF) is physically invalid or cannot be loaded."""


class ShapeError(HydrobsError, ValueError):
    """An array argument has the wrong shape."""


class NonFiniteError(HydrobsError, ValueError):
    """An array argument contains NaN or infinity."""


class SimulationDivergedError(HydrobsError, RuntimeError):
    """A simulation produced a non-finite or diverging state.

    Attributes
    ----------
    time : float
        Simulated time [s] of the first bad value.
    subsystem : str
        Which part of the state went bad (for example ``"plant"`` or ``"controller"``).
    index : int | None
        Index of the first bad entry in that part's state, if known.
    partial_result : Any
        The :class:`hydrobs.sim.SimResult` holding every sample up to the failure.
    """

    def __init__(self, message: str, *, time: float, subsystem: str,
                 index: int | None = None, partial_result: Any = None) -> None:
        super().__init__(message)
        self.time = time
        self.subsystem = subsystem
        self.index = index
        self.partial_result = partial_result
