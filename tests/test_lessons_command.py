"""``slamedu lessons DIR``: every lesson and worked solution copied, nothing overwritten unasked.

Here the package runs from the checkout, so the lessons come from the repository's lessons/
folder (as in an editable install); tests/test_wheel.py checks the same command from a built wheel.
"""
import importlib
import inspect
import os
import runpy
from pathlib import Path

import pytest

from slamedu import cli, course

REPO = Path(__file__).resolve().parent.parent
LESSONS = sorted(p.name for p in (REPO / "lessons").iterdir() if p.suffix in (".py", ".ipynb"))
SOLUTIONS = sorted(p.name for p in (REPO / "slamedu" / "exercises" / "solutions").glob("lesson*.py"))


def _fails(argv, capsys) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, f"not one line: {err!r}"
    return err


def test_the_checkout_reads_the_repositorys_lessons():
    assert course.lessons_folder() == REPO / "lessons"
    assert len(LESSONS) >= 18 and any(name.endswith(".ipynb") for name in LESSONS)


def test_every_lesson_and_solution_is_copied_byte_for_byte(tmp_path, capsys):
    folder = tmp_path / "my course"
    assert cli.main(["lessons", str(folder)]) == 0
    out = capsys.readouterr().out
    for name in LESSONS + ["jupytext.toml"]:
        assert (folder / name).read_bytes() == (REPO / "lessons" / name).read_bytes(), name
        assert f"wrote {folder / name}\n" in out
    assert sorted(p.name for p in (folder / "solutions").iterdir()) == SOLUTIONS
    for name in SOLUTIONS:
        assert f"wrote {folder / 'solutions' / name}\n" in out
    assert f"{len(LESSONS) + 1} lesson files and {len(SOLUTIONS)} worked solutions written in {folder}/;" in out
    assert f"open {folder / min(n for n in LESSONS if n.endswith('.ipynb'))} in Jupyter" in out


def test_copied_solutions_run_on_their_own_and_define_the_checked_functions(tmp_path):
    """The package's solutions import relatively (``from ...models import``); the copies import
    ``slamedu`` by name, so a student can run or import one from their folder."""
    course.copy_lessons(tmp_path)
    for name in SOLUTIONS:
        text = (tmp_path / "solutions" / name).read_text()
        assert "from ." not in text, name
        names = runpy.run_path(str(tmp_path / "solutions" / name))
        original = importlib.import_module(f"slamedu.exercises.solutions.{name[:-3]}")
        functions = {k for k, v in inspect.getmembers(original, inspect.isfunction) if v.__module__ == original.__name__}
        assert functions and functions <= set(names), f"{name}: missing {functions - set(names)}"


def test_relative_imports_are_made_absolute():
    source = "from ...models import A\n    from .. import lesson01\nfrom .lesson02 import f\nfrom numpy import x\n"
    assert course._absolute_imports(source) == ("from slamedu.models import A\n    from slamedu.exercises import "
                                                "lesson01\nfrom slamedu.exercises.solutions.lesson02 import f\n"
                                                "from numpy import x\n")


def test_existing_files_are_not_overwritten_and_nothing_is_written(tmp_path, capsys):
    (tmp_path / "02_world.py").write_text("# my own notes\n")
    err = _fails(["lessons", str(tmp_path)], capsys)
    assert err.startswith("slamedu lessons: error: DIR: ") and "02_world.py" in err and "--force" in err
    assert (tmp_path / "02_world.py").read_text() == "# my own notes\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["02_world.py"], "refused, yet wrote some files"


def test_a_second_run_keeps_identical_files_and_names_only_the_edited_ones(tmp_path, capsys):
    assert cli.main(["lessons", str(tmp_path)]) == 0
    capsys.readouterr()
    assert cli.main(["lessons", str(tmp_path)]) == 0, "unchanged copies are no conflict"
    out = capsys.readouterr().out
    assert "wrote" not in out and f"0 lesson files and 0 worked solutions written in {tmp_path}/ (" in out

    edited, removed = tmp_path / "solutions" / SOLUTIONS[0], tmp_path / LESSONS[-1]
    edited.write_text("edited\n")
    removed.unlink()
    err = _fails(["lessons", str(tmp_path)], capsys)
    assert f"already holds other versions of solutions/{SOLUTIONS[0]} (edited?)" in err and " more" not in err
    assert not removed.exists(), "refused, yet wrote the missing lesson"


def test_force_overwrites_only_what_differs(tmp_path, capsys):
    assert cli.main(["lessons", str(tmp_path)]) == 0
    for name in LESSONS[:4]:
        (tmp_path / name).write_text("edited\n")
    err = _fails(["lessons", str(tmp_path)], capsys)
    assert f"{', '.join(LESSONS[:3])} and 1 more" in err
    assert cli.main(["lessons", str(tmp_path), "--force"]) == 0
    out = capsys.readouterr().out
    assert out.count("wrote ") == 4 and f"({len(LESSONS) + len(SOLUTIONS) + 1 - 4} there already, unchanged)" in out
    for name in LESSONS[:4]:
        assert (tmp_path / name).read_bytes() == (REPO / "lessons" / name).read_bytes()


def test_a_file_for_dir_fails_clearly(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("x")
    err = _fails(["lessons", str(tmp_path / "notes.txt")], capsys)
    assert "DIR: " in err and "is a file; give a folder" in err


def test_an_unwritable_dir_fails_clearly(tmp_path, capsys, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    if os.geteuid() == 0:  # root writes into read-only folders: let the permission check say no instead
        monkeypatch.setattr(os, "access", lambda path, mode: False)
    err = _fails(["lessons", str(locked)], capsys)
    assert "DIR: " in err and "not writable" in err


def test_dir_is_required(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["lessons"])
    assert exit_info.value.code == 2
    assert "DIR" in capsys.readouterr().err


@pytest.mark.parametrize("kwargs, message", [
    ({"folder": 3}, "folder: expected a path"),
    ({"folder": ".", "force": "yes"}, "force: expected True or False"),
])
def test_the_python_function_names_the_field(kwargs, message):
    folder = kwargs.pop("folder")
    with pytest.raises(TypeError, match=message):
        course.copy_lessons(folder, **kwargs)


def test_the_python_function_refuses_with_the_names(tmp_path):
    (tmp_path / "solutions").mkdir()
    (tmp_path / "solutions" / SOLUTIONS[-1]).write_text("mine")
    with pytest.raises(course.LessonsExistError, match="folder: .*force=True") as error:
        course.copy_lessons(tmp_path)
    assert error.value.existing == [f"solutions/{SOLUTIONS[-1]}"]


def test_a_package_without_lessons_says_so(tmp_path, capsys, monkeypatch):
    """A wheel built without the lessons package has neither slamedu/course/lessons/ nor a checkout beside it."""
    monkeypatch.setattr(course, "__file__", str(tmp_path / "site-packages" / "slamedu" / "course" / "__init__.py"))
    err = _fails(["lessons", str(tmp_path / "out")], capsys)
    assert "no lessons found" in err and "built without them" in err
    assert not any((tmp_path / "out").iterdir())


def test_pyproject_lists_every_package_and_maps_the_lessons():
    """pyproject.toml lists the packages (it cannot find one outside slamedu/): a new subpackage
    of slamedu/ left off the list would be missing from the wheel."""
    try:
        import tomllib  # Python 3.11+
    except ModuleNotFoundError:  # Python 3.10: the same parser, as pip vendors it
        from pip._vendor import tomli as tomllib
    from setuptools import find_packages

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = find_packages(str(REPO), include=["slamedu", "slamedu.*"])
    assert sorted(config["packages"]) == sorted(found + ["slamedu.course.lessons"])
    assert config["package-dir"] == {"slamedu.course.lessons": "lessons"}
    assert set(config["package-data"]["slamedu.course.lessons"]) | {"*.py"} == set(course.LESSON_PATTERNS)
