"""The notebooks of examples/notebooks/ run from top to bottom without an error (nbclient, the
engine of ``jupyter nbconvert --execute``), each in a fresh kernel in its own folder, and are
stored without outputs. Each cell's asserts check its numbers; a failing cell fails its test."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "examples" / "notebooks"
PATHS = sorted(NOTEBOOKS.glob("*.ipynb"))
CELL_TIMEOUT = 300  # s: a cell that compiles numba's kernels for the first time takes minutes


def test_there_are_three_notebooks():
    assert {p.stem for p in PATHS} >= {"first_run", "paper_analysis", "parameter_study"}


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.stem)
def test_notebook_is_stored_without_outputs(path):
    book = json.loads(path.read_text())
    for cell in book["cells"]:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None, \
                f"{path.name}: clear the outputs before committing"


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.stem)
def test_notebook_runs_without_error(path, tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    book = nbformat.read(path, as_version=4)
    # the kernel inherits this environment: one numba cache for all, the figures off-screen
    monkeypatch.setenv("MPLBACKEND", "Agg")
    client = nbclient.NotebookClient(book, timeout=CELL_TIMEOUT, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError at the first error
    outputs = [o for c in book.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    # the figures were drawn: each figure cell leaves a PNG
    assert any("image/png" in o.get("data", {}) for o in outputs)
    assert list(tmp_path.glob("*.h5")), "the notebook made no run file in its folder"
