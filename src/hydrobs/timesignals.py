"""Time signals of the scenarios: loads, faults and disturbances as functions of time alone.

Two forms cover every case study of the thesis:

* :class:`Onset`: an amplitude switched on over ``[t_on, t_off)`` as a step, an exponential
  onset or a linear ramp::

      s(t) = amplitude * g(t - t_on)   for t_on <= t < t_off,   else 0
      g(s) = 1                          step (rate = inf, ramp = 0; the default)
      g(s) = 1 - exp(-rate s)           exponential onset, rate [1/s]
      g(s) = min(s / ramp, 1)           linear ramp over ``ramp`` seconds

  the foot load of chapter 3 (``Onset((10, -20), rate=1.0)`` N), the force step of chapter 4
  case 1 (``Onset((10, -10), t_on=5, t_off=15)`` N), the internal-leakage faults of chapter 3
  (``Onset(1.5e-9, t_on=40, rate=0.5)`` m^3/(s sqrt(Pa))), the tip-load step of chapter 5
  (``Onset((-300, -100, -300), t_on=2.5)``), and a joint-torque step (chapter 2).
* :class:`SumOfSines`: ``s(t) = offset + sum_j a_j sin(omega_j t + phi_j)``, the matched
  disturbance of chapter 3 and sinusoidal test inputs.

Both are frozen records of plain floats: called with ``t`` [s] they return a Python float (a
scalar amplitude) or a tuple of floats (a vector one), cheap enough for a plant's hot path, and
:meth:`to_dict` records them in a result's parameters. The unit is the amplitude's: the
consumer (plant, disturbance term) documents what it expects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ._jit import jitable
from ._validation import check_finite_scalar
from .errors import ParameterError

__all__ = ["Onset", "SumOfSines", "OnsetParams", "onset_gain", "onset_scaled", "sum_of_sines"]


class OnsetParams(NamedTuple):
    """The timing of an :class:`Onset` as a record for compiled kernels: window
    ``[t_on, t_off)`` [s], ``rate`` [1/s], ``ramp`` [s], ``step`` (True: neither)."""

    t_on: float
    t_off: float
    rate: float
    ramp: float
    step: bool


@jitable
def onset_gain(p, t):
    """``(inside, g)``: whether ``t`` [s] lies in ``[t_on, t_off)`` of the :class:`OnsetParams`
    ``p``, and the unit onset there: 1 (step), ``min((t - t_on) / ramp, 1)`` (ramp) or
    ``1 - exp(-rate (t - t_on))``; ``(False, 0.0)`` outside."""
    if t < p.t_on or t >= p.t_off:
        return False, 0.0
    if p.step:
        return True, 1.0
    if p.ramp > 0.0:
        return True, min((t - p.t_on) / p.ramp, 1.0)
    return True, 1.0 - math.exp(-p.rate * (t - p.t_on))


@jitable
def onset_scaled(p, a, t):
    """One entry of an :class:`Onset` at ``t``: ``a g(t)``, 0.0 outside the window and ``a``
    itself for a step (what ``Onset.__call__`` returns, entry by entry)."""
    inside, g = onset_gain(p, t)
    if not inside:
        return 0.0
    if p.step:
        return a
    return a * g


@jitable
def sum_of_sines(a, omega, phi, offset, t):
    """``offset + sum_j a_j sin(omega_j t + phi_j)``, accumulated in the order of the terms."""
    s = offset
    for j in range(len(a)):
        s += a[j] * math.sin(omega[j] * t + phi[j])
    return s


def _floats(name: str, value) -> float | tuple[float, ...]:
    """A finite float, or a non-empty tuple of finite floats."""
    if isinstance(value, (list, tuple)) or hasattr(value, "__array__"):
        try:
            items = [float(v) for v in (value.tolist() if hasattr(value, "tolist") else value)]
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a number or a sequence of numbers, got "
                                 f"{value!r}") from None
        if not items or not all(math.isfinite(v) for v in items):
            raise ParameterError(f"{name} = {items} must be one or more finite numbers")
        if any(isinstance(v, bool) for v in (value if isinstance(value, (list, tuple)) else ())):
            raise ParameterError(f"{name} = {value!r}: booleans are not numbers here")
        return tuple(items)
    return check_finite_scalar(name, value)


@dataclass(frozen=True)
class Onset:
    """An amplitude switched on at ``t_on`` (step, exponential onset or ramp) and off at
    ``t_off`` (module docstring).

    Parameters
    ----------
    amplitude : float or sequence of floats
        Final value (any unit: the consumer's), finite.
    t_on : float
        Switch-on time [s], >= 0.
    t_off : float
        Switch-off time [s], > t_on (math.inf: never).
    rate : float
        Exponential onset rate [1/s], > 0; math.inf (default) means no exponential onset.
    ramp : float
        Linear rise time [s], >= 0; 0 (default) means no ramp. ``rate`` and ``ramp`` exclude
        each other.
    """

    amplitude: float | tuple[float, ...]
    t_on: float = 0.0
    t_off: float = math.inf
    rate: float = math.inf
    ramp: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _floats("amplitude", self.amplitude))
        t_on = check_finite_scalar("t_on", self.t_on)
        if t_on < 0.0:
            raise ParameterError(f"t_on = {t_on:g} s must be >= 0 s")
        if isinstance(self.t_off, bool) or not isinstance(self.t_off, (int, float)) \
                or not float(self.t_off) > t_on:
            raise ParameterError(f"t_off = {self.t_off!r} s must be a number later than "
                                 f"t_on = {t_on:g} s (math.inf: never switched off)")
        if isinstance(self.rate, bool) or not isinstance(self.rate, (int, float)) \
                or not float(self.rate) > 0.0:
            raise ParameterError(f"rate = {self.rate!r} 1/s must be a number > 0 "
                                 "(math.inf, the default, for no exponential onset)")
        ramp = check_finite_scalar("ramp", self.ramp)
        if ramp < 0.0:
            raise ParameterError(f"ramp = {ramp:g} s must be >= 0 (0: no ramp)")
        if ramp > 0.0 and not math.isinf(float(self.rate)):
            raise ParameterError(f"give either rate = {self.rate:g} 1/s (exponential onset) or "
                                 f"ramp = {ramp:g} s (linear ramp), not both")
        object.__setattr__(self, "t_on", t_on)
        object.__setattr__(self, "t_off", float(self.t_off))
        object.__setattr__(self, "rate", float(self.rate))
        object.__setattr__(self, "ramp", ramp)
        # the value outside the window, and whether the amplitude is held as it is (a step)
        a = self.amplitude
        object.__setattr__(self, "_zero", tuple(0.0 for _ in a) if isinstance(a, tuple) else 0.0)
        object.__setattr__(self, "_step", ramp == 0.0 and math.isinf(self.rate))
        object.__setattr__(self, "_n", len(a) if isinstance(a, tuple) else 0)
        object.__setattr__(self, "_p", self.params())

    def params(self) -> OnsetParams:
        """The timing as an :class:`OnsetParams` record (for compiled kernels)."""
        return OnsetParams(self.t_on, self.t_off, self.rate, self.ramp, self._step)

    @property
    def size(self) -> int | None:
        """Length of a vector amplitude, None for a scalar one."""
        return len(self.amplitude) if isinstance(self.amplitude, tuple) else None

    def gain(self, t: float) -> float:
        """g(t - t_on) inside [t_on, t_off), 0 outside (dimensionless, in [0, 1]): the signal of
        a unit amplitude."""
        unit = self.__dict__.get("_unit")
        if unit is None:                  # built on first use (the formula is __call__'s)
            unit = self if self.amplitude == 1.0 else Onset(1.0, self.t_on, self.t_off,
                                                            self.rate, self.ramp)
            object.__setattr__(self, "_unit", unit)
        return unit(t)

    def __call__(self, t: float):
        inside, g = onset_gain(self._p, t)
        if not inside:
            return self._zero
        if self._step:                    # the amplitude itself (= amplitude * 1.0)
            return self.amplitude
        a = self.amplitude
        n = self._n
        if n == 2:                        # the planar forces of the hot paths
            return (a[0] * g, a[1] * g)
        if n:
            return tuple([v * g for v in a])
        return a * g

    def to_dict(self) -> dict:
        return {"type": "Onset", "amplitude": (list(self.amplitude)
                                               if isinstance(self.amplitude, tuple)
                                               else self.amplitude),
                "t_on": self.t_on, "t_off": self.t_off, "rate": self.rate, "ramp": self.ramp}


@dataclass(frozen=True)
class SumOfSines:
    """s(t) = offset + sum_j a_j sin(omega_j t + phi_j) (any unit: the consumer's).

    Parameters
    ----------
    terms : sequence of (a, omega [rad/s], phi [rad])
        The sine terms, finite numbers.
    offset : float
        Constant part.
    """

    terms: tuple
    offset: float = 0.0

    def __post_init__(self) -> None:
        try:
            terms = tuple(tuple(float(v) for v in term) for term in self.terms)
        except (TypeError, ValueError):
            raise ParameterError(f"terms must be (a, omega, phi) triples of numbers, got "
                                 f"{self.terms!r}") from None
        if any(len(term) != 3 or not all(map(math.isfinite, term)) for term in terms):
            raise ParameterError(f"terms = {self.terms!r}: each term must be three finite "
                                 "numbers (a, omega [rad/s], phi [rad])")
        object.__setattr__(self, "terms", terms)
        object.__setattr__(self, "offset", check_finite_scalar("offset", self.offset))
        object.__setattr__(self, "_columns", tuple(tuple(c) for c in zip(*terms)) if terms
                           else ((), (), ()))

    @property
    def columns(self) -> tuple:
        """``(a, omega, phi)``: the terms as three tuples (what :func:`sum_of_sines` reads)."""
        return self._columns

    def __call__(self, t: float) -> float:
        a, w, p = self._columns
        return sum_of_sines(a, w, p, self.offset, t)

    def to_dict(self) -> dict:
        return {"type": "SumOfSines", "terms": [list(term) for term in self.terms],
                "offset": self.offset}
