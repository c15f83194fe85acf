"""Exception types of hydrobs.

Every error a user can trigger with bad input is a ``ValueError`` subclass that names the
offending value, the valid range and the likely fix, and is raised before any integration
starts. A simulation that fails part-way raises a :class:`SimulationError`, which carries the
partial result so that nothing computed is lost: :class:`SimulationDivergedError` when the state
or the controller output went non-finite or diverged, and for an exception raised inside a
plant's or controller's own code (or a recorded signal that changed its keys or shape) the
:class:`SimulationError` returned by :func:`simulation_error_for`, whose ``__cause__`` is the
original exception. Such an error keeps the original's category: a ``ValueError`` (and any
hydrobs ``ValueError`` subclass: ShapeError, NonFiniteError, ParameterError, ModelError) comes
out as a SimulationError subclass that also derives from that class, so ``except ShapeError``
and ``except ValueError`` still catch it.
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


class ObserverStateError(HydrobsError, RuntimeError):
    """An observer was used out of order: ``update()`` or ``current`` before ``reset()`` (or a
    state of another observer passed to ``step``); the message names the call to make."""


class SimulationError(HydrobsError, RuntimeError):
    """A simulation stopped part-way; ``partial_result`` holds everything recorded before.

    Attributes
    ----------
    time : float
        Simulated time [s] at which the failing part was called (for a failure inside an
        integration step: the start of that step).
    tick : int | None
        Index of the controller tick (``t_i = i dt_ctrl``) during which the failure happened
        (for a failure inside the plant's integration: the tick whose hold interval it was in).
    component : str
        What failed, e.g. ``"controller.step"``, ``"plant.deriv_floats"``, ``"plant.measure"``,
        ``"plant.post_step"``, ``"controller logs['e']"``.
    partial_result : Any
        The :class:`hydrobs.sim.SimResult` holding every sample of the ticks completed before
        the failure (status "failed" or "diverged"; ``x_final`` / ``t_final`` = the last good
        state and its time).
    """

    def __init__(self, message: str, *, time: float, component: str,
                 tick: int | None = None, partial_result: Any = None) -> None:
        super().__init__(message)
        self.time = time
        self.component = component
        self.tick = tick
        self.partial_result = partial_result


class SimulationValueError(SimulationError, ValueError):
    """A :class:`SimulationError` whose cause is a ``ValueError``."""


class SimulationShapeError(SimulationError, ShapeError):
    """A :class:`SimulationError` whose cause is a :class:`ShapeError` (e.g. a recorded signal
    that changed its keys or shape part-way, or a controller output of the wrong shape)."""


class SimulationNonFiniteError(SimulationError, NonFiniteError):
    """A :class:`SimulationError` whose cause is a :class:`NonFiniteError`."""


class SimulationParameterError(SimulationError, ParameterError):
    """A :class:`SimulationError` whose cause is a :class:`ParameterError`."""


class SimulationModelError(SimulationError, ModelError):
    """A :class:`SimulationError` whose cause is a :class:`ModelError`."""


#: the category kept by :func:`simulation_error_for`, most specific first
_KEEP_CATEGORY = ((ShapeError, SimulationShapeError), (NonFiniteError, SimulationNonFiniteError),
                  (ParameterError, SimulationParameterError), (ModelError, SimulationModelError),
                  (ValueError, SimulationValueError))


def simulation_error_for(cause: BaseException) -> type[SimulationError]:
    """The :class:`SimulationError` class to raise for ``cause``: the subclass that keeps the
    cause's category (a ``ValueError`` stays a ``ValueError``, a ``ShapeError`` a
    ``ShapeError``, ...), else :class:`SimulationError` itself."""
    for base, cls in _KEEP_CATEGORY:
        if isinstance(cause, base):
            return cls
    return SimulationError


class SimulationDivergedError(SimulationError):
    """A simulation produced a non-finite or diverging state.

    Attributes
    ----------
    time : float
        Simulated time [s] of the first bad value.
    subsystem : str
        Which part of the state went bad (for example ``"plant"`` or ``"controller"``); also
        ``component``.
    index : int | None
        Index of the first bad entry in that part's state, if known.
    tick : int | None
        The controller tick during which it happened, if known.
    partial_result : Any
        The :class:`hydrobs.sim.SimResult` holding every sample up to the failure.
    """

    def __init__(self, message: str, *, time: float, subsystem: str,
                 index: int | None = None, partial_result: Any = None,
                 tick: int | None = None) -> None:
        super().__init__(message, time=time, component=subsystem, tick=tick,
                         partial_result=partial_result)
        self.subsystem = subsystem
        self.index = index


class MissingExtraError(HydrobsError, ImportError):
    """An optional package is not installed; the one-line message names the extra of
    ``pyproject.toml`` that installs it, e.g. ``hydrobs.viz needs meshcat: pip install
    'hydrobs[viz]'`` (raised by ``hydrobs._optional.require``).

    Attributes
    ----------
    package : str | None
        Import name of the missing package (also ``name``, as for any ``ImportError``).
    extra : str | None
        The extra that installs it (``fast``, ``viz``, ``plots``, ``notebooks``, ``dask``,
        ``parquet``).
    """

    def __init__(self, message: str, *, package: str | None = None,
                 extra: str | None = None) -> None:
        super().__init__(message, name=package)
        self.package = package
        self.extra = extra
