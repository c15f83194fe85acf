"""The controller contract: a sampled part the simulator calls once per controller period.

``reset(t0, y0)`` once from the first measurement, then ``step(t, y) -> (u, logs)`` per period,
returning the input to hold until the next call and a dict of named internal signals
(estimates, flags, virtual controls) to record.

Declared logs: ``log_signals`` (a tuple of :class:`~hydrobs.contracts.signals.Signal`, may be a
property) names every key of the logs with its per-sample shape, SI unit and thesis symbol;
None (the default) leaves the logs undeclared (rule in :mod:`hydrobs.contracts.signals`).

State: a controller keeps everything that changes from tick to tick in one record,
``controller.state`` (a NamedTuple or a small record class of arrays; None before
:meth:`Controller.reset`). Reading it gives the live record (``copy.deepcopy`` it to keep a
checkpoint); assigning a record of the same layout restores it, so that the next steps repeat
bit for bit; ``copy.deepcopy(controller)`` gives an independent controller; ``reset`` puts the
state back to the initial one for the given first measurement.

Compiled step (optional): ``compiled_step(layout)`` returns a :class:`CompiledStep` (the step
as a compiled kernel over the plant's measurement row, whose ``layout`` it is given) or a
string saying why not; :mod:`hydrobs.sim.compiled_loop` then runs whole blocks of ticks in one
compiled call.
"""

from __future__ import annotations

from typing import Any, Iterator, Mapping, NamedTuple

import numpy as np

from .signals import Signal


class LogRows(Mapping):
    """Logs as the rows of one array: ``LogRows(keys, rows)`` reads as the mapping
    ``{keys[j]: rows[j]}`` (each value a view of one row), which a controller can build for
    nothing; the recorder stores the whole array at once when the keys are the same tuple as
    at the first tick. ``keys``: a tuple of str; ``rows``: an array whose first axis has one
    entry per key.

    ``LogRows(keys, rows, index)``: logs of several shapes in one array, ``keys[j]`` reading
    ``rows[index[j]]`` with ``index[j] = (row, col)``: ``col`` a slice (a row or part of one)
    or an int (a scalar); ``rows`` may then hold rows no key reads. The recorder stores the
    whole array at once when ``keys`` and ``index`` are the same objects as at the first
    tick."""

    __slots__ = ("keys_", "rows", "index")
    _INDEX: dict = {}

    def __init__(self, keys: tuple, rows: np.ndarray, index: tuple | None = None) -> None:
        self.keys_ = keys
        self.rows = rows
        self.index = index

    def _index(self) -> dict:
        ix = LogRows._INDEX.get(self.keys_)
        if ix is None:
            ix = LogRows._INDEX[self.keys_] = {k: j for j, k in enumerate(self.keys_)}
        return ix

    def __getitem__(self, key: str) -> np.ndarray:
        j = self._index()[key]
        if self.index is None:
            return self.rows[j]
        return self.rows[self.index[j]]

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys_)

    def __len__(self) -> int:
        return len(self.keys_)

    def __repr__(self) -> str:
        return f"LogRows({dict(self)!r})"


def is_own_method(obj, name: str, original) -> bool:
    """True when ``obj.<name>`` is ``original``, the function a compiled form was written for:
    neither a subclass's override nor replaced on the class or on the instance. A part offers
    its compiled form (``compiled_step``, ``compiled_measure``, ...) only then, so that a
    changed method is what runs."""
    return (getattr(type(obj), name, None) is original
            and name not in getattr(obj, "__dict__", {}))


class CompiledStep(NamedTuple):
    """A controller's step as a compiled kernel, for the compiled tick loop
    (:mod:`hydrobs.sim.compiled_loop`): ``fn(t, y, out, *args)`` reads the measurement row
    ``y`` and writes ``out`` (an array of shape ``out_shape``) with the same numbers as
    ``step(t, y)``: the command is ``out[u_row]`` and the logs are
    ``LogRows(log_keys, out[:len(log_keys)])``. ``fn`` is a kernel (``hydrobs._jit.kernel``)
    or a plain function numba can compile: the loop compiles its plain form into its own code
    (:func:`hydrobs._jit.law`). ``args`` holds the controller's state arrays, which the kernel
    advances in place as ``step`` would. The loop is cached on disk when ``fn`` is hydrobs's
    own code and no argument is a compiled function (``hydrobs.sim.compiled_loop``); a
    function a step needs is best closed over (a factory, as
    ``hydrobs.control.backstepping_ftc.make_ftc_step`` closes over its reference)."""

    fn: Any
    args: tuple
    out_shape: tuple
    u_row: int
    log_keys: tuple


class Controller:
    """Base class of sampled controllers (and of observers run as the controller runs them).

    Attributes
    ----------
    dt : float
        The controller period [s]; the simulator checks it equals its ``dt_ctrl``.
    log_signals : tuple[Signal, ...] or None
        Declaration of every key of the logs :meth:`step` returns (None: not declared).
    """

    dt: float
    log_signals: tuple[Signal, ...] | None = None

    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        """Initialise the internal state from the first measurement."""
        raise NotImplementedError

    def step(self, t: float, y: Mapping[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """One controller period: return the input to hold and the signals to log."""
        raise NotImplementedError

    def params(self) -> Mapping[str, object]:
        """The gains and settings used, JSON-serialisable, recorded in the result."""
        return {}


class RowState:
    """A controller state record over one float array ``data`` whose leading-axis entries or
    slices are named fields (a subclass lists them in ``FIELDS``: ``(name, index or slice)``
    pairs, each readable as an attribute giving a view of ``data``).

    It is what compiled ticks advance in place: the controller keeps one ``data`` array and
    hands it to its kernels; :attr:`Controller.state` wraps it. ``copy.deepcopy`` and
    :meth:`copy` give an independent record (a checkpoint); two records are equal when their
    types and arrays are (the same values, NaN equal to NaN)."""

    __slots__ = ("data",)
    FIELDS: tuple[tuple[str, Any], ...] = ()

    def __init_subclass__(cls, **kw) -> None:
        super().__init_subclass__(**kw)
        for name, index in cls.FIELDS:
            setattr(cls, name, property(lambda self, i=index: self.data[i],
                                        doc=f"field {name!r} of the state (a view of data)"))

    def __init__(self, data: np.ndarray) -> None:
        self.data = data

    def copy(self) -> "RowState":
        return type(self)(np.array(self.data, dtype=float))

    def __deepcopy__(self, memo) -> "RowState":
        return self.copy()

    def __getstate__(self):
        return np.array(self.data, dtype=float)

    def __setstate__(self, data) -> None:
        self.data = data

    def as_dict(self) -> dict[str, np.ndarray]:
        """The fields as named copies."""
        return {name: np.array(self.data[i]) for name, i in self.FIELDS}

    # mapping-style access to the views (``state["x2_hat"]``), as for a dict of views
    def __getitem__(self, name: str) -> np.ndarray:
        for k, i in self.FIELDS:
            if k == name:
                return self.data[i]
        raise KeyError(f"{type(self).__name__} has no field {name!r}; fields are "
                       f"{[k for k, _ in self.FIELDS]}")

    def keys(self) -> list[str]:
        return [k for k, _ in self.FIELDS]

    def items(self) -> list[tuple[str, np.ndarray]]:
        """``(name, view)`` pairs."""
        return [(k, self.data[i]) for k, i in self.FIELDS]

    def __eq__(self, other) -> bool:
        return (type(other) is type(self) and self.data.shape == other.data.shape
                and bool(np.array_equal(self.data, other.data, equal_nan=True)))

    __hash__ = None

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v.tolist()}" for k, v in self.as_dict().items())
        return f"{type(self).__name__}({fields})"


def assign_state(owner, live: np.ndarray, value, cls: type) -> None:
    """Copy the record ``value`` into the live array ``live`` of controller ``owner`` (in
    place: the views and kernel arguments bound to it stay valid), after checking its type
    and shape; raise :class:`~hydrobs.errors.ParameterError` naming the fix otherwise."""
    from ..errors import ParameterError

    if type(value) is not cls or np.shape(value.data) != live.shape:
        raise ParameterError(f"state must be a {cls.__name__} of data shape {live.shape} (this "
                             f"{type(owner).__name__}'s), got {value!r}; take it from "
                             "controller.state (copy.deepcopy it to keep a checkpoint)")
    live[...] = value.data
