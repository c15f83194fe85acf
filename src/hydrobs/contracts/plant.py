"""The plant contract: a continuous "true" system ``x_dot = deriv(t, x, u)`` that the
simulator (:func:`hydrobs.sim.simulate`) integrates.

Time and state live outside the plant (the simulator owns them): a plant is a continuous system
over a flat float state with labels; it never sees the step size. ``measure(t, x)`` gives what
the sensors read, as a dict of named arrays (for example ``{"q": ..., "P1": ..., "P2": ...,
"F": ...}``); ``truth(t, x, u)`` gives true internal signals the report compares estimates with
(true disturbance, contact force, leakage coefficient); controllers never see it.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .signals import Signal


class Plant:
    """Base class of the "true" systems. Subclasses set the label tuples and implement
    :meth:`deriv` and :meth:`measure`; the other methods have working defaults.

    Optional fast path: a plant may also define ``deriv_floats(t, x, u) -> tuple of floats``
    (``x`` a tuple of Python floats, read-only, ``u`` the held input as a tuple of Python
    floats; the same values as :meth:`deriv`; another sequence type is accepted and converted).
    The simulator then integrates on Python floats without array round trips (bit-identical
    results); on that path :meth:`post_step` and :meth:`check_state` receive the state as a
    list of floats, so they must use index access or unpacking only (see
    :mod:`hydrobs.sim.loop`).

    Optional flat truth: ``truth_layout`` (a tuple of ``(key, shape)`` pairs) with
    ``truth_flat(t, x, u) -> sequence of floats`` (the entries of :meth:`truth` raveled and
    concatenated in layout order; ``x`` and ``u`` tuples of Python floats) lets the simulator
    record the truth of a tick as one row.

    Attributes
    ----------
    state_labels : tuple[str, ...]
        One label per entry of the flat state ``x`` (for example ``("q1", "q2", "v1", ...)``).
    input_labels : tuple[str, ...]
        One label per entry of the input ``u``.
    input_signals : tuple[Signal, ...] or None
        Declaration of the input vector ``u`` (normally one :class:`Signal` of shape
        ``(nu,)`` with its unit and symbol).
    measurement_signals : tuple[Signal, ...] or None
        Declaration of every key :meth:`measure` returns (name, per-sample shape, SI unit,
        thesis symbol, role).
    truth_signals : tuple[Signal, ...] or None
        Declaration of every key :meth:`truth` returns.

    The three declarations may be properties when shapes depend on the instance. None (the
    default) means "not declared": the simulator records the keys as they come, without units
    or roles (rule in :mod:`hydrobs.contracts.signals`).
    """

    state_labels: tuple[str, ...] = ()
    input_labels: tuple[str, ...] = ()
    input_signals: tuple[Signal, ...] | None = None
    measurement_signals: tuple[Signal, ...] | None = None
    truth_signals: tuple[Signal, ...] | None = None

    @property
    def nx(self) -> int:
        return len(self.state_labels)

    @property
    def nu(self) -> int:
        return len(self.input_labels)

    def deriv(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Time derivative of the state; must not modify ``x`` or ``u``."""
        raise NotImplementedError

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """What the sensors read at time ``t`` (named arrays, copies)."""
        raise NotImplementedError

    def truth(self, t: float, x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """True internal signals to record beside the estimates (default: none)."""
        return {}

    def saturate(self, u: np.ndarray) -> tuple[np.ndarray, int]:
        """Apply the actuator limits to a commanded input; return it and how many entries
        were clipped (the simulator counts them). Default: no limits."""
        return np.asarray(u, dtype=float), 0

    def check_state(self, t: float, x: np.ndarray) -> tuple[int, str] | None:
        """Physical divergence check beyond NaN/inf (for example chamber pressures far outside
        [0, P_s]). Return ``(index, reason)`` for the first bad entry, or None."""
        return None

    def check_initial_state(self, x0: np.ndarray) -> None:
        """Refuse a start state the plant cannot start from (for example a chamber pressure
        outside [P_r, P_s] or a joint outside its limits): raise
        :class:`~hydrobs.errors.ParameterError` naming the state's label, its value, the valid
        range and the fix. The simulator calls it (when a plant overrides it) after checking
        ``x0``'s shape and finiteness, before anything runs. Default: accept."""

    def post_step(self, x: np.ndarray) -> int:
        """Project the state after an accepted integration step (for example clamp pressures
        to their physical range) in place; return the number of entries changed (counted as
        ``clamped_entries``; 0 must mean that ``x`` was left unchanged, the simulator then
        keeps its own copy). Default: nothing."""
        return 0

    def projection_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The box :meth:`post_step` clips to, when that is all it does: ``(lo, hi)``, one
        bound pair per state entry in the entry's unit (``-inf`` / ``inf`` where it clips
        nothing), or None (default: none declared). Read by
        :class:`~hydrobs.sim.integrators.ProjectedRK4`, which locates the crossings of this
        box instead of clipping after each step."""
        return None

    def params(self) -> Mapping[str, object]:
        """The parameters used, JSON-serialisable, recorded in the result."""
        return {}
