"""The ``hydrobs`` command (also ``python -m hydrobs``).

::

    hydrobs list                                   chapters available to reproduce
    hydrobs [--debug] reproduce <chapter|all> [--quick] [--out DIR] [--jobs N] [--runs-hz HZ]
                      [--no-progress] [--force] [--robustness]
    hydrobs play RUN.npz [--speed S] [--html OUT.html] [--robot R] [--host H] [--port P]
    hydrobs sweep SPEC.toml [--executor serial|processes|dask] [--scheduler ADDR] [--jobs N]
                  [--out DIR]                    a parameter sweep (see hydrobs.sweep)

``reproduce`` writes ``DIR/<chapter>/{metrics.json, tables.md, figures/*.png, runs/*.npz,
manifest.json}``. The jobs of all requested chapters (``Chapter.jobs``, see
:mod:`hydrobs.scenarios.registry`) run together on ``N`` worker processes (default: all cores;
``--jobs 1`` runs them in this process, same results) and each chapter's report is written
when its jobs are done (:mod:`hydrobs.runner`); a chapter that declares no jobs runs its
``run`` function in this process first. The metrics use every recorded sample; the saved
``--robustness`` adds the chapter's robustness study under real sensors (its jobs run with the
chapter's, its tables and figures go to ``DIR/<chapter>/robustness/``; a later run without it
into the same folder is refused unless ``--force``, since it would drop the study). The saved
``runs/*.npz`` keep at most ``HZ`` samples per second (default
:data:`hydrobs.runner.RUNS_HZ`, 0 = all). Progress: on a terminal a live line per running job and
a total line with the time left; otherwise one line per job start and end; none with
``--no-progress``. Then a summary.

Output safety (:mod:`hydrobs.runner`, "Outputs", "Reruns", "Interrupts"): before anything runs,
a regular file, a symbolic link or a non-writable folder where hydrobs writes under ``DIR``
(``DIR`` itself may be a link the user typed) is refused; ``DIR/.hydrobs.lock`` is held for the
whole call (a second ``reproduce`` into the same ``DIR`` is refused, naming the first one's
pid); an existing chapter folder of another kind of run (``--quick`` or not, another hydrobs
version) or one without ``manifest.json`` is refused unless ``--force`` (which replaces it
whole); the same command again replaces it whole. Ctrl-C, SIGTERM and SIGHUP stop the workers,
keep the interrupted chapter's partial folder as ``DIR/<chapter>.interrupted/`` (the previous
``DIR/<chapter>`` untouched), leave no temporary file and print one line. A usage or I/O error
is one line ``hydrobs reproduce: <message>`` (its traceback with ``--debug``).

Exit codes: 0 all chapters succeeded, 1 at least one failed (the others still complete), 2
usage or I/O error (unknown chapter, missing file, bad ``--jobs``, an ``--out`` refused, a
locked ``--out``, a rerun refused), 130 interrupted by Ctrl-C (SIGINT), 143 by SIGTERM, 129 by
SIGHUP. ``play`` hands over to :func:`hydrobs.viz.play.main_play`, ``sweep`` to
:func:`hydrobs.sweep.cli.run`.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Sequence


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"--jobs {text!r}: give a whole number >= 1 (the "
                                         "number of worker processes)")
    return n


def _rate(text: str) -> float:
    try:
        hz = float(text)
    except ValueError:
        hz = -1.0
    if not (hz >= 0.0) or hz == float("inf"):
        raise argparse.ArgumentTypeError(f"--runs-hz {text!r}: give a rate >= 0 in Hz (0 = "
                                         "keep every recorded sample)")
    return hz


def _cores() -> int:
    """Cores this process may run on (``os.sched_getaffinity``, else ``os.cpu_count``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _parser() -> argparse.ArgumentParser:
    from . import __version__
    p = argparse.ArgumentParser(prog="hydrobs", description="Observer-based control of robot "
                                "manipulators: reproduce the thesis's case studies.")
    p.add_argument("--version", action="version", version=f"hydrobs {__version__}")
    p.add_argument("--debug", action="store_true", help="show the traceback of a usage or I/O "
                   "error (otherwise one line)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.add_parser("list", help="list the chapters that can be reproduced")
    r = sub.add_parser("reproduce", help="run a chapter (or all) and write its metrics, tables, "
                       "figures and runs")
    r.add_argument("chapter", help="chapter id as shown by `hydrobs list` (e.g. ch3), or 'all'")
    r.add_argument("--quick", action="store_true", help="shortened horizons (for tests)")
    r.add_argument("--out", default="out", type=Path, help="output folder (default: out)")
    r.add_argument("--jobs", "-j", type=_positive_int, default=None, metavar="N",
                   help="worker processes (default: all cores; 1 = serially in this process)")
    r.add_argument("--runs-hz", type=_rate, default=None, metavar="HZ",
                   help="sample rate of the saved runs/*.npz (default 100; 0 = every recorded "
                   "sample; the metrics always use every sample)")
    r.add_argument("--no-progress", action="store_true", help="no progress lines")
    r.add_argument("--robustness", action="store_true", help="also run the chapter's "
                   "robustness study under real sensors (into DIR/<chapter>/robustness/)")
    r.add_argument("--force", action="store_true", help="replace an existing chapter folder "
                   "whole even if it holds another kind of run (--quick or not, another "
                   "hydrobs version, other overrides) or was not written by hydrobs")
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of a usage or I/O error")
    pl = sub.add_parser("play", help="3D playback of a saved run (Meshcat)")
    pl.add_argument("run", type=Path, help="a runs/*.npz file written by `hydrobs reproduce`")
    pl.add_argument("--speed", type=float, default=1.0, help="playback speed factor in [0.001, 1000] (default 1)")
    pl.add_argument("--html", type=Path, default=None,
                    help="write a self-contained HTML page instead of opening a viewer")
    pl.add_argument("--robot", default=None, metavar="NAME_OR_URDF",
                    help="robot to draw: a registered name or any URDF path (overrides the run "
                    "file's own, which may only name a registered robot or a URDF in its folder)")
    pl.add_argument("--host", default="127.0.0.1",
                    help="loopback address the viewer listens on (default 127.0.0.1)")
    pl.add_argument("--port", type=int, default=None,
                    help="viewer port (default: a free port the system picks)")
    from .sweep import cli as sweep_cli
    sweep_cli.add_parser(sub)
    return p


def _cmd_list() -> int:
    from .scenarios import registry
    chs = registry.chapters()
    errs = registry.import_errors()
    if not chs and not errs:
        print("no chapters registered yet (modules hydrobs.scenarios.ch*.py defining CHAPTER)")
        return 0
    for cid, ch in chs.items():
        line = f"{cid:8s} {ch.title}"
        print(line)
        if ch.description:
            print(f"{'':8s} {ch.description}")
    for mod, err in errs.items():
        last = err.strip().splitlines()[-1] if err.strip() else ""
        print(f"{mod:8s} (cannot be imported: {last})")
    return 0


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (its type's name when it has none)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _interrupt_line(exc: BaseException, out: Path) -> str:
    """The one stderr line of a run stopped by a signal."""
    from . import runner
    parts = [f"interrupted by {runner.signal_name(runner.signal_of(exc))}"]
    for cid, dest, n_ok, n in getattr(exc, "kept", []):
        parts.append(f"{cid}: {n_ok} of {n} jobs finished, partial output kept in {dest} "
                     f"(the previous {out / cid}, if any, is unchanged)")
    return "; ".join(parts) + "; rerun the same command to redo it"


def _claims_line(chapter_dir: Path) -> str | None:
    """The count of the thesis's claims in ``chapter_dir/metrics.json`` (None without one)."""
    import json

    from .report.claims import count_line
    try:
        return count_line(json.loads((chapter_dir / "metrics.json").read_text("utf-8")))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _cmd_reproduce(args, command: Sequence[str] | None = None) -> int:
    """``hydrobs reproduce``: usage and I/O errors as one line (exit 2; the traceback with
    ``--debug``), a signal (Ctrl-C, SIGTERM, SIGHUP) as one line (exit 128 + its number)."""
    from . import runner
    from .errors import HydrobsError
    try:
        with runner.stop_signals_raise():
            return _reproduce(args, command)
    except KeyboardInterrupt as exc:
        print(f"hydrobs reproduce: {_interrupt_line(exc, Path(args.out))}", file=sys.stderr)
        return 128 + runner.signal_of(exc)
    except (HydrobsError, OSError) as exc:
        if getattr(args, "debug", False):
            traceback.print_exc()
        print(f"hydrobs reproduce: {_one_line(exc)}", file=sys.stderr)
        return 2


def _reproduce(args, command) -> int:
    from .scenarios import registry
    chs = registry.chapters()
    errs = registry.import_errors()
    if args.chapter == "all":
        targets = list(chs.values())
        broken = dict(errs)
    elif args.chapter in chs:
        targets, broken = [chs[args.chapter]], {}
    elif args.chapter in errs:
        targets, broken = [], {args.chapter: errs[args.chapter]}
    else:
        print(f"hydrobs reproduce: no chapter {args.chapter!r}; available: "
              f"{', '.join(chs) or 'none'} (or 'all'); see `hydrobs list`", file=sys.stderr)
        return 2
    if not targets and not broken:
        print("hydrobs reproduce: no chapters registered yet; nothing to do", file=sys.stderr)
        return 0
    if getattr(args, "robustness", False):
        without = [c.id for c in targets if c.robustness_jobs is None]
        if args.chapter != "all" and without:
            print(f"hydrobs reproduce: chapter {args.chapter!r} has no robustness study; "
                  f"the chapters with one: {[c.id for c in chs.values() if c.robustness_jobs]}",
                  file=sys.stderr)
            return 2
        targets = [c if c.robustness_jobs is None else registry.with_robustness(c)
                   for c in targets]
    from . import runner
    out = Path(args.out)
    workers = args.jobs or _cores()
    jobbed = [c for c in targets if c.jobs is not None]
    # before anything runs: the paths, the lock, the rerun policy (hydrobs.runner)
    runner.check_output(out, [c.id for c in targets])
    with runner.output_lock(out):
        runner.check_rerun(out, [c.id for c in jobbed], quick=args.quick, force=args.force)
        summary: list[tuple[str, str, float, str]] = []
        for mod, err in broken.items():
            print(f"==> {mod}: cannot be imported\n{err}", file=sys.stderr)
            summary.append((mod, "FAILED (import)", 0.0, err.strip().splitlines()[-1]))
        for ch in [c for c in targets if c.jobs is None]:       # chapters without jobs
            print(f"==> {ch.id}: {ch.title}" + (" (quick)" if args.quick else ""),
                  file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            try:
                registry.run_chapter(ch, out, quick=args.quick, progress=not args.no_progress)
            except Exception as exc:  # one failing chapter must not stop the others
                traceback.print_exc()
                summary.append((ch.id, "FAILED", time.perf_counter() - t0,
                                f"{type(exc).__name__}: {exc}".splitlines()[0]))
                continue
            summary.append((ch.id, "ok", time.perf_counter() - t0, str(out / ch.id)))
        if jobbed:
            display = runner.make_display(not args.no_progress)
            hz = runner.RUNS_HZ if args.runs_hz is None else (args.runs_hz or None)
            summary += runner.reproduce(jobbed, out, quick=args.quick, workers=workers,
                                        display=display, runs_hz=hz, force=args.force,
                                        command=command)
    print("\nsummary:", file=sys.stderr)
    for cid, status, wall, info in summary:
        print(f"  {cid:8s} {status:16s} {wall:8.1f} s  {info}", file=sys.stderr)
        line = _claims_line(out / cid) if status == "ok" else None
        if line:
            print(f"  {'':8s} {line}", file=sys.stderr)
    failed = [s for s in summary if s[1] != "ok"]
    print(f"{len(summary) - len(failed)} ok, {len(failed)} failed", file=sys.stderr)
    return 1 if failed else 0


def _cmd_play(args) -> int:
    if not args.run.is_file():
        print(f"hydrobs play: no run file {str(args.run)!r}; give a runs/*.npz written by "
              "`hydrobs reproduce`", file=sys.stderr)
        return 2
    try:
        play = importlib.import_module("hydrobs.viz.play")
    except ModuleNotFoundError as exc:
        if exc.name in ("hydrobs.viz.play", "hydrobs.viz"):
            print("hydrobs play: the viewer (hydrobs.viz.play) is not available in this "
                  "installation", file=sys.stderr)
            return 2
        print(f"hydrobs play needs the optional package {exc.name!r}: pip install {exc.name}",
              file=sys.stderr)
        return 2
    main_play = getattr(play, "main_play", None)
    if main_play is None:
        print("hydrobs play: hydrobs.viz.play has no main_play(args)", file=sys.stderr)
        return 2
    rc = main_play(args)
    return int(rc or 0)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hydrobs`` command; returns the exit code."""
    parser = _parser()
    argv = list(argv) if argv is not None else sys.argv[1:]
    args = parser.parse_args(argv)
    if args.command == "list":
        return _cmd_list()
    if args.command == "reproduce":
        return _cmd_reproduce(args, ["hydrobs", *argv])
    if args.command == "play":
        return _cmd_play(args)
    if args.command == "sweep":
        from .sweep import cli as sweep_cli
        return sweep_cli.run(args)
    parser.print_help()
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
