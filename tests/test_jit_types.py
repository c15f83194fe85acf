"""hydrobs._jit.arg_type: numba's argument types with structured arrays memoized must be the
types numba's dispatcher gives the same arguments, for every flag the type depends on."""

from typing import NamedTuple

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from hydrobs import _jit  # noqa: E402


@_jit.kernel(cache=False)
def _first(a):
    return a


class Pair(NamedTuple):
    a: object
    b: object


def _variants():
    packed = np.dtype([("x", "f8"), ("k", "i4"), ("y", "f8", (2,))])
    aligned = np.dtype([("x", "f8"), ("k", "i4"), ("y", "f8", (2,))], align=True)
    nested = np.dtype([("p", packed), ("z", "f8", (3,))])
    base = np.zeros(6, dtype=packed)
    ro = np.zeros(3, dtype=packed)
    ro.setflags(write=False)
    grid = np.zeros((3, 4), dtype=aligned)
    return {
        "C 1-d": base,
        "read-only": ro,
        "aligned dtype": np.zeros(6, dtype=aligned),
        "strided": base[::2],
        "one element": base[:1],
        "F 2-d": np.asfortranarray(grid),
        "C 2-d": grid,
        "non-contiguous 2-d": grid[:, ::2],
        "nested record": np.zeros(2, dtype=nested),
        "0-d": np.zeros((), dtype=packed),
        "float array": np.zeros(3),
        "float": 1.5,
        "int": 3,
        "tuple": (base, 2.0, (ro, grid)),
        "named tuple": Pair(base, (1.0, grid)),
        "tuple of floats": (1.0, 2.0),
    }


@pytest.mark.parametrize("order", ["forward", "backward"])
def test_arg_type_equals_the_dispatchers_type(order):
    """Whatever was memoized before, every variant gets exactly numba's own type."""
    _jit._RECORD_ARRAY_TYPES.clear()
    items = list(_variants().items())
    if order == "backward":
        items.reverse()
    for name, a in items:
        assert _jit.arg_type(_first, a) == _first.typeof_pyval(a), name
    # and again, now every record type comes from the memo
    for name, a in items:
        assert _jit.arg_type(_first, a) == _first.typeof_pyval(a), name


def test_arg_type_memoizes_by_dtype_and_flags():
    _jit._RECORD_ARRAY_TYPES.clear()
    dt = np.dtype([("x", "f8"), ("y", "f8")])
    a, b = np.zeros(4, dtype=dt), np.ones(7, dtype=dt)
    _jit.arg_type(_first, a)
    _jit.arg_type(_first, b)                    # same dtype, flags and ndim: the same entry
    assert len(_jit._RECORD_ARRAY_TYPES) == 1
    c = np.zeros(4, dtype=dt)
    c.setflags(write=False)
    assert _jit.arg_type(_first, c) != _jit.arg_type(_first, a)
    assert len(_jit._RECORD_ARRAY_TYPES) == 2


def test_entry_point_of_a_record_kernel_runs_like_the_dispatcher():
    dt = np.dtype([("x", "f8"), ("y", "f8", (2,))])

    @_jit.kernel(cache=False)
    def total(r, s):
        return r[0].x + r[0].y[1] * s[1]

    r = np.zeros(1, dtype=dt)
    r[0]["x"], r[0]["y"] = 2.0, (0.0, 3.0)
    f = _jit.entry_point(total, r, (1.0, 4.0))
    assert f is not total                       # the compiled entry point, not the dispatcher
    assert f(r, (1.0, 4.0)) == total(r, (1.0, 4.0)) == 14.0
    assert len(total.overloads) == 1            # one compilation: the types were the same


@_jit.kernel(cache=False)
def _scaled(x, a, r):
    return a * x + r[0].x


@_jit.kernel(cache=False)
def _apply(f, n, fa):
    s = 0.0
    for i in range(n):
        s += f(1.0 * i, *fa)
    return s


def test_fn_arg_types_a_kernel_by_its_signature_and_values_unwraps_it():
    dt = np.dtype([("x", "f8")])
    r = np.ones(1, dtype=dt)
    f = _jit.fn_arg(_scaled, 0.0, 2.0, r)
    assert isinstance(f, _jit.Fn) and f.fn is _scaled
    sig = f.type.signature
    assert sig.return_type == numba.types.float64
    assert sig.args == (numba.types.float64, numba.types.float64, _scaled.typeof_pyval(r))
    assert _jit.arg_type(_apply, f) == f.type
    args = (f, 4, (2.0, r))
    nested = Pair(f, (1.0, f))
    assert _jit.values(args) == (_scaled, 4, (2.0, r))
    v = _jit.values(nested)
    assert type(v) is Pair and v.a is _scaled and v.b[1] is _scaled
    ep = _jit.entry_point(_apply, *args)
    # 2 (0 + 1 + 2 + 3) + 4 r.x, the function called through its signature's address
    assert ep(*_jit.values(args)) == 16.0
    assert len(_apply.overloads) == 1
    (key,) = _apply.overloads
    assert isinstance(key[0], numba.types.FunctionType)
