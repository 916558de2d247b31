"""Exercises of lesson 6, "Filtering versus smoothing": NEES, its band, and a smoother's backward pass."""
from __future__ import annotations

import numpy as np
from scipy import stats

from ..geometry import wrap_angle
from . import as_number, call_student, checker, compare_array, describe, failed, passed


def _cases():
    rng = np.random.default_rng(5)
    for _ in range(5):
        a = rng.normal(size=(3, 3))
        cov = a @ a.T + 0.1 * np.eye(3)
        truth = rng.normal(size=3) * [5, 5, 3]
        estimate = truth + rng.multivariate_normal(np.zeros(3), cov)
        estimate[2] = wrap_angle(estimate[2] + 2 * np.pi * rng.integers(-1, 2))  # a heading across the seam
        yield estimate, cov, truth


def reference_nees(estimate, cov, truth):
    error = np.asarray(estimate, float) - truth
    error[2] = wrap_angle(error[2])
    return float(error @ np.linalg.solve(cov, error))


@checker
def check_pose_nees(student_nees):
    """``student_nees(estimate (3,), cov (3, 3), truth (3,)) -> float``, with the heading error wrapped."""
    name = "pose NEES"
    for estimate, cov, truth in _cases():
        got, error = call_student(name, student_nees, estimate.copy(), cov.copy(), truth.copy())
        if error is not None:
            return error
        got, wrong = as_number(name, got, f"at truth {np.round(truth, 3).tolist()}")
        if wrong is not None:
            return wrong
        expected = reference_nees(estimate, cov, truth)
        raw = estimate - truth
        if np.isclose(got, float(raw @ np.linalg.solve(cov, raw))) and not np.isclose(got, expected):
            return failed(name, f"at truth {np.round(truth, 3).tolist()} the heading error is {raw[2]:.3f} rad: "
                                "wrap it to [-pi, pi) before using it")
        if np.isclose(got, float(raw @ cov @ raw)) and not np.isclose(got, expected):
            return failed(name, "you multiplied by the covariance; NEES uses its inverse, e^T P^-1 e")
        wrong = compare_array(name, got, expected, f"at truth {np.round(truth, 3).tolist()}", labels=lambda i: "NEES")
        if wrong is not None:
            return wrong
    return passed(name, "your NEES matches on five poses, one heading across ±pi")


@checker
def check_nees_band(student_band):
    """``student_band(dof, n_runs, confidence) -> (low, high)`` of the average NEES over ``n_runs``."""
    name = "chi-square band of the average NEES"
    for dof, n_runs, confidence in ((3, 1, 0.95), (3, 50, 0.95), (2, 20, 0.99)):
        got, error = call_student(name, student_band, dof, n_runs, confidence)
        if error is not None:
            return error
        alpha = 1 - confidence
        expected = np.array([stats.chi2.ppf(alpha / 2, dof * n_runs), stats.chi2.ppf(1 - alpha / 2, dof * n_runs)]) / n_runs
        unscaled = expected * n_runs
        try:
            got = np.asarray(got, dtype=float)
        except (TypeError, ValueError):
            return failed(name, f"return the pair (low, high), got {describe(got)}")
        if n_runs > 1 and got.shape == (2,) and np.allclose(got, unscaled):
            return failed(name, f"for {n_runs} runs the band is for the *average*: divide the chi-square "
                                f"quantiles of {dof * n_runs} degrees of freedom by {n_runs}")
        wrong = compare_array(name, got, expected, f"for dof={dof}, n_runs={n_runs}, confidence={confidence}",
                              labels=lambda i: ("low", "high")[i[0]] + " end", rtol=1e-4)
        if wrong is not None:
            return wrong
    return passed(name, "your band matches scipy's chi-square quantiles for three cases")


def random_walk_problem(n_steps: int = 12, seed: int = 0):
    """A 1-D random walk x_t = x_{t-1} + w_t, measured z_t = x_t + v_t, with x_0 ~ N(0, 1).

    Returns ``(z, q, r)``: measurements (T,), process variance, measurement variance.
    """
    rng = np.random.default_rng(seed)
    q, r = 0.5, 2.0
    x = np.cumsum(rng.normal(0, np.sqrt(q), n_steps)) + rng.normal()
    return x + rng.normal(0, np.sqrt(r), n_steps), q, r


def kalman_filter_1d(z, q, r):
    """The forward pass: filtered means and variances, predicted means and variances."""
    mean, var = 0.0, 1.0
    filtered_mean, filtered_var, predicted_mean, predicted_var = [], [], [], []
    for t, zt in enumerate(z):
        if t > 0:
            var = var + q
        predicted_mean.append(mean)
        predicted_var.append(var)
        gain = var / (var + r)
        mean, var = mean + gain * (zt - mean), (1 - gain) * var
        filtered_mean.append(mean)
        filtered_var.append(var)
    return tuple(np.array(a) for a in (filtered_mean, filtered_var, predicted_mean, predicted_var))


def _exact_smoother(z, q, r):
    """The smoothed posterior by dense linear algebra: the reference."""
    n = len(z)
    precision = np.diag(np.full(n, 1 / r))
    precision[0, 0] += 1.0
    for t in range(1, n):
        precision[t - 1:t + 1, t - 1:t + 1] += np.array([[1, -1], [-1, 1]]) / q
    cov = np.linalg.inv(precision)
    return cov @ (z / r), np.diag(cov)


@checker
def check_rts_backward_pass(student_backward):
    """``student_backward(filtered_mean, filtered_var, predicted_mean, predicted_var, q) -> (means, vars)``.

    The Rauch-Tung-Striebel pass from the last step back: with gain
    ``C_t = filtered_var[t] / predicted_var[t+1]``, ``m_t = f_t + C_t (m_{t+1} - p_{t+1})`` and
    ``P_t = F_t + C_t^2 (P_{t+1} - Pp_{t+1})``.
    """
    name = "RTS backward pass"
    for seed in (0, 1):
        z, q, r = random_walk_problem(seed=seed)
        forward = kalman_filter_1d(z, q, r)
        got, error = call_student(name, student_backward, *[a.copy() for a in forward], q)
        if error is not None:
            return error
        if not (isinstance(got, (tuple, list)) and len(got) == 2):
            return failed(name, "return two arrays: the smoothed means and the smoothed variances")
        means, variances = _exact_smoother(z, q, r)
        wrong = compare_array(name, got[0], means, f"(random walk, seed {seed})", labels=lambda i: f"smoothed mean of step {i[0]}")
        if wrong is None:
            wrong = compare_array(name, got[1], variances, f"(random walk, seed {seed})",
                                  labels=lambda i: f"smoothed variance of step {i[0]}")
        if wrong is not None:
            if np.allclose(np.asarray(got[0], float)[-1:], means[-1:]) and not np.allclose(got[0], means):
                wrong = failed(name, wrong.message + " — the last step is right (it equals the filter), so look at "
                                                     "the recursion, which runs backwards from it")
            return wrong
    return passed(name, "your smoother equals the exact posterior of the random walk (dense linear algebra)")
