"""The ``hydrobs sweep`` command (also ``python -m hydrobs.sweep``).

::

    hydrobs sweep SPEC.toml [--executor serial|processes|dask] [--scheduler ADDR] [--jobs N]
                            [--out DIR] [--retry-failed] [--check] [--report] [--no-progress]
    hydrobs sweep --params BUILDER          the parameters a builder takes (names, units, ranges)

A builder or metric module (``"module:function"``) next to the spec file is importable (the
spec's folder is put on the path of this process and of the workers it starts; workers of a
remote Dask cluster need the module installed). The spec is checked completely before any
run: an unknown parameter name or a bad range is one line on stderr naming it (and listing
the valid names) and exit code 2. ``--check`` stops
there and prints the plan; ``--report`` only redraws the exports, figures and tables from the
store. Output folder (default ``out/sweeps/<name>``): ``sweep.sqlite`` (the store),
``results.csv``, ``results.parquet``, ``figures/``, ``quantiles.md``, ``runs/`` (kept runs),
``manifest.json`` (written last). Exit codes: 0 the sweep is complete (diverged and failed
runs are results, stored as rows), 1 an unexpected error, 2 a usage or spec error, 130
interrupted (Ctrl-C, SIGTERM; rerun the same command to resume).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

__all__ = ["add_parser", "run", "main"]


def _configure(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("spec", nargs="?", help="sweep spec (TOML), e.g. examples/sweeps/ch3.toml")
    p.add_argument("--executor", choices=("serial", "processes", "dask"), default="processes",
                   help="where the runs execute (default: processes, all cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="Dask scheduler address tcp://HOST:PORT (with --executor dask; default: "
                        "a local cluster)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes (default: all cores)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default: out/sweeps/<spec name>)")
    p.add_argument("--retry-failed", action="store_true",
                   help="run the stored failed runs again")
    p.add_argument("--check", action="store_true", help="check the spec, print the plan, stop")
    p.add_argument("--report", action="store_true",
                   help="only redraw exports, figures and tables from the store")
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    p.add_argument("--params", metavar="BUILDER", default=None,
                   help="print the parameters of a builder (ch2, ch3, ch5 or module:function)")
    return p


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to an argparse ``subparsers`` object; returns its parser
    (dispatch with :func:`run`)."""
    p = subparsers.add_parser("sweep", help="run a parameter sweep or Monte Carlo study from "
                              "a spec (TOML) into a store; resumable",
                              description="Run the runs of a sweep spec on an executor and "
                              "keep every result in a store (see hydrobs.sweep).")
    return _configure(p)


def _err(msg: str) -> int:
    print(f"hydrobs sweep: {msg}", file=sys.stderr)
    return 2


def run(args) -> int:
    """Execute the ``sweep`` subcommand for parsed ``args``; returns the exit code."""
    from ..errors import ParameterError
    from .params import describe
    if args.params is not None:
        from .builders import resolve_builder
        try:
            table = resolve_builder(args.params).table()
        except ParameterError as exc:
            return _err(str(exc).splitlines()[0])
        print("(undeclared: any name is passed through)" if table is None else describe(table))
        return 0
    if not args.spec:
        return _err("give a spec file (SPEC.toml), or --params BUILDER")
    from .runner import SweepInterrupted, default_out, make_report, run_sweep
    from .spec import load_spec
    spec_dir = str(Path(args.spec).resolve().parent)
    if spec_dir not in sys.path:        # a builder module beside the spec is importable, in
        sys.path.insert(0, spec_dir)    # this process and in the workers it starts
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [spec_dir] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))
    try:
        spec = load_spec(args.spec)
        tasks = spec.tasks()
    except (ParameterError, ImportError) as exc:
        return _err(str(exc).splitlines()[0])
    out = args.out if args.out is not None else default_out(spec)
    if args.check:
        from .store import Store
        stored = 0
        if (out / "sweep.sqlite").is_file():
            with Store(out / "sweep.sqlite", readonly=True) as st:
                stored = len({t.id for t in tasks} & st.stored())
        print(f"{spec.source}: ok; builder {spec.builder}; {len(tasks)} runs = "
              f"{spec.space.n} draws x {spec.space.n_grid} grid points; metrics "
              f"{', '.join(spec.metrics)}; {stored} already stored in {out}")
        return 0
    if args.report:
        from .store import Store
        if not (out / "sweep.sqlite").is_file():
            return _err(f"no store {out / 'sweep.sqlite'}; run the sweep first")
        mine = {t.id for t in tasks}
        with Store(out / "sweep.sqlite") as st:
            st.to_csv(out / "results.csv", sweep=spec.name, runs=mine)
            try:
                st.to_parquet(out / "results.parquet", sweep=spec.name, runs=mine)
            except ImportError as exc:
                print(f"hydrobs sweep: {exc}", file=sys.stderr)
            rep = make_report(st, spec, out, mine)
        for kind, items in rep.items():
            for it in items:
                print(f"{kind}: {it}")
        return 0
    try:
        res = run_sweep(spec, executor=args.executor, jobs=args.jobs, scheduler=args.scheduler,
                        out=out, progress=not args.no_progress, retry_failed=args.retry_failed)
    except SweepInterrupted:
        return 130
    except KeyboardInterrupt:
        return 130
    except (ParameterError, ImportError) as exc:
        return _err(str(exc).splitlines()[0])
    for w in res.files.get("report", {}).get("wins", []):
        print(f"{w['a']} beats {w['b']} on {w['metric']} in {w['a_better']} of {w['pairs']} "
              f"pairs ({w['b_better']} the other way, {w['equal']} equal, {w['not_ok']} with a "
              f"run not ok)")
    print(f"{res.out}: {res.counts.get('ok', 0)} ok, {res.counts.get('diverged', 0)} diverged, "
          f"{res.counts.get('failed', 0)} failed")
    return 0


def main(argv=None) -> int:
    """``python -m hydrobs.sweep SPEC.toml ...``."""
    p = _configure(argparse.ArgumentParser(prog="python -m hydrobs.sweep",
                                           description="Run a hydrobs sweep spec."))
    return run(p.parse_args(argv))
