"""Lesson 2's checkers pass the reference solutions and catch typical mistakes with a useful message."""
import numpy as np

from slamedu.exercises import lesson02

from slamedu.exercises.solutions import lesson02 as solution


def test_reference_solutions_pass():
    assert lesson02.check_car_step(solution.car_step)
    assert lesson02.check_bearing_jacobian(solution.bearing_jacobian)
    assert lesson02.check_inverse_model(solution.inverse_model)
    assert lesson02.check_jacobian_error(solution.jacobian_error)


def _car(travel, wrap=True):
    """A car step that travels along ``travel(theta, new heading, steer)``, heading wrapped or not."""
    def step(state, control, dt, wheelbase):
        x, y, theta = state
        v, steer = control
        heading = theta + v * dt / wheelbase * np.sin(steer)
        angle = travel(theta, heading, steer)
        return np.array([x + v * dt * np.cos(angle), y + v * dt * np.sin(angle),
                         (heading + np.pi) % (2 * np.pi) - np.pi if wrap else heading])
    return step


RIGHT, THETA_ONLY, NEW_HEADING = (lambda t, h, s: t + s), (lambda t, h, s: t), (lambda t, h, s: h + s)
WRAP_HINT, THETA_HINT, NEW_HINT = "wrap the heading", "not along theta alone", "not the new one"


def test_each_car_step_hint_names_its_own_mistake():
    """Issue 21: theta instead of theta + phi got "right angle, but wrap the heading" because the hint
    fired whenever the heading's cosine matched. Each hint now fires on its own mistake only."""
    assert lesson02.check_car_step(_car(RIGHT))
    cases = [(_car(RIGHT, wrap=False), WRAP_HINT, "at pose (-3, 4, 3.1)", "next heading"),
             (_car(THETA_ONLY), THETA_HINT, "at pose (0, -5, 0)", "next x"),
             (_car(THETA_ONLY, wrap=False), THETA_HINT, "at pose (0, -5, 0)", "next x"),
             (_car(NEW_HEADING), NEW_HINT, "at pose (0, -5, 0)", "next x")]
    for step, hint, where, entry in cases:
        feedback = lesson02.check_car_step(step)
        assert not feedback and hint in feedback.message, feedback.message
        assert where in feedback.message and entry in feedback.message, feedback.message
        others = {WRAP_HINT, THETA_HINT, NEW_HINT} - {hint}
        assert not any(other in feedback.message for other in others), feedback.message


def test_a_mistake_no_hint_names_gets_no_hint():
    def sine_for_cosine(state, control, dt, wheelbase):  # x uses sin: the heading is right, x is not
        right = _car(RIGHT)(state, control, dt, wheelbase)
        return np.array([state[0] + control[0] * dt * np.sin(state[2] + control[1]), right[1], right[2]])

    def heading_in_0_2pi(state, control, dt, wheelbase):  # wrapped, but to [0, 2 pi): the wrap hint is right
        right = _car(RIGHT)(state, control, dt, wheelbase)
        return np.array([right[0], right[1], right[2] % (2 * np.pi)])

    feedback = lesson02.check_car_step(sine_for_cosine)
    assert not feedback and "next x" in feedback.message and " — " not in feedback.message, feedback.message
    feedback = lesson02.check_car_step(heading_in_0_2pi)
    assert not feedback and WRAP_HINT in feedback.message, feedback.message


def test_jacobian_check_exercise_catches_the_usual_slips():
    import slamedu as se

    sensor = se.RangeBearingSensor()

    def unwrapped(jacobian, pose, landmark):
        return se.check_jacobian(lambda p: sensor.h(p, landmark), pose, jacobian(pose, landmark)).max_error

    def whole_check(jacobian, pose, landmark):
        return se.check_jacobian(lambda p: sensor.h(p, landmark), pose, jacobian(pose, landmark), angle_outputs=(1,))

    def with_itself(jacobian, pose, landmark):
        return se.check_jacobian(lambda p: sensor.h(p, landmark), pose, lambda p: jacobian(p, landmark),
                                 angle_outputs=(1,)).max_error * 0.0

    def over_the_landmark(jacobian, pose, landmark):
        return se.check_jacobian(lambda m: sensor.h(pose, m), landmark, sensor.jacobians(pose, landmark)[1],
                                 angle_outputs=(1,)).max_error + 1.0

    feedback = lesson02.check_jacobian_error(unwrapped)
    assert not feedback and "angle_outputs=(1,)" in feedback.message and "straight behind" in feedback.message
    assert "`.max_error`" in lesson02.check_jacobian_error(whole_check).message
    assert "not with itself" in lesson02.check_jacobian_error(with_itself).message
    feedback = lesson02.check_jacobian_error(over_the_landmark)
    assert not feedback and "differentiate sensor.h over the pose" in feedback.message
    assert "the right Jacobian at pose (1, 2, 0.5)" in feedback.message
    assert lesson02.check_jacobian_error(solution.jacobian_error).message.startswith("your check passes")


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
