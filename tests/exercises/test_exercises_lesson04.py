"""Lesson 4's checkers pass the reference solutions and catch typical mistakes with a useful message."""
import numpy as np

from slamedu.exercises import lesson04

from slamedu.exercises.solutions import lesson04 as solution


def test_reference_solutions_pass():
    assert lesson04.check_normalise_log_weights(solution.normalise_log_weights)
    assert lesson04.check_systematic_resample(solution.systematic_resample)
    assert lesson04.check_weighted_mean_heading(solution.weighted_mean_heading)


def test_unfilled_stubs_give_feedback():
    def stub(*args):
        raise NotImplementedError

    for check in (lesson04.check_normalise_log_weights, lesson04.check_systematic_resample,
                  lesson04.check_weighted_mean_heading):
        feedback = check(stub)
        assert not feedback and "not implemented yet" in feedback.message


def test_naive_exponentiation_is_caught():
    def naive(log_w):
        with np.errstate(all="ignore"):
            weights = np.exp(log_w) / np.sum(np.exp(log_w))
        return weights, 1.0 / np.sum(weights**2)

    feedback = lesson04.check_normalise_log_weights(naive)
    assert not feedback and "subtract the largest log-weight" in feedback.message


def test_wrong_ess_and_unnormalised_weights_are_named():
    def ess_is_n(log_w):
        weights, _ = solution.normalise_log_weights(log_w)
        return weights, float(len(weights))

    def unnormalised(log_w):
        return np.exp(log_w - np.max(log_w)), 1.0

    feedback = lesson04.check_normalise_log_weights(ess_is_n)
    assert not feedback and "ESS" in feedback.message and "1 / sum(w_i^2)" in feedback.message
    feedback = lesson04.check_normalise_log_weights(unnormalised)
    assert not feedback and "sum to" in feedback.message


def test_resampling_mistakes():
    def left_side(weights, u):  # picks a particle when the position equals its cumulative weight
        n = len(weights)
        return np.searchsorted(np.cumsum(weights), (u + np.arange(n)) / n, side="left")

    def reversed_order(weights, u):
        return solution.systematic_resample(weights, u)[::-1]

    def random_positions(weights, u):  # multinomial instead of systematic
        return np.searchsorted(np.cumsum(weights), np.random.default_rng(0).random(len(weights)))

    feedback = lesson04.check_systematic_resample(left_side)
    assert not feedback and "side='right'" in feedback.message
    feedback = lesson04.check_systematic_resample(reversed_order)
    assert not feedback and "out of order" in feedback.message
    feedback = lesson04.check_systematic_resample(random_positions)
    assert not feedback and "expected indices" in feedback.message


def test_arithmetic_mean_of_headings_is_caught():
    def arithmetic(headings, weights):
        return float(np.sum(weights * headings))

    def unwrapped(headings, weights):
        return float(np.arctan2(np.sum(weights * np.sin(headings)), np.sum(weights * np.cos(headings)))) % (2 * np.pi)

    feedback = lesson04.check_weighted_mean_heading(arithmetic)
    assert not feedback and "arithmetic mean" in feedback.message and "unit vectors" in feedback.message
    feedback = lesson04.check_weighted_mean_heading(unwrapped)
    assert not feedback and "wrap the result" in feedback.message
