"""Lesson 5's checkers pass the reference solutions and catch typical mistakes with a useful message."""
import math

import numpy as np

from slamedu.exercises import lesson05

from slamedu.exercises.solutions import lesson05 as solution


def test_reference_solutions_pass():
    assert lesson05.check_diagonal_entropy(solution.diagonal_entropy)
    assert lesson05.check_reparameterised_sample(solution.reparameterised_sample)
    assert lesson05.check_mean_field_variance(solution.mean_field_variance)


def test_unfilled_stubs_give_feedback():
    def stub(*args):
        raise NotImplementedError

    for check in (lesson05.check_diagonal_entropy, lesson05.check_reparameterised_sample,
                  lesson05.check_mean_field_variance):
        feedback = check(stub)
        assert not feedback and "not implemented yet" in feedback.message


def test_entropy_mistakes_are_named():
    def variance_not_std(log_std):
        return float(np.sum(0.5 * math.log(2 * math.pi * math.e) + 2 * log_std))

    def constant_once(log_std):
        return float(np.sum(log_std)) + 0.5 * math.log(2 * math.pi * math.e)

    def no_half(log_std):
        return float(np.sum(0.5 * math.log(2 * math.pi) + log_std))

    assert "log(sigma^2)" in lesson05.check_diagonal_entropy(variance_not_std).message
    assert "once per coordinate" in lesson05.check_diagonal_entropy(constant_once).message
    assert "E[eps^2]/2" in lesson05.check_diagonal_entropy(no_half).message
    assert "got" in lesson05.check_diagonal_entropy(lambda log_std: 0.0).message


def test_sample_mistakes_are_named():
    assert "exp(log_std)" in lesson05.check_reparameterised_sample(lambda m, s, e: m + s * e).message
    assert "variance" in lesson05.check_reparameterised_sample(lambda m, s, e: m + np.exp(2 * s) * e).message
    assert "add the mean" in lesson05.check_reparameterised_sample(lambda m, s, e: np.exp(s) * e).message
    feedback = lesson05.check_reparameterised_sample(lambda m, s, e: m + np.exp(s) * e[..., ::-1])
    assert not feedback and "coordinate" in feedback.message


def test_mean_field_variance_mistakes_are_named():
    feedback = lesson05.check_mean_field_variance(lambda p: np.diag(np.linalg.inv(p)))
    assert not feedback and "diag(Lambda^-1)" in feedback.message
    feedback = lesson05.check_mean_field_variance(lambda p: 1.0 / np.sqrt(np.diag(p)))
    assert not feedback and "standard deviations" in feedback.message
    feedback = lesson05.check_mean_field_variance(lambda p: np.diag(p))
    assert not feedback and "variance of x_" in feedback.message
