"""The package as a student installs it: a built wheel in a fresh virtual environment.

The wheel is built from a copy of the repository (``pip wheel --no-deps --no-build-isolation``)
and installed into a new venv that has no slamedu of its own; the dependencies (numpy, torch, ...)
come from this interpreter's site-packages through a ``.pth`` line. A plain path line adds the
folder but runs none of its ``.pth`` files, so the editable install registered there
(``__editable__.slamedu-*.pth`` and its finder) stays out, and ``PYTHONPATH`` is removed: the only
slamedu the venv can import is the wheel's. There ``slamedu lessons DIR`` copies the course and the
first lesson runs from the copy, as a script. An editable install is checked too: it copies nothing
at build time and reads the checkout's lessons/ folder, edits included.
"""
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
#: what a build needs: the sources, the lessons and the build's own files
SOURCES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "slamedu", "lessons")
LESSONS = sorted(p.name for p in (REPO / "lessons").iterdir() if p.suffix in (".py", ".ipynb"))

pytestmark = pytest.mark.slow


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INDEX="1", PYTHONNOUSERSITE="1",
               OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MPLBACKEND="Agg", **extra)
    return env


def _run(args, cwd, timeout=120, **extra) -> subprocess.CompletedProcess:
    result = subprocess.run([str(a) for a in args], cwd=cwd, env=_env(**extra), capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, f"{' '.join(map(str, args))} failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


def _source_copy(tmp_path: Path) -> Path:
    source = tmp_path / "source"
    source.mkdir()
    for name in SOURCES:
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(REPO / name, source / name)
    return source


def _bare_venv(folder: Path) -> tuple[Path, Path]:
    """A venv without slamedu, whose python is ``(python, site-packages)``."""
    _run([sys.executable, "-m", "venv", "--without-pip", folder], cwd=folder.parent)
    python = folder / "bin" / "python"
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=folder.parent).stdout.strip())
    return python, site


def _borrow_dependencies(site: Path) -> None:
    """This interpreter's site-packages as a plain path line: no .pth of it runs (no editable finder)."""
    (site / "dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")


def _slamedu_file(python: Path, cwd: Path) -> Path:
    return Path(_run([python, "-c", "import slamedu; print(slamedu.__file__)"], cwd=cwd).stdout.strip())


def test_the_wheel_ships_the_lessons_and_a_student_runs_one(tmp_path):
    source = _source_copy(tmp_path)
    _run([sys.executable, "-m", "pip", "wheel", source, "--no-deps", "--no-build-isolation", "-q", "-w",
          tmp_path / "dist"], cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("slamedu-*.whl")

    python, site = _bare_venv(tmp_path / "venv")
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-compile", "-q", wheel],
         cwd=tmp_path)
    _borrow_dependencies(site)
    home = tmp_path / "student"
    home.mkdir()
    assert _slamedu_file(python, home) == site / "slamedu" / "__init__.py"

    out = _run([tmp_path / "venv" / "bin" / "slamedu", "lessons", "course"], cwd=home).stdout
    course = home / "course"
    for name in LESSONS + ["jupytext.toml"]:
        assert (course / name).read_bytes() == (REPO / "lessons" / name).read_bytes(), name
    assert f"wrote {Path('course') / LESSONS[0]}" in out
    solutions = sorted(p.name for p in (REPO / "slamedu" / "exercises" / "solutions").glob("lesson*.py"))
    assert sorted(p.name for p in (course / "solutions").iterdir()) == solutions

    # the first lesson, as a script from the student's copy, with the wheel's slamedu
    lesson = min(name for name in LESSONS if name.endswith(".py"))
    run = _run([python, "-c", f"import runpy; runpy.run_path({lesson!r}, run_name='__main__'); "
                              "import slamedu; print('slamedu from', slamedu.__file__)"], cwd=course, timeout=300)
    assert run.stdout.strip().splitlines()[-1] == f"slamedu from {site / 'slamedu' / '__init__.py'}"
    assert len(run.stdout.splitlines()) > 5, f"{lesson} printed almost nothing:\n{run.stdout}"


def test_an_editable_install_reads_the_checkouts_lessons(tmp_path):
    source = _source_copy(tmp_path)
    python, site = _bare_venv(tmp_path / "venv")
    _borrow_dependencies(site)  # the build backend (setuptools) comes from there too
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-build-isolation", "-q",
          "-e", source], cwd=tmp_path)
    assert _slamedu_file(python, tmp_path) == source / "slamedu" / "__init__.py"
    assert not (source / "slamedu" / "course" / "lessons").exists(), "the editable build copied the lessons"

    lesson = min(name for name in LESSONS if name.endswith(".py"))
    with open(source / "lessons" / lesson, "a") as file:
        file.write("# edited in the checkout\n")
    _run([tmp_path / "venv" / "bin" / "slamedu", "lessons", tmp_path / "course"], cwd=tmp_path)
    assert (tmp_path / "course" / lesson).read_text().endswith("# edited in the checkout\n")
    assert len(list((tmp_path / "course").glob("*.ipynb"))) == len([n for n in LESSONS if n.endswith(".ipynb")])
