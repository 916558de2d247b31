"""Exercises: checkers a student calls from a lesson notebook for immediate feedback.

Each lesson's exercises live in ``slamedu.exercises.lessonNN``. A checker takes
the student's function or value, tries it on cases where the answer is known,
and returns a :class:`Feedback` that says exactly what is wrong, e.g.
``the d(bearing)/d(heading) entry is wrong at pose (1, 2, 0.5): expected -1, got 1``.
Worked solutions ship with the package, in ``slamedu.exercises.solutions.lessonNN``:
``solution(3, "car_step")`` shows one when a student is stuck. The capstone (EKF-SLAM end to
end, :mod:`slamedu.exercises.capstone`) has its own, ``solution("capstone", "ekf_slam")``. The tests run every checker
against them and against typical wrong answers.
"""
from __future__ import annotations

import functools
import importlib
import inspect
import pkgutil
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Feedback:
    """The verdict of a checker: ``passed`` and a message for the student."""

    exercise: str
    passed: bool
    message: str

    def __bool__(self) -> bool:
        return self.passed

    def __str__(self) -> str:
        mark = "correct" if self.passed else "not yet"
        return f"[{self.exercise}] {mark}: {self.message}"

    def _repr_markdown_(self) -> str:
        mark = "✅" if self.passed else "❌"
        return f"{mark} **{self.exercise}**: {self.message}"

    __repr__ = __str__


def passed(exercise: str, message: str = "all checks pass") -> Feedback:
    return Feedback(exercise, True, message)


def failed(exercise: str, message: str) -> Feedback:
    return Feedback(exercise, False, message)


def call_student(exercise: str, function, *args):
    """Call the student's function; a crash becomes feedback instead of a traceback.

    Returns ``(result, None)`` or ``(None, Feedback)``. Test the second with
    ``is not None``: a failed Feedback is falsy. Something that is not a function,
    and a function that returns ``None`` (a forgotten ``return``), are feedback too.
    """
    if not callable(function):
        return None, failed(exercise, f"pass your function itself (its name, without brackets), got "
                                      f"{describe(function)}")
    try:
        result = function(*args)
    except NotImplementedError:
        return None, failed(exercise, "not implemented yet: replace the `raise NotImplementedError` with your code")
    except Exception as error:  # noqa: BLE001 - any error is the student's to see
        return None, failed(exercise, f"your function raised {type(error).__name__}: {error}")
    if result is None:
        return None, failed(exercise, "your function returned None: did you forget the `return` line?")
    return result, None


def describe(value) -> str:
    """A short, plain description of what the student handed in: ``a str``, ``an array of shape (2,)``."""
    if value is None:
        return "None"
    if isinstance(value, (np.ndarray, list, tuple)):
        try:
            return f"an array of shape {np.asarray(value, dtype=float).shape}"
        except (TypeError, ValueError):  # ragged, or not numbers
            return f"a {type(value).__name__} of {len(value)} items that is not an array of numbers"
    return f"a {type(value).__name__}"


def shape_of(value):
    """The shape of the student's result as an array of numbers, or ``None`` if it is not one."""
    try:
        return np.asarray(value, dtype=float).shape
    except (TypeError, ValueError):
        return None


def plain(values) -> str:
    """Numbers as a student writes them: ``(5, 0.157)``, never ``(np.float64(5.0), ...)``."""
    flat = np.asarray(values, dtype=float)
    if flat.ndim == 0:
        return f"{float(flat):g}"
    return "(" + ", ".join(f"{float(v):g}" for v in flat.ravel()) + ")"


def as_number(exercise: str, value, where: str):
    """One finite number from the student's result: ``(float, None)`` or ``(None, Feedback)``.

    Accepts a Python or numpy scalar and any array holding exactly one number; an
    array of several numbers (the whole ``np.polyfit`` result, say) gets a hint.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None, failed(exercise, f"{where}: expected one number, got {describe(value)}")
    if array.size != 1:
        return None, failed(exercise, f"{where}: expected one number, got {describe(value)} — "
                                      "if it came from np.polyfit, take the entry you need, e.g. [0] for the slope")
    number = float(array.reshape(()))
    if not np.isfinite(number):
        return None, failed(exercise, f"{where}: expected a finite number, got {number}")
    return number, None


def checker(function):
    """Decorator for a ``check_*`` function: whatever the student hands in, feedback, never a traceback.

    The checker's own tests catch the cases it foresees; this is the safety net for the rest.
    """
    @functools.wraps(function)
    def guarded(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        except Exception as error:  # noqa: BLE001 - the student gets a message, not a numpy traceback
            exercise = function.__name__.removeprefix("check_").replace("_", " ")
            return failed(exercise, f"could not check your answer ({type(error).__name__}: {error}); "
                                    "look at what your function returns: the shape and the kind of the result")

    return guarded


def compare_array(exercise: str, got, expected, where: str, labels=None, rtol=1e-6, atol=1e-8):
    """Compare one array result with the expected one; ``None`` if it matches, else a (falsy) Feedback.

    ``labels`` maps an index tuple to a readable name of the entry, such as
    ``"d(bearing)/d(heading)"``, so the message points at the wrong entry.
    """
    if got is None:
        return failed(exercise, f"{where}: got None, expected an array of numbers")
    try:
        got = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        return failed(exercise, f"{where}: expected an array of numbers, got {describe(got)}")
    expected = np.asarray(expected, dtype=float)
    if got.shape != expected.shape:
        return failed(exercise, f"{where}: expected shape {expected.shape}, got {got.shape}")
    if not np.all(np.isfinite(got)):
        shown = np.round(got, 4).tolist() if got.size <= 12 else f"{int((~np.isfinite(got)).sum())} of {got.size} entries"
        return failed(exercise, f"{where}: your result contains NaN or inf: {shown}")
    wrong = ~np.isclose(got, expected, rtol=rtol, atol=atol)
    if not wrong.any():
        return None
    index = tuple(int(i) for i in np.argwhere(wrong)[0])
    name = labels(index) if callable(labels) else (labels[index] if labels is not None else f"entry {index}")
    return failed(
        exercise,
        f"the {name} entry is wrong {where}: expected {expected[index]:.6g}, got {got[index]:.6g}"
        + (f" ({int(wrong.sum())} entries wrong in all)" if wrong.sum() > 1 else ""),
    )


@dataclass(frozen=True)
class Solution:
    """A worked solution: ``code`` is its source; Jupyter shows it as a code block, ``print`` as text."""

    lesson: int | str
    name: str
    code: str

    def __str__(self) -> str:
        return self.code

    def _repr_markdown_(self) -> str:
        where = "The capstone" if self.lesson == "capstone" else f"Lesson {self.lesson}"
        return f"**{where}, `{self.name}`** (a worked solution):\n\n```python\n{self.code}```"

    __repr__ = __str__


def solution(lesson, name: str) -> Solution:
    """The worked solution of the exercise ``name`` of lesson ``lesson`` (e.g. ``solution(1, "update_1d")``),
    or of the capstone (``solution("capstone", "ekf_slam")``)."""
    from . import solutions

    lessons = sorted(int(m.name.removeprefix("lesson")) for m in pkgutil.iter_modules(solutions.__path__)
                     if m.name.startswith("lesson"))
    if isinstance(lesson, str) and lesson == "capstone":
        module, where = importlib.import_module(f"{solutions.__name__}.capstone"), "the capstone"
    elif isinstance(lesson, bool) or not isinstance(lesson, (int, np.integer)) or int(lesson) not in lessons:
        raise ValueError(f"lesson: no exercises for lesson {lesson!r}; lessons with exercises: {lessons} "
                         "and \"capstone\"")
    else:
        lesson = int(lesson)
        module, where = importlib.import_module(f"{solutions.__name__}.lesson{lesson:02d}"), f"lesson {lesson}"
    names = sorted(n for n, f in vars(module).items()
                   if inspect.isfunction(f) and f.__module__ == module.__name__ and not n.startswith("_"))
    if name not in names:
        raise ValueError(f"name: {where} has no exercise {name!r}; its exercises: {', '.join(names)}")
    return Solution(lesson, name, inspect.getsource(getattr(module, name)))


__all__ = ["Feedback", "Solution", "solution", "as_number", "call_student", "checker", "compare_array", "describe", "failed", "passed", "plain", "shape_of"]
