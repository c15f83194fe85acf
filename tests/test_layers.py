"""The layers of docs/ARCHITECTURE.md ("Layers": each imports only layers above it), checked on
the source: no scenario module imports ``hydrobs.report`` (the scenarios name their reports by
reference, resolved by the CLI layer), and the plants, observers and controllers import neither
the simulator, the scenarios nor the report. Every module is parsed (ast), so an import inside
a function counts too; the hooks every chapter declares resolve to callables."""

from __future__ import annotations

import ast
import pickle
from pathlib import Path

import pytest

import hydrobs

SRC = Path(hydrobs.__file__).resolve().parent

#: scenario modules that still import hydrobs.report, owned elsewhere and reported: remove an
#: entry once its import is gone (the test below fails until then, so none stays stale)
KNOWN_SCENARIO_REPORT_IMPORTS: set = set()


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names; relative imports resolved against its
    package), at module level or inside functions and classes. ``from X import y`` counts as
    X and X.y (y may be a submodule)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


def _violations(folder: str, forbidden: tuple[str, ...]) -> dict[str, list[str]]:
    bad = {}
    for path in sorted((SRC / folder).rglob("*.py")):
        hits = sorted(m for m in imported_modules(path)
                      if any(m == f or m.startswith(f + ".") for f in forbidden))
        if hits:
            bad[path.relative_to(SRC).as_posix()] = hits
    return bad


def test_the_import_parser_sees_relative_and_nested_imports():
    mods = imported_modules(SRC / "scenarios" / "registry.py")
    assert "hydrobs.errors" in mods             # `from ..errors import ParameterError`
    assert "hydrobs.runner" in mods             # `from ..runner import ...` inside a function


def test_no_scenario_module_imports_the_report():
    bad = _violations("scenarios", ("hydrobs.report",))
    assert set(bad) == KNOWN_SCENARIO_REPORT_IMPORTS, bad


@pytest.mark.parametrize("layer", ["plants", "estimation", "control"])
def test_models_and_laws_import_neither_sim_scenarios_nor_report(layer):
    bad = _violations(layer, ("hydrobs.sim", "hydrobs.scenarios", "hydrobs.report"))
    assert not bad, bad


def test_every_chapter_hook_resolves_to_a_callable():
    from hydrobs.runner import resolve_hook
    from hydrobs.scenarios import registry
    chapters = registry.chapters()
    assert not registry.import_errors()
    assert {"ch2", "ch3", "ch4", "ch5"} <= set(chapters)
    for cid, ch in chapters.items():
        assert callable(ch.run) and callable(ch.jobs), cid
        for attr in ("report", "robustness_report"):
            hook = getattr(ch, attr)
            if hook is None:
                continue
            assert isinstance(hook, str) and hook.startswith("hydrobs.report.chapters."), (
                cid, attr, hook)                # declared by reference, not imported
            assert callable(resolve_hook(hook)), (cid, attr, hook)
        if ch.robustness_report is not None:
            combined = registry.with_robustness(ch).report
            assert callable(pickle.loads(pickle.dumps(combined)))    # runs in a worker


def test_a_bad_hook_names_itself():
    from hydrobs.errors import ParameterError
    from hydrobs.runner import resolve_hook
    from hydrobs.scenarios.registry import Chapter
    with pytest.raises(ParameterError, match="module:function"):
        resolve_hook("hydrobs.report.chapters.ch3")
    with pytest.raises(ParameterError, match="no callable 'nope'"):
        resolve_hook("hydrobs.report.chapters.ch3:nope")
    with pytest.raises(ParameterError, match="does not import"):
        resolve_hook("hydrobs.report.chapters.nope:report")
    with pytest.raises(ParameterError, match="report must be callable or a 'module:function'"):
        Chapter(id="x", title="x", jobs=lambda quick=False: [], report="not a hook")
    # a chapter with jobs and a report hook needs no run: its jobs run serially, then the hook
    ch = Chapter(id="x", title="x", jobs=lambda quick=False: [],
                 report="hydrobs.report.chapters.ch3:report")
    assert callable(ch.run)
