"""Convergence of the reproduced tables in the plant's integration step.

Each chapter integrates its plant with fixed-step RK4 at the module constant ``DT_PLANT``
(read when a run starts). :func:`check` runs a chapter twice through the job runner, once as
it is and once with ``DT_PLANT`` divided by ``factor`` (an override of the constant in every
job, :mod:`hydrobs.runner`), and compares every number of its tables:
each statistic ``cases/<case>/controllers/<controller>/<signal>/<window>/<stat>`` of
``metrics.json``. The relative change of a cell is ``|b - a| / max(|a|, |b|)`` (0 when both
are below :data:`ZERO`); a table converges when its largest change is below
:data:`TOLERANCE`.

The recorded result (:data:`RECORD`, a JSON file shipped with the package, written by
``python -m hydrobs.scenarios.convergence CHAPTER... --write``) is what each chapter's
``tables.md`` quotes (:func:`statement`); the slow tests (``tests/test_convergence.py``) run
the check again.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterator, Mapping

__all__ = ["TOLERANCE", "RECORD", "plant_step_divided", "table_cells", "compare", "check",
           "statement", "main"]

#: largest relative change of a table metric that counts as converged
TOLERANCE = 0.01
#: cells whose magnitudes are both below this are equal (relative change 0)
ZERO = 1e-12
#: the recorded results, one entry per chapter
RECORD = Path(__file__).with_name("data") / "convergence.json"


@contextlib.contextmanager
def plant_step_divided(module, factor: float = 2.0) -> Iterator[float]:
    """Within the block, the chapter ``module``'s ``DT_PLANT`` is divided by ``factor``
    (restored on exit); yields the step used."""
    from ..errors import ParameterError
    if not hasattr(module, "DT_PLANT"):
        raise ParameterError(f"{module.__name__} has no DT_PLANT (its plant step) to refine")
    if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not factor >= 1.0:
        raise ParameterError(f"factor = {factor!r} must be a number >= 1 (the plant step is "
                             "divided by it)")
    old = module.DT_PLANT
    module.DT_PLANT = old / factor
    try:
        yield module.DT_PLANT
    finally:
        module.DT_PLANT = old


def table_cells(doc: Mapping[str, Any]) -> dict[str, float]:
    """Every statistic of our tables in a metrics document, keyed
    ``case/controller/signal/window/stat``."""
    out = {}
    for case, body in doc["cases"].items():
        for ctrl, sigs in body.get("controllers", {}).items():
            for sig, wins in sigs.items():
                for win, leaf in wins.items():
                    for stat, v in leaf.items():
                        if stat != "unit":
                            out[f"{case}/{ctrl}/{sig}/{win}/{stat}"] = float(v)
    return out


def compare(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict:
    """Relative changes between two metrics documents of the same chapter: the largest, its
    cell, the number of cells and the cells at or above :data:`TOLERANCE`."""
    from ..errors import ParameterError
    ca, cb = table_cells(a), table_cells(b)
    if set(ca) != set(cb):
        raise ParameterError(f"the two documents hold different tables: "
                             f"{sorted(set(ca) ^ set(cb))[:5]}")
    rel = {}
    for k, x in ca.items():
        y = cb[k]
        m = max(abs(x), abs(y))
        rel[k] = 0.0 if m < ZERO else abs(y - x) / m
    worst = max(rel, key=rel.get) if rel else None
    return {"cells": len(rel), "max_rel_change": rel[worst] if worst else 0.0,
            "worst_cell": worst, "worst_values": [ca[worst], cb[worst]] if worst else None,
            "over_tolerance": {k: v for k, v in sorted(rel.items()) if v >= TOLERANCE}}


def check(chapter_id: str, out_dir: str | Path, *, quick: bool = False,
          factor: float = 2.0, workers: int = 1, base: str | Path | None = None,
          display=None) -> dict:
    """Run chapter ``chapter_id`` at its plant step (into ``out_dir/base``, unless ``base``
    names the folder of such a run already made, e.g. ``out/ch3``) and at the step divided by
    ``factor`` (into ``out_dir/refined``), on ``workers`` processes through
    :func:`hydrobs.runner.reproduce` (the refined step is an override of the chapter module's
    ``DT_PLANT``), and :func:`compare` their tables."""
    from .. import runner
    from ..errors import ParameterError
    from .tables import load_metrics_json
    from ..scenarios import registry
    chapter = registry.get(chapter_id)
    module = importlib.import_module(chapter.run.__module__)
    out_dir = Path(out_dir)
    with plant_step_divided(module, factor) as dt_fine:     # checks the module and factor
        pass
    dt = module.DT_PLANT                                    # as the base run uses it
    base_dir = Path(base) if base is not None else out_dir / "base" / chapter_id
    if base is not None and not (base_dir / "metrics.json").is_file():
        raise ParameterError(f"base = {str(base_dir)!r} holds no metrics.json; give the folder "
                             f"of a `hydrobs reproduce {chapter_id}` run or leave base unset")
    runs = [("refined", {module.__name__: {"DT_PLANT": dt_fine}})]
    if base is None:
        runs.insert(0, ("base", None))
    for name, overrides in runs:
        # the check's own folders: a previous check (other factor or mode) is replaced whole
        rows = runner.reproduce([chapter], out_dir / name, quick=quick, workers=workers,
                                display=display, overrides=overrides, force=True)
        bad = [r for r in rows if r[1] != "ok"]
        if bad:
            raise RuntimeError(f"convergence check of {chapter_id}: the {name} run failed: "
                               f"{bad[0][3]}")
    a = load_metrics_json(base_dir / "metrics.json")
    b = load_metrics_json(out_dir / "refined" / chapter_id / "metrics.json")
    return {"chapter": chapter_id, "quick": bool(quick), "dt_plant_s": dt,
            "dt_plant_refined_s": dt_fine, **compare(a, b)}


def statement(chapter_id: str, *, quick: bool = False) -> str:
    """One line for ``tables.md``: the recorded convergence check of the chapter (or that
    none is recorded)."""
    try:
        rec = json.loads(RECORD.read_text(encoding="utf-8")).get(chapter_id)
    except (OSError, ValueError):
        rec = None
    if not rec:
        return (f"Convergence in the plant step: no check recorded (run `python -m "
                f"hydrobs.scenarios.convergence {chapter_id} --write`).\n")
    worst = rec["worst_cell"]
    verdict = ("below" if rec["max_rel_change"] < TOLERANCE else "NOT below")
    over = rec.get("over_tolerance") or {}
    detail = ""
    if over:
        who = sorted({k.split("/")[1] for k in over})
        detail = (f"; {len(over)} cells move by 1 % or more, all of them of "
                  f"{', '.join(who)}: those cells are one realization, not converged numbers")
    scope = " (recorded for the full-horizon runs; this is a quick run)" if quick else ""
    return (f"Convergence in the plant step{scope}: with the plant step halved "
            f"({rec['dt_plant_s']:g} s -> {rec['dt_plant_refined_s']:g} s) the largest change "
            f"of any of the {rec['cells']} table metrics is {100 * rec['max_rel_change']:.3g} % "
            f"(`{worst}`), {verdict} the {100 * TOLERANCE:g} % bound{detail}; hydrobs "
            f"{rec.get('hydrobs', '?')}, checked by `tests/test_convergence.py` (slow).\n")


def main(argv=None) -> int:
    """``python -m hydrobs.scenarios.convergence CHAPTER... [--quick] [--factor F] [--jobs N]
    [--base DIR] [--out DIR] [--write]``: run the check, print it as JSON, with ``--write``
    store it in :data:`RECORD`. ``--base DIR``: reuse ``DIR/<chapter>`` of a ``hydrobs
    reproduce`` run of this same version instead of running the base again. Exit code 1 when
    a chapter does not converge."""
    from .. import __version__, runner
    p = argparse.ArgumentParser(prog="python -m hydrobs.scenarios.convergence")
    p.add_argument("chapters", nargs="+")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--factor", type=float, default=2.0)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--base", type=Path, default=None,
                   help="the --out folder of a `hydrobs reproduce` run to compare against")
    p.add_argument("--out", type=Path, default=None, help="keep the runs here")
    p.add_argument("--write", action="store_true", help=f"record the result in {RECORD.name}")
    args = p.parse_args(argv)
    ok = True
    display = runner.make_display(True)
    for cid in args.chapters:
        with tempfile.TemporaryDirectory() as tmp:
            rec = check(cid, args.out / cid if args.out else Path(tmp), quick=args.quick,
                        factor=args.factor, workers=args.jobs, display=display,
                        base=args.base / cid if args.base else None)
        rec["hydrobs"] = __version__
        ok &= rec["max_rel_change"] < TOLERANCE
        print(json.dumps(rec, indent=2), flush=True)
        if args.write and not args.quick:
            data = json.loads(RECORD.read_text(encoding="utf-8")) if RECORD.exists() else {}
            data[cid] = rec
            RECORD.parent.mkdir(parents=True, exist_ok=True)
            RECORD.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n",
                              encoding="utf-8")
    return 0 if ok else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
