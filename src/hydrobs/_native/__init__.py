"""Pinocchio called from compiled kernels: the rigid-body bridge.

numba cannot call Pinocchio's Python bindings, so a compiled kernel that needs ``aba`` or
``computeRNEADerivatives`` used to return to Python for them (2-5 us a call through the
bindings, against about 1 us for the algorithm itself on a 2-DOF leg). This module builds, once
per machine, a small C++ library (``rigid_body.cpp``, beside this file) against the installed
Pinocchio and exposes two functions that kernels call like laws:

``rb_aba(h, q, v, tau, ddq)``
    ``ddq = aba(q, v, tau)`` on the model of handle ``h`` (arrays of nv floats; ``ddq`` is
    written).
``rb_rnea_derivatives(h, q, v, a, tau, dtau_dq, dtau_dv, M)``
    ``computeRNEADerivatives(q, v, a)``: ``tau`` (nv,), ``dtau_dq``, ``dtau_dv`` and the
    symmetric ``M`` (nv, nv), written.

Called from Python they go through ctypes to the same library (the readable path of a kernel's
``py_func``); called from a compiled kernel numba emits a direct call. A :class:`RigidBody`
holds one handle: a copy of a ``pin.Model`` rebuilt joint by joint from its own numbers, checked
against ``pin.aba`` and ``pin.computeRNEADerivatives`` bit for bit at random states before it
is handed out; a model the bridge cannot copy exactly (other joint kinds, mimic joints, a
mismatch) gets none, and its callers keep the Python bindings (:func:`rigid_body` returns
``None`` and :func:`why_not` says why).

Build: ``g++`` (or ``$CXX``) with Pinocchio's and Eigen's headers from the installed ``pin`` and
``cmeel-eigen`` wheels (the ``[fast]`` extra), about 15 s (the algorithms are called with the
argument types of the library's explicit instantiations, so they link to
``libpinocchio_default`` instead of being compiled here), into
``$HYDROBS_CACHE_DIR/native/<key>`` (default ``~/.cache/hydrobs/native``), keyed by the
source, the Pinocchio version and the compiler; concurrent first uses wait on a lock and one
builds. ``HYDROBS_NATIVE=0`` (or ``HYDROBS_JIT=0``, or no numba) turns the bridge off; a build
that fails is reported once (:func:`why_not`) and the Python bindings serve.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["available", "why_not", "build", "rigid_body", "RigidBody", "rb_aba",
           "rb_rnea_derivatives", "JOINT_KINDS"]

#: joint kinds the bridge copies, in the order of ``joint_of_kind`` in rigid_body.cpp
JOINT_KINDS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
               "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")
_UNALIGNED = {"JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"}

_SOURCE = Path(__file__).with_name("rigid_body.cpp")
_VOIDP, _DP, _INT = ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.c_int


def _off() -> str | None:
    for var in ("HYDROBS_NATIVE", "HYDROBS_JIT"):
        if os.environ.get(var, "1").strip().lower() in ("0", "false", "no", "off"):
            return f"{var}=0"
    return None


def _prefix() -> Path:
    """The cmeel prefix of the installed Pinocchio (headers in include/, libraries in lib/)."""
    import pinocchio
    p = Path(pinocchio.__file__).resolve()
    for parent in p.parents:
        if (parent / "include" / "pinocchio").is_dir():
            return parent
    raise FileNotFoundError(f"no Pinocchio headers above {p}: install the 'pin' wheel")


def _eigen_include(prefix: Path) -> Path:
    for cand in (prefix / "include" / "eigen3", Path(sys.prefix) / "include" / "eigen3",
                 Path("/usr/include/eigen3")):
        if (cand / "Eigen" / "Core").is_file():
            return cand
    raise FileNotFoundError("no Eigen headers: pip install cmeel-eigen (part of "
                            "'hydrobs[fast]')")


def _compiler() -> str:
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if not cxx:
        raise FileNotFoundError("no C++ compiler (g++ or $CXX)")
    return cxx


def _key(prefix: Path, cxx: str) -> str:
    import pinocchio
    h = hashlib.sha1(_SOURCE.read_bytes())
    h.update(f"{pinocchio.__version__}|{prefix}|{cxx}|{sys.platform}".encode())
    return h.hexdigest()[:16]


def _native_dir() -> Path:
    base = os.environ.get("HYDROBS_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "hydrobs")
    return Path(base) / "native"


def _command(prefix: Path, cxx: str, out: Path) -> list[str]:
    lib = prefix / "lib"
    return [cxx, "-O2", "-DNDEBUG", "-std=c++17", "-shared", "-fPIC", "-w",
            # Pinocchio's own compile definitions (its CMake target's interface)
            "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
            "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
            "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
            f"-I{prefix / 'include'}", f"-I{_eigen_include(prefix)}", str(_SOURCE),
            "-o", str(out), f"-L{lib}", "-lpinocchio_default", f"-Wl,-rpath,{lib}"]


def build(quiet: bool = False) -> Path:
    """The path of the built library, building it first if this machine has none (about
    15 s; one process builds, others wait on a lock). Raises ``OSError``/``RuntimeError``
    with the compiler's message when it cannot be built."""
    import fcntl
    prefix = _prefix()
    cxx = _compiler()
    folder = _native_dir() / _key(prefix, cxx)
    lib = folder / "librigid_body.so"
    if lib.is_file():
        return lib
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if lib.is_file():               # another process built it while this one waited
            return lib
        if not quiet:
            print("hydrobs: building the Pinocchio bridge for compiled kernels "
                  f"(once per machine, about 15 s) into {folder}", file=sys.stderr,
                  flush=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=folder)
        os.close(fd)
        try:
            r = subprocess.run(_command(prefix, cxx, Path(tmp)), capture_output=True,
                               text=True)
            if r.returncode != 0:
                raise RuntimeError("the C++ build of hydrobs/_native/rigid_body.cpp failed: "
                                   + (r.stderr.strip().splitlines() or ["(no output)"])[-1])
            os.replace(tmp, lib)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return lib


@functools.lru_cache(maxsize=None)
def _library():
    """(ctypes library, None) or (None, reason)."""
    why = _off()
    if why is None:
        try:
            import numba  # noqa: F401
        except ImportError:
            why = "numba is not installed"
    if why is not None:
        return None, why
    try:
        path = build()
        lib = ctypes.CDLL(str(path))
        from .._jit import prune_versions
        prune_versions(path.parent)           # builds of other sources, unused for a day
    except Exception as exc:            # no compiler, no headers, a failed build
        return None, f"{type(exc).__name__}: {exc}"
    lib.hb_rb_new.restype = _VOIDP
    lib.hb_rb_new.argtypes = []
    lib.hb_rb_free.argtypes = [_VOIDP]
    lib.hb_rb_add_joint.restype = _INT
    lib.hb_rb_add_joint.argtypes = [_VOIDP, _INT, _INT, _DP, _DP]
    lib.hb_rb_set_inertia.argtypes = [_VOIDP, _INT, ctypes.c_double, _DP, _DP]
    lib.hb_rb_finish.argtypes = [_VOIDP, _DP, _DP]
    lib.hb_rb_nv.restype = _INT
    lib.hb_rb_nv.argtypes = [_VOIDP]
    lib.hb_rb_aba.argtypes = [_VOIDP] * 5
    lib.hb_rb_rnea_derivatives.argtypes = [_VOIDP] * 8
    from llvmlite import binding
    binding.load_library_permanently(str(path))    # compiled kernels resolve the symbols
    return lib, None


def available() -> bool:
    """True if compiled kernels can call Pinocchio through the bridge in this process."""
    return _library()[0] is not None


def why_not() -> str | None:
    """None if the bridge is available, else the reason (one line)."""
    return _library()[1]


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_DP)


class RigidBody:
    """A bridge copy of a ``pin.Model``: ``handle`` (an int) is what kernels pass to
    :func:`rb_aba` and :func:`rb_rnea_derivatives`. Build it with :func:`rigid_body`, which
    checks it; each instance owns its Pinocchio ``Data`` (one per caller, as with
    ``model.createData()``)."""

    def __init__(self, model) -> None:
        lib, why = _library()
        if lib is None:
            raise RuntimeError(f"the Pinocchio bridge is not available: {why}")
        self._lib = lib
        self.nq, self.nv = int(model.nq), int(model.nv)
        self.handle = int(lib.hb_rb_new())
        for j in range(1, model.njoints):
            jm = model.joints[j]
            kind = jm.shortname()
            if kind not in JOINT_KINDS:
                self.close()
                raise ValueError(f"joint {model.names[j]!r} is a {kind}; the bridge copies "
                                 f"{', '.join(JOINT_KINDS)}")
            axis = np.ascontiguousarray(jm.extract().axis if kind in _UNALIGNED
                                        else np.zeros(3), dtype=float)
            M = model.jointPlacements[j]
            placement = np.concatenate([np.asarray(M.rotation).ravel(), M.translation])
            idx = lib.hb_rb_add_joint(self.handle, int(model.parents[j]), JOINT_KINDS.index(kind),
                                      _ptr(axis), _ptr(np.ascontiguousarray(placement)))
            if idx != j:
                self.close()
                raise ValueError(f"joint {model.names[j]!r}: the bridge numbered it {idx}")
            Y = model.inertias[j]
            Ic = np.asarray(Y.inertia)
            sym = np.array([Ic[0, 0], Ic[0, 1], Ic[1, 1], Ic[0, 2], Ic[1, 2], Ic[2, 2]])
            lib.hb_rb_set_inertia(self.handle, j, float(Y.mass),
                                  _ptr(np.ascontiguousarray(Y.lever, dtype=float)), _ptr(sym))
        lib.hb_rb_finish(self.handle, _ptr(np.ascontiguousarray(model.armature, dtype=float)),
                         _ptr(np.ascontiguousarray(model.gravity.linear, dtype=float)))

    def close(self) -> None:
        if getattr(self, "handle", 0):
            self._lib.hb_rb_free(self.handle)
            self.handle = 0

    def __del__(self) -> None:
        self.close()

    def __reduce__(self):
        raise TypeError("a RigidBody holds a C++ pointer: rebuild it with rigid_body(model) "
                        "in the new process")

    def mismatch(self, model, states: int = 20, seed: int = 0) -> str | None:
        """None if this copy gives ``pin.aba`` and ``pin.computeRNEADerivatives``'s numbers bit
        for bit at ``states`` random states, else what differed."""
        import pinocchio as pin
        rng = np.random.default_rng(seed)
        data = model.createData()
        n = self.nv
        out = np.empty(n)
        tau, dq, dv, M = np.empty(n), np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
        lo = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -3.0)
        hi = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, 3.0)
        for s in range(states):
            q = rng.uniform(np.maximum(lo, -3.0), np.minimum(hi, 3.0))
            v = rng.normal(0.0, 3.0, n)
            w = rng.normal(0.0, 50.0, n)
            rb_aba(self.handle, q, v, w, out)
            ref = pin.aba(model, data, q, v, w)
            if not np.array_equal(out, ref):
                return f"aba differs at state {s}: {out.tolist()} != {ref.tolist()}"
            rb_rnea_derivatives(self.handle, q, v, w, tau, dq, dv, M)
            r_dq, r_dv, r_M = pin.computeRNEADerivatives(model, data, q, v, w)
            for name, a, b in (("tau", tau, data.tau), ("dtau_dq", dq, r_dq),
                               ("dtau_dv", dv, r_dv), ("M", M, r_M)):
                if not np.array_equal(a, b):
                    return f"computeRNEADerivatives' {name} differs at state {s}"
        return None


_REFUSED: dict[int, str] = {}


def rigid_body(model) -> RigidBody | None:
    """A checked :class:`RigidBody` of ``model``, or None when the bridge is off, cannot be
    built, or cannot copy this model exactly (:func:`refusal` says why for this model)."""
    if not available():
        return None
    try:
        rb = RigidBody(model)
    except ValueError as exc:
        _REFUSED[id(model)] = str(exc)
        return None
    bad = rb.mismatch(model)
    if bad is not None:
        rb.close()
        _REFUSED[id(model)] = f"the bridge's copy of the model is not exact: {bad}"
        return None
    return rb


def refusal(model) -> str | None:
    """Why :func:`rigid_body` returned None for ``model`` (None if it did not)."""
    return _REFUSED.get(id(model), why_not())


# ------------------------------------------------------------------- the two kernel calls
def _check(name: str, a: np.ndarray, n: int) -> None:
    if a.dtype != np.float64 or not a.flags.c_contiguous or a.size < n:
        raise ValueError(f"{name} must be a C-contiguous float64 array of at least {n} "
                         f"entries, got {a.dtype} {a.shape}")


def rb_aba(h, q, v, tau, ddq) -> None:
    """``ddq[:] = aba(q, v, tau)`` on the bridge model ``h`` (a :attr:`RigidBody.handle`)."""
    lib = _library()[0]
    if lib is None or not h:
        raise RuntimeError(f"rb_aba needs a live RigidBody handle ({why_not() or 'got 0'})")
    n = lib.hb_rb_nv(h)
    for name, a in (("q", q), ("v", v), ("tau", tau), ("ddq", ddq)):
        _check(name, a, n)
    lib.hb_rb_aba(h, q.ctypes.data, v.ctypes.data, tau.ctypes.data, ddq.ctypes.data)


def rb_rnea_derivatives(h, q, v, a, tau, dtau_dq, dtau_dv, M) -> None:
    """``computeRNEADerivatives(q, v, a)`` on the bridge model ``h``: writes ``tau``,
    ``dtau_dq``, ``dtau_dv`` and ``M`` (C-contiguous (nv, nv))."""
    lib = _library()[0]
    if lib is None or not h:
        raise RuntimeError("rb_rnea_derivatives needs a live RigidBody handle "
                           f"({why_not() or 'got 0'})")
    n = lib.hb_rb_nv(h)
    for name, x, size in (("q", q, n), ("v", v, n), ("a", a, n), ("tau", tau, n),
                          ("dtau_dq", dtau_dq, n * n), ("dtau_dv", dtau_dv, n * n),
                          ("M", M, n * n)):
        _check(name, x, size)
    lib.hb_rb_rnea_derivatives(h, q.ctypes.data, v.ctypes.data, a.ctypes.data,
                               tau.ctypes.data, dtau_dq.ctypes.data, dtau_dv.ctypes.data,
                               M.ctypes.data)


def _register_overloads() -> None:
    """Teach numba the two calls: a compiled kernel emits a direct call of the C functions
    (resolved by symbol name, so cached kernels stay valid in a new process once
    :func:`_library` has loaded the library)."""
    from .._jit import jit_enabled
    if not jit_enabled():
        return
    from numba import types
    from numba.extending import overload
    ip = types.intp
    c_aba = types.ExternalFunction("hb_rb_aba", types.void(ip, ip, ip, ip, ip))
    c_rnea = types.ExternalFunction("hb_rb_rnea_derivatives",
                                    types.void(ip, ip, ip, ip, ip, ip, ip, ip))

    @overload(rb_aba, jit_options={"cache": True})
    def _aba(h, q, v, tau, ddq):
        def impl(h, q, v, tau, ddq):
            qc = np.ascontiguousarray(q)
            vc = np.ascontiguousarray(v)
            tc = np.ascontiguousarray(tau)
            c_aba(h, qc.ctypes.data, vc.ctypes.data, tc.ctypes.data, ddq.ctypes.data)
        return impl

    @overload(rb_rnea_derivatives, jit_options={"cache": True})
    def _rnea(h, q, v, a, tau, dtau_dq, dtau_dv, M):
        def impl(h, q, v, a, tau, dtau_dq, dtau_dv, M):
            qc = np.ascontiguousarray(q)
            vc = np.ascontiguousarray(v)
            ac = np.ascontiguousarray(a)
            c_rnea(h, qc.ctypes.data, vc.ctypes.data, ac.ctypes.data, tau.ctypes.data,
                   dtau_dq.ctypes.data, dtau_dv.ctypes.data, M.ctypes.data)
        return impl


_register_overloads()
