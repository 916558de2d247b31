"""Exercises of lesson 5, "The seed, reproduced and improved": the entropy of a diagonal
Gaussian, the reparameterised sample, and the mean-field variance of a correlated Gaussian.

Each checker calls the student's function on cases with a known answer and names the
typical slip: a missing 1/2, standard deviations where variances belong, the diagonal of
the covariance where the diagonal of the precision belongs.
"""
from __future__ import annotations

import math

import numpy as np

from . import call_student, checker, compare_array, failed, passed, shape_of

_LOG_STD_CASES = [np.zeros(1), np.log(np.array([0.01, 0.01, 0.01])), np.array([-2.0, 0.5, 1.0, 3.0])]


def _entropy(log_std):
    return float(np.sum(0.5 * (1.0 + math.log(2 * math.pi)) + log_std))


@checker
def check_diagonal_entropy(student_entropy):
    """``student_entropy(log_std) -> float``: H of N(mu, diag(exp(log_std))^2), in nats."""
    name = "entropy of a diagonal Gaussian"
    for log_std in _LOG_STD_CASES:
        where = f"for log_std = {np.round(log_std, 3).tolist()}"
        result, error = call_student(name, student_entropy, log_std.copy())
        if error is not None:
            return error
        try:
            got = float(np.asarray(result, dtype=float))
        except (TypeError, ValueError):
            return failed(name, f"{where}: return one number (the total entropy), got {type(result).__name__}")
        expected = _entropy(log_std)
        if np.isclose(got, expected, rtol=1e-9, atol=1e-9):
            continue
        n = len(log_std)
        hints = [
            (float(np.sum(0.5 * math.log(2 * math.pi * math.e) + 2 * log_std)),
             "you used log(sigma^2) where log(sigma) belongs: H = sum_i (1/2 log(2 pi e) + log sigma_i)"),
            (float(np.sum(log_std)) + 0.5 * math.log(2 * math.pi * math.e),
             "the constant 1/2 log(2 pi e) is paid once per coordinate, not once in all"),
            (float(np.sum(log_std)), "you left out the constant 1/2 log(2 pi e) per coordinate"),
            (float(np.sum(0.5 * math.log(2 * math.pi) + log_std)), "the constant is 1/2 (1 + log 2 pi): the +1/2 per "
                                                                  "coordinate is E[eps^2]/2"),
        ]
        for value, hint in hints:
            if np.isclose(got, value, rtol=1e-9, atol=1e-9):
                return failed(name, f"{where}: expected {expected:.6g}, got {got:.6g} — {hint}")
        return failed(name, f"{where}: expected {expected:.6g}, got {got:.6g} (n = {n} coordinates; "
                            "H = sum_i (1/2 (1 + log 2 pi) + log sigma_i))")
    return passed(name, "right for one and several coordinates, including the seed's sigma = 0.01 "
                        "(negative entropy is fine for a narrow density)")


@checker
def check_reparameterised_sample(student_sample):
    """``student_sample(mean, log_std, eps) -> x``: x = mean + exp(log_std) * eps, elementwise, batched."""
    name = "reparameterised sample"
    rng = np.random.default_rng(4)
    mean = np.array([1.0, -2.0, 0.5])
    log_std = np.log(np.array([0.1, 2.0, 0.01]))
    for eps in (np.array([1.0, 1.0, 1.0]), rng.standard_normal((5, 3))):
        where = f"for mean {mean.tolist()}, std {np.exp(log_std).round(3).tolist()} and eps of shape {eps.shape}"
        result, error = call_student(name, student_sample, mean.copy(), log_std.copy(), eps.copy())
        if error is not None:
            return error
        expected = mean + np.exp(log_std) * eps
        got = np.asarray(result, dtype=float) if shape_of(result) == expected.shape else None
        if got is not None and np.allclose(got, mean + log_std * eps):
            return failed(name, f"{where}: you scaled eps by log_std; scale it by the standard deviation exp(log_std)")
        if got is not None and np.allclose(got, mean + np.exp(2 * log_std) * eps):
            return failed(name, f"{where}: you scaled eps by the variance; scale it by the standard deviation")
        if got is not None and np.allclose(got, np.exp(log_std) * eps):
            return failed(name, f"{where}: add the mean: x = mean + sigma * eps")
        wrong = compare_array(name, result, expected, where,
                              labels=lambda i: f"sample {i[0]}, coordinate {i[-1]}" if len(i) > 1 else f"coordinate {i[0]}")
        if wrong is not None:
            return wrong
    return passed(name, "x = mu + sigma * eps, for one eps and for a batch: the randomness is all in eps, so "
                        "gradients flow to mu and log sigma")


_PRECISIONS = [
    np.array([[2.0, 0.0], [0.0, 0.5]]),
    np.array([[4.0, 1.0], [1.0, 1.0]]),
    np.array([[101.0, -99.0], [-99.0, 101.0]]),  # strongly correlated: the seed's situation
]


@checker
def check_mean_field_variance(student_variance):
    """``student_variance(precision) -> (2,)``: the mean-field optimum's variances for N(0, precision^-1)."""
    name = "mean-field variance"
    for precision in _PRECISIONS:
        where = f"for the precision matrix {precision.tolist()}"
        result, error = call_student(name, student_variance, precision.copy())
        if error is not None:
            return error
        expected = 1.0 / np.diag(precision)
        got = np.asarray(result, dtype=float) if shape_of(result) == (2,) else None
        if got is not None and np.allclose(got, np.diag(np.linalg.inv(precision))) \
                and not np.allclose(expected, got):
            return failed(name, f"{where}: those are the true marginal variances diag(Lambda^-1); the mean field "
                                "gets 1 / diag(Lambda), smaller when the coordinates are correlated")
        if got is not None and np.allclose(got, np.sqrt(expected)) and not np.allclose(expected, got):
            return failed(name, f"{where}: those are standard deviations; return variances 1 / Lambda_ii")
        wrong = compare_array(name, result, expected, where, labels=lambda i: f"variance of x_{i[0] + 1}")
        if wrong is not None:
            return wrong
    return passed(name, "1 / Lambda_ii: with correlation 0.98 the mean field reports a variance about 50 times "
                        "smaller than the truth, the shrinkage lesson 5 measures on the seed world")
