"""The ``hydrobs`` command (also ``python -m hydrobs``).

::

    hydrobs list                                   chapters available to reproduce
    hydrobs reproduce <chapter|all> [--quick] [--out DIR] [--no-progress]
    hydrobs play RUN.npz [--speed S] [--html OUT.html]

``reproduce`` writes ``DIR/<chapter>/{metrics.json, tables.md, figures/*.png, runs/*.npz}``
through each chapter's run function (see :mod:`hydrobs.scenarios.registry`), shows progress on
the terminal and prints a summary. Exit codes: 0 all chapters succeeded, 1 at least one
failed (under ``all`` the others still run), 2 usage error (unknown chapter, missing file),
130 interrupted. ``play`` hands over to :func:`hydrobs.viz.play.main_play`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import traceback
from pathlib import Path
from typing import Sequence


def _parser() -> argparse.ArgumentParser:
    from . import __version__
    p = argparse.ArgumentParser(prog="hydrobs", description="Observer-based control of robot "
                                "manipulators: reproduce the thesis's case studies.")
    p.add_argument("--version", action="version", version=f"hydrobs {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.add_parser("list", help="list the chapters that can be reproduced")
    r = sub.add_parser("reproduce", help="run a chapter (or all) and write its metrics, tables, "
                       "figures and runs")
    r.add_argument("chapter", help="chapter id as shown by `hydrobs list` (e.g. ch3), or 'all'")
    r.add_argument("--quick", action="store_true", help="shortened horizons (for tests)")
    r.add_argument("--out", default="out", type=Path, help="output folder (default: out)")
    r.add_argument("--no-progress", action="store_true", help="no progress lines")
    pl = sub.add_parser("play", help="3D playback of a saved run (Meshcat)")
    pl.add_argument("run", type=Path, help="a runs/*.npz file written by `hydrobs reproduce`")
    pl.add_argument("--speed", type=float, default=1.0, help="playback speed factor (default 1)")
    pl.add_argument("--html", type=Path, default=None,
                    help="write a self-contained HTML page instead of opening a viewer")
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


def _cmd_reproduce(args) -> int:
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
    out = Path(args.out)
    summary: list[tuple[str, str, float, str]] = []
    for mod, err in broken.items():
        print(f"==> {mod}: cannot be imported\n{err}", file=sys.stderr)
        summary.append((mod, "FAILED (import)", 0.0, err.strip().splitlines()[-1]))
    for ch in targets:
        print(f"==> {ch.id}: {ch.title}" + (" (quick)" if args.quick else ""), file=sys.stderr,
              flush=True)
        t0 = time.perf_counter()
        try:
            registry.run_chapter(ch, out, quick=args.quick, progress=not args.no_progress)
        except KeyboardInterrupt:
            print(f"==> {ch.id}: interrupted", file=sys.stderr)
            return 130
        except Exception as exc:  # one failing chapter must not stop the others
            traceback.print_exc()
            summary.append((ch.id, "FAILED", time.perf_counter() - t0,
                            f"{type(exc).__name__}: {exc}".splitlines()[0]))
            continue
        summary.append((ch.id, "ok", time.perf_counter() - t0, str(out / ch.id)))
    print("\nsummary:", file=sys.stderr)
    for cid, status, wall, info in summary:
        print(f"  {cid:8s} {status:16s} {wall:8.1f} s  {info}", file=sys.stderr)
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
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.command == "list":
        return _cmd_list()
    if args.command == "reproduce":
        return _cmd_reproduce(args)
    if args.command == "play":
        return _cmd_play(args)
    parser.print_help()
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
