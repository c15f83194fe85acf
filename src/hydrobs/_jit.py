"""numba at the edge: one source for every compiled law.

A *law* is a plain Python function of floats and named records (``typing.NamedTuple``) marked
with :func:`jitable`. Called from Python it is that function, unchanged (the readable
reference the tests read); called from a compiled *kernel* numba compiles the same source.
A *kernel* (:func:`kernel`) is a function that numba compiles on its first call; its
uncompiled form is ``kernel.py_func``, which calls the laws as Python functions, so the
compiled path and the reference run the same code.

numba is optional (the ``[fast]`` extra): without it, or with ``HYDROBS_JIT=0`` in the
environment, :func:`jitable` returns the function itself and :func:`kernel` a thin wrapper
whose call *is* ``py_func`` (the same numbers, slower). Without numba (and without
``HYDROBS_JIT=0``, which says so on purpose) the first law defined warns once per process, in
one line, that compiled speed needs ``pip install 'hydrobs[fast]'``. ``import hydrobs``
never imports this module.

Compiled kernels are cached on disk under ``HYDROBS_CACHE_DIR`` (default
``~/.cache/hydrobs/numba``) in a folder keyed by a hash of hydrobs's own sources: numba's
cache checks only the kernel's file, not the laws it calls, so without the key an edited law
could be served stale machine code.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path
from typing import Callable

__all__ = ["jitable", "kernel", "entry_point", "numba_available", "jit_enabled", "cache_dir",
           "prune_versions", "arg_type", "Fn", "fn_arg", "values", "names_a_dispatcher"]


@functools.lru_cache(maxsize=None)
def _numba():
    if os.environ.get("HYDROBS_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    try:
        import numba
    except ImportError as exc:
        _warn_no_numba(exc)
        return None
    numba.config.CACHE_DIR = str(cache_dir())
    _prune_cache()
    return numba


def _warn_no_numba(exc: ImportError) -> None:
    """The one-line warning (once per process: :func:`_numba` is cached) that the laws run
    uncompiled because numba cannot be imported."""
    import warnings

    from ._optional import missing_message
    msg = missing_message("numba", "fast", "compiled speed", exc)
    # warn_explicit with a file name that has no source line: the warning prints as one line
    warnings.warn_explicit(f"hydrobs runs its laws uncompiled (same results, slower); {msg}",
                           RuntimeWarning, filename="hydrobs", lineno=0, module="hydrobs._jit")


#: how many source versions keep their compiled kernels on disk
KEEP_VERSIONS = 4


def _prune_cache() -> None:
    """Remove the kernel folders of source versions unused for a day, beyond the newest
    :data:`KEEP_VERSIONS` (every edit of the sources makes a new one)."""
    prune_versions(cache_dir())


def prune_versions(cur: Path, keep: int = KEEP_VERSIONS) -> None:
    """Mark the folder ``cur`` used (its time stamp) and remove the other folders beside it
    that have not been used for a day, beyond the newest ``keep``: the current one is always
    kept, and so is any folder another process may still be using today. (The numba cache
    and the Pinocchio bridge's builds keep one folder per source version.)"""
    import shutil
    try:
        cur.mkdir(parents=True, exist_ok=True)
        os.utime(cur)
        others = sorted((p for p in cur.parent.iterdir() if p.is_dir() and p != cur),
                        key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    import time
    for p in others[keep - 1:]:
        try:
            if time.time() - p.stat().st_mtime > 86400.0:
                shutil.rmtree(p, ignore_errors=True)
        except OSError:
            pass


def numba_available() -> bool:
    """True if numba can be imported (whatever ``HYDROBS_JIT`` says)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def jit_enabled() -> bool:
    """True if laws and kernels are compiled in this process (numba present, not disabled)."""
    return _numba() is not None


@functools.lru_cache(maxsize=None)
def _source_hash() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha1()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The on-disk cache folder of compiled kernels for this version of the sources."""
    base = os.environ.get("HYDROBS_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "hydrobs", "numba")
    return Path(base) / _source_hash()


def jitable(fn: Callable) -> Callable:
    """Mark ``fn`` as a law: a plain Python function that compiled kernels may call.

    Returns ``fn`` itself (registered with numba when numba is there), so a Python call costs
    nothing extra and the tests read the very function the kernels compile."""
    nb = _numba()
    if nb is None:
        return fn
    from numba.extending import register_jitable
    return register_jitable(fn)


class _PyKernel:
    """A kernel without numba: calling it calls ``py_func``."""

    def __init__(self, fn: Callable) -> None:
        self.py_func = fn
        functools.update_wrapper(self, fn)

    def __call__(self, *args, **kwargs):
        return self.py_func(*args, **kwargs)


def kernel(fn: Callable | None = None, *, cache: bool = True):
    """Compile ``fn`` with numba (``nopython``, no fastmath: IEEE semantics, so the compiled
    results equal ``fn.py_func``'s to the bit where the operations are the same) on its first
    call; ``kernel.py_func`` is the uncompiled function. ``cache=False`` for kernels built at
    run time (closures over a user's law), which numba cannot cache."""

    def wrap(f):
        nb = _numba()
        if nb is None:
            return _PyKernel(f)
        return nb.njit(cache=cache)(f)

    return wrap(fn) if fn is not None else wrap


_RECORD_ARRAY_TYPES: dict = {}


def arg_type(k, a):
    """numba's type of the argument ``a``, as the dispatcher ``k`` types it
    (``k.typeof_pyval(a)``), with the types of structured arrays memoized.

    numba rebuilds a record type from its dtype field by field on every call (1-3 ms for the
    plant's records), so binding a kernel to a few records cost tens of milliseconds per
    simulation. The memo is keyed by what that type depends on: the dtype (fields, offsets,
    alignment), the array class, the number of dimensions, the layout and the writeable and
    aligned flags. Tuples are typed element by element through the memo."""
    import numpy as np
    if isinstance(a, np.ndarray) and a.dtype.fields is not None:
        f = a.flags
        key = (type(a), a.dtype, a.dtype.isalignedstruct, a.ndim, f.c_contiguous, f.f_contiguous,
               f.writeable, f.aligned)
        t = _RECORD_ARRAY_TYPES.get(key)
        if t is None:
            t = _RECORD_ARRAY_TYPES[key] = k.typeof_pyval(a)
        return t
    if isinstance(a, Fn):
        return a.type
    if isinstance(a, tuple) and any(isinstance(e, (tuple, np.ndarray, Fn)) for e in a):
        from numba.core import types as nb_types
        return nb_types.BaseTuple.from_types([arg_type(k, e) for e in a], type(a))
    return k.typeof_pyval(a)


def names_a_dispatcher(t) -> bool:
    """Whether numba type ``t`` holds a dispatcher's type (in a tuple or a first-class
    function's signature): such a type names one object of one process, so no disk cache can
    key on it."""
    from numba.core import types as nb_types
    if isinstance(t, nb_types.Dispatcher):
        return True
    if isinstance(t, nb_types.FunctionType):
        sig = t.signature
        return any(names_a_dispatcher(a) for a in sig.args + (sig.return_type,))
    if isinstance(t, nb_types.BaseTuple):
        return any(names_a_dispatcher(e) for e in t.types)
    return False


def _compiled_for(k, example_args):
    """``k`` compiled (or loaded from the cache) for the types of ``example_args``
    (:func:`arg_type`): numba's compile result of that overload."""
    ts = tuple(arg_type(k, a) for a in example_args)
    k.compile(ts)
    for s, cres in k.overloads.items():
        if tuple(s) == ts:
            return cres
    raise TypeError(f"numba compiled {k} for other types than "  # pragma: no cover
                    f"{ts}")


class Fn:
    """A compiled function handed to a kernel as an argument typed by its signature
    (:func:`fn_arg`): ``fn``, the function (a numba dispatcher); ``type``, numba's first-class
    function type of one of its compiled signatures.

    A kernel whose argument is typed by a dispatcher (numba's default for a function
    argument) cannot be cached on disk, since that type names one dispatcher object of one
    process, and compiling it links and re-optimizes the callee's whole code. Typed by the
    signature, the kernel calls the function through its address: it is cached like any
    other kernel, and compiled in a fraction of the time. In the argument tuples given to
    :func:`entry_point` and :func:`arg_type` an ``Fn`` stands for its function; the call
    itself takes the plain values (:func:`values`)."""

    __slots__ = ("fn", "type")

    def __init__(self, fn, type_) -> None:
        self.fn = fn
        self.type = type_

    def __repr__(self) -> str:
        return f"Fn({getattr(self.fn, '__name__', self.fn)!r}, {self.type})"


def fn_arg(k, *example_args):
    """Kernel ``k`` as an argument of another kernel, typed by its signature for the types of
    ``example_args`` (those of the call inside the other kernel; an ``Fn`` among them stands
    for its type): an :class:`Fn`, ``k`` compiled (or loaded from the cache) for them.
    Without numba: ``k.py_func``."""
    if isinstance(k, _PyKernel) or not hasattr(k, "overloads"):
        return getattr(k, "py_func", k)
    from numba.core import types as nb_types
    return Fn(k, nb_types.FunctionType(_compiled_for(k, example_args).signature))


def values(a):
    """``a`` with every :class:`Fn` replaced by its function (in tuples, recursively): the
    arguments to call an entry point with."""
    if isinstance(a, Fn):
        return a.fn
    if isinstance(a, tuple) and any(isinstance(e, (tuple, Fn)) for e in a):
        vs = [values(e) for e in a]
        return type(a)(*vs) if hasattr(a, "_fields") else tuple(vs)
    return a


def entry_point(k, *example_args) -> Callable:
    """A direct caller of kernel ``k`` compiled for the types of ``example_args``.

    numba's dispatcher resolves the argument types on every call (about 0.3 us per call for a
    few floats, 3-5 us for named-tuple records); a hot loop that always passes the same types
    calls the compiled entry point instead, which only unboxes (0.25-0.5 us). The caller
    promises to pass arguments of the example's types (a wrong type raises or is converted by
    numba's unboxing, as the dispatcher would after type resolution). The kernel is compiled
    (or loaded from the cache) for these types, not called: the example arguments are left
    as they are. An :class:`Fn` among them is typed by its signature (the call then takes
    its function: :func:`values`). Without numba this is ``k.py_func``."""
    if isinstance(k, _PyKernel) or not hasattr(k, "overloads"):
        return getattr(k, "py_func", k)
    return _compiled_for(k, example_args).entry_point
