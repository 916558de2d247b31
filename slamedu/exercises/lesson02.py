"""Exercises of lesson 2, "The world": the car step, the sensor Jacobian, the inverse model.

Each checker calls the student's function on a handful of poses (headings near
+-pi included) and compares with the package's own models.
"""
from __future__ import annotations

import numpy as np

from ..models import CarMotion, RangeBearingSensor
from . import call_student, checker, compare_array, failed, passed, plain, shape_of

_POSES = np.array([[0.0, -5.0, 0.0], [1.0, 2.0, 0.5], [-3.0, 4.0, 3.1], [10.0, -2.0, -3.1], [5.0, 5.0, -1.2]])
_LANDMARKS = np.array([[20.0, 0.0], [0.0, 30.0], [-20.0, 0.0], [0.0, -10.0], [12.0, 9.0]])
_CONTROLS = np.array([[5.0, 0.05 * np.pi], [2.0, -0.3], [2.0, 0.4], [7.5, 0.0], [0.0, 0.6]])
_STATE = ("x", "y", "heading")


def _where(pose) -> str:
    return "at pose (" + ", ".join(f"{v:g}" for v in pose) + ")"


@checker
def check_car_step(student_step, dt: float = 1.0, wheelbase: float = 2.0):
    """``student_step(state, control, dt, wheelbase) -> next state`` for the seed's car (heading wrapped)."""
    name, motion = "car step", CarMotion(dt, wheelbase)
    for pose, control in zip(_POSES, _CONTROLS):
        got, error = call_student(name, student_step, pose.copy(), control.copy(), dt, wheelbase)
        if error is not None:
            return error
        wrong = compare_array(name, got, motion.f(pose, control), _where(pose) + f" with control {plain(control)}",
                              labels=lambda i: f"next {_STATE[i[0]]}")
        if wrong is not None:
            if shape_of(got) == (3,) and np.isclose(np.cos(got[2]), np.cos(motion.f(pose, control)[2])):
                return failed(name, wrong.message + " — right angle, but wrap the heading to [-pi, pi)")
            return wrong
    return passed(name, "your car step matches CarMotion.f on five poses, headings near ±pi included")


@checker
def check_bearing_jacobian(student_jacobian):
    """``student_jacobian(pose, landmark) -> (2, 3)`` d(range, bearing)/d(x, y, heading)."""
    name, sensor = "range-bearing Jacobian", RangeBearingSensor()
    names = lambda i: f"d({('range', 'bearing')[i[0]]})/d({_STATE[i[1]]})"  # noqa: E731
    for pose, landmark in zip(_POSES, _LANDMARKS):
        got, error = call_student(name, student_jacobian, pose.copy(), landmark.copy())
        if error is not None:
            return error
        wrong = compare_array(name, got, sensor.jacobians(pose, landmark)[0], _where(pose), labels=names)
        if wrong is not None:
            return wrong
    return passed(name, "all six entries match the analytic Jacobian at five poses")


@checker
def check_inverse_model(student_inverse):
    """``student_inverse(pose, z) -> landmark (2,)``: where is the landmark that gave ``z``?"""
    name, sensor = "inverse sensor model", RangeBearingSensor()
    for pose, landmark in zip(_POSES, _LANDMARKS):
        z = sensor.h(pose, landmark)
        got, error = call_student(name, student_inverse, pose.copy(), z.copy())
        if error is not None:
            return error
        wrong = compare_array(name, got, landmark, _where(pose) + f" with z = ({z[0]:.3f}, {z[1]:.3f})",
                              labels=lambda i: f"landmark {'xy'[i[0]]}")
        if wrong is not None:
            return wrong
    return passed(name, "your inverse model puts every landmark back where it was")
