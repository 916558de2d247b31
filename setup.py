"""One build step that pyproject.toml cannot say: the lessons go into the wheel.

lessons/ stays at the top of the repository, where the site, the tests and the Makefile read it.
Building a wheel (``pip wheel .``, ``python -m build``) copies lessons/*.py, *.ipynb and
jupytext.toml into slamedu/course/lessons/ of the build, where ``slamedu lessons DIR`` finds them
(slamedu/course/__init__.py). An editable install (``pip install -e .``) copies nothing: there
the command reads the checkout's lessons/ folder itself. Everything else is in pyproject.toml.
"""
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

LESSONS = Path(__file__).resolve().parent / "lessons"
PATTERNS = ("*.py", "*.ipynb", "jupytext.toml")  # slamedu.course.LESSON_PATTERNS


class BuildWithLessons(build_py):
    """``build_py``, then the lessons copied into the built package (the old copy removed first,
    so that a lesson deleted or renamed in the repository does not linger in the next wheel)."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        lessons = sorted({path for pattern in PATTERNS for path in LESSONS.glob(pattern) if path.is_file()})
        if not any(path.suffix == ".ipynb" for path in lessons):
            raise SystemExit(f"no lessons in {LESSONS}: the wheel would ship none (an sdist needs MANIFEST.in)")
        target = Path(self.build_lib) / "slamedu" / "course" / "lessons"
        shutil.rmtree(target, ignore_errors=True)
        self.mkpath(str(target))
        for path in lessons:
            self.copy_file(str(path), str(target / path.name))


setup(cmdclass={"build_py": BuildWithLessons})
