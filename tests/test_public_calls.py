"""Every public callable of the law layers (estimation, control, actuators, sim: the names in
each module's ``__all__``) is used by some test: called, subclassed, or checked with
isinstance. A public name no test touches is a law or a contract that nothing pins."""

from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

import pytest

LAYERS = ("estimation", "control", "actuators", "sim")
TESTS = Path(__file__).resolve().parent


def public_callables() -> list[tuple[str, str]]:
    out = []
    for pkg in LAYERS:
        top = importlib.import_module(f"hydrobs.{pkg}")
        mods = [top] + [importlib.import_module(f"hydrobs.{pkg}.{i.name}")
                        for i in pkgutil.iter_modules(top.__path__)]
        for mod in mods:
            for name in getattr(mod, "__all__", ()):
                obj = getattr(mod, name, None)
                if callable(obj) and not (isinstance(obj, type)
                                          and issubclass(obj, BaseException)):
                    out.append((mod.__name__, name))
    return sorted(set(out))


def used(name: str, text: str) -> bool:
    n = re.escape(name)
    return bool(re.search(rf"\b{n}\s*[(.]|class \w+\([^)]*\b{n}\b|isinstance\([^)]*\b{n}\b",
                          text))


def test_every_public_callable_of_the_law_layers_is_used_by_a_test():
    text = "\n".join(p.read_text(encoding="utf-8") for p in TESTS.glob("*.py")
                     if p.name != Path(__file__).name)
    names = public_callables()
    assert len(names) > 150
    missing = [f"{m}.{n}" for m, n in names if not used(n, text)]
    assert missing == [], f"public names no test uses: {missing}"


@pytest.mark.parametrize("snippet,ok", [("foo(1)", True), ("x.foo.bar()", True),
                                        ("class A(Base, foo):", True),
                                        ("isinstance(x, foo)", True), ("# foo only", False),
                                        ("foobar(1)", False)])
def test_the_use_check_itself(snippet, ok):
    assert used("foo", snippet) is ok
