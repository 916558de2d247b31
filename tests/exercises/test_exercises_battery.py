"""Every checker of every lesson survives the bad answers a student really hands in.

The checkers are discovered (every ``check_*`` in ``slamedu.exercises.lessonNN``), so a
new one is covered without an edit here. For each bad answer the checker must return a
failed Feedback with a message (no exception, no numpy traceback), print plain numbers
(never ``np.float64(5.0)``), and say "returned None" to a function that forgot ``return``.
"""
import importlib
import pkgutil

import numpy as np
import pytest

import slamedu.exercises as exercises
from slamedu.exercises import Feedback

CHECKERS = [
    (f"{info.name}.{name}", getattr(module, name))
    for info in pkgutil.iter_modules(exercises.__path__) if info.name.startswith("lesson")
    for module in [importlib.import_module(f"slamedu.exercises.{info.name}")]
    for name in sorted(vars(module)) if name.startswith("check_") and callable(getattr(module, name))
]


def _raises(*args):
    raise ValueError("the student's bug")


# values a student may return (or pass instead of a function)
BAD_VALUES = {
    "None": None,
    "a string": "0.5",
    "wrong shape": np.zeros((7, 5, 3)),
    "NaN": float("nan"),
    "an empty list": [],
    "the whole polyfit array": np.polyfit(np.log([1.0, 2.0, 4.0]), np.log([1.0, 4.0, 16.0]), 1),
    "a dict": {"answer": 1.0},
    "a ragged list": [[1.0, 2.0], [3.0]],
}


def test_every_lesson_has_checkers():
    lessons = {name.split(".")[0] for name, _ in CHECKERS}
    assert len(lessons) >= 6 and len(CHECKERS) >= 18, sorted(lessons)


def _assert_plain_failure(feedback, what):
    assert isinstance(feedback, Feedback), f"{what}: returned {type(feedback).__name__}, not a Feedback"
    assert not feedback.passed, f"{what}: a bad answer passed: {feedback.message}"
    assert len(feedback.message) > 10, f"{what}: no useful message: {feedback.message!r}"
    assert "np.float" not in feedback.message and "np.int" not in feedback.message, \
        f"{what}: numpy reprs in the message: {feedback.message}"
    assert "Traceback" not in feedback.message
    assert "could not check" not in feedback.message, f"{what}: only the safety net caught it: {feedback.message}"
    assert len(feedback.message) < 600, f"{what}: a message of {len(feedback.message)} characters"


@pytest.mark.parametrize("name, check", CHECKERS, ids=[name for name, _ in CHECKERS])
def test_checker_survives_the_battery(name, check):
    if getattr(check, "takes_value", False):  # a checker of a value (and the lesson's data), not of a function
        lags, errors = np.array([0, 1, 2, 5, 10]), np.array([1.0, 0.8, 0.5, 0.49, 0.48])
        for label, value in BAD_VALUES.items():
            _assert_plain_failure(check(value, lags, errors), f"{name} given {label}")
        return
    for label, value in BAD_VALUES.items():
        _assert_plain_failure(check(value), f"{name} given {label} instead of a function")
        _assert_plain_failure(check(lambda *args, value=value: value), f"{name} given a function returning {label}")
    feedback = check(_raises)
    _assert_plain_failure(feedback, f"{name} given a function that raises")
    assert "the student's bug" in feedback.message and "ValueError" in feedback.message
    feedback = check(lambda *args: None)
    _assert_plain_failure(feedback, f"{name} given a function returning None")
    assert "returned None" in feedback.message, feedback.message
    assert "nan" not in feedback.message.lower()
    assert "function itself" in check(None).message
    assert "function itself" in check("my_function").message


def test_messages_print_plain_numbers():
    """A numpy scalar in a where-clause once printed as np.float64(5.0)."""
    from slamedu.exercises import lesson02, lesson03

    feedback = lesson02.check_car_step(lambda state, control, dt, wheelbase: np.zeros(3))
    assert "with control (5, 0.15708)" in feedback.message, feedback.message
    feedback = lesson03.check_nis(lambda z, predicted, s: 123.0)
    assert "for z = (10, 0.5), predicted (9.8, 0.45)" in feedback.message, feedback.message


def test_a_scalar_checker_explains_the_polyfit_array():
    from slamedu.exercises import lesson07

    feedback = lesson07.check_loglog_slope(lambda sizes, times: np.polyfit(np.log(sizes), np.log(times), 1))
    assert "expected one number" in feedback.message and "[0]" in feedback.message, feedback.message
