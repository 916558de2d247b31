"""Lesson 9's checkers: the references pass, typical mistakes fail with a useful message."""
import numpy as np

import slamedu as se
from slamedu.exercises import lesson09
from slamedu.estimators.smoothers.window import schur_complement

from slamedu.exercises.solutions import lesson09 as solution


def test_reference_solutions_pass():
    assert lesson09.check_schur_complement(solution.marginal_information)
    assert lesson09.check_flattening_prediction(2, [0, 1, 2, 5, 10], [1.2, 1.0, 0.9, 0.88, 0.87])


def test_the_checker_agrees_with_the_smoother_s_schur_complement():
    for information, keep in lesson09._information_cases():
        reduced, _, kept = schur_complement(information, np.zeros(len(information)),
                                            np.setdiff1d(np.arange(len(information)), keep))
        np.testing.assert_array_equal(kept, keep)
        np.testing.assert_allclose(lesson09.reference_marginal_information(information, keep), reduced, atol=1e-10)


def test_schur_mistakes():
    conditioning = lambda h, keep: h[np.ix_(keep, keep)]  # noqa: E731
    assert "conditioning" in lesson09.check_schur_complement(conditioning).message
    covariance = lambda h, keep: np.linalg.inv(h)[np.ix_(keep, keep)]  # noqa: E731
    assert "covariance" in lesson09.check_schur_complement(covariance).message

    def plus(h, keep):
        return 2 * h[np.ix_(keep, keep)] - solution.marginal_information(h, keep)

    assert "sign" in lesson09.check_schur_complement(plus).message
    assert "not implemented" in lesson09.check_schur_complement(lambda h, k: (_ for _ in ()).throw(NotImplementedError())).message
    assert "shape" in lesson09.check_schur_complement(lambda h, k: h).message


def test_flattening_rule_and_predictions():
    lags, errors = [0, 1, 2, 5, 10, 20, 50], [1.2, 1.3, 0.93, 0.95, 0.96, 0.94, 1.0]
    assert lesson09.flattening_lag(lags, errors) == 2
    assert lesson09.flattening_lag(lags, errors, tolerance=0.0) == 2
    assert lesson09.flattening_lag([0, 5, 10], [3.0, 2.0, 1.0]) == 10
    assert lesson09.check_flattening_prediction(5, lags, errors)  # the next lag of the grid
    assert not lesson09.check_flattening_prediction(1, lags, errors)  # where the curve still falls
    late = lesson09.check_flattening_prediction(50, lags, errors)
    assert not late and "earlier" in late.message
    early = lesson09.check_flattening_prediction(0, [0, 1, 2, 5, 10, 20], [3, 2.5, 2, 1.5, 1.0, 0.99])
    assert not early and "keeps falling" in early.message
    assert "integer" in lesson09.check_flattening_prediction("five", lags, errors).message


def test_the_prediction_before_the_dial_is_judged_against_the_bend():
    """Lesson 9's curve (the mean lagged error over 12 draws) bends at L = 5 with 20 %: 5 and the next grid lag
    pass; L = 0, 1 and 2 are where it still falls; 20 and 50 past the bend; no prediction yet is not a pass."""
    lags = [0, 1, 2, 5, 10, 20, 50]
    errors = [1.234, 1.116, 1.032, 0.985, 0.959, 0.870, 0.848]
    assert lesson09.flattening_lag(lags, errors, tolerance=0.2) == 5
    for good in (5, 6, 10):
        assert lesson09.check_flattening_prediction(good, lags, errors, tolerance=0.2), good
    for early in (0, 1, 2, 3):
        feedback = lesson09.check_flattening_prediction(early, lags, errors, tolerance=0.2)
        assert not feedback and "keeps falling" in feedback.message and "earlier" not in feedback.message, early
    for late in (20, 50):
        feedback = lesson09.check_flattening_prediction(late, lags, errors, tolerance=0.2)
        assert not feedback and "earlier" in feedback.message and "keeps falling" not in feedback.message, late
    none = lesson09.check_flattening_prediction(None, lags, errors, tolerance=0.2)
    assert not none and "no prediction yet" in none.message
    assert "0 or more" in lesson09.check_flattening_prediction(-3, lags, errors, tolerance=0.2).message


def test_the_reference_prediction_from_the_data():
    world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
    data = se.simulate(world, seed=2)
    assert solution.predicted_flattening_lag(data, [0, 1, 2, 5, 10, 20, 50]) == 5
