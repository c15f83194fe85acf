"""Logs as the rows of one array (hydrobs.contracts.LogRows): a mapping like the dict it
replaces, recorded at once by the simulator, with the same result as the dict and the same
diagnosis of a changed key or shape."""

from __future__ import annotations

import numpy as np
import pytest

from hydrobs.contracts import LogRows
from hydrobs.errors import SimulationError
from hydrobs.sim import Controller, simulate

from toy_loop import Osc

KEYS = ("e", "e_int", "flag")


class _Toy(Controller):
    """A PI on a toy plant whose logs are three rows of one array (``rows=True``) or a dict."""

    def __init__(self, rows: bool, change_at: int | None = None, how: str = "keys") -> None:
        self.dt = 1e-2
        self.rows = rows
        self.change_at, self.how = change_at, how

    def reset(self, t0, y0):
        self.i = 0
        self.acc = np.zeros(1)

    def step(self, t, y):
        e = 1.0 - np.asarray(y["q"], dtype=float)
        self.acc = self.acc + e * self.dt
        out = np.empty((3, 1))
        out[0], out[1], out[2] = e, self.acc, float(t > 0.2)
        self.i += 1
        keys = KEYS
        if self.change_at is not None and self.i > self.change_at:
            if self.how == "keys":
                keys = ("e", "e_int", "other")
            else:
                out = np.empty((3, 2))
        u = 2.0 * e + 5.0 * self.acc
        if self.rows:
            return u, LogRows(keys, out)
        return u, dict(zip(keys, out))


def test_a_mapping_of_row_views():
    rows = np.arange(6.0).reshape(3, 2)
    logs = LogRows(KEYS, rows)
    assert list(logs) == list(KEYS) and len(logs) == 3
    assert logs["e_int"].tolist() == [2.0, 3.0]
    assert np.shares_memory(logs["flag"], rows)
    assert dict(logs).keys() == dict(zip(KEYS, rows)).keys()
    with pytest.raises(KeyError):
        logs["nope"]


def test_recorded_as_the_dict_would_be():
    x0 = np.zeros(2)
    a = simulate(Osc(), _Toy(rows=True), t_end=0.5, x0=x0, dt_plant=1e-3, dt_ctrl=1e-2)
    b = simulate(Osc(), _Toy(rows=False), t_end=0.5, x0=x0, dt_plant=1e-3, dt_ctrl=1e-2)
    assert list(a.logs) == list(b.logs) == list(KEYS)
    for k in KEYS:
        assert a.logs[k].shape == b.logs[k].shape == (50, 1)
        assert a.logs[k].tobytes() == b.logs[k].tobytes(), k
    assert a.x.tobytes() == b.x.tobytes()


@pytest.mark.parametrize("how, match", [("keys", "keys"), ("shape", "shape")])
def test_a_change_is_diagnosed_as_for_a_dict(how, match):
    with pytest.raises(SimulationError, match=match) as info:
        simulate(Osc(), _Toy(rows=True, change_at=10, how=how), t_end=0.5, x0=np.zeros(2),
                 dt_plant=1e-3, dt_ctrl=1e-2)
    part = info.value.partial_result
    assert part is not None and len(part.t) == 10 and "controller logs" in str(info.value)


# ----------------------------------------------------- logs of several shapes in one array
MIXED_KEYS = ("vec", "head", "s0", "s1")
MIXED_INDEX = ((0, slice(None)), (1, slice(0, 2)), (2, 0), (2, 2))


class _Mixed(Controller):
    """Logs of shapes (3,), (2,) and two scalars read from one (4, 3) array (row 3 read by no
    key), as LogRows with an index (``rows=True``) or as the dict it stands for."""

    def __init__(self, rows: bool) -> None:
        self.dt = 1e-2
        self.rows = rows

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        q = float(np.asarray(y["q"], dtype=float)[0])
        out = np.empty((4, 3))
        out[:] = np.arange(12.0).reshape(4, 3) * q + t
        u = np.array([-q])
        if self.rows:
            return u, LogRows(MIXED_KEYS, out, MIXED_INDEX)
        return u, {"vec": out[0], "head": out[1, :2], "s0": float(out[2, 0]),
                   "s1": float(out[2, 2])}


def test_an_index_reads_parts_of_rows_and_scalars():
    rows = np.arange(12.0).reshape(4, 3)
    logs = LogRows(MIXED_KEYS, rows, MIXED_INDEX)
    assert list(logs) == list(MIXED_KEYS) and len(logs) == 4
    assert logs["vec"].tolist() == [0.0, 1.0, 2.0]
    assert logs["head"].tolist() == [3.0, 4.0]
    assert logs["s0"] == 6.0 and logs["s1"] == 8.0
    assert np.shares_memory(logs["head"], rows)


def test_an_indexed_log_is_recorded_as_the_dict_would_be():
    x0 = np.array([0.3, 0.0])
    a = simulate(Osc(), _Mixed(rows=True), t_end=0.5, x0=x0, dt_plant=1e-3, dt_ctrl=1e-2)
    b = simulate(Osc(), _Mixed(rows=False), t_end=0.5, x0=x0, dt_plant=1e-3, dt_ctrl=1e-2)
    assert list(a.logs) == list(b.logs) == list(MIXED_KEYS)
    for k in MIXED_KEYS:
        assert a.logs[k].shape == b.logs[k].shape, k
        assert np.array_equal(a.logs[k], b.logs[k]), k
    assert a.logs["vec"].shape == (50, 3) and a.logs["s1"].shape == (50,)
    assert a.x.tobytes() == b.x.tobytes()
