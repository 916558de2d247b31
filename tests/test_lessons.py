"""Every lesson executes top to bottom (fast mode) and its .ipynb pair is in sync with its .py."""
import os
import time
from pathlib import Path

import jupytext
import nbformat
import pytest
from nbclient import NotebookClient

LESSONS = sorted((Path(__file__).parent.parent / "lessons").glob("[0-9][0-9]_*.py"))


def test_there_are_lessons():
    assert len(LESSONS) >= 1


@pytest.mark.slow
@pytest.mark.parametrize("path", LESSONS, ids=lambda p: p.stem)
def test_lesson_executes(path, tmp_path, monkeypatch):
    """SLAMEDU_FAST=1 is the documented fast mode: smaller Monte Carlo loops, same lesson."""
    monkeypatch.setenv("SLAMEDU_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    notebook = jupytext.read(path)
    start = time.perf_counter()
    NotebookClient(notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    elapsed = time.perf_counter() - start
    errors = [out for cell in notebook.cells if cell.cell_type == "code" for out in cell.get("outputs", [])
              if out.get("output_type") == "error"]
    assert not errors
    images = sum("image/png" in out.get("data", {}) for cell in notebook.cells if cell.cell_type == "code"
                 for out in cell.get("outputs", []))
    assert images >= 1, f"{path.name} shows no figure"
    print(f"{path.name}: {elapsed:.1f} s, {images} figures")


@pytest.mark.parametrize("path", LESSONS, ids=lambda p: p.stem)
def test_notebook_pair_in_sync(path):
    paired = path.with_suffix(".ipynb")
    assert paired.exists(), f"{paired.name} is missing: run `make lessons`"
    from_py = jupytext.read(path)
    from_ipynb = nbformat.read(paired, as_version=4)
    sources = lambda nb: [(c.cell_type, c.source.strip()) for c in nb.cells]  # noqa: E731
    assert sources(from_py) == sources(from_ipynb), f"{paired.name} differs from {path.name}: run `make lessons`"


@pytest.mark.parametrize("path", LESSONS, ids=lambda p: p.stem)
def test_lesson_structure(path):
    """One voice: a title with the number, what you will learn, a summary, exercises."""
    text = path.read_text()
    number = path.name[:2]
    assert f"# Lesson {int(number)}" in text or f"# Lesson {number}" in text
    lowered = text.lower()
    assert "what you will learn" in lowered
    assert "## summary" in lowered
    assert "## exercises" in lowered
