"""hydrobs._jit: arg_type, numba's argument types with structured arrays memoized, must be the
types numba's dispatcher gives the same arguments, for every flag the type depends on; law and
why_not_cached, how kernels closing over given functions are built and when they may be
cached on disk."""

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


def _plain(x):
    return 3.0 * x


def _caller(f):
    def call(x):
        return f(x) + 1.0
    return call


def test_law_is_the_plain_function_and_compiles_into_callers():
    """law(kernel) is the kernel's py_func, law(plain) the function itself, which a kernel
    closing over it then compiles into its own code."""
    k = _jit.kernel(_plain, cache=False)
    assert _jit.law(k) is _plain and _jit.law(_plain) is _plain
    assert _jit.kernel(_caller(_jit.law(_plain)), cache=False)(2.0) == 7.0


def test_why_not_cached_admits_only_hydrobs_code_that_pickles_the_same_everywhere():
    from hydrobs.actuators.laws import saturate_into
    from hydrobs.control.backstepping_ftc import make_ftc_step
    from hydrobs.scenarios import ch3
    ref = _jit.law(ch3.sinusoid_rows)
    assert _jit.why_not_cached((saturate_into, 1.0, (2, "a"))) is None
    # a hydrobs closure over hydrobs functions: pickled by value, the same in every process
    assert _jit.why_not_cached((make_ftc_step(ref),)) is None
    # a function of another module: the cache key (its name) would not see an edit of it
    why = _jit.why_not_cached((make_ftc_step(_plain),))
    assert why == (f"'_plain' of module {__name__!r} is not hydrobs's own code (the cache "
                   "would not see an edit of it)")
    # a dispatcher pickles with an identifier of its process
    why = _jit.why_not_cached((make_ftc_step(ch3.sinusoid_rows),))
    assert why == ("it holds the compiled function 'sinusoid_rows' (a dispatcher pickles "
                   "differently in every process)")


def test_names_a_dispatcher_looks_into_tuples():
    t = _first.typeof_pyval
    assert _jit.names_a_dispatcher(t(_first))
    assert _jit.names_a_dispatcher(t((1.0, (2, _first))))
    assert not _jit.names_a_dispatcher(t((1.0, (2, np.zeros(3)))))
