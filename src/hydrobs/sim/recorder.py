"""The samples of one run, recorded at the controller ticks into arrays allocated once:
:class:`Recorder`.

One row per tick ``i``: the state ``x`` at the tick, the held input ``u`` (after saturation),
the commanded input ``u_cmd``, the measurements ``y`` and the controller's ``logs`` (dicts of
named arrays, allocated from the first sample: shapes and dtypes, bool kept as bool, other
numbers as float), and the plant's true signals: ``plant.truth(t, x, u)`` (a dict like ``y``)
or, when the plant has the flat form, ``plant.truth_flat(t, x, u)`` (one row of one
``(n, width)`` array, split into the named arrays of ``plant.truth_layout`` at the end). The
times are not recorded: they are the clock's, ``t_i = i r / f_plant``. With ``n_plant`` the
state after every plant step is kept too (``XP``, written by the fixed-step integrator).

Failures: a sample that is not a dict of numbers, whose keys differ from the first sample's,
or whose entry changed shape, and an exception raised by ``truth`` / ``truth_flat``, leave
:meth:`Recorder.record` as the integrators' ``_Failed`` naming the group and key (e.g.
``"controller logs['e']"``) with a :class:`~hydrobs.errors.ShapeError` (or the exception
raised) as its cause; nothing of that tick is counted as recorded (the simulator keeps the
rows before it).
"""

from __future__ import annotations

from itertools import chain
from typing import Any, Callable, Mapping

import numpy as np

from ..contracts.controller import LogRows
from ..errors import ShapeError
from .integrators import _Failed

__all__ = ["Recorder", "flat_layout"]

_chain = chain.from_iterable


def flat_layout(layout) -> tuple[list, int]:
    """``([(key, shape, offset, size)], width)`` of a ``truth_layout`` (``(key, shape)``
    pairs)."""
    out, off = [], 0
    try:
        for key, shape in layout:
            shape = (int(shape),) if np.ndim(shape) == 0 else tuple(int(n) for n in shape)
            if any(n < 0 for n in shape):
                raise ValueError
            size = int(np.prod(shape)) if shape else 1
            out.append((str(key), shape, off, size))
            off += size
    except (TypeError, ValueError):
        raise ShapeError(f"plant.truth_layout must be a tuple of (key, shape) pairs, got "
                         f"{layout!r}") from None
    return out, off


def _alloc(group: str, sample: Mapping[str, Any], n: int) -> dict[str, np.ndarray]:
    if not isinstance(sample, Mapping):
        raise ShapeError(f"{group} must be a dict of named arrays, got {type(sample).__name__}")
    out = {}
    for k, v in sample.items():
        a = np.asarray(v)
        if a.dtype.kind not in "biuf":
            raise ShapeError(f"{group}[{k!r}] has dtype {a.dtype}; record only numbers or bools")
        out[str(k)] = np.zeros((n,) + a.shape, dtype=bool if a.dtype.kind == "b" else float)
    return out


def _keys_error(group: str, sample, store, t: float) -> ShapeError:
    return ShapeError(f"{group} at t = {t:g} s has keys {sorted(sample)}, but the first sample "
                      f"had {sorted(store)}; return the same keys at every call")


#: the part of the run each recorded group comes from
_SOURCE = {"plant.measure()": "plant.measure", "controller logs": "controller logs",
           "plant.truth()": "plant.truth"}


def _group_failure(group: str, sample, store: dict, t: float, exc: BaseException) -> _Failed:
    """Why writing ``sample`` (one tick of ``group``) into ``store`` failed with ``exc``: a
    ``_Failed`` naming the group and the key, its cause a :class:`ShapeError` saying what
    changed (chained to ``exc``)."""
    src = _SOURCE.get(group, group)
    if not isinstance(sample, Mapping):
        err = ShapeError(f"{group} at t = {t:g} s is a {type(sample).__name__}, not a dict of "
                         f"named arrays like the first sample ({sorted(store)}); return the same "
                         "keys at every call")
        key = None
    elif set(map(str, sample)) != set(store):
        err = _keys_error(group, sample, store, t)
        key = sorted(set(store).symmetric_difference(map(str, sample)))[0]
    else:
        err, key = None, None
        for k, a in store.items():
            try:
                v = np.asarray(sample[k])
            except Exception:                      # noqa: BLE001 - reported below
                v = None
            if v is None or v.dtype.kind not in "biuf":
                kind = "not a number array" if v is None else f"of dtype {v.dtype}"
                err = ShapeError(f"{group}[{k!r}] at t = {t:g} s is {kind}; record only numbers "
                                 "or bools")
                key = k
                break
            if v.shape != a.shape[1:]:
                err = ShapeError(f"{group}[{k!r}] at t = {t:g} s has shape {v.shape}, but the "
                                 f"first sample had shape {a.shape[1:]}; return the same shape "
                                 "at every call")
                key = k
                break
        if err is None:
            err = ShapeError(f"{group} at t = {t:g} s could not be recorded: "
                             f"{type(exc).__name__}: {exc}")
    if not (isinstance(exc, KeyError) and exc.args == (None,)):     # not record()'s marker
        err.__cause__ = exc
    return _Failed(src if key is None else f"{src}[{key!r}]", t, err)


class Recorder:
    """Arrays for ``n_ticks`` samples of a plant with ``nx`` states and ``nu`` inputs.

    Parameters
    ----------
    n_ticks, nx, nu : int
        Rows and widths.
    truth : callable or None
        ``plant.truth(t, x, u)`` (dict of named arrays), called with the state array and the
        read-only input array; ignored when ``truth_flat`` is given.
    truth_flat : callable or None
        ``plant.truth_flat(t, x, u)`` (``x``, ``u`` tuples of floats) -> ``width`` floats in
        the order of ``truth_layout``.
    truth_layout : sequence of (key, shape)
        The flat truth's layout.
    n_plant : int or None
        Plant steps in the run: keep ``XP`` of shape ``(n_plant + 1, nx)`` (row ``k`` the
        state after step ``k``).

    The simulator writes the state at tick ``i`` into row ``i`` of ``X`` itself and hands that
    row to the plant's ``measure`` and ``truth`` (nothing writes it afterwards).
    ``record(i, t, x, xa, u, u_row, uc_row, y, logs)`` records the rest of tick ``i``: ``x``
    the state tuple, ``xa`` its row of ``X``, ``u`` the held input as an array (what ``truth``
    gets), ``u_row`` the same as a tuple of floats (what ``truth_flat`` gets), ``uc_row`` the
    command as a list of floats (both fresh objects the caller does not change), ``y`` and
    ``logs`` the dicts; it calls the truth once. The first call allocates the dict groups. The
    rows of ``u``, ``u_cmd`` and the flat truth are kept as the Python sequences they arrive in
    (the truth as a tuple) and written into the arrays in blocks of :attr:`block` rows (one
    conversion per block instead of one array write per row); the dict groups, whose arrays
    the caller may reuse, are copied at once. :meth:`arrays` writes the pending rows before it
    reads.
    """

    block = 512

    def __init__(self, n_ticks: int, nx: int, nu: int, *, truth: Callable | None = None,
                 truth_flat: Callable | None = None, truth_layout=(),
                 n_plant: int | None = None) -> None:
        self.n_ticks = n_ticks
        self.X = np.empty((n_ticks, nx))
        self.U = np.empty((n_ticks, nu))
        self.UC = np.empty((n_ticks, nu))
        self.XP = np.empty((n_plant + 1, nx)) if n_plant is not None else None
        self._truth, self._truth_flat = truth, truth_flat
        self.TR = None
        self.width = 0
        if truth_flat is not None:
            self.layout, self.width = flat_layout(truth_layout or ())
            self.TR = np.empty((n_ticks, self.width))
        self.y: dict[str, np.ndarray] = {}
        self.logs: dict[str, np.ndarray] = {}
        # logs that arrive as LogRows: one array (row, tick, ...) whose rows (or the parts
        # LogRows.index names) are self.logs
        self.LOG: np.ndarray | None = None
        self._log_keys: tuple | None = None
        self._log_index: tuple | None = None
        self.truth: dict[str, np.ndarray] = {}
        # pending rows (i, u, u_cmd, flat truth), written into the arrays by flush()
        self._rows: list[tuple] = []
        self.record = self._record_first

    def flush(self, n: int | None = None) -> None:
        """Write the pending rows (those below ``n`` when given) into the arrays. Each pending
        row carries its tick index, so a flush cut short by Ctrl-C can simply be repeated."""
        rows = self._rows
        if not rows:
            return
        i0 = rows[0][0]
        m = len(rows) if n is None else max(0, min(len(rows), n - i0))
        if m:
            _, us, ucs, trs = zip(*rows[:m])
            for a, vals in ((self.U, us), (self.UC, ucs), (self.TR, trs)):
                if a is not None and a.shape[1]:
                    a[i0:i0 + m] = np.fromiter(_chain(vals), dtype=float,
                                               count=m * a.shape[1]).reshape(m, a.shape[1])
        del rows[:]

    def _record_first(self, i, t, x, xa, u, u_row, uc_row, y, logs) -> None:
        for group, attr, sample in (("plant.measure()", "y", y), ("controller logs", "logs",
                                                                    logs)):
            try:
                setattr(self, attr, _alloc(group, sample, self.n_ticks))
            except Exception as exc:
                raise _Failed(_SOURCE[group], t, exc) from exc
        if type(logs) is LogRows and logs.rows.dtype.kind in "iuf":
            # the rows of one array per tick: stored at once (the keys' arrays are its rows,
            # or the parts of them logs.index names)
            rows = logs.rows
            n_rows = len(logs) if logs.index is None else rows.shape[0]
            self.LOG = np.zeros((n_rows, self.n_ticks) + rows.shape[1:])
            if logs.index is None:
                self.logs = {k: self.LOG[j] for j, k in enumerate(logs.keys_)}
            else:
                self.logs = {k: self.LOG[(r, slice(None), c)]
                             for k, (r, c) in zip(logs.keys_, logs.index)}
            self._log_keys, self._log_index = logs.keys_, logs.index
        tr = None
        if self.TR is None:
            try:
                tr = self._truth(t, xa, u) if self._truth is not None else {}
            except Exception as exc:
                raise _Failed("plant.truth", t, exc) from exc
            try:
                self.truth = _alloc("plant.truth()", tr, self.n_ticks)
            except Exception as exc:
                raise _Failed("plant.truth", t, exc) from exc
        self.record = self._make_record()
        self.record(i, t, x, xa, u, u_row, uc_row, y, logs, tr)

    def _make_record(self) -> Callable:
        TR = self.TR
        rows = self._rows
        add = rows.append
        block, flush = self.block, self.flush
        ys, lgs, trd = self.y, self.logs, self.truth
        y_items, l_items, t_items = list(ys.items()), list(lgs.items()), list(trd.items())
        ny, nl, nt = len(y_items), len(l_items), len(t_items)
        truth, truth_flat = self._truth, self._truth_flat
        width = self.width
        LOG, log_keys, log_index = self.LOG, self._log_keys, self._log_index

        def record(i, t, x, xa, u, u_row, uc_row, y, logs, tr=None):
            # a shape or key that changed is diagnosed on failure only (_group_failure)
            try:
                if len(y) != ny:
                    raise KeyError(None)
                for k, a in y_items:
                    a[i] = y[k]
            except Exception as exc:
                raise _group_failure("plant.measure()", y, ys, t, exc) from exc
            try:
                if LOG is not None and type(logs) is LogRows and logs.keys_ is log_keys \
                        and logs.index is log_index:
                    LOG[:, i] = logs.rows
                else:
                    if len(logs) != nl:
                        raise KeyError(None)
                    for k, a in l_items:
                        a[i] = logs[k]
            except Exception as exc:
                raise _group_failure("controller logs", logs, lgs, t, exc) from exc
            if TR is not None:
                try:
                    tr = truth_flat(t, x, u_row)
                    n_tr = len(tr)
                except Exception as exc:
                    raise _Failed("plant.truth_flat", t, exc) from exc
                if n_tr != width:
                    raise _Failed("plant.truth_flat", t, ShapeError(
                        f"plant.truth_flat returned {n_tr} values at t = {t:g} s; "
                        f"plant.truth_layout has {width}"))
                if type(tr) is not tuple:
                    tr = tuple(tr)
            elif truth is not None:
                if tr is None:
                    try:
                        tr = truth(t, xa, u)
                    except Exception as exc:
                        raise _Failed("plant.truth", t, exc) from exc
                try:
                    if len(tr) != nt:
                        raise KeyError(None)
                    for k, a in t_items:
                        a[i] = tr[k]
                except Exception as exc:
                    raise _group_failure("plant.truth()", tr, trd, t, exc) from exc
            add((i, u_row, uc_row, tr))
            if len(rows) >= block:
                flush()

        return record

    def arrays(self, n: int, n_plant: int | None = None) -> dict[str, Any]:
        """The first ``n`` rows (the arrays themselves when all rows are filled, else copies):
        ``x``, ``u``, ``u_cmd``, ``y``, ``logs``, ``truth`` and, if kept, ``x_plant`` (the
        first ``n_plant + 1`` rows of ``XP``)."""
        self.flush(n)

        def cut(a):
            return a if n == a.shape[0] else a[:n].copy()

        if self.TR is not None:
            truth = {k: self.TR[:n, off:off + size].reshape((n,) + shape).copy()
                     for k, shape, off, size in self.layout}
        else:
            truth = {k: cut(v) for k, v in self.truth.items()}
        out = {"x": cut(self.X), "u": cut(self.U), "u_cmd": cut(self.UC),
               "y": {k: cut(v) for k, v in self.y.items()},
               "logs": {k: cut(v) for k, v in self.logs.items()}, "truth": truth,
               "x_plant": None}
        if self.XP is not None and n_plant is not None:
            out["x_plant"] = self.XP[:n_plant + 1].copy()
        return out
