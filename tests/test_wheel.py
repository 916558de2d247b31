"""The package as a student installs it: a built wheel in a fresh virtual environment.

The wheel is built from a copy of the repository (``pip wheel --no-deps --no-build-isolation``, so
that nothing is written into the checkout and nothing is downloaded) and installed into a new venv
that has no slamedu of its own. Its dependencies (numpy, torch, ...) are borrowed, not installed:
downloading torch would take minutes and a network the tests do not have. The borrowing is a
``.pth`` file holding the path of this interpreter's site-packages. Not ``--system-site-packages``:
this interpreter is itself a venv, and that flag would give the base Python's site-packages, which
hold no torch. And a plain path line adds the folder but runs none of its ``.pth`` files, so the
editable install of the checkout registered there (``__editable__.slamedu-*.pth`` and its finder)
stays out; ``PYTHONPATH`` is removed too: the only slamedu the venv can import is the wheel's
(asserted). There ``slamedu lessons DIR`` copies the course, and 01_line, the cheapest lesson (a
1-D world, about 11 s of CPU), runs from the copy as a script; its copied notebook holds the same
code. The sdist is checked to carry the lessons into the wheel built from it, and an editable
install to read the checkout's lessons/ folder, edits included. About a minute and a half in all.
"""
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
#: what a build needs: pyproject.toml, the sources and the lessons
SOURCES = ("pyproject.toml", "README.md", "slamedu", "lessons")
#: the lesson run in the fresh venv: the cheapest one
LESSON = "01_line"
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

    # the cheapest lesson, as a script from the student's copy, with the wheel's slamedu
    run = _run([python, "-c", f"import runpy; runpy.run_path('{LESSON}.py', run_name='__main__'); "
                              "import slamedu; print('slamedu from', slamedu.__file__)"], cwd=course, timeout=300)
    assert run.stdout.strip().splitlines()[-1] == f"slamedu from {site / 'slamedu' / '__init__.py'}"
    assert len(run.stdout.splitlines()) > 5, f"{LESSON} printed almost nothing:\n{run.stdout}"
    # the notebook the student opens holds the code that ran
    same = _run([python, "-c", "import jupytext; code = lambda f: [c.source for c in jupytext.read(f).cells "
                                "if c.cell_type == 'code']; "
                                f"print(code('{LESSON}.ipynb') == code('{LESSON}.py'))"], cwd=course)
    assert same.stdout.strip() == "True"


def test_the_sdist_carries_the_lessons_into_its_wheel(tmp_path):
    """``pip install slamedu-*.tar.gz`` builds the wheel from the sdist: the lessons must be in both."""
    import tarfile

    source = _source_copy(tmp_path)
    build = "from setuptools import build_meta; print(build_meta.build_sdist({!r}))".format(str(tmp_path / "sdist"))
    name = _run([sys.executable, "-c", build], cwd=source).stdout.strip().splitlines()[-1]
    with tarfile.open(tmp_path / "sdist" / name) as sdist:
        sdist.extractall(tmp_path / "unpacked", filter="data")
        lessons = sorted(Path(m.name).name for m in sdist.getmembers() if Path(m.name).parent.name == "lessons")
    assert lessons == sorted(LESSONS + ["jupytext.toml"])
    (unpacked,) = (tmp_path / "unpacked").iterdir()
    _run([sys.executable, "-m", "pip", "wheel", unpacked, "--no-deps", "--no-build-isolation", "-q", "-w",
          tmp_path / "dist"], cwd=tmp_path)
    (wheel,) = (tmp_path / "dist").glob("slamedu-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        shipped = sorted(Path(n).name for n in archive.namelist() if n.startswith("slamedu/course/lessons/"))
    assert shipped == lessons


def test_an_editable_install_reads_the_checkouts_lessons(tmp_path):
    source = _source_copy(tmp_path)
    python, site = _bare_venv(tmp_path / "venv")
    _borrow_dependencies(site)  # the build backend (setuptools) comes from there too
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-build-isolation", "-q",
          "-e", source], cwd=tmp_path)
    assert _slamedu_file(python, tmp_path) == source / "slamedu" / "__init__.py"
    assert not (source / "slamedu" / "course" / "lessons").exists(), "the editable build copied the lessons"

    lesson = f"{LESSON}.py"
    with open(source / "lessons" / lesson, "a") as file:
        file.write("# edited in the checkout\n")
    _run([tmp_path / "venv" / "bin" / "slamedu", "lessons", tmp_path / "course"], cwd=tmp_path)
    assert (tmp_path / "course" / lesson).read_text().endswith("# edited in the checkout\n")
    assert len(list((tmp_path / "course").glob("*.ipynb"))) == len([n for n in LESSONS if n.endswith(".ipynb")])
