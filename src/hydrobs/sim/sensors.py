"""Sensors between the plant's ``measure`` and the controller: quantization, noise, bias and
drift, transport delay and sensor faults, seeded and recorded.

A :class:`SensorSet` maps measurement keys of a plant (``"q"`` [rad], ``"P1"``/``"P2"`` [Pa],
``"F"`` [N], ...) to a :class:`Sensor`; :func:`hydrobs.sim.simulate` takes it as
``sensors=``. At every controller tick the simulator measures the true plant once; the set
turns each declared key into what a real sensor would report, and the controller sees only
that (the recorded ``result.y`` is what it saw; the plant's truth stays in the state). Keys
the set does not name pass through unchanged. ``sensors=None`` (the default) is the ideal
sensor: ``simulate`` then calls ``plant.measure`` directly, at no cost.

One sensor, in the order a physical measurement chain applies them (``x`` the true value of
one entry, ``t`` the tick time, ``k`` the tick index)::

    x_g = g(t) x                                  gain fault (1 before its onset)
    x_b = x_g + bias + drift t + b_f(t)           offset, linear drift, bias-jump fault
    x_n = x_b + sigma w_k,  w_k ~ N(0, 1)         white noise, independent per entry and tick
    x_s = x_n(t_f) after a stuck fault at t_f; 0 after a dropout fault
    x_c = clip(x_s, lo, hi)                       the sensor's range, when given
    x_q = lo + step round((x_c - lo) / step)      quantization (mid-tread; lo = 0 without a
                                                  range), when step > 0
    y_k = x_q at tick k - delay                   transport delay of whole controller periods
                                                  (before the first sample: the first sample)

Randomness: one :class:`numpy.random.Generator` per simulation, ``default_rng(seed)``, drawn
in a fixed order (keys in the set's order, then entries), so a seed gives the same run, and a
set without noise draws nothing. The set's description (:meth:`SensorSet.describe`, seed
included) is stored in ``result.meta["sensors"]``.

Presets (:meth:`Sensor.encoder`, :meth:`Sensor.adc`, :meth:`Sensor.pressure_transducer`,
:meth:`Sensor.load_cell`) build the usual sensors from their datasheet figures; see each one for
the reading of its figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .._validation import check_finite_scalar, check_nonnegative, check_positive
from ..errors import ParameterError, ShapeError

__all__ = ["Sensor", "SensorFault", "SensorSet", "FAULT_KINDS"]

#: kinds of :class:`SensorFault`
FAULT_KINDS = ("stuck", "dropout", "bias", "gain")


@dataclass(frozen=True)
class SensorFault:
    """A sensor fault from time ``t_on`` [s] on (module docstring).

    Attributes
    ----------
    kind : {"stuck", "dropout", "bias", "gain"}
        ``stuck``: the output holds its value of the first tick at or after ``t_on``;
        ``dropout``: the output is 0; ``bias``: ``value`` (in the signal's unit) is added;
        ``gain``: the true value is multiplied by ``value``.
    t_on : float
        Onset [s], >= 0.
    value : float
        The added bias (``"bias"``) or the gain (``"gain"``); unused otherwise.
    entries : tuple of int or None
        The entries of the signal the fault affects (None: all).
    """

    kind: str
    t_on: float
    value: float = 0.0
    entries: tuple | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ParameterError(f"SensorFault kind = {self.kind!r} is not valid: choose one of "
                                 f"{list(FAULT_KINDS)}")
        object.__setattr__(self, "t_on", check_nonnegative("SensorFault t_on", self.t_on, "s"))
        object.__setattr__(self, "value", check_finite_scalar("SensorFault value", self.value))
        object.__setattr__(self, "entries", _entries("SensorFault entries", self.entries))


@dataclass(frozen=True)
class Sensor:
    """One measured signal's sensor (module docstring for the order of the effects).

    Attributes
    ----------
    noise_std : float
        Standard deviation of the additive white Gaussian noise, in the signal's unit
        (rad, Pa, N), >= 0.
    step : float
        Quantization step (resolution) in the signal's unit, >= 0 (0: none).
    range : (lo, hi) or None
        Output range (a saturating ADC); None: unbounded.
    bias : float
        Constant offset, in the signal's unit.
    drift : float
        Linear drift of the offset [unit/s].
    delay : int
        Transport delay in whole controller periods, >= 0.
    faults : tuple of SensorFault
        Sensor faults, applied from their onsets.
    source : str
        Where the figures come from (a datasheet, a standard); recorded with the run.
    """

    noise_std: float = 0.0
    step: float = 0.0
    range: tuple | None = None
    bias: float = 0.0
    drift: float = 0.0
    delay: int = 0
    faults: tuple = ()
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise_std", check_nonnegative("noise_std", self.noise_std))
        object.__setattr__(self, "step", check_nonnegative("step", self.step))
        object.__setattr__(self, "bias", check_finite_scalar("bias", self.bias))
        object.__setattr__(self, "drift", check_finite_scalar("drift", self.drift))
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) \
                or self.delay < 0:
            raise ParameterError(f"delay = {self.delay!r} is not valid: give a whole number of "
                                 "controller periods >= 0")
        object.__setattr__(self, "delay", int(self.delay))
        if self.range is not None:
            try:
                lo, hi = (check_finite_scalar("range", v) for v in self.range)
            except TypeError:
                raise ParameterError(f"range = {self.range!r}: give (lo, hi) or None") from None
            if not lo < hi:
                raise ParameterError(f"range = {self.range!r}: lo must be < hi")
            object.__setattr__(self, "range", (lo, hi))
        faults = tuple(self.faults)
        for f in faults:
            if not isinstance(f, SensorFault):
                raise ParameterError(f"faults must be SensorFault objects, got {f!r}")
        object.__setattr__(self, "faults", faults)

    @property
    def ideal(self) -> bool:
        """True when the sensor changes nothing."""
        return (self.noise_std == 0.0 and self.step == 0.0 and self.range is None
                and self.bias == 0.0 and self.drift == 0.0 and self.delay == 0
                and not self.faults)

    # ----------------------------------------------------------------------- presets
    @classmethod
    def encoder(cls, bits: int, **kw) -> "Sensor":
        """A single-turn absolute rotary encoder of ``bits`` bits: ``2**bits`` counts per
        revolution, step ``2 pi / 2**bits`` rad (a 17-bit encoder: 131 072 counts, 4.79e-5
        rad), no noise beyond its quantization unless given. The step is the definition of
        the resolution, not a datasheet reading."""
        b = _whole("bits", bits, 1, 40)
        return cls(step=2.0 * math.pi / 2 ** b,
                   source=kw.pop("source", f"{b}-bit absolute encoder, 2^{b} counts/rev"), **kw)

    @classmethod
    def adc(cls, bits: int, lo: float, hi: float, **kw) -> "Sensor":
        """A signal read by a ``bits``-bit ADC over ``[lo, hi]`` (signal units): step
        ``(hi - lo) / 2**bits``, codes 0 .. 2**bits - 1, so the output lies in
        ``[lo, hi - step]``."""
        b = _whole("bits", bits, 1, 40)
        lo, hi = check_finite_scalar("lo", lo), check_finite_scalar("hi", hi)
        if not lo < hi:
            raise ParameterError(f"adc range [{lo:g}, {hi:g}]: lo must be < hi")
        step = (hi - lo) / 2 ** b
        return cls(step=step, range=(lo, lo + (2 ** b - 1) * step),
                   source=kw.pop("source", f"{b}-bit ADC over [{lo:g}, {hi:g}]"), **kw)

    @classmethod
    def pressure_transducer(cls, span: float, accuracy: float = 0.0025, *, bits: int = 16,
                            **kw) -> "Sensor":
        """A pressure transducer of measuring range ``[0, span]`` [Pa] with a total error of
        ``accuracy`` of span, read by a ``bits``-bit ADC. Sources: a datasheet's accuracy is a
        +- percentage of full-scale output that combines linearity, hysteresis and
        repeatability (Taber Industries, "Performance accuracy",
        https://www.tabertransducer.com/performance-accuracy); modern industrial transmitters
        offer about 0.1-0.5 % of span (Pondus Instruments, "Pressure transmitter accuracy",
        https://pondus-instruments.com/knowledge/pressure-transmitter-accuracy/), so 0.25 % is
        the middle of that class. The error band is read as two standard deviations of white
        noise (``noise_std = accuracy span / 2``): 0.25 % of 250 bar gives 0.31 bar std. Give
        ``bias=`` to model a calibration offset instead."""
        s = check_positive("span", span, "Pa")
        a = check_positive("accuracy", accuracy)
        base = cls.adc(bits, 0.0, s)
        return cls(noise_std=kw.pop("noise_std", a * s / 2.0), step=base.step, range=base.range,
                   source=kw.pop("source", f"pressure transducer 0..{s / 1e5:g} bar, "
                                 f"{100 * a:g} % of span (2 sigma), {bits}-bit ADC"), **kw)

    @classmethod
    def load_cell(cls, capacity: float, noise_fraction: float = 2e-4, *, bits: int = 16,
                  **kw) -> "Sensor":
        """A load cell of ``capacity`` [N] (range ``[-capacity, capacity]``) with white noise
        of ``noise_fraction`` of capacity (0.02 %, the order of a strain-gauge cell's combined
        error), read by a ``bits``-bit ADC."""
        c = check_positive("capacity", capacity, "N")
        f = check_nonnegative("noise_fraction", noise_fraction)
        base = cls.adc(bits, -c, c)
        return cls(noise_std=kw.pop("noise_std", f * c), step=base.step, range=base.range,
                   source=kw.pop("source", f"load cell +-{c:g} N, noise {100 * f:g} % of "
                                 f"capacity, {bits}-bit ADC"), **kw)

    def describe(self) -> dict:
        return {"noise_std": self.noise_std, "step": self.step,
                "range": None if self.range is None else list(self.range), "bias": self.bias,
                "drift": self.drift, "delay": self.delay, "source": self.source,
                "faults": [{"kind": f.kind, "t_on": f.t_on, "value": f.value,
                            "entries": None if f.entries is None else list(f.entries)}
                           for f in self.faults]}


@dataclass(frozen=True)
class SensorSet:
    """Sensors per measurement key, and the seed of their noise (module docstring).

    Attributes
    ----------
    sensors : mapping str -> Sensor
        One sensor per measurement key of the plant (every entry of that key gets it).
    seed : int
        Seed of the noise generator (``numpy.random.default_rng(seed)``).
    """

    sensors: Mapping[str, Sensor] = field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.sensors, Mapping):
            raise ParameterError(f"sensors must be a mapping key -> Sensor, got "
                                 f"{type(self.sensors).__name__}")
        for k, s in self.sensors.items():
            if not isinstance(s, Sensor):
                raise ParameterError(f"sensors[{k!r}] must be a Sensor, got {s!r}")
        object.__setattr__(self, "sensors", dict(self.sensors))
        object.__setattr__(self, "seed", _whole("seed", self.seed, 0, 2 ** 63 - 1))

    @property
    def ideal(self) -> bool:
        return all(s.ideal for s in self.sensors.values())

    def describe(self) -> dict:
        return {"seed": self.seed, "sensors": {k: s.describe() for k, s in self.sensors.items()}}

    def bind(self, measure) -> "_BoundSensors":
        """A callable ``(t, x) -> y`` around ``measure`` for one simulation (a fresh generator
        and delay buffers); its first call checks the keys against what the plant measures."""
        return _BoundSensors(self, measure)


class _BoundSensors:
    """One simulation's sensor state: the generator, stuck values, delay buffers."""

    def __init__(self, ss: SensorSet, measure) -> None:
        self.set, self.measure = ss, measure
        self.rng = np.random.default_rng(ss.seed)
        self.items: list | None = None

    def _setup(self, y0) -> list:
        missing = [k for k in self.set.sensors if k not in y0]
        if missing:
            raise ParameterError(f"sensors for {missing}: the plant measures {sorted(y0)}; "
                                 "name only keys the plant's measure() returns")
        items = []
        for k, s in self.set.sensors.items():
            n = np.atleast_1d(np.asarray(y0[k], dtype=float)).shape[0]
            for f in s.faults:
                if f.entries is not None and max(f.entries) >= n:
                    raise ShapeError(f"sensors[{k!r}] fault entries {list(f.entries)}: the "
                                     f"signal has {n} entries")
            # the faults by stage, each with the entries it takes (a slice: all of them)
            at = [(f, slice(None) if f.entries is None else list(f.entries)) for f in s.faults]
            gains = [(f.t_on, e, f.value) for f, e in at if f.kind == "gain"]
            biases = [(f.t_on, e, f.value) for f, e in at if f.kind == "bias"]
            holds = [(j, f.kind, f.t_on, e) for j, (f, e) in enumerate(at)
                     if f.kind in ("stuck", "dropout")]
            items.append((k, s, n, gains, biases, holds, {}, []))  # stuck values, delay buffer
        return items

    def __call__(self, t: float, x):
        y = dict(self.measure(t, x))
        if self.items is None:
            self.items = self._setup(y)
        for key, s, n, gains, biases, holds, stuck, buf in self.items:
            v = np.array(y[key], dtype=float, copy=True).reshape(-1)
            if v.shape[0] != n:
                raise ShapeError(f"measure()[{key!r}] changed from {n} to {v.shape[0]} "
                                 "entries during the run")
            for t_on, e, g in gains:
                if t >= t_on:
                    v[e] = v[e] * g
            off = s.bias + s.drift * t
            if off:
                v += off
            for t_on, e, b in biases:
                if t >= t_on:
                    v[e] = v[e] + b
            if s.noise_std:
                v += s.noise_std * self.rng.standard_normal(n)
            for j, kind, t_on, e in holds:
                if t >= t_on:
                    v[e] = stuck.setdefault(j, v.copy())[e] if kind == "stuck" else 0.0 * v[e]
            lo = 0.0
            if s.range is not None:
                lo = s.range[0]
                np.clip(v, lo, s.range[1], out=v)
            if s.step:
                v = lo + s.step * np.round((v - lo) / s.step)
            if s.delay:
                buf.append(v)
                v = buf[0] if len(buf) <= s.delay else buf.pop(0)
            y[key] = v.reshape(np.shape(y[key])) if np.ndim(y[key]) else v[0]
        return y


def _entries(name: str, entries):
    if entries is None:
        return None
    try:
        out = tuple(int(_whole(name, e, 0, 10 ** 6)) for e in entries)
    except TypeError:
        raise ParameterError(f"{name} = {entries!r}: give a tuple of entry indices or None"
                             ) from None
    if not out:
        raise ParameterError(f"{name} = (): give at least one entry, or None for all")
    return out


def _whole(name: str, v, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise ParameterError(f"{name} = {v!r} is not valid: give a whole number in "
                             f"[{lo}, {hi}]")
    return int(v)


def sensed_measure(sensors: SensorSet | None, measure):
    """``measure`` itself when ``sensors`` is None or ideal (no cost), else the bound set."""
    if sensors is None:
        return measure
    if not isinstance(sensors, SensorSet):
        raise ParameterError(f"sensors must be a SensorSet or None, got "
                             f"{type(sensors).__name__}")
    if sensors.ideal:
        return measure
    return sensors.bind(measure)
