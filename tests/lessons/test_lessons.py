"""Every lesson executes top to bottom, as a student runs it, and its .ipynb pair is in sync with its .py."""
import jupytext
import nbformat
import pytest

from lesson_runs import LESSONS, count_figures, errors, executed


def test_there_are_lessons():
    assert len(LESSONS) >= 1


@pytest.mark.slow
@pytest.mark.parametrize("path", LESSONS, ids=lambda p: p.stem)
def test_lesson_executes(path):
    """Executed as `make lab` runs it (its environment, see tests/lesson_runs.py): the student's run,
    the one every claims test reads. The figures must come back as images: a kernel handed
    MPLBACKEND=Agg shows none.
    """
    notebook, elapsed = executed(path)
    assert not errors(notebook), errors(notebook)
    images = count_figures(notebook)
    assert images >= 1, f"{path.name} shows no figure under make lab's environment"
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
