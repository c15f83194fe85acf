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
"diverged", "interrupted"), ``message``, ``counters`` (plant steps, controller calls,
saturated and clamped entries, the integrator's name, settings and step statistics),
``params`` ({"plant": ..., "controller": ..., "rates": {..., "integrator": {...}}}),
``versions`` (hydrobs, numpy, python, pinocchio when loaded), ``meta`` (free-form JSON:
scenario data a viewer or report needs, e.g. ``{"robot": "hyq_leg", "wall_x": 0.2}``),
``t_final`` / ``x_final`` (time and state at the end of the integration; for a diverged run the
last finite state), when recorded at the plant rate, ``t_plant`` / ``x_plant``, and ``every``
(1 for a run; m for a result loaded from a file saved with ``every=m``: the rows are every m-th
sample).

File format
-----------
:meth:`SimResult.save` writes ONE ``.npz`` file (numpy's zip of ``.npy`` arrays, no pickles;
deflate-compressed by default, ``compress=False`` for a plain zip): arrays under the keys
``t``, ``x``, ``u``, ``u_cmd``, ``x_final``, ``t_plant``, ``x_plant`` and ``y/<name>``,
``logs/<name>``, ``truth/<name>``; every non-array field as one UTF-8 JSON document stored as a
uint8 array under ``__meta__`` (with ``format``, ``format_version`` and ``every``). With
``every=m`` only every m-th sample is written (rows 0, m, 2m, ... of every sampled array, and
of ``t_plant`` / ``x_plant``); ``x_final``, ``t_final``, counters and parameters are kept
whole, and the loaded result has ``every == m`` (compute metrics at the full rate before
saving a decimated copy). The file is written to a temporary file in the same directory and
moved over the final name with :func:`os.replace`, so a crash mid-write never leaves a
truncated file under the final name. :meth:`SimResult.load` reads both forms (and files of
format version 1, which had no ``every``) with ``allow_pickle=False``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ParameterError

FORMAT = "hydrobs.SimResult"
FORMAT_VERSION = 2
_READABLE_VERSIONS = (1, 2)
STATUSES = ("completed", "diverged", "interrupted")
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
    """Call ``write(fileobj)`` on a temporary file in ``path``'s directory, flush it to disk
    and move it over ``path`` with :func:`os.replace`. On any exception the temporary file is
    removed and ``path`` is left as it was (absent or with its old content)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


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
    def load(cls, path: str | os.PathLike) -> "SimResult":
        """Read a file written by :meth:`save` (compressed or not, any ``every``)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no run file {str(path)!r}")
        with np.load(path, allow_pickle=False) as z:
            if _META_KEY not in z.files:
                raise ParameterError(f"{str(path)!r} is not a hydrobs run file (no {_META_KEY} "
                                     "entry); write it with SimResult.save")
            md = json.loads(bytes(z[_META_KEY]).decode("utf-8"))
            if md.get("format") != FORMAT:
                raise ParameterError(f"{str(path)!r} has format {md.get('format')!r}, "
                                     f"expected {FORMAT!r}")
            if md.get("format_version") not in _READABLE_VERSIONS:
                raise ParameterError(f"{str(path)!r} has format version "
                                     f"{md.get('format_version')!r}; this hydrobs reads "
                                     f"versions {list(_READABLE_VERSIONS)}: update hydrobs")
            arrays = {k: z[k] for k in z.files if k != _META_KEY}
        groups = {g: {k: arrays[f"{g}/{k}"] for k in md["keys"][g]} for g in _GROUPS}
        return cls(t=arrays["t"], x=arrays["x"], u=arrays["u"], u_cmd=arrays["u_cmd"],
                   **groups, labels=md["labels"], status=md["status"], message=md["message"],
                   counters=md["counters"], params=md["params"], versions=md["versions"],
                   meta=md["meta"], name=md["name"], t_final=md["t_final"],
                   x_final=arrays.get("x_final"), t_plant=arrays.get("t_plant"),
                   x_plant=arrays.get("x_plant"), every=int(md.get("every", 1)))

    # ------------------------------------------------------------------ pandas
    def to_dataframe(self):
        """All sampled signals as one ``pandas.DataFrame`` indexed by ``t``. Columns: state
        labels as they are (``q1``, ``v1``, ...), ``u.<label>``, ``u_cmd.<label>``, and
        ``<group>.<name>`` / ``<group>.<name>.<j>`` (flattened components) for y, logs, truth.
        Needs pandas (not a hydrobs dependency)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimResult.to_dataframe() needs pandas, which hydrobs does not "
                              "install; run `pip install pandas`, or use the arrays "
                              "(result.t, result.x, result.y, ...) directly") from None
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
