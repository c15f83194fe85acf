"""A small mutation tester for hydrobs's laws (``make mutation``; long: minutes per file).

Why not mutmut: mutmut 3 (3.8.1 checked) rewrites each function into a "trampoline" that
looks the active mutant up at call time, and it leaves decorated functions and module-level
constants alone. Every law of hydrobs is a decorated (``@jitable``, :mod:`hydrobs._jit`)
function that numba compiles, and the gains are module constants (``LEVANT_LAMBDAS``): on
``estimation/levant.py`` mutmut mutates only the wrappers ``levant_deriv``, ``levant_step``
and ``_as_gain``, not the law ``levant_rates``/``levant_update`` nor the gains (and a
trampoline could not be compiled by numba anyway). This tool is the plain version of the
idea, with the standard :mod:`ast` module:

1. parse a law file and enumerate single-point mutants (deterministic order):

   ``binop``     ``+`` <-> ``-``, ``*`` <-> ``/``, ``**`` -> ``*``, ``//`` -> ``/`` (not on
                 list or tuple operands: ``[None] * n``)
   ``compare``   a comparison negated (``<`` -> ``>=``, ``==`` -> ``!=``, ...)
   ``const``     a number ``c`` -> ``c * 1.5`` (floats; ``0.0`` -> ``1.0``), ``c + 1`` (ints)
   ``unary``     ``-x`` -> ``x``
   ``return``    ``return e`` -> ``return -e`` (numeric-looking ``e``)

   inside the bodies of the selected functions (all of the module by default) and in
   module-level numeric constants (``LEVANT_LAMBDAS = (...)``). Not mutated: docstrings,
   f-strings and messages, ``raise`` statements and input-validation guards (an ``if`` whose
   body only raises; tests/test_bad_inputs.py covers those), annotations, decorators;
2. write each mutant into a private copy of the package on a temporary ``PYTHONPATH`` (the
   sources under ``src/`` are never touched), with ``HYDROBS_JIT=0`` (the laws then run as
   the Python functions they are, no recompilation per mutant) and no bytecode cache;
3. run the file's mapped tests (``tools/mutation_targets.toml``) with ``pytest -x`` and a
   timeout; the mutant is *killed* when they fail, *survives* when they pass, and a timeout
   counts as detected but is listed apart.

Known equivalent mutants (a mutant that cannot change any result, with the reason) are
listed in the targets file and excluded from the score.

Output: JSON (per file: mutants, killed, timeouts, survived with line and description,
equivalent) and the score ``killed / (mutants - equivalent)``; ``--out`` also writes it to a
file. Examples::

    python tools/mutation.py                                   # every target file
    python tools/mutation.py --files estimation/levant.py --max 40
    python tools/mutation.py --sample 30 --seed 1 --out tools/mutation_results.json
    python tools/mutation.py --files estimation/eso.py --list  # enumerate, run nothing
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

try:
    import tomllib
except ImportError:  # pragma: no cover - Python < 3.11
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "hydrobs"
TARGETS = Path(__file__).resolve().with_name("mutation_targets.toml")

_BINOP_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
               ast.Pow: ast.Mult, ast.FloorDiv: ast.Div}
_CMP_NEG = {ast.Lt: ast.GtE, ast.GtE: ast.Lt, ast.Gt: ast.LtE, ast.LtE: ast.Gt,
            ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is,
            ast.In: ast.NotIn, ast.NotIn: ast.In}
_SYM = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**",
        ast.FloorDiv: "//", ast.Lt: "<", ast.GtE: ">=", ast.Gt: ">", ast.LtE: "<=",
        ast.Eq: "==", ast.NotEq: "!=", ast.Is: "is", ast.IsNot: "is not", ast.In: "in",
        ast.NotIn: "not in"}


@dataclass(frozen=True)
class Mutant:
    """One single-point mutant: the ``index``-th site of the file (enumeration order)."""

    file: str            # relative to src/hydrobs
    index: int
    line: int
    kind: str
    description: str
    function: str


def _is_number(node) -> bool:
    return (isinstance(node, ast.Constant) and isinstance(node.value, (int, float))
            and not isinstance(node.value, bool))


def _is_guard(stmt) -> bool:
    """``if cond: raise ...`` (an input-validation guard), no else branch."""
    return (isinstance(stmt, ast.If) and not stmt.orelse
            and all(isinstance(s, ast.Raise) for s in stmt.body))


def _numeric_return(e) -> bool:
    """A returned expression worth negating: arithmetic, a local name, a call of a lowercase
    function (not a record constructor such as ``ESOState(...)``, whose negation only raises)."""
    if isinstance(e, (ast.BinOp, ast.UnaryOp, ast.Name)):
        return True
    if isinstance(e, ast.Call):
        f = e.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) \
            else ""
        return bool(name) and name[0].islower() and name not in (
            "tuple", "list", "dict", "float", "int", "str", "bool", "range", "len")
    return False


class _Sites(ast.NodeVisitor):
    """Collect mutation sites as (node path, kind, description, line, function)."""

    def __init__(self, functions: set[str] | None) -> None:
        self.functions = functions
        self.sites = []
        self._fn = []

    # -- scope ---------------------------------------------------------------------------
    def visit_Module(self, node):
        for stmt in node.body:
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                self.visit(stmt)
            elif isinstance(stmt, (ast.Assign, ast.AnnAssign)) and self.functions is None:
                value = stmt.value
                if value is not None and all(
                        _is_number(n) or isinstance(n, (ast.Tuple, ast.List, ast.UnaryOp,
                                                        ast.USub, ast.Load))
                        for n in ast.walk(value)):
                    self._fn.append("<module>")
                    self._expr(value)
                    self._fn.pop()

    def visit_ClassDef(self, node):
        self._fn.append(node.name)
        for stmt in node.body:
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                self.visit(stmt)
        self._fn.pop()

    def visit_FunctionDef(self, node):
        name = ".".join(self._fn + [node.name])
        selected = self.functions is None or node.name in self.functions or name in \
            self.functions
        self._fn.append(node.name)
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            body = body[1:]
        for stmt in body:
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                self.visit(stmt)
            elif selected:
                self._stmt(stmt)
        self._fn.pop()

    visit_AsyncFunctionDef = visit_FunctionDef

    def _stmt(self, stmt):
        if isinstance(stmt, (ast.Raise, ast.Assert, ast.Import, ast.ImportFrom)) \
                or _is_guard(stmt):
            return
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            self.visit(stmt)
            return
        for field, value in ast.iter_fields(stmt):
            if field in ("annotation", "returns", "decorator_list", "type_comment"):
                continue
            for child in (value if isinstance(value, list) else [value]):
                if isinstance(child, ast.stmt):
                    self._stmt(child)
                elif isinstance(child, ast.AST):
                    self._expr(child)
        if isinstance(stmt, ast.Return) and stmt.value is not None \
                and _numeric_return(stmt.value):
            self._add(stmt, "return", f"return {ast.unparse(stmt.value)[:40]} -> return -(...)")
        if isinstance(stmt, ast.AugAssign) and type(stmt.op) in _BINOP_SWAP \
                and not isinstance(stmt.value, (ast.List, ast.ListComp, ast.Tuple)):
            new = _BINOP_SWAP[type(stmt.op)]
            self._add(stmt, "binop", f"{_SYM[type(stmt.op)]}= -> {_SYM[new]}=")

    def _expr(self, node):
        if isinstance(node, (ast.JoinedStr, ast.Lambda)) or isinstance(node, ast.expr_context):
            return
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOP_SWAP \
                and not isinstance(node.left, (ast.List, ast.ListComp, ast.Tuple)):
            new = _BINOP_SWAP[type(node.op)]
            self._add(node, "binop", f"{_SYM[type(node.op)]} -> {_SYM[new]} in "
                                     f"{ast.unparse(node)[:50]}")
        elif isinstance(node, ast.Compare):
            for i, op in enumerate(node.ops):
                if type(op) in _CMP_NEG:
                    self._add(node, "compare",
                              f"{_SYM[type(op)]} -> {_SYM[_CMP_NEG[type(op)]]} in "
                              f"{ast.unparse(node)[:50]}", i)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            self._add(node, "unary", f"-x -> x in {ast.unparse(node)[:50]}")
        elif _is_number(node):
            c = node.value
            new = (c + 1) if isinstance(c, int) else (c * 1.5 if c != 0.0 else 1.0)
            self._add(node, "const", f"{c!r} -> {new!r}")
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.AST):
                self._expr(child)

    def _add(self, node, kind, desc, sub=0):
        self.sites.append((node, kind, desc, getattr(node, "lineno", 0), sub,
                           ".".join(self._fn)))


def _apply(node, kind, sub):
    """Mutate ``node`` in place (it belongs to a deep copy of the tree)."""
    if kind == "binop":
        node.op = _BINOP_SWAP[type(node.op)]()
        return node
    if kind == "compare":
        node.ops[sub] = _CMP_NEG[type(node.ops[sub])]()
        return node
    if kind == "const":
        c = node.value
        node.value = (c + 1) if isinstance(c, int) else (c * 1.5 if c != 0.0 else 1.0)
        return node
    raise AssertionError(kind)  # pragma: no cover


class _Replace(ast.NodeTransformer):
    def __init__(self, target, kind):
        self.target = target
        self.kind = kind

    def visit_UnaryOp(self, node):
        self.generic_visit(node)
        if node is self.target and self.kind == "unary":
            return node.operand
        return node

    def visit_Return(self, node):
        self.generic_visit(node)
        if node is self.target and self.kind == "return":
            node.value = ast.UnaryOp(op=ast.USub(), operand=node.value)
        return node


def enumerate_mutants(rel: str, functions=None) -> tuple[ast.Module, list]:
    src = (PKG / rel).read_text()
    tree = ast.parse(src)
    v = _Sites(set(functions) if functions else None)
    v.visit(tree)
    return tree, v.sites


def mutant_source(tree: ast.Module, sites: list, index: int) -> str:
    """Source of the file with site ``index`` mutated (the tree itself is not changed)."""
    memo = {}
    new_tree = copy.deepcopy(tree, memo)
    node, kind, _, _, sub, _ = sites[index]
    target = memo[id(node)]
    if kind in ("unary", "return"):
        new_tree = _Replace(target, kind).visit(new_tree)
    else:
        _apply(target, kind, sub)
    ast.fix_missing_locations(new_tree)
    return ast.unparse(new_tree) + "\n"


def _load_targets(path: Path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def _select(n: int, max_n: int | None, sample: int | None, seed: int) -> list[int]:
    idx = list(range(n))
    if sample is not None and sample < n:
        idx = sorted(random.Random(f"{seed}").sample(idx, sample))
    if max_n is not None:
        idx = idx[:max_n]
    return idx


def _run_tests(tests: list[str], env: dict, timeout: float) -> tuple[str, float]:
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
           "--no-header", *tests]
    t0 = time.monotonic()
    try:
        p = subprocess.run(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.monotonic() - t0
    # 0: all passed (mutant survived); 5: no test collected (a mapping error, not a kill)
    if p.returncode == 5:
        raise SystemExit(f"no tests collected for {tests}: fix tools/mutation_targets.toml")
    return ("survived" if p.returncode == 0 else "killed"), time.monotonic() - t0


def _totals(result: dict) -> None:
    for rec in result["files"].values():
        denom = rec["mutants"] - len(rec["equivalent"])
        rec["score"] = round((rec["killed"] + rec["timeouts"]) / denom, 4) if denom else None
    tot = {k: sum(r[k] for r in result["files"].values())
           for k in ("mutants", "killed", "timeouts")}
    tot["equivalent"] = sum(len(r["equivalent"]) for r in result["files"].values())
    tot["survived"] = sum(len(r["survived"]) for r in result["files"].values())
    denom = tot["mutants"] - tot["equivalent"]
    tot["score"] = round((tot["killed"] + tot["timeouts"]) / denom, 4) if denom else None
    result["total"] = tot


def merge(paths: list[Path], equivalent: dict) -> dict:
    """Combine result files; per file and mutant index the later run wins (a re-run of the
    survivors after new tests replaces their outcome). Survivors listed in ``equivalent``
    are moved there."""
    files: dict = {}
    for path in paths:
        res = json.loads(Path(path).read_text())
        for rel, rec in res["files"].items():
            cur = files.setdefault(rel, {"tests": rec["tests"], "sites": rec["sites"],
                                         "outcome": {}})
            cur["tests"], cur["sites"] = rec["tests"], rec["sites"]
            for i in rec.get("killed_idx", []):
                cur["outcome"][i] = ("killed", None)
            for i in rec.get("timeout_idx", []):
                cur["outcome"][i] = ("timeout", None)
            for e in rec["survived"] + rec["equivalent"]:
                e = {k: v for k, v in e.items() if k != "why"}
                cur["outcome"][e["index"]] = ("survived", e)
    out = {"tool": "tools/mutation.py", "merged": [Path(p).name for p in paths], "files": {}}
    for rel, cur in files.items():
        rec = {"tests": cur["tests"], "sites": cur["sites"], "mutants": len(cur["outcome"]),
               "killed": 0, "timeouts": 0, "equivalent": [], "survived": [],
               "killed_idx": [], "timeout_idx": []}
        for i in sorted(cur["outcome"]):
            status, e = cur["outcome"][i]
            if status == "killed":
                rec["killed"] += 1
                rec["killed_idx"].append(i)
            elif status == "timeout":
                rec["timeouts"] += 1
                rec["timeout_idx"].append(i)
            else:
                why = equivalent.get((rel, e["line"], e["description"]))
                (rec["equivalent"] if why else rec["survived"]).append(
                    {**e, "why": why} if why else e)
        out["files"][rel] = rec
    _totals(out)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--targets", type=Path, default=TARGETS, help="targets TOML file")
    ap.add_argument("--files", nargs="*", help="files (relative to src/hydrobs) to mutate; "
                                                "default: every target")
    ap.add_argument("--max", type=int, default=None, help="at most N mutants per file "
                                                           "(the first N of the selection)")
    ap.add_argument("--sample", type=int, default=None,
                    help="a deterministic random sample of N mutants per file (see --seed)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", nargs="*", type=int, help="run only these mutant indices")
    ap.add_argument("--list", action="store_true", help="list the mutants, run nothing")
    ap.add_argument("--timeout-factor", type=float, default=4.0,
                    help="timeout = factor * baseline test time + 20 s")
    ap.add_argument("--out", type=Path, help="also write the JSON result here")
    ap.add_argument("--merge", nargs="+", type=Path,
                    help="run nothing: merge these result files (later runs win per mutant)")
    args = ap.parse_args(argv)

    targets = _load_targets(args.targets)
    if args.merge:
        eq = {(e["file"], e["line"], e["description"]): e["why"]
              for e in targets.get("equivalent", [])}
        text = json.dumps(merge(args.merge, eq), indent=1)
        print(text)
        if args.out:
            args.out.write_text(text + "\n")
        return 0
    files = targets["file"]
    chosen = args.files or list(files)
    unknown = [f for f in chosen if f not in files]
    if unknown:
        ap.error(f"{unknown} have no entry in {args.targets.name}; known: {list(files)}")
    equivalent = {(e["file"], e["line"], e["description"]): e["why"]
                  for e in targets.get("equivalent", [])}

    result = {"tool": "tools/mutation.py", "seed": args.seed, "sample": args.sample,
              "max": args.max, "files": {}}
    work = Path(tempfile.mkdtemp(prefix="hydrobs-mut-"))
    try:
        if not args.list:
            shutil.copytree(PKG, work / "src" / "hydrobs",
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            os.symlink(ROOT / "robots", work / "robots")   # robot.py finds ../../robots
            env = dict(os.environ, PYTHONPATH=str(work / "src"), HYDROBS_JIT="0",
                       PYTHONDONTWRITEBYTECODE="1", MPLBACKEND="Agg")
            where = subprocess.run([sys.executable, "-c", "import hydrobs; print(hydrobs.__file__)"],
                                   env=env, cwd=ROOT, capture_output=True, text=True)
            if str(work) not in where.stdout:
                raise SystemExit(f"the package copy is not the one imported: {where.stdout}"
                                 f"{where.stderr}")
        for rel in chosen:
            spec = files[rel]
            tree, sites = enumerate_mutants(rel, spec.get("functions"))
            idx = args.only if args.only is not None else _select(len(sites), args.max,
                                                                   args.sample, args.seed)
            if args.list:
                for i in idx:
                    _, kind, desc, line, _, fn = sites[i]
                    print(f"{rel}:{line} #{i} [{fn}] {kind}: {desc}")
                continue
            tests = spec["tests"]
            dest = work / "src" / "hydrobs" / rel
            original = dest.read_text()
            status, base = _run_tests(tests, env, 1800.0)
            if status != "survived":
                raise SystemExit(f"{rel}: the mapped tests fail on the unmutated package "
                                 f"({tests}); fix them before mutation testing")
            timeout = args.timeout_factor * base + 20.0
            rec = {"tests": tests, "sites": len(sites), "mutants": 0, "killed": 0,
                   "timeouts": 0, "equivalent": [], "survived": [], "baseline_s": round(base, 1),
                   "killed_idx": [], "timeout_idx": []}
            for i in idx:
                _, kind, desc, line, _, fn = sites[i]
                entry = {"index": i, "line": line, "function": fn, "kind": kind,
                         "description": desc}
                dest.write_text(mutant_source(tree, sites, i))
                try:
                    status, _ = _run_tests(tests, env, timeout)
                finally:
                    dest.write_text(original)
                rec["mutants"] += 1
                why = equivalent.get((rel, line, desc))
                if status == "killed":
                    rec["killed"] += 1
                    rec["killed_idx"].append(i)
                elif status == "timeout":
                    rec["timeouts"] += 1
                    rec["timeout_idx"].append(i)
                elif why is not None:
                    rec["equivalent"].append({**entry, "why": why})
                else:
                    rec["survived"].append(entry)
                print(f"{rel}:{line} #{i} {kind}: {desc} -> "
                      f"{'equivalent' if status == 'survived' and why else status}",
                      file=sys.stderr, flush=True)
            n_eq = len(rec["equivalent"])
            denom = rec["mutants"] - n_eq
            rec["score"] = round((rec["killed"] + rec["timeouts"]) / denom, 4) if denom else None
            result["files"][rel] = rec
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.list:
        return 0
    _totals(result)
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
