"""Exercises: checkers a student calls from a lesson notebook for immediate feedback.

Each lesson's exercises live in ``slamedu.exercises.lessonNN``. A checker takes
the student's function or value, tries it on cases where the answer is known,
and returns a :class:`Feedback` that says exactly what is wrong, e.g.
``the d(bearing)/d(heading) entry is wrong at pose (1, 2, 0.5): expected -1, got 1``.
The reference solutions are not part of the package; the instructors' tests
hold them and run every checker against them and against typical wrong answers.
"""
from __future__ import annotations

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
    ``is not None``: a failed Feedback is falsy.
    """
    try:
        return function(*args), None
    except NotImplementedError:
        return None, failed(exercise, "not implemented yet: replace the `raise NotImplementedError` with your code")
    except Exception as error:  # noqa: BLE001 - any error is the student's to see
        return None, failed(exercise, f"your function raised {type(error).__name__}: {error}")


def compare_array(exercise: str, got, expected, where: str, labels=None, rtol=1e-6, atol=1e-8):
    """Compare one array result with the expected one; ``None`` if it matches, else a (falsy) Feedback.

    ``labels`` maps an index tuple to a readable name of the entry, such as
    ``"d(bearing)/d(heading)"``, so the message points at the wrong entry.
    """
    try:
        got = np.asarray(got, dtype=float)
    except (TypeError, ValueError):
        return failed(exercise, f"{where}: expected an array of numbers, got {type(got).__name__}")
    expected = np.asarray(expected, dtype=float)
    if got.shape != expected.shape:
        return failed(exercise, f"{where}: expected shape {expected.shape}, got {got.shape}")
    if not np.all(np.isfinite(got)):
        return failed(exercise, f"{where}: your result contains NaN or inf: {np.round(got, 4).tolist()}")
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


__all__ = ["Feedback", "call_student", "compare_array", "failed", "passed"]
