"""Lesson 2's checkers pass the reference solutions and catch typical mistakes with a useful message."""
import numpy as np

from slamedu.exercises import lesson02

from slamedu.exercises.solutions import lesson02 as solution


def test_reference_solutions_pass():
    assert lesson02.check_car_step(solution.car_step)
    assert lesson02.check_bearing_jacobian(solution.bearing_jacobian)
    assert lesson02.check_inverse_model(solution.inverse_model)


def test_car_step_mistakes():
    def no_wrap(state, control, dt, wheelbase):
        x, y, theta = state
        v, steer = control
        return np.array([x + v * dt * np.cos(theta + steer), y + v * dt * np.sin(theta + steer),
                         theta + v * dt / wheelbase * np.sin(steer)])

    def heading_only(state, control, dt, wheelbase):  # forgets the steering in the direction of travel
        x, y, theta = state
        v, steer = control
        return np.array([x + v * dt * np.cos(theta), y + v * dt * np.sin(theta),
                         (theta + v * dt / wheelbase * np.sin(steer) + np.pi) % (2 * np.pi) - np.pi])

    feedback = lesson02.check_car_step(no_wrap)
    assert not feedback and "wrap the heading" in feedback.message
    feedback = lesson02.check_car_step(heading_only)
    assert not feedback and "next x" in feedback.message and "at pose (0, -5, 0)" in feedback.message


def test_jacobian_sign_error_is_named():
    def wrong_sign(pose, landmark):
        jac = solution.bearing_jacobian(pose, landmark)
        jac[1, 2] = 1.0
        return jac

    feedback = lesson02.check_bearing_jacobian(wrong_sign)
    assert not feedback
    assert "d(bearing)/d(heading) entry is wrong" in feedback.message
    assert "expected -1, got 1" in feedback.message


def test_stub_and_bad_shapes_give_feedback_not_tracebacks():
    def stub(pose, z):
        raise NotImplementedError

    assert "not implemented yet" in lesson02.check_inverse_model(stub).message
    assert "expected shape (2, 3)" in lesson02.check_bearing_jacobian(lambda p, m: np.zeros(3)).message
    assert "raised ZeroDivisionError" in lesson02.check_inverse_model(lambda p, z: 1 / 0).message
    degrees = lambda p, z: np.array([p[0] + z[0] * np.cos(p[2] + np.degrees(z[1])), p[1]])  # noqa: E731
    assert "landmark x entry is wrong" in lesson02.check_inverse_model(degrees).message
