"""Exercises of lesson 2, "The world": the car step, the sensor Jacobian, checking a Jacobian by finite
differences, the inverse model.

Each checker calls the student's function on a handful of poses (headings near
+-pi included) and compares with the package's own models.
"""
from __future__ import annotations

import numpy as np

from ..geometry import wrap_angle
from ..models import CarMotion, RangeBearingSensor, jacobian_check
from . import as_number, call_student, checker, compare_array, failed, passed, plain, shape_of

_POSES = np.array([[0.0, -5.0, 0.0], [1.0, 2.0, 0.5], [-3.0, 4.0, 3.1], [10.0, -2.0, -3.1], [5.0, 5.0, -1.2]])
_LANDMARKS = np.array([[20.0, 0.0], [0.0, 30.0], [-20.0, 0.0], [0.0, -10.0], [12.0, 9.0]])
_CONTROLS = np.array([[5.0, 0.05 * np.pi], [2.0, -0.3], [2.0, 0.4], [7.5, 0.0], [0.0, 0.6]])
_STATE = ("x", "y", "heading")


def _where(pose) -> str:
    return "at pose (" + ", ".join(f"{v:g}" for v in pose) + ")"


def _car_mistakes(pose, control, dt, wheelbase):
    """``(hint, the pose that mistake returns)`` for typical wrong car steps; headings compared wrapped."""
    (x, y, theta), (v, steer) = pose, control
    heading = theta + v * dt / wheelbase * np.sin(steer)
    along = lambda angle: [x + v * dt * np.cos(angle), y + v * dt * np.sin(angle), heading]  # noqa: E731
    return [
        ("right position and angle, but wrap the heading to [-pi, pi)", along(theta + steer)),
        ("the car travels along its heading turned by the steering, cos(theta + phi) and sin(theta + phi), "
         "not along theta alone", along(theta)),
        ("the car travels along the heading it had at the start of the step, theta_(t-1) + phi, "
         "not the new one", along(heading + steer)),
    ]


def _same_pose(got, expected) -> bool:
    """The same position, and headings equal up to a multiple of 2 pi."""
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    return bool(np.allclose(got[:2], expected[:2], rtol=1e-6, atol=1e-8)
                and np.isclose(wrap_angle(got[2] - expected[2]), 0.0, atol=1e-8))


@checker
def check_car_step(student_step, dt: float = 1.0, wheelbase: float = 2.0):
    """``student_step(state, control, dt, wheelbase) -> next state`` for the seed's car (heading wrapped).

    A hint is added only when the answer is exactly what one typical mistake gives (the heading not
    wrapped, travelling along theta instead of theta + phi, or along the new heading).
    """
    name, motion = "car step", CarMotion(dt, wheelbase)
    for pose, control in zip(_POSES, _CONTROLS):
        got, error = call_student(name, student_step, pose.copy(), control.copy(), dt, wheelbase)
        if error is not None:
            return error
        wrong = compare_array(name, got, motion.f(pose, control), _where(pose) + f" with control {plain(control)}",
                              labels=lambda i: f"next {_STATE[i[0]]}")
        if wrong is not None:
            if shape_of(got) == (3,):
                for hint, mistake in _car_mistakes(pose, control, dt, wheelbase):
                    if _same_pose(got, mistake):  # exactly this mistake (the first: only the wrap is missing)
                        return failed(name, wrong.message + " — " + hint)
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


def _sign_error(pose, landmark):
    """The range-bearing Jacobian with the classic slip: d(bearing)/d(heading) = +1."""
    jac = RangeBearingSensor().jacobians(pose, landmark)[0].copy()
    jac[1, 2] = 1.0
    return jac


def _right(pose, landmark):
    return RangeBearingSensor().jacobians(pose, landmark)[0]


#: (which Jacobian, pose, landmark, what the case shows): the last landmark is straight behind the car,
#: where the bearing is -pi and a sideways step of the pose reads pi - d on one side, -pi + d on the other.
_JACOBIAN_CASES = [
    (_right, np.array([1.0, 2.0, 0.5]), np.array([12.0, 9.0]), "the right Jacobian"),
    (_sign_error, np.array([1.0, 2.0, 0.5]), np.array([12.0, 9.0]), "a Jacobian with d(bearing)/d(heading) = +1"),
    (_right, np.array([0.0, 0.0, 0.0]), np.array([-20.0, 0.0]), "the right Jacobian, landmark straight behind"),
]


@checker
def check_jacobian_error(student_error):
    """``student_error(jacobian, pose, landmark) -> float``: the largest difference between
    ``jacobian(pose, landmark)`` and the finite differences of the range-bearing ``h`` over the pose
    (``se.check_jacobian``, the bearing's differences wrapped)."""
    name, sensor = "Jacobian check", RangeBearingSensor()
    for jacobian, pose, landmark, what in _JACOBIAN_CASES:
        got, error = call_student(name, student_error, jacobian, pose.copy(), landmark.copy())
        if error is not None:
            return error
        where = f"for {what} at pose {plain(pose)}, landmark {plain(landmark)}"
        if hasattr(got, "max_error"):
            return failed(name, f"{where}: you returned the whole check; return its largest difference, "
                                "`.max_error`")
        got, error = as_number(name, got, where)
        if error is not None:
            return error
        expected = jacobian_check.check_jacobian(lambda p: sensor.h(p, landmark), pose, jacobian(pose, landmark),
                                                 angle_outputs=(1,)).max_error
        if expected < 1e-6:                      # a right Jacobian: rounding only
            if got > 1e3 and what.endswith("behind"):
                return failed(name, f"{where}: expected about 0, got {got:.3g} — the bearing is -pi here and "
                                    "jumps by 2 pi across the seam: wrap its differences (angle_outputs=(1,))")
            if not 0 <= got < 1e-4:
                return failed(name, f"{where}: expected about 0 (rounding only), got {got:.3g} — differentiate "
                                    "sensor.h over the pose, with the landmark held fixed")
        elif not np.isclose(got, expected, rtol=1e-3):
            hint = (" — your check finds no difference: compare jacobian(pose, landmark) with finite differences "
                    "of sensor.h, not with itself" if abs(got) < 1e-4 else "")
            return failed(name, f"{where}: expected a largest difference of {expected:.4g}, got {got:.4g}{hint}")
    return passed(name, "your check passes the right Jacobian (the landmark behind the car included) and "
                        "finds the sign error")


__all__ = ["check_bearing_jacobian", "check_car_step", "check_inverse_model", "check_jacobian_error"]
