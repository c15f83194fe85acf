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
           "prune_versions", "arg_type", "law", "why_not_cached", "names_a_dispatcher"]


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
    if isinstance(a, tuple) and any(isinstance(e, (tuple, np.ndarray)) for e in a):
        from numba.core import types as nb_types
        return nb_types.BaseTuple.from_types([arg_type(k, e) for e in a], type(a))
    return k.typeof_pyval(a)


def names_a_dispatcher(t) -> bool:
    """Whether numba type ``t`` holds a dispatcher's type (alone or in a tuple): such a type
    names one object of one process, so no disk cache can key on it."""
    from numba.core import types as nb_types
    if isinstance(t, nb_types.Dispatcher):
        return True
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


#: the functions marked by :func:`law`, by id (held, so that an id is never reused)
_LAWS: dict = {}


def law(fn: Callable) -> Callable:
    """The plain function of ``fn`` (a kernel's ``py_func``, or ``fn`` itself), marked as a law
    (:func:`jitable`) once per process, so that another kernel may call it, and compile it
    into its own code: how a kernel built around given parts (a closure over them, such as
    the compiled tick loop) calls them."""
    f = getattr(fn, "py_func", fn)
    if _LAWS.get(id(f)) is not f and _numba() is not None:
        jitable(f)
        _LAWS[id(f)] = f
    return f


def why_not_cached(cells) -> str | None:
    """None if a kernel that closes over ``cells`` (plain functions and constants) may be
    cached on disk, else why not.

    numba keys the disk cache of a closure on its pickled cells. That key is sound only when
    (a) the pickle is the same in every process: a dispatcher pickles with an identifier of
    its process, so a cell or a global of a function pickled by value that holds one would
    add a cache entry in every process and never load one; and (b) it changes whenever the
    code does: a function pickled by reference (its module and name) is keyed by its name
    only, and the cache folder is keyed by hydrobs's own sources (:func:`cache_dir`), so a
    function of any other module (numba's own aside, whose version the cache checks) could
    be served stale code after an edit."""
    nb = _numba()
    if nb is None:
        return "numba is not in use"
    import inspect

    from numba.core.dispatcher import Dispatcher
    from numba.core.serialize import NumbaPickler

    class _Refuse(Exception):
        pass

    class Probe(NumbaPickler):
        def reducer_override(self, obj):
            if isinstance(obj, Dispatcher):
                raise _Refuse(f"it holds the compiled function {obj.py_func.__qualname__!r} "
                              "(a dispatcher pickles differently in every process)")
            if inspect.isfunction(obj):
                mod = obj.__module__ or ""
                # numba's own functions (its pickler's among them) change with its version,
                # which numba's cache index checks
                if mod.split(".")[0] not in ("hydrobs", "numba"):
                    raise _Refuse(f"{obj.__qualname__!r} of module {mod!r} is not hydrobs's "
                                  "own code (the cache would not see an edit of it)")
            return super().reducer_override(obj)

    import io
    try:
        Probe(io.BytesIO(), protocol=4).dump(tuple(cells))
    except _Refuse as exc:
        return str(exc)
    except Exception as exc:      # not picklable at all: numba could not key a cache either
        return f"its parts cannot be pickled ({type(exc).__name__}: {exc})"[:300]
    return None


def entry_point(k, *example_args) -> Callable:
    """A direct caller of kernel ``k`` compiled for the types of ``example_args``.

    numba's dispatcher resolves the argument types on every call (about 0.3 us per call for a
    few floats, 3-5 us for named-tuple records); a hot loop that always passes the same types
    calls the compiled entry point instead, which only unboxes (0.25-0.5 us). The caller
    promises to pass arguments of the example's types (a wrong type raises or is converted by
    numba's unboxing, as the dispatcher would after type resolution). The kernel is compiled
    (or loaded from the cache) for these types, not called: the example arguments are left
    as they are. Without numba this is ``k.py_func``."""
    if isinstance(k, _PyKernel) or not hasattr(k, "overloads"):
        return getattr(k, "py_func", k)
    return _compiled_for(k, example_args).entry_point
