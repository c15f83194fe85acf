"""The plant as the integrators see it: :class:`PlantRHS` (the right-hand side over tuples of
floats) and :class:`StateChecker` (non-finite states, ``post_step`` projections and
``check_state`` divergence checks after each accepted step).

The simulator keeps the state as a tuple of Python floats. On the float path (the plant has
``deriv_floats`` and ``use_floats`` is on) the tuple goes to ``plant.deriv_floats(t, x, u)``
as it is, with ``u`` the held input as a tuple of floats; on the array path an array is made
from it for ``plant.deriv(t, x, u)``, with ``u`` the held input as a read-only array. The hooks
get what their contract says (:class:`hydrobs.sim.Plant`): ``post_step`` a mutable state (a
list of floats on the float path, an array on the array path) that it may change in place,
``check_state`` the same object after ``post_step``.

Failures: an exception raised by ``post_step`` or ``check_state`` leaves the hooks as the
integrators' ``_Failed`` naming the hook; the integrators wrap one raised by the right-hand
side likewise, naming :attr:`PlantRHS.component` (the simulator turns either into a
:class:`~hydrobs.errors.SimulationError` with the partial result).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ..errors import ShapeError
from .integrators import _Failed
from ..contracts import Plant

__all__ = ["PlantRHS", "StateChecker", "overrides"]


def overrides(obj: Any, name: str) -> bool:
    """True if ``obj`` defines ``name`` other than the do-nothing default of :class:`Plant`."""
    meth = getattr(type(obj), name, None)
    if meth is None:
        return False
    return meth is not getattr(Plant, name)


class PlantRHS:
    """``f(t, x, u) -> tuple of nx floats`` for the integrators (``x`` a tuple of floats, ``u``
    the held input: a tuple of floats on the float path, a read-only array on the array
    path).

    The first evaluations check the plant's output (a sequence of ``nx`` numbers, else
    :class:`ShapeError`) and then ``f`` is replaced by the direct call: ``deriv_floats`` itself
    when it returns tuples, else a converting wrapper.
    """

    def __init__(self, plant: Plant, labels: list[str], use_floats: bool = True) -> None:
        self.labels = list(labels)
        self.nx = len(self.labels)
        fast = getattr(plant, "deriv_floats", None) if use_floats else None
        self.floats = fast is not None
        self._raw = fast if fast is not None else plant.deriv
        self._name = "deriv_floats" if self.floats else "deriv"
        #: what a failure of the right-hand side is attributed to
        self.component = f"plant.{self._name}"
        #: the plant's compiled right-hand side for whole runs of steps (``plant.compiled_rhs``:
        #: ``(f, fa, box)``, read by the RK4 stepper), on the float path only
        self.compiled = getattr(plant, "compiled_rhs", None) if self.floats else None
        self.f: Callable = self._checked

    def _shape_error(self, n) -> ShapeError:
        return ShapeError(f"plant.{self._name} returned {n} values; the state has {self.nx} "
                          f"({', '.join(self.labels)})")

    def _checked(self, t: float, x: tuple, u) -> tuple:
        raw, nx = self._raw, self.nx
        if self.floats:
            r = raw(t, x, u)
            try:
                n = len(r)
            except TypeError:
                raise self._shape_error(f"a {type(r).__name__}, not") from None
            if n != nx:
                raise self._shape_error(n)
            if type(r) is tuple:
                self.f = raw
                return r
            self.f = self._tuple_floats
            return tuple(r)
        r = raw(t, np.array(x), u)
        a = np.asarray(r, dtype=float)
        if a.shape != (nx,):
            raise ShapeError(f"plant.deriv returned shape {a.shape}; the state has shape ({nx},) "
                             f"({', '.join(self.labels)})")
        self.f = self._array if (type(r) is np.ndarray and r.dtype == np.float64) else \
            self._array_any
        return tuple(a.tolist())

    def _tuple_floats(self, t, x, u):
        return tuple(self._raw(t, x, u))

    def _array(self, t, x, u, _array=np.array):
        return tuple(self._raw(t, _array(x), u).tolist())

    def _array_any(self, t, x, u, _array=np.array):
        return tuple(np.asarray(self._raw(t, _array(x), u), dtype=float).tolist())


def _bounds(plant: Plant) -> tuple[np.ndarray, np.ndarray] | None:
    """``plant.projection_bounds()`` checked: two float arrays of the state's size with
    ``lo <= hi`` and no NaN, or None."""
    b = plant.projection_bounds()
    if b is None:
        return None
    name = f"{type(plant).__name__}.projection_bounds()"
    try:
        lo, hi = (np.array(v, dtype=float) for v in b)
    except (TypeError, ValueError):
        raise ShapeError(f"{name} must return (lo, hi), two sequences of {plant.nx} numbers, "
                         f"or None; got {b!r}") from None
    if lo.shape != (plant.nx,) or hi.shape != (plant.nx,):
        raise ShapeError(f"{name} returned bounds of shapes {lo.shape} and {hi.shape}; the "
                         f"state has shape ({plant.nx},)")
    bad = np.flatnonzero(np.isnan(lo) | np.isnan(hi) | (lo > hi))
    if bad.size:
        i = int(bad[0])
        raise ShapeError(f"{name}: entry {i} ({plant.state_labels[i]}) has bounds "
                         f"[{lo[i]}, {hi[i]}]; each must be a number with lo <= hi (use "
                         "-inf / inf where nothing is clipped)")
    return lo, hi


class StateChecker:
    """What happens to a new state after an accepted step.

    ``hooks(t, x) -> x'`` (None when the plant overrides neither ``post_step`` nor
    ``check_state``): ``post_step`` on a mutable copy (its count of changed entries added to
    :attr:`clamped`; a count of 0 means it changed nothing, and ``x`` is kept), then
    ``check_state`` on the same copy; returns the (projected) state as a tuple, or None for a
    divergence, whose ``(index, reason)`` is then in :attr:`bad`. The NaN/inf test of a
    state is the integrators' (a finite sum means finite entries); :meth:`nonfinite` confirms it
    entry by entry.
    """

    def __init__(self, plant: Plant, floats: bool) -> None:
        self.clamped = 0
        self.bad: tuple[int, str] | None = None
        post = plant.post_step if overrides(plant, "post_step") else None
        check = plant.check_state if overrides(plant, "check_state") else None
        self.hooks = None if post is None and check is None else self._make_hooks(
            post, check, floats)
        #: the plant's projection box ``(lo, hi)`` (float arrays of nx), or None
        self.bounds = _bounds(plant) if overrides(plant, "projection_bounds") else None

    def _make_hooks(self, post, check, floats: bool):
        to_mutable = list if floats else np.array
        to_tuple = tuple if floats else (lambda a: tuple(a.tolist()))
        checker = self

        def hooks(t, x):
            xm = to_mutable(x)
            if post is not None:
                try:
                    n = post(xm)
                except Exception as exc:
                    raise _Failed("plant.post_step", t, exc) from exc
                if n:
                    checker.clamped += int(n)
                    x = to_tuple(xm)
            if check is not None:
                try:
                    r = check(t, xm)
                except Exception as exc:
                    raise _Failed("plant.check_state", t, exc) from exc
                if r is not None:
                    checker.bad = (int(r[0]), f"state diverged ({r[1]})")
                    return None
            return x

        return hooks

    @staticmethod
    def nonfinite(x) -> tuple[int, str] | None:
        """``(index, reason)`` of the first NaN/inf entry of ``x``, or None."""
        for j, v in enumerate(x):
            if not math.isfinite(v):
                return j, f"state became non-finite (value {v})"
        return None

    @staticmethod
    def first_nonfinite(x, default: int = 0) -> int:
        """Index of the first NaN/inf entry of ``x``, else ``default``."""
        for j, v in enumerate(x):
            if not math.isfinite(v):
                return j
        return default
