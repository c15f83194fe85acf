"""The record of one simulation run: :class:`SimResult`.

Layout
------
All sampled arrays share the first axis, one row per recorded sample (the controller ticks
``t_i = i * dt_ctrl``, see :func:`hydrobs.sim.simulate`):

========== ================ ==========================================================
field      shape            meaning
========== ================ ==========================================================
t          (N,)             sample times [s]
x          (N, nx)          true plant state at the tick (labels ``labels["x"]``)
u          (N, nu)          input held from this tick on, after the plant's saturation
u_cmd      (N, nu)          input the controller commanded (before saturation)
y          {name: (N, ..)}  measurements the controller saw (``plant.measure``)
logs       {name: (N, ..)}  internal controller signals (second output of ``step``)
truth      {name: (N, ..)}  true internal signals (``plant.truth``), never seen by the
                            controller
========== ================ ==========================================================

Beside them: ``name``, ``labels`` ({"x": [...], "u": [...]}), ``status`` ("completed",
"diverged", "interrupted", "failed": an exception inside a part, see
:class:`~hydrobs.errors.SimulationError`), ``message``, ``counters`` (plant steps, controller calls,
saturated and clamped entries, the integrator's name, settings and step statistics),
``params`` ({"plant": ..., "controller": ..., "rates": {..., "integrator": {...}}}),
``versions`` (hydrobs, numpy, python, pinocchio when loaded), ``meta`` (free-form JSON:
scenario data a viewer or report needs, e.g. ``{"robot": "hyq_leg", "wall_x": 0.2}``),
``t_final`` / ``x_final`` (time and state at the end of the integration; for a diverged run the
last finite state), when recorded at the plant rate, ``t_plant`` / ``x_plant``, and ``every``
(1 for a run; m for a result loaded from a file saved with ``every=m``: the rows are every m-th
sample), ``source`` (the file a loaded result was read from, None for a run made in this
process; not saved), and ``signals``: the declarations of the run's plant and controller
(:class:`~hydrobs.contracts.signals.SignalSet`: name, per-sample shape, unit, thesis symbol
and role of every input, measurement, truth and log signal, and the recorded keys nothing
declares), None for a result loaded from a file of format version 1 or 2 or built without
them. :func:`hydrobs.sim.simulate` fills it and checks the recorded keys against it (the rule
is in :mod:`hydrobs.contracts.signals`).

File format
-----------
:meth:`SimResult.save` writes ONE ``.npz`` file (numpy's zip of ``.npy`` arrays, no pickles;
deflate-compressed by default, ``compress=False`` for a plain zip): arrays under the keys
``t``, ``x``, ``u``, ``u_cmd``, ``x_final``, ``t_plant``, ``x_plant`` and ``y/<name>``,
``logs/<name>``, ``truth/<name>``; every non-array field as one UTF-8 JSON document stored as a
uint8 array under ``__meta__`` (with ``format``, ``format_version``, ``every`` and, from
version 3, ``signals``: the declarations as JSON, or null). With
``every=m`` only every m-th sample is written (rows 0, m, 2m, ... of every sampled array, and
of ``t_plant`` / ``x_plant``); ``x_final``, ``t_final``, counters and parameters are kept
whole, and the loaded result has ``every == m`` (compute metrics at the full rate before
saving a decimated copy). The file is written to a temporary file in the same directory and
moved over the final name with :func:`os.replace`, so a crash mid-write never leaves a
truncated file under the final name; the file gets the permissions ``open(path, "w")`` gives a
new file (0666 minus the process umask).

Reading untrusted files
-----------------------
A run file is data from wherever it came from, so :meth:`SimResult.load` reads the archive
itself (never a pickle) and checks, in this order, before it inflates any array:

1. the file is a zip archive of ``.npy`` members (stored or deflated, not encrypted);
2. its inflated size, the sum of the members' declared sizes, is at most ``max_bytes``
   (default :data:`DEFAULT_MAX_BYTES`); above :data:`RATIO_FREE_BYTES` the archive and each
   member inflate to at most ``max_ratio`` (default :data:`DEFAULT_MAX_RATIO`) times their
   compressed size (a deflate stream of zeros inflates ~1000 times; recorded runs ~2 times);
3. ``__meta__`` is a JSON object of format ``hydrobs.SimResult`` and a version this hydrobs
   reads (:data:`READABLE_VERSIONS`), with the fields listed above;
4. every array's ``.npy`` header declares a numeric dtype (bool, int, float; no objects) and
   a shape whose size is exactly the member's size, and the shapes fit together: ``t`` (N,),
   ``x`` (N, nx), ``u`` and ``u_cmd`` (N, nu), ``x_final`` (nx,), ``t_plant`` (M,) with
   ``x_plant`` (M, nx), every listed ``y``/``logs``/``truth`` signal (N, ...), and the labels
   as long as the columns.

Anything else raises one :class:`~hydrobs.errors.ParameterError` line naming the file, what
is wrong and the fix; zip members that are not part of the layout are not read.
The zip reader inflates a member to at most its declared size, so the bounds of step 2 hold
for what is allocated.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import numbers
import os
import re
import secrets
import struct
import sys
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..contracts.signals import GROUPS, SignalSet, check_signals, signal_problems
from ..errors import HydrobsError, ParameterError

FORMAT = "hydrobs.SimResult"
FORMAT_VERSION = 3
#: Format versions :meth:`SimResult.load` reads (1 had no ``every``, 1 and 2 no ``signals``:
#: their results load with ``signals = None``).
READABLE_VERSIONS = (1, 2, 3)
#: Default bound [bytes] on the inflated size of a run file :meth:`SimResult.load` reads: 4 GiB,
#: e.g. 100 s at 10 kHz with 500 float64 columns.
DEFAULT_MAX_BYTES = 4 * 2**30
#: Default bound on the inflation ratio (inflated / compressed size) of a run file and of each
#: of its members, applied above :data:`RATIO_FREE_BYTES`.
DEFAULT_MAX_RATIO = 100.0
#: Inflated size [bytes] up to which any compression ratio is accepted (a long constant signal
#: deflates ~1000 times and is harmless at this size).
RATIO_FREE_BYTES = 256 * 2**20
STATUSES = ("completed", "diverged", "interrupted", "failed")
_GROUPS = ("y", "logs", "truth")
_META_KEY = "__meta__"


def jsonable(obj: Any) -> Any:
    """Convert ``obj`` to plain JSON types: numpy scalars and arrays to numbers and lists,
    tuples to lists, dataclasses to dicts, paths to strings, non-finite floats to strings
    ("nan", "inf", "-inf"); anything else unknown becomes its ``repr`` (so that a callable
    parameter is still named in the record)."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else repr(obj)
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        d = {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        return {"type": type(obj).__name__, **d}
    if isinstance(obj, Path):
        return str(obj)
    return repr(obj)


def library_versions() -> dict[str, str]:
    """Versions of hydrobs, numpy, python and, when already imported, pinocchio and scipy."""
    from .. import __version__
    out = {"hydrobs": __version__, "numpy": np.__version__,
           "python": sys.version.split()[0]}
    for mod in ("pinocchio", "scipy"):
        m = sys.modules.get(mod)
        if m is not None:
            out[mod] = str(getattr(m, "__version__", "unknown"))
    return out


def atomic_write(path: Path, write) -> Path:
    """Call ``write(fileobj)`` on a new temporary file in ``path``'s directory, flush it to
    disk and move it over ``path`` with :func:`os.replace`; return ``path``.

    The temporary file is created with mode 0666, which the kernel reduces by the process
    umask, so the final file has the permissions ``open(path, "w")`` gives a new file (0644
    under umask 022, 0664 under 002), also when it replaces an older file. Readers never see
    a partly written file under ``path``: it appears there complete or not at all. On any
    exception, KeyboardInterrupt included, the temporary file is removed and ``path`` is left
    as it was (absent or with its old content)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
             | getattr(os, "O_BINARY", 0) | getattr(os, "O_NOFOLLOW", 0))
    tmp = None
    try:
        for _ in range(100):
            tmp = path.parent / f".{path.name}.{secrets.token_hex(8)}.tmp"
            try:
                fd = os.open(tmp, flags, 0o666)
                break
            except FileExistsError:
                tmp = None
        else:
            raise FileExistsError(f"could not create a temporary file next to {str(path)!r}")
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    except BaseException:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        raise
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    """:func:`atomic_write` of ``text`` encoded as UTF-8; returns ``path``."""
    data = text.encode("utf-8")
    return atomic_write(path, lambda f: f.write(data))


# ---------------------------------------------------------------------- reading run files
_CORE = ("t", "x", "u", "u_cmd")
_OPTIONAL = ("x_final", "t_plant", "x_plant")
_NUMERIC_KINDS = "biuf"          # bool, signed and unsigned int, float: what the recorder stores


def _check_limit(name: str, value, unit: str, lo: float) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or value < lo:
        raise ParameterError(f"{name} = {value!r} must be a finite number >= {lo:g}"
                             f"{' ' + unit if unit else ''}")
    return value


def _mb(n: float) -> str:
    return f"{n / 1e6:.1f} MB"


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _sniff(path: Path, e: BaseException) -> str:
    """What a file that is not a zip archive looks like, for the error message."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError:
        head = b""
    if not head:
        return "it is empty"
    if head.lstrip()[:1] in (b"{", b"["):
        return "it holds JSON text (e.g. a metrics.json), not a run"
    if head.startswith(b"\x93NUMPY"):
        return "it is a single .npy array, not a run archive"
    if head.startswith(b"PK"):
        return f"it is a truncated or damaged zip archive ({_one_line(e)})"
    return "it is not a zip archive"


class _Member:
    """One ``.npy`` member opened once: its header is read and checked on opening (numeric
    dtype, a shape whose size is exactly the member's declared size, so reading it allocates
    no more than that); :meth:`read` then reads the data from the same stream."""

    def __init__(self, zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> None:
        fmt = np.lib.format
        self.info = info
        self.f = zf.open(info)
        version = fmt.read_magic(self.f)
        if version == (1, 0):
            shape, self.fortran, dtype = fmt.read_array_header_1_0(self.f)
        elif version == (2, 0):
            shape, self.fortran, dtype = fmt.read_array_header_2_0(self.f)
        else:
            raise ParameterError(f"{where} entry {info.filename!r} is a .npy of version "
                                 f"{version}; SimResult.save writes versions 1.0 and 2.0")
        if dtype.kind not in _NUMERIC_KINDS or dtype.fields is not None or dtype.subdtype:
            raise ParameterError(f"{where} entry {info.filename!r} has dtype {dtype}; run files "
                                 "hold bool, integer or float arrays only")
        self.shape, self.dtype = tuple(int(n) for n in shape), dtype
        self.nbytes = math.prod(self.shape) * dtype.itemsize
        held = info.file_size - self.f.tell()
        if held != self.nbytes:
            raise ParameterError(f"{where} entry {info.filename!r} declares a {dtype} array of "
                                 f"shape {self.shape} ({self.nbytes} bytes) but holds {held} "
                                 "bytes of data: the file is truncated or damaged")

    def read(self) -> np.ndarray:
        flat = np.empty(math.prod(self.shape), dtype=self.dtype)
        buf = memoryview(flat.view(np.uint8))
        pos = 0
        while pos < self.nbytes:
            n = self.f.readinto(buf[pos:pos + _CHUNK])
            if not n:
                raise EOFError(f"{self.info.filename!r} ends after {pos} of {self.nbytes} "
                               "bytes")
            pos += n
        if self.fortran:
            return flat.reshape(self.shape[::-1]).T
        return flat.reshape(self.shape)


_CHUNK = 1 << 24


def _version_error(where: str, found) -> ParameterError:
    known = list(READABLE_VERSIONS)
    if type(found) is int and found > max(known):
        fix = "update hydrobs (pip install -U hydrobs) to read it"
        what = "newer than this hydrobs"
    else:
        fix = ("the file is damaged or was not written by SimResult.save: write it again with "
               "SimResult.save")
        what = "missing" if found is None else "not a version hydrobs ever wrote"
    return ParameterError(f"{where} has format version {found!r} ({what}); this hydrobs "
                          f"reads versions {known}: {fix}")


def _check_metadata(md, where: str) -> dict:
    """The ``__meta__`` document, checked field by field; returns it with ``every`` set."""
    if not isinstance(md, dict):
        raise ParameterError(f"{where}: its {_META_KEY} entry is a JSON {type(md).__name__}, "
                             "not an object; write the file with SimResult.save")
    if md.get("format") != FORMAT:
        raise ParameterError(f"{where} has format {md.get('format')!r}, expected {FORMAT!r}; "
                             "give a run file written by SimResult.save")
    version = md.get("format_version")
    if type(version) is not int or version not in READABLE_VERSIONS:
        raise _version_error(where, version)
    every = md.get("every", 1) if version >= 2 else 1
    if version >= 2 and "every" not in md:
        raise ParameterError(f"{where} (format version {version}) has no 'every' field; the "
                             "file is damaged, write it again with SimResult.save")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ParameterError(f"{where} has every = {every!r}; it must be a whole number >= 1")
    signals = None
    if version >= 3:
        if "signals" not in md:
            raise ParameterError(f"{where} (format version {version}) has no 'signals' field; "
                                 "the file is damaged, write it again with SimResult.save")
        if md["signals"] is not None:
            try:
                signals = SignalSet.from_dict(md["signals"])
            except (ParameterError, TypeError, ValueError) as e:
                raise ParameterError(f"{where}: its signal declarations are malformed "
                                     f"({_one_line(e)}); the file is damaged, write it again "
                                     "with SimResult.save") from None
    kinds = {"name": str, "status": str, "message": str, "labels": dict, "counters": dict,
             "params": dict, "versions": dict, "meta": dict, "keys": dict}
    for key, kind in kinds.items():
        if not isinstance(md.get(key), kind):
            found = "missing" if key not in md else f"a {type(md[key]).__name__}"
            raise ParameterError(f"{where}: metadata field {key!r} is {found}, expected a "
                                 f"{kind.__name__}; the file is damaged, write it again with "
                                 "SimResult.save")
    t_final = md.get("t_final")
    if isinstance(t_final, bool) or not isinstance(t_final, (int, float)) \
            or not math.isfinite(t_final):
        raise ParameterError(f"{where}: metadata field 't_final' = {t_final!r} is not a finite "
                             "number; the file is damaged, write it again with SimResult.save")
    for g in _GROUPS:
        names = md["keys"].get(g, [])
        if not isinstance(names, list) or not all(isinstance(k, str) for k in names) \
                or len(set(names)) != len(names):
            raise ParameterError(f"{where}: metadata keys[{g!r}] = {names!r} is not a list of "
                                 "distinct names; the file is damaged")
    for g, labels in md["labels"].items():
        if not isinstance(labels, list) or not all(isinstance(v, str) for v in labels):
            raise ParameterError(f"{where}: labels[{g!r}] is not a list of strings; the file "
                                 "is damaged")
    return {**md, "every": every, "keys": {g: md["keys"].get(g, []) for g in _GROUPS},
            "signals": signals}


def _layout_keys(md: dict) -> list[str]:
    return [*_CORE, *_OPTIONAL, *(f"{g}/{k}" for g in _GROUPS for k in md["keys"][g])]


def _check_layout(headers: dict, md: dict, where: str) -> None:
    """The arrays' shapes and dtypes (from their headers) against the layout."""
    def fail(msg: str):
        raise ParameterError(f"{where}: {msg}; the file is damaged or not a run file, write it "
                             "again with SimResult.save")

    for k in _CORE + tuple(f"{g}/{n}" for g in _GROUPS for n in md["keys"][g]):
        if k not in headers:
            fail(f"the array {k!r} is missing")
    for k in (*_CORE, *_OPTIONAL):
        if k in headers and headers[k][1].kind != "f":
            fail(f"{k} has dtype {headers[k][1]}, expected float")
    (t_shape, _), (x_shape, _) = headers["t"], headers["x"]
    if len(t_shape) != 1:
        fail(f"t has shape {t_shape}, expected (N,)")
    n = t_shape[0]
    if len(x_shape) != 2 or x_shape[0] != n:
        fail(f"x has shape {x_shape}, expected (N, nx) with N = len(t) = {n}")
    nx = x_shape[1]
    u_shape = headers["u"][0]
    if len(u_shape) != 2 or u_shape[0] != n:
        fail(f"u has shape {u_shape}, expected (N, nu) with N = {n}")
    if headers["u_cmd"][0] != u_shape:
        fail(f"u_cmd has shape {headers['u_cmd'][0]}, expected the shape of u {u_shape}")
    if "x_final" in headers and headers["x_final"][0] != (nx,):
        fail(f"x_final has shape {headers['x_final'][0]}, expected ({nx},)")
    if ("t_plant" in headers) != ("x_plant" in headers):
        fail("t_plant and x_plant come together, the file has only one of them")
    if "t_plant" in headers:
        tp, xp = headers["t_plant"][0], headers["x_plant"][0]
        if len(tp) != 1 or xp != (tp[0], nx):
            fail(f"t_plant {tp} and x_plant {xp} must have shapes (M,) and (M, {nx})")
    for g in _GROUPS:
        for name in md["keys"][g]:
            shape = headers[f"{g}/{name}"][0]
            if len(shape) < 1 or shape[0] != n:
                fail(f"{g}/{name} has shape {shape}, expected (N, ...) with N = {n}")
    for g, cols in (("x", nx), ("u", u_shape[1])):
        labels = md["labels"].get(g)
        if labels is not None and len(labels) != cols:
            fail(f"labels[{g!r}] names {len(labels)} columns, the array has {cols}")


@dataclass
class SimResult:
    """Everything one run produced; see the module docstring for the layout."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    y: dict[str, np.ndarray] = field(default_factory=dict)
    logs: dict[str, np.ndarray] = field(default_factory=dict)
    truth: dict[str, np.ndarray] = field(default_factory=dict)
    labels: dict[str, list[str]] = field(default_factory=dict)
    status: str = "completed"
    message: str = ""
    counters: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    name: str = ""
    t_final: float = 0.0
    x_final: np.ndarray | None = None
    t_plant: np.ndarray | None = None
    x_plant: np.ndarray | None = None
    every: int = 1
    source: Path | None = field(default=None, compare=False)
    signals: SignalSet | None = None

    # ------------------------------------------------------------------ access helpers
    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def ok(self) -> bool:
        """True when the run completed."""
        return self.status == "completed"

    @property
    def robot(self) -> str | None:
        """Name of the robot the plant simulates (``meta["robot"]``, else the plant's
        ``params()["robot"]``), for playback; None if the plant has none."""
        r = self.meta.get("robot")
        if r is None:
            r = self.params.get("plant", {}).get("robot") if isinstance(
                self.params.get("plant"), Mapping) else None
        return r

    def state(self, label: str) -> np.ndarray:
        """Column of the true state with this label, e.g. ``result.state("q1")``."""
        return self.x[:, self._index("x", label)]

    @property
    def q(self) -> np.ndarray:
        """Joint-angle trajectory (N, n): the state columns labelled ``q<digits>`` in order."""
        idx = [i for i, lab in enumerate(self.labels.get("x", [])) if re.fullmatch(r"q\d+", lab)]
        return self.x[:, idx]

    def signal(self, group: str, key: str) -> np.ndarray:
        """One recorded signal: ``group`` is "x", "u" or "u_cmd" (``key`` a label) or "y",
        "logs", "truth" (``key`` a name of that dict); ``result.signal("logs", "d_hat")``."""
        if group in ("x", "u", "u_cmd"):
            arr = getattr(self, group)
            return arr[:, self._index("u" if group == "u_cmd" else group, key)]
        if group in _GROUPS:
            d = getattr(self, group)
            if key not in d:
                raise KeyError(f"result.{group} has no signal {key!r}; it has {sorted(d)}")
            return d[key]
        raise KeyError(f"unknown group {group!r}; use one of x, u, u_cmd, y, logs, truth")

    def window(self, t0: float | None = None, t1: float | None = None) -> np.ndarray:
        """Boolean mask of the samples with t0 <= t <= t1 (None: open end)."""
        m = np.ones(self.t.shape, dtype=bool)
        if t0 is not None:
            m &= self.t >= t0
        if t1 is not None:
            m &= self.t <= t1
        return m

    def _index(self, group: str, label: str) -> int:
        labels = list(self.labels.get(group, []))
        try:
            return labels.index(label)
        except ValueError:
            raise KeyError(f"no {group} label {label!r}; labels are {labels}") from None

    # ------------------------------------------------------------------ declarations
    def recorded_shapes(self) -> dict[str, dict[str, tuple]]:
        """Per declaration group (:data:`~hydrobs.contracts.signals.GROUPS`), the recorded
        keys and their per-sample shapes (``inputs``: ``{"u": (nu,)}``)."""
        out: dict[str, dict[str, tuple]] = {
            "inputs": {"u": tuple(np.shape(self.u)[1:])}}
        for g, attr in (("measurements", "y"), ("truth", "truth"), ("logs", "logs")):
            out[g] = {k: tuple(np.shape(v)[1:]) for k, v in getattr(self, attr).items()}
        return out

    def check_signals(self) -> None:
        """Check the recorded keys against :attr:`signals` (the rule of
        :mod:`hydrobs.contracts.signals`): raise :class:`~hydrobs.errors.ShapeError` for a
        declared signal missing or of another shape, warn for an undeclared key of a declared
        group, and fill ``signals.undeclared``. Nothing to check without declarations or
        samples."""
        if self.signals is None or len(self) == 0:
            return
        self.signals = check_signals(self.signals, self.recorded_shapes(),
                                     f"run {self.name or '(unnamed)'}")

    def signal_unit(self, group: str, key: str) -> str:
        """Declared unit of ``key`` in result group ``group`` ("u", "y", "logs", "truth");
        ``"?"`` when undeclared."""
        g = {v: k for k, v in GROUPS.items()}.get(group)
        if g is None:
            raise KeyError(f"unknown group {group!r}; use one of {list(GROUPS.values())}")
        return "?" if self.signals is None else self.signals.unit(key, g)

    # ------------------------------------------------------------------ persistence
    def _metadata(self, every: int) -> dict[str, Any]:
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "every": every,
            "name": self.name,
            "labels": jsonable(self.labels), "status": self.status, "message": self.message,
            "counters": jsonable(self.counters), "params": jsonable(self.params),
            "versions": jsonable(self.versions), "meta": jsonable(self.meta),
            "t_final": float(self.t_final),
            "keys": {g: list(getattr(self, g)) for g in _GROUPS},
            "signals": None if self.signals is None else self.signals.as_dict(),
        }

    def save(self, path: str | os.PathLike, *, every: int = 1, compress: bool = True) -> Path:
        """Write the run to ``path`` (``.npz`` appended if missing) atomically; return the
        path. ``every``: keep every ``every``-th sample (rows 0, every, 2 every, ...; the final
        state is always kept); ``compress``: deflate the arrays (default) or store them plain
        (faster to write and read, larger). See the module docstring for the format."""
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ParameterError(f"every = {every!r} must be a whole number >= 1 (keep every "
                                 "every-th sample; 1 keeps all)")
        every = int(every) * self.every
        step = every // self.every
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")

        def rows(a):
            return np.asarray(a) if step == 1 else np.asarray(a)[::step]

        arrays: dict[str, np.ndarray] = {"t": rows(self.t), "x": rows(self.x),
                                         "u": rows(self.u), "u_cmd": rows(self.u_cmd)}
        if self.x_final is not None:
            arrays["x_final"] = np.asarray(self.x_final)
        for opt in ("t_plant", "x_plant"):
            v = getattr(self, opt)
            if v is not None:
                arrays[opt] = rows(v)
        for g in _GROUPS:
            for k, v in getattr(self, g).items():
                arrays[f"{g}/{k}"] = rows(v)
        meta = json.dumps(self._metadata(every), allow_nan=False).encode("utf-8")
        arrays[_META_KEY] = np.frombuffer(meta, dtype=np.uint8)
        if compress:
            return atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
        return atomic_write(path, lambda f: np.savez(f, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike, *, max_bytes: int = DEFAULT_MAX_BYTES,
             max_ratio: float = DEFAULT_MAX_RATIO) -> "SimResult":
        """Read a file written by :meth:`save` (compressed or not, any ``every``, format
        versions :data:`READABLE_VERSIONS`), checking it as untrusted data first (see "Reading
        untrusted files" in the module docstring).

        Parameters
        ----------
        path : the ``.npz`` run file.
        max_bytes : largest inflated size [bytes] to read (default 4 GiB); raise it for a
            bigger genuine run.
        max_ratio : largest inflated / compressed size of the file and of each member above
            :data:`RATIO_FREE_BYTES` (default 100); raise it for a genuine run of long
            constant signals.

        Raises
        ------
        FileNotFoundError : no such file.
        ParameterError : not a run file, damaged, truncated, of an unknown format version,
            inconsistent, or above the size limits; the message says which and the fix.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no run file {str(path)!r}")
        max_bytes = _check_limit("max_bytes", max_bytes, "bytes", 1)
        max_ratio = _check_limit("max_ratio", max_ratio, "", 1)
        where = repr(str(path))
        try:
            zf = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError,
                struct.error) as e:
            raise ParameterError(f"{where} is not a hydrobs run file: {_sniff(path, e)}; give "
                                 "a .npz written by SimResult.save (e.g. runs/*.npz of "
                                 "`hydrobs reproduce`)") from None
        with zf:
            try:
                return cls._read_archive(zf, path, where, max_bytes, max_ratio)
            except HydrobsError:
                raise
            except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, KeyError,
                    IndexError, TypeError, struct.error, zlib.error, NotImplementedError,
                    RecursionError, OverflowError) as e:
                raise ParameterError(f"{where} is a damaged or truncated run file "
                                     f"({_one_line(e)}); write it again with SimResult.save"
                                     ) from None

    @classmethod
    def _read_archive(cls, zf: zipfile.ZipFile, path: Path, where: str, max_bytes: int,
                      max_ratio: float) -> "SimResult":
        infos = zf.infolist()
        # -- 1, 2: the members' headers and sizes, from the central directory only
        members: dict[str, zipfile.ZipInfo] = {}
        for info in infos:
            if info.flag_bits & 0x1:
                raise ParameterError(f"{where} has an encrypted entry {info.filename!r}; "
                                     "hydrobs run files are never encrypted")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise ParameterError(f"{where} entry {info.filename!r} uses zip compression "
                                     f"method {info.compress_type}; SimResult.save writes "
                                     "stored or deflated entries only")
            if info.filename.endswith(".npy"):
                key = info.filename[:-4]
                if key in members:
                    raise ParameterError(f"{where} holds two entries named {info.filename!r}; "
                                         "write it again with SimResult.save")
                members[key] = info
        total = sum(i.file_size for i in infos)
        if total > max_bytes:
            raise ParameterError(
                f"{where} would inflate to {_mb(total)} ({total} bytes), above the limit "
                f"max_bytes = {max_bytes} ({_mb(max_bytes)}); if it is a genuine run, load it "
                f"with SimResult.load(path, max_bytes={total})")
        packed = max(path.stat().st_size, 1)
        if total > RATIO_FREE_BYTES and total > max_ratio * packed:
            raise ParameterError(
                f"{where} ({_mb(packed)}) would inflate to {_mb(total)}, {total / packed:.0f} "
                f"times its size, above the limit max_ratio = {max_ratio:g} for files over "
                f"{_mb(RATIO_FREE_BYTES)} (a zip bomb or a damaged file); if it is a genuine "
                f"run, load it with SimResult.load(path, max_ratio={math.ceil(total / packed)})")
        for info in infos:
            ratio = info.file_size / max(info.compress_size, 1)
            if info.file_size > RATIO_FREE_BYTES and ratio > max_ratio:
                raise ParameterError(
                    f"{where} entry {info.filename!r} would inflate from "
                    f"{_mb(info.compress_size)} to {_mb(info.file_size)}, {ratio:.0f} times, "
                    f"above the limit max_ratio = {max_ratio:g} for entries over "
                    f"{_mb(RATIO_FREE_BYTES)} (a zip bomb or a damaged file); if it is a "
                    "genuine run, load it with "
                    f"SimResult.load(path, max_ratio={math.ceil(ratio)})")
        # -- 3: the metadata
        if _META_KEY not in members:
            raise ParameterError(f"{where} is not a hydrobs run file (no {_META_KEY} entry; it "
                                 f"holds {sorted(members)[:8]}); write it with SimResult.save")
        with contextlib.ExitStack() as stack:
            return cls._read_members(zf, members, stack, path, where)

    @classmethod
    def _read_members(cls, zf: zipfile.ZipFile, members: dict, stack: contextlib.ExitStack,
                      path: Path, where: str) -> "SimResult":
        def open_member(key: str) -> _Member:
            m = _Member(zf, members[key], where)
            stack.callback(m.f.close)
            return m

        meta = open_member(_META_KEY)
        if meta.dtype != np.uint8 or len(meta.shape) != 1:
            raise ParameterError(f"{where}: its {_META_KEY} entry is a {meta.dtype} array of "
                                 f"shape {meta.shape}, not the UTF-8 bytes SimResult.save "
                                 "writes")
        raw = meta.read()
        try:
            md = json.loads(raw.tobytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
            raise ParameterError(f"{where}: its {_META_KEY} entry is not UTF-8 JSON "
                                 f"({_one_line(e)}); the file is damaged, write it again with "
                                 "SimResult.save") from None
        md = _check_metadata(md, where)
        # -- 4: the arrays' headers against the layout, before any array is inflated
        opened = {k: open_member(k) for k in _layout_keys(md) if k in members}
        _check_layout({k: (m.shape, m.dtype) for k, m in opened.items()}, md, where)
        arrays = {k: m.read() for k, m in opened.items()}
        groups = {g: {k: arrays[f"{g}/{k}"] for k in md["keys"][g]} for g in _GROUPS}
        out = cls(t=arrays["t"], x=arrays["x"], u=arrays["u"], u_cmd=arrays["u_cmd"],
                   **groups, labels=md["labels"], status=md["status"], message=md["message"],
                   counters=md["counters"], params=md["params"], versions=md["versions"],
                   meta=md["meta"], name=md["name"], t_final=float(md["t_final"]),
                   x_final=arrays.get("x_final"), t_plant=arrays.get("t_plant"),
                   x_plant=arrays.get("x_plant"), every=md["every"],
                   source=path.resolve(), signals=md["signals"])
        if out.signals is not None and len(out):
            problems, _ = signal_problems(out.signals, out.recorded_shapes(), missing=False)
            if problems:
                raise ParameterError(f"{where}: its arrays differ from its signal declarations "
                                     f"({'; '.join(problems)}); the file is damaged, write it "
                                     "again with SimResult.save")
        return out

    # ------------------------------------------------------------------ pandas
    def to_dataframe(self):
        """All sampled signals as one ``pandas.DataFrame`` indexed by ``t``. Columns: state
        labels as they are (``q1``, ``v1``, ...), ``u.<label>``, ``u_cmd.<label>``, and
        ``<group>.<name>`` / ``<group>.<name>.<j>`` (flattened components) for y, logs, truth.
        Needs pandas: ``pip install 'hydrobs[parquet]'``."""
        from .._optional import require
        pd = require("pandas", "parquet", "SimResult.to_dataframe()")
        n = len(self)
        cols: dict[str, np.ndarray] = {}
        for j, lab in enumerate(self.labels.get("x", [])):
            cols[lab] = self.x[:, j]
        for g in ("u", "u_cmd"):
            arr = getattr(self, g)
            for j, lab in enumerate(self.labels.get("u", [])):
                cols[f"{g}.{lab}"] = arr[:, j]
        for g in _GROUPS:
            for k, v in getattr(self, g).items():
                v = np.asarray(v).reshape(n, -1)
                if v.shape[1] == 1 and np.ndim(getattr(self, g)[k]) == 1:
                    cols[f"{g}.{k}"] = v[:, 0]
                else:
                    for j in range(v.shape[1]):
                        cols[f"{g}.{k}.{j}"] = v[:, j]
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))

    def __repr__(self) -> str:
        return (f"SimResult(name={self.name!r}, status={self.status!r}, samples={len(self)}, "
                f"t_final={self.t_final:g}, x={self.labels.get('x')}, y={sorted(self.y)}, "
                f"logs={sorted(self.logs)}, truth={sorted(self.truth)})")
