"""se.check_jacobian: a right Jacobian agrees to rounding, a wrong one is found and located, angle outputs
wrap, and bad input names the field."""
import numpy as np
import pytest

import slamedu as se
from slamedu.models import numeric_jacobian


def test_a_right_jacobian_agrees_and_a_wrong_entry_is_located():
    f = lambda x: np.array([x[0] ** 2 * x[1], np.sin(x[1]) + x[2]])  # noqa: E731
    jac = lambda x: np.array([[2 * x[0] * x[1], x[0] ** 2, 0.0], [0.0, np.cos(x[1]), 1.0]])  # noqa: E731
    x = np.array([1.5, -0.7, 3.0])
    right = se.check_jacobian(f, x, jac)
    assert right and right.max_error < 1e-8
    wrong = jac(x)
    wrong[1, 1] = -wrong[1, 1]
    found = se.check_jacobian(f, x, wrong)
    assert not found and found.where == (1, 1)
    assert found.max_error == pytest.approx(2 * np.cos(-0.7), rel=1e-6)
    assert "DIFFERS" in str(found) and "output 1, input 1" in str(found)


def test_a_scalar_function_has_one_output_row():
    check = se.check_jacobian(lambda x: x @ x, np.array([1.0, 2.0]), np.array([[2.0, 4.0]]))
    assert check and check.numeric.shape == (1, 2)


def test_the_bearing_across_the_seam_needs_the_wrapped_difference():
    """A landmark straight behind the car: the bearing is -pi, and moving the pose by +-eps sideways reads
    -pi + d and pi - d. Unwrapped, the difference is about 2 pi / 2 eps; wrapped, the Jacobian agrees."""
    sensor, pose, landmark = se.RangeBearingSensor(), np.array([0.0, 0.0, 0.0]), np.array([-20.0, 0.0])
    h = lambda p: sensor.h(p, landmark)  # noqa: E731
    jac = sensor.jacobians(pose, landmark)[0]
    assert se.check_jacobian(h, pose, jac, angle_outputs=(1,))
    unwrapped = se.check_jacobian(h, pose, jac)
    assert not unwrapped and unwrapped.where == (1, 1) and unwrapped.max_error > 1e5


def test_a_batch_of_points_at_once(rng):
    motion = se.CarMotion()
    states = np.column_stack([rng.uniform(-20, 20, (50, 2)), rng.uniform(-np.pi, np.pi, 50)])
    controls = np.column_stack([rng.uniform(0, 5, 50), rng.uniform(-0.5, 0.5, 50)])
    check = se.check_jacobian(lambda s: motion.f(s, controls), states, motion.jacobian_state(states, controls),
                              angle_outputs=(2,))
    assert check and check.numeric.shape == (50, 3, 3) and len(check.where) == 3
    assert numeric_jacobian(lambda s: motion.f(s, controls), states, angle_outputs=(2,)).shape == (50, 3, 3)


def test_bad_input_names_the_field():
    f = lambda x: 2 * x  # noqa: E731
    with pytest.raises(ValueError, match="jacobian: expected shape \\(2, 2\\)"):
        se.check_jacobian(f, np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match="eps: expected a small positive step"):
        se.check_jacobian(f, np.ones(2), np.eye(2) * 2, eps=0.0)
    with pytest.raises(ValueError, match="x: contains NaN"):
        se.check_jacobian(f, np.array([1.0, np.nan]), np.eye(2))
    with pytest.raises(ValueError, match="angle_outputs: output 5 does not exist"):
        se.check_jacobian(f, np.ones(2), np.eye(2) * 2, angle_outputs=(5,))
    with pytest.raises(ValueError, match="f: returned NaN or inf"):
        se.check_jacobian(lambda x: np.where(x[0] > 0, x, np.inf), np.array([0.0, 1.0]), np.eye(2))
    with pytest.raises(ValueError, match="jacobian: contains NaN"):
        se.check_jacobian(f, np.ones(2), np.full((2, 2), np.nan))
