"""The documentation site builds in strict mode (a broken link or cross-reference, a page missing
from the nav or a nav entry without a page fails), and every public module has an API page.
The build needs the ``docs`` extra (``pip install -e ".[docs]"``); without mkdocs it is skipped."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"
SRC = ROOT / "src" / "hydrobs"


def _public_modules() -> set[str]:
    out = set()
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts[-1] == "__main__" or any(p.startswith("_") for p in parts):
            continue
        out.add(".".join(parts))
    return out


def test_every_public_module_has_an_api_entry():
    documented = set()
    for page in API.glob("*.md"):
        documented |= set(re.findall(r"^::: *([\w.]+)", page.read_text(), flags=re.M))
    missing = sorted(_public_modules() - documented)
    assert not missing, f"public modules without a '::: module' entry in docs/api/*.md: {missing}"
    unknown = sorted(documented - _public_modules())
    assert not unknown, f"docs/api/*.md documents modules that do not exist: {unknown}"


def test_notebooks_are_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    missing = [p.name for p in sorted((ROOT / "notebooks").glob("*.ipynb"))
               if f"notebooks/{p.name}" not in nav]
    assert not missing, f"notebooks missing from mkdocs.yml's nav: {missing}"


def test_site_builds_strict(tmp_path):
    pytest.importorskip("mkdocs", reason="the docs extra is not installed")
    pytest.importorskip("mkdocstrings_handlers.python", reason="the docs extra is not installed")
    pytest.importorskip("mkdocs_jupyter", reason="the docs extra is not installed")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    # run from tmp_path so the notebook converter's cache (.cache/) stays out of the checkout
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q",
         "-f", str(ROOT / "mkdocs.yml"), "-d", str(tmp_path / "site")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    site = tmp_path / "site"
    for page in ["index.html", "ARCHITECTURE/index.html", "sweeps/index.html",
                 "api/estimation/index.html", "notebooks/02_observers/index.html"]:
        assert (site / page).is_file(), f"{page} missing from the built site"
    api = (site / "api" / "sim" / "index.html").read_text()
    assert "hydrobs.sim.loop.simulate" in api, "the API page of hydrobs.sim lacks simulate"
    assert not re.search(r":(func|class|meth|mod|attr|data):", api), "Sphinx roles left raw"
