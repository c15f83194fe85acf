"""Every notebook in notebooks/ runs in its short mode (HYDROBS_QUICK=1), ends with its own
assertions, is stored without outputs and shows its figures inline (``%matplotlib inline``, so
they show in Jupyter whatever MPLBACKEND says). Chapter engineers only add notebooks."""

from __future__ import annotations

from pathlib import Path

import nbclient
import nbformat
import pytest

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NB_DIR.glob("*.ipynb"))
CELL_TIMEOUT_S = 900


def test_there_are_notebooks():
    assert NOTEBOOKS, f"no notebooks found in {NB_DIR}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert not cell.get("outputs"), f"{path.name} cell {i} is stored with outputs"
            assert cell.get("execution_count") is None, f"{path.name} cell {i} has a count"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_does_not_force_a_backend(path):
    nb = nbformat.read(path, as_version=4)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert "matplotlib.use(" not in cell.source, (
                f"{path.name} cell {i} forces a matplotlib backend: its figures would not show "
                "in Jupyter; use %matplotlib inline")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_in_quick_mode(path, monkeypatch):
    nb = nbformat.read(path, as_version=4)
    monkeypatch.setenv("HYDROBS_QUICK", "1")
    # a non-interactive backend in the environment: the figures must still come out inline
    monkeypatch.setenv("MPLBACKEND", "Agg")
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()          # raises CellExecutionError (with the traceback) on any failure
    assert any(c.get("outputs") for c in nb.cells if c.cell_type == "code")
    images = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"
              for out in c.get("outputs", []) if "image/png" in out.get("data", {})]
    assert images, f"{path.name} shows no figure inline (no image/png output in any cell)"
