"""Griffe extension for the documentation build: reads hydrobs's docstrings as they are written.

hydrobs's docstrings are plain-text numpy style with Sphinx roles; mkdocstrings renders them as
Markdown. This extension changes only the rendered text (never the sources), in three ways:

* Sphinx roles (``:func:`simulate```, ``:class:`~hydrobs.sim.SimResult```, ...) become inline
  code wrapped in an *optional* cross-reference: a link when the name resolves in the documented
  API (in the object's scope, as Sphinx would), plain code otherwise, never a build warning.
* Brackets that Markdown would read as a link or a reference (``[-u_max, u_max] [V]``,
  ``[10, -20](1 - e^-t)``: intervals and units, the house notation) are escaped outside code.
* Prose written after the last item of a numpy section (Parameters, Attributes, Returns, ...)
  would be parsed as more items and lost; it is put under a "Notes" heading instead.
"""

from __future__ import annotations

import re

import griffe

_ROLE = re.compile(r":(?:py:)?(?P<role>func|class|meth|mod|attr|data|obj|exc|const|ref)"
                   r":`(?P<target>[^`]+)`")
_TOKEN = re.compile(_ROLE.pattern + r"|(?P<ticks>`+)(?:.|\n)*?(?<!`)(?P=ticks)(?!`)")
_LINK_LIKE = re.compile(r"\]( ?)([\[(])")
_DASHES = re.compile(r"^-{3,}\s*$")
_ITEM_SECTIONS = {"parameters", "other parameters", "attributes", "returns", "yields",
                  "receives", "raises", "warns", "methods", "functions", "classes", "modules"}


def _role_target(obj: griffe.Object, target: str) -> tuple[str, str]:
    """(identifier, shown text) of a Sphinx role's target, resolved in ``obj``'s scope."""
    text = target.strip()
    if "<" in text and text.endswith(">"):          # :func:`shown <target>`
        shown, _, text = text[:-1].partition("<")
        shown = shown.strip()
    else:
        shown = None
    short = text.startswith("~")
    path = text.lstrip("~.").strip()
    if shown is None:
        shown = path.rsplit(".", 1)[-1] if short else path
    shown = shown.rstrip("()")
    head, _, rest = path.partition(".")
    ident = path
    if not path.startswith("hydrobs."):
        try:
            ident = obj.resolve(head) + ("." + rest if rest else "")
        except Exception:                            # unresolved: stays plain code
            ident = path
    return ident.rstrip("()"), shown


def _roles_and_brackets(obj: griffe.Object, text: str) -> str:
    out, pos = [], 0
    for m in _TOKEN.finditer(text):
        out.append(_LINK_LIKE.sub(r"]\1\\\2", text[pos:m.start()]))
        if m.group("target") is not None:
            ident, shown = _role_target(obj, m.group("target"))
            out.append(f'<autoref identifier="{ident}" optional><code>{shown}</code></autoref>')
        else:
            out.append(m.group(0))                   # a code span: as written
        pos = m.end()
    out.append(_LINK_LIKE.sub(r"]\1\\\2", text[pos:]))
    return "".join(out)


def _notes_after_items(text: str) -> str:
    """Insert a "Notes" heading before prose that follows the items of a numpy section."""
    lines = text.split("\n")
    out: list[str] = []
    section = None
    for i, line in enumerate(lines):
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if nxt and _DASHES.match(nxt) and line.strip():
            section = line.strip().lower()
        elif (section in _ITEM_SECTIONS and line and not line[0].isspace()
              and not _DASHES.match(line) and i > 0 and not lines[i - 1].strip()
              and not (nxt.startswith(" ") and nxt.strip())):
            out.extend(["Notes", "-----"])
            section = "notes"
        out.append(line)
    return "\n".join(out)


class HydrobsDocstrings(griffe.Extension):
    """Rewrites each docstring's text once the whole package is loaded (names then resolve)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        seen: set[int] = set()

        def walk(obj: griffe.Object) -> None:
            if id(obj) in seen:
                return
            seen.add(id(obj))
            if obj.docstring is not None:
                obj.docstring.value = _notes_after_items(
                    _roles_and_brackets(obj, obj.docstring.value))
            for member in obj.members.values():
                if not member.is_alias:
                    walk(member)

        walk(pkg)
