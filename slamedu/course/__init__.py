"""The course a student takes home: the lessons and their worked solutions, copied into a folder.

A student who clones the repository has ``lessons/``; one who installs the package (``pip install
slamedu-*.whl``) has only what the wheel holds. So the wheel carries the lessons (the jupytext
``.py`` files, their paired ``.ipynb`` notebooks and ``jupytext.toml``, which keeps each pair in
sync) as the package ``slamedu.course.lessons``: pyproject.toml maps that package to the repository's
``lessons/`` folder, so the wheel and the sdist carry the one copy of the lessons there is. And
``slamedu lessons DIR`` (:func:`copy_lessons`) writes them into a folder of the student's, with the
worked solutions of the exercises in ``DIR/solutions/``::

    DIR/01_line.py, DIR/01_line.ipynb, ..., DIR/jupytext.toml
    DIR/solutions/lesson01.py, ...

In a checkout (``pip install -e .``, or the repository on ``PYTHONPATH``) :func:`lessons_folder`
finds the repository's own ``lessons/`` folder, so the command copies what the repository holds now.

Nothing is overwritten unless asked (``force=True``): a student's edited notebook is their work. A
file already there with the same contents is no conflict (it is left as it is), so running the
command again after an upgrade adds the new lessons and names the ones the student changed.
"""
from __future__ import annotations

import os
import re
from importlib import resources
from pathlib import Path

#: The files of ``lessons/`` that make the course (pyproject.toml's package data ships the same).
LESSON_PATTERNS = ("*.py", "*.ipynb", "jupytext.toml")
#: The package the worked solutions live in (``se.exercises.solution(lesson, name)`` shows one).
SOLUTIONS_PACKAGE = "slamedu.exercises.solutions"


class LessonsExistError(FileExistsError):
    """Copying would overwrite files in the folder whose contents differ; ``existing`` names them."""

    def __init__(self, folder: Path, existing: list[str]):
        self.folder, self.existing = folder, existing
        #: the first few of them, for a one-line message
        self.shown = ", ".join(existing[:3]) + (f" and {len(existing) - 3} more" if len(existing) > 3 else "")
        super().__init__(f"folder: {folder} already holds other versions of {self.shown}; "
                         "pass force=True to overwrite them")


class LessonsMissingError(FileNotFoundError):
    """The installed package holds no lessons (a wheel built without pyproject.toml's lessons package)."""


def lessons_folder() -> Path:
    """The folder the lessons are copied from.

    Installed from a wheel, that is ``slamedu/course/lessons/`` inside the package; in a checkout
    (an editable install, or the repository on ``PYTHONPATH``) it is the repository's ``lessons/``.
    """
    packaged = Path(__file__).resolve().parent / "lessons"
    if packaged.is_dir():
        return packaged
    checkout = Path(__file__).resolve().parents[2]
    if (checkout / "lessons").is_dir() and (checkout / "pyproject.toml").is_file():
        return checkout / "lessons"
    raise LessonsMissingError(f"no lessons found: neither {packaged} (an installed wheel) nor "
                              f"{checkout / 'lessons'} (a checkout) exists; this slamedu was built without them")


def _absolute_imports(source: str) -> str:
    """A solution's relative imports (``from ...models import X``) made absolute
    (``from slamedu.models import X``), so that the copied file runs on its own."""
    def absolute(match: re.Match) -> str:
        indent, dots, rest = match.group(1), match.group(2), match.group(3)
        base = SOLUTIONS_PACKAGE.rsplit(".", len(dots) - 1)[0]
        return f"{indent}from {base}{'.' + rest if rest else ''} import"

    return re.sub(r"^([ \t]*)from (\.+)([\w.]*) import", absolute, source, flags=re.M)


def course_files() -> dict[str, bytes]:
    """``{path relative to the student's folder: contents}``: every lesson file and every worked solution."""
    folder = lessons_folder()
    lessons = sorted({path for pattern in LESSON_PATTERNS for path in folder.glob(pattern) if path.is_file()})
    if not any(path.suffix == ".ipynb" for path in lessons):
        raise LessonsMissingError(f"no lessons found in {folder}: this slamedu was built without them")
    files = {path.name: path.read_bytes() for path in lessons}
    solutions = resources.files(SOLUTIONS_PACKAGE)
    for entry in sorted(solutions.iterdir(), key=lambda e: e.name):
        if re.fullmatch(r"lesson\d+\.py", entry.name):
            files[f"solutions/{entry.name}"] = _absolute_imports(entry.read_text(encoding="utf-8")).encode("utf-8")
    return files


def copy_lessons(folder: str | os.PathLike, *, force: bool = False) -> list[Path]:
    """Write the lessons and the worked solutions into ``folder`` (made if missing); the paths written.

    A file already in ``folder`` with the same contents is left alone (and not among the paths
    returned). One with other contents (the student's edits, or an older version) makes it refuse,
    before writing anything (:class:`LessonsExistError`), unless ``force=True``.
    """
    if not isinstance(folder, (str, os.PathLike)):
        raise TypeError(f"folder: expected a path (str or Path), got {type(folder).__name__}")
    if not isinstance(force, bool):
        raise TypeError(f"force: expected True or False, got {force!r}")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(f"folder: {folder} exists and is a file; give a folder")
    files = course_files()
    unchanged = {name for name, content in files.items()
                 if (folder / name).is_file() and (folder / name).read_bytes() == content}
    differing = [name for name in files if name not in unchanged and (folder / name).exists()]
    if differing and not force:
        raise LessonsExistError(folder, differing)
    written = []
    for name, content in files.items():
        if name in unchanged:
            continue
        target = folder / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content)
        written.append(target)
    return written
