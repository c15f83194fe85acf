"""The observer contract: one way to build, start, advance and read every observer of hydrobs.

An observer is a law over an *explicit state* that lives outside the object (Drake's systems,
diffrax's ``init`` / ``step``). The object holds only what does not change over a run: the
nominal model it was given and its frozen parameters.

Construction
    ``Obs(model, *, param=..., ...)``: the model (a robot, a robot and its actuators, or
    nothing) is the only positional argument; every parameter is keyword-only, so
    ``ESMO(robot, 150.0, 1.0, 1e-3)`` is a ``TypeError`` and never a silently misread
    ``eps``. Numbers are type-checked: a string (``omega="150"``) or a bool (``omega=True``)
    is refused with a :class:`~hydrobs.errors.ParameterError`, as is every value out of range
    or an unstable discretization.

Explicit state (the pure form)
    ``init(y0, **initial) -> state``
        the state at the first sample, from the first measurement ``y0`` and optional initial
        values (``v0=``, ``d0=``, ... as the law documents);
    ``step(state, y, u) -> state``
        one sample period: the measurement ``y`` of sample ``t_k`` and the known input ``u``
        held over ``[t_k, t_{k+1})``; returns a *new* state (the argument is never mutated),
        the same for the same arguments (deterministic);
    ``estimate(state) -> record``
        the estimate record (a NamedTuple or frozen dataclass whose fields are the declared
        :attr:`Observer.estimates`) at the state's sample time.

    ``y`` is the observer's measurement: an array ``(n,)`` (joint angles for the joint-space
    observers, the sampled signal for Levant's differentiator, the measured force for the
    matched observer), or a small documented NamedTuple when a law needs two (the momentum
    observer: ``JointMeasurement(q, v)``). ``u`` is the known input of the period: the applied
    joint torque for the observers on a manipulator model, the known rate ``b_known`` for the
    matched observer, and ``None`` for a law that has none (Levant's differentiator).

Class form (a thin convenience over the pure form)
    ``reset(y0, **initial)`` sets ``self.state = self.init(y0, **initial)`` and returns the
    estimate; ``update(y, u=None)`` does ``self.state = self.step(self.state, y, u)`` and
    returns the estimate; :attr:`Observer.current` is ``self.estimate(self.state)``. Both forms
    give the same floats (a test shows it for every observer). Using the class form before
    ``reset`` raises :class:`~hydrobs.errors.ObserverStateError` naming the call to make.

Timing (the joint-space observers, see :mod:`hydrobs.estimation.base`): at sample ``t_k`` the
controller reads :attr:`current` (the prediction for ``t_k``), applies ``u_k``, then calls
``update(y_k, u_k)``, which returns the estimate for ``t_{k+1}``. The momentum observer's
residual depends on the current sample and returns the estimate for ``t_k`` (its docstring).

Declared signals: each observer class lists its estimate fields in :attr:`Observer.estimates`
(:class:`~hydrobs.contracts.Signal` records: name, per-sample shape, unit, thesis symbol);
:attr:`Observer.dims` gives the sizes of the named dimensions (``"n"``, ...) of an instance.
"""

from __future__ import annotations

from typing import Any, ClassVar

from ..errors import ObserverStateError
from .signals import Signal

__all__ = ["Observer"]


class Observer:
    """Base class of every observer: the contract of the module docstring.

    A subclass sets :attr:`law` (its name in messages) and :attr:`estimates`, and implements
    :meth:`init`, :meth:`step` and :meth:`estimate`; the class form (:meth:`reset`,
    :meth:`update`, :attr:`current`) comes from here.

    Attributes
    ----------
    law : str
        name of the law, used in error messages.
    estimates : tuple of Signal
        the fields of the estimate record, in order, with shape, unit and thesis symbol.
    state : object or None
        the explicit state of the class form (None before :meth:`reset`).
    """

    law: ClassVar[str] = "observer"
    estimates: ClassVar[tuple[Signal, ...]] = ()
    state: Any = None

    # -- the pure form ------------------------------------------------------------------------
    def init(self, y0, **initial):  # pragma: no cover - abstract
        """The state at the first sample from the first measurement ``y0``."""
        raise NotImplementedError

    def step(self, state, y, u=None):  # pragma: no cover - abstract
        """One sample period: a new state from ``state``, the measurement ``y`` and the known
        input ``u`` held over the period (``state`` is not mutated)."""
        raise NotImplementedError

    def estimate(self, state):  # pragma: no cover - abstract
        """The estimate record of ``state`` (fields: :attr:`estimates`)."""
        raise NotImplementedError

    @property
    def dims(self) -> dict[str, int]:
        """Sizes of the named dimensions in the shapes of :attr:`estimates` (``{"n": 2}``)."""
        n = getattr(self, "n", None)
        return {} if n is None else {"n": int(n)}

    # -- the class form -----------------------------------------------------------------------
    def reset(self, y0, **initial):
        """Start the class form: ``self.state = self.init(y0, **initial)``; returns
        :attr:`current`."""
        self.state = self.init(y0, **initial)
        return self.current

    def update(self, y, u=None):
        """Advance the class form one period: ``self.state = self.step(self.state, y, u)``;
        returns :attr:`current`."""
        self.state = self.step(self._started_state("update()"), y, u)
        return self.current

    @property
    def current(self):
        """The estimate record of the present state, ``self.estimate(self.state)``."""
        return self.estimate(self._started_state("current"))

    def _started_state(self, what: str):
        if self.state is None:
            raise ObserverStateError(
                f"{self.law}: {what} before reset(); call reset(y0) first (y0 the first "
                f"measurement), or use the pure form state = init(y0); state = step(state, y, u)")
        return self.state

    def _check_state(self, state, cls) -> None:
        """Refuse a state that is not this observer's (None, or a record of another law)."""
        if not isinstance(state, cls):
            raise ObserverStateError(
                f"{self.law}: step() needs a {cls.__name__} from this observer's init(), got "
                f"{type(state).__name__}; start with state = obs.init(y0)")
