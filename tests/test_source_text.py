"""The package's source speaks of laws, not of the people or the tracker that made it: no team
roles, no issue numbers, no dated results in module docstrings (results belong in a run's
``tables.md``)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import hydrobs

SRC = Path(hydrobs.__file__).parent

#: phrases that name a team role or a tracker entry
FORBIDDEN = [
    re.compile(r"\b(estimation|control|simulation|hydraulics|lead|founding|QA)\s+engineer", re.I),
    re.compile(r"\b(reviewer|CEO|helper session|subagent)\b", re.I),
    re.compile(r"\bissues?\s*#?\d+\b", re.I),
    re.compile(r"(?:^|[\s(])#\d{1,5}(?=[\s).,:]|$)"),     # "#123", not "#222;" or "&#9679;"
]
#: a date, as results "measured on ..." carry them
DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")


def _sources():
    return sorted(p for p in SRC.rglob("*.py") if "__pycache__" not in p.parts)


def test_no_team_roles_or_issue_numbers_in_the_source():
    found = []
    for path in _sources():
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for rx in FORBIDDEN:
                if rx.search(line):
                    found.append(f"{path.relative_to(SRC)}:{lineno}: {line.strip()}")
    assert not found, "\n".join(found)


def test_no_dated_results_in_module_docstrings():
    found = []
    for path in _sources():
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        for lineno, line in enumerate(doc.splitlines(), 1):
            if DATE.search(line):
                found.append(f"{path.relative_to(SRC)} docstring line {lineno}: {line.strip()}")
    assert not found, "\n".join(found)


def test_the_patterns_catch_what_they_are_for():
    assert any(rx.search("the estimation engineer's cores") for rx in FORBIDDEN)
    assert any(rx.search("see issue 12") for rx in FORBIDDEN)
    assert any(rx.search("fixed in #123") for rx in FORBIDDEN)
    assert not any(rx.search("eq. 3.11 and x[12]") for rx in FORBIDDEN)
    assert not any(rx.search("color:#222; (on ? '&#9679; ' : '#999')") for rx in FORBIDDEN)
    assert DATE.search("full run, 2026-12-12")
