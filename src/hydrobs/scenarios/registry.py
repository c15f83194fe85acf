"""Chapter registry: every module ``hydrobs.scenarios.ch<N>`` that defines a module-level
``CHAPTER = Chapter(id=..., title=..., jobs=..., report=...)`` (or ``run=...``) is found
automatically; nobody edits a shared list.

``run(out_dir: Path, *, quick: bool, progress: bool) -> dict`` writes ``out_dir/metrics.json``,
``tables.md``, ``figures/*.png`` and ``runs/*.npz`` and returns the metrics dict (the schema of
:func:`hydrobs.report.tables.write_metrics_json`).

A chapter may also declare its work as jobs (:mod:`hydrobs.runner`): ``jobs(quick: bool) ->
list[Job]`` (independent simulation runs, with their dependencies) and ``report(out_dir: Path,
results: dict, *, quick: bool) -> dict`` (metrics.json, tables.md and figures from the jobs'
returned values, ``results`` keyed by job name in the order ``jobs`` gave them). ``hydrobs
reproduce`` then runs the jobs of all requested chapters together on worker processes;
``run`` stays the same chapter run serially in the calling process
(:func:`hydrobs.runner.run_serially`; the default when ``run`` is not given).

The report is a declared hook, given by reference: a ``"module:function"`` string
(``report="hydrobs.report.chapters.ch3:report"``) that the CLI layer resolves at run time
(:func:`hydrobs.runner.resolve_hook`), so that no scenario module imports :mod:`hydrobs.report`
(``docs/ARCHITECTURE.md``, "Layers"); a callable is accepted too.

A chapter module that fails to import does not hide the others: :func:`chapters` skips it and
:func:`import_errors` reports why (``hydrobs list`` prints it, ``hydrobs reproduce`` counts it as
a failure).
"""

from __future__ import annotations

import importlib
import pkgutil
import re
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..errors import ParameterError

_MODULE_RE = re.compile(r"ch\d+\w*")


@dataclass(frozen=True)
class Chapter:
    """One reproducible chapter.

    Attributes
    ----------
    id : str
        Short id used on the command line ("ch3").
    title : str
        Human title ("Chapter 3: fault-tolerant backstepping control of the HyQ leg").
    run : callable or None
        ``run(out_dir: Path, *, quick: bool, progress: bool) -> dict``; when not given (a
        chapter with ``jobs``), its jobs run serially, then its report
        (:func:`hydrobs.runner.run_serially`).
    description : str
        One or two lines for ``hydrobs list``.
    jobs : callable or None
        ``jobs(quick: bool) -> list[hydrobs.runner.Job]`` (module docstring).
    report : str, callable or None
        ``report(out_dir: Path, results: dict, *, quick: bool) -> dict``; given with ``jobs``,
        as a ``"module:function"`` hook (module docstring) or a callable.
    robustness_jobs, robustness_report : callable or None
        The chapter's robustness study under real sensors (``hydrobs reproduce <id>
        --robustness``, :func:`with_robustness`): jobs named ``robustness-*`` and a report
        ``robustness_report(robustness_dir: Path, results, *, quick) -> dict`` writing
        ``<out>/<id>/robustness/`` (tables, figures). Given together, with ``jobs``;
        ``robustness_report`` a hook like ``report``.
    """

    id: str
    title: str
    run: Callable[..., dict] | None = None
    description: str = ""
    jobs: Callable[..., list] | None = None
    report: str | Callable[..., dict] | None = None
    robustness_jobs: Callable[..., list] | None = None
    robustness_report: str | Callable[..., dict] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not re.fullmatch(r"[A-Za-z0-9_\-]+", self.id):
            raise ParameterError(f"Chapter id {self.id!r} must be a short word like 'ch3'")
        if self.run is None and self.jobs is not None and self.report is not None:
            object.__setattr__(self, "run", _SerialRun(self.jobs, self.report))
        if not callable(self.run):
            raise ParameterError(f"Chapter {self.id!r}: run must be callable "
                                 "run(out_dir, *, quick, progress) -> dict (or give jobs and "
                                 "report and leave run out)")
        if (self.jobs is None) != (self.report is None):
            raise ParameterError(f"Chapter {self.id!r}: give both jobs(quick) -> list[Job] and "
                                 "report(out_dir, results, *, quick) -> dict, or neither")
        if (self.robustness_jobs is None) != (self.robustness_report is None) or (
                self.robustness_jobs is not None and self.jobs is None):
            raise ParameterError(f"Chapter {self.id!r}: give both robustness_jobs and "
                                 "robustness_report (with jobs and report), or neither")
        for attr in ("jobs", "robustness_jobs"):
            if getattr(self, attr) is not None and not callable(getattr(self, attr)):
                raise ParameterError(f"Chapter {self.id!r}: {attr} must be callable")
        for attr in ("report", "robustness_report"):
            hook = getattr(self, attr)
            if hook is not None and not callable(hook) and not _is_hook_string(hook):
                raise ParameterError(f"Chapter {self.id!r}: {attr} must be callable or a "
                                     "'module:function' string such as "
                                     f"'hydrobs.report.chapters.ch3:report'; got {hook!r}")


def _is_hook_string(hook) -> bool:
    """A ``"module:function"`` reference (not imported here: :func:`hydrobs.runner.resolve_hook`
    does, at run time)."""
    return isinstance(hook, str) and bool(re.fullmatch(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*", hook))


class _SerialRun:
    """A chapter's default ``run``: its jobs one after another in this process, then its
    report hook (:func:`hydrobs.runner.run_serially`)."""

    def __init__(self, jobs: Callable[..., list], report):
        self.jobs, self.report = jobs, report
        # the chapter's module (hydrobs.scenarios.convergence finds DT_PLANT through it)
        self.__module__ = getattr(jobs, "__module__", __name__)

    def __call__(self, out_dir, *, quick: bool = False, progress: bool = False) -> dict:
        from ..runner import run_serially
        return run_serially(self.jobs(quick), self.report, out_dir, quick=quick,
                            progress=progress)


ROBUSTNESS_PREFIX = "robustness-"


class _WithRobustnessReport:
    """The chapter's report, then its robustness report into ``robustness/`` (picklable: it
    runs as the report job in a worker process; both hooks, callables or ``"module:function"``
    strings, are resolved when it runs, :func:`hydrobs.runner.resolve_hook`)."""

    def __init__(self, report, robustness_report):
        self.report, self.robustness_report = report, robustness_report

    def __call__(self, out_dir, results: dict, *, quick: bool = False) -> dict:
        from ..runner import resolve_hook
        own = {k: v for k, v in results.items() if not k.startswith(ROBUSTNESS_PREFIX)}
        rob = {k: v for k, v in results.items() if k.startswith(ROBUSTNESS_PREFIX)}
        doc = resolve_hook(self.report)(out_dir, own, quick=quick)
        d = Path(out_dir) / "robustness"
        d.mkdir(parents=True, exist_ok=True)
        resolve_hook(self.robustness_report, "robustness_report")(d, rob, quick=quick)
        return doc


def with_robustness(chapter: Chapter) -> Chapter:
    """The chapter whose jobs are its own plus its robustness study's and whose report writes
    both (``hydrobs reproduce <id> --robustness``): one run, one folder ``<out>/<id>/`` with
    ``robustness/`` inside, one manifest. ParameterError for a chapter without a study."""
    import dataclasses
    if chapter.robustness_jobs is None:
        raise ParameterError(f"chapter {chapter.id!r} has no robustness study")
    base_jobs, rob_jobs = chapter.jobs, chapter.robustness_jobs

    def jobs(quick: bool = False) -> list:
        extra = list(rob_jobs(quick))
        bad = [j.name for j in extra if not j.name.startswith(ROBUSTNESS_PREFIX)]
        if bad:
            raise ParameterError(f"chapter {chapter.id!r}: robustness jobs must be named "
                                 f"{ROBUSTNESS_PREFIX}*; got {bad}")
        return list(base_jobs(quick)) + extra

    report = _WithRobustnessReport(chapter.report, chapter.robustness_report)
    return dataclasses.replace(chapter, title=chapter.title + " + robustness study", jobs=jobs,
                               report=report)


def slug(name: str) -> str:
    """A label as a lower-case name for files, jobs and log keys: every run of characters other
    than letters and digits becomes one underscore (``"Proposed [omega_e = 400]"`` ->
    ``"proposed_omega_e_400"``)."""
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_").lower()


def _sort_key(cid: str):
    m = re.match(r"([A-Za-z_]*)(\d+)(.*)", cid)
    return (m.group(1), int(m.group(2)), m.group(3)) if m else (cid, 0, "")


def _discover() -> tuple[dict[str, Chapter], dict[str, str]]:
    from .. import scenarios
    found: dict[str, Chapter] = {}
    errors: dict[str, str] = {}
    for info in pkgutil.iter_modules(scenarios.__path__):
        if not _MODULE_RE.fullmatch(info.name):
            continue
        modname = f"{scenarios.__name__}.{info.name}"
        try:
            mod = importlib.import_module(modname)
        except Exception:
            errors[info.name] = traceback.format_exc(limit=5)
            continue
        ch = getattr(mod, "CHAPTER", None)
        if ch is None:
            continue
        if not isinstance(ch, Chapter):
            errors[info.name] = f"{modname}.CHAPTER is a {type(ch).__name__}, not a Chapter"
            continue
        if ch.id in found:
            errors[info.name] = f"duplicate chapter id {ch.id!r} (also in another module)"
            continue
        found[ch.id] = ch
    return dict(sorted(found.items(), key=lambda kv: _sort_key(kv[0]))), errors


def chapters() -> dict[str, Chapter]:
    """All importable chapters, ``{id: Chapter}`` sorted by chapter number."""
    return _discover()[0]


def import_errors() -> dict[str, str]:
    """``{module name: traceback}`` of chapter modules that failed to import."""
    return _discover()[1]


def get(chapter_id: str) -> Chapter:
    """The chapter with this id; ParameterError naming the available ones otherwise."""
    chs = chapters()
    if chapter_id not in chs:
        raise ParameterError(f"no chapter {chapter_id!r}; available: {sorted(chs) or 'none'} "
                             "(see `hydrobs list`)")
    return chs[chapter_id]


def run_chapter(chapter: Chapter, out_root: Path, *, quick: bool = False,
                progress: bool = False) -> dict:
    """Run one chapter with its ``run`` function in this process into a fresh folder beside
    ``out_root/<id>/``, check it wrote ``metrics.json`` and move it to ``out_root/<id>/``
    (replacing the previous one as a whole; a failed run's folder becomes
    ``out_root/<id>.failed/``, see :mod:`hydrobs.runner`)."""
    import os
    import shutil
    from ..runner import _swap_in, clean_stale
    out_root = Path(out_root)
    clean_stale(out_root, chapter.id)
    tmp = out_root / f".{chapter.id}.partial-{os.getpid()}"
    for sub in ("figures", "runs"):
        (tmp / sub).mkdir(parents=True, exist_ok=True)
    try:
        result = chapter.run(tmp, quick=quick, progress=progress)
        if not (tmp / "metrics.json").is_file():
            raise RuntimeError(f"chapter {chapter.id!r} finished without writing "
                               f"{out_root / chapter.id / 'metrics.json'}")
    except BaseException:
        failed = out_root / f"{chapter.id}.failed"
        if failed.exists():
            shutil.rmtree(failed)
        os.rename(tmp, failed)
        raise
    _swap_in(tmp, out_root / chapter.id)
    return result
