"""Exercises of lesson 4, "Particles": stable log-weights and ESS, systematic resampling,
the weighted mean heading.

Each checker calls the student's function on cases with a known answer, including
the ones that break naive code: log-weights around -10^4 (exp underflows to 0),
weights that put everything on one particle, headings straddling +-pi.
"""
from __future__ import annotations

import numpy as np

from ..geometry import wrap_angle
from . import as_number, call_student, checker, compare_array, describe, failed, passed

_LOG_WEIGHT_CASES = [
    np.log(np.array([0.1, 0.2, 0.3, 0.4])),
    np.array([-1e4, -1e4 - 1.0, -1e4 - 2.0, -1e4 - 0.5]),  # exp() underflows to 0 for all
    np.array([800.0, 799.0, 0.0]),                         # exp() overflows to inf
    np.array([-np.inf, 0.0, -np.inf, -np.inf]),            # one possible particle
    np.zeros(6),
]


def _normalised(log_w):
    w = np.exp(log_w - np.max(log_w))
    return w / w.sum()


@checker
def check_normalise_log_weights(student_normalise):
    """``student_normalise(log_w) -> (weights, ess)``: weights summing to 1 and ESS = 1 / sum(w^2)."""
    name = "normalise log-weights"
    for log_w in _LOG_WEIGHT_CASES:
        where = f"for log-weights {np.round(log_w, 1).tolist()}"
        result, error = call_student(name, student_normalise, log_w.copy())
        if error is not None:
            return error
        if not (isinstance(result, tuple) and len(result) == 2):
            return failed(name, f"return a pair (weights, ess), got {type(result).__name__}")
        weights, ess = result
        expected = _normalised(log_w)
        try:
            got = np.asarray(weights, dtype=float)
        except (TypeError, ValueError):
            return failed(name, f"{where}: the weights should be an array of numbers, got {describe(weights)}")
        if got.shape == expected.shape and not np.all(np.isfinite(got)):
            return failed(name, f"{where}: your weights contain NaN or inf — exp() of large log-weights "
                                "under- or overflows; subtract the largest log-weight first")
        wrong = compare_array(name, weights, expected, where, labels=lambda i: f"weight {i[0]}")
        if wrong is not None:
            if got.shape == expected.shape and not np.isclose(got.sum(), 1.0):
                return failed(name, wrong.message + f" — your weights sum to {got.sum():.4g}, not 1")
            return wrong
        wrong = compare_array(name, ess, 1.0 / np.sum(expected**2), where, labels=lambda i: "ESS")
        if wrong is not None:
            return failed(name, wrong.message + " — the ESS is 1 / sum(w_i^2) of the normalised weights")
    return passed(name, "stable for log-weights near -10^4 and +800, and the ESS is right (N for equal weights, "
                        "1 for a single survivor)")


_RESAMPLE_CASES = [
    (np.array([0.25, 0.25, 0.25, 0.25]), 0.5),
    (np.array([0.1, 0.6, 0.05, 0.25]), 0.0),
    (np.array([0.1, 0.6, 0.05, 0.25]), 0.99),
    (np.array([0.0, 0.0, 1.0, 0.0, 0.0]), 0.3),
    (np.array([0.3, 0.05, 0.05, 0.2, 0.1, 0.3]), 0.7),
]


def _systematic(weights, u, side="right"):
    positions = (u + np.arange(len(weights))) / len(weights)
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, positions, side=side)


@checker
def check_systematic_resample(student_resample):
    """``student_resample(weights, u) -> indices (N,)`` at positions (u + k) / N."""
    name = "systematic resampling"
    for weights, u in _RESAMPLE_CASES:
        where = f"for weights {weights.tolist()} and u = {u}"
        got, error = call_student(name, student_resample, weights.copy(), u)
        if error is not None:
            return error
        expected = _systematic(weights, u)
        try:
            got = np.asarray(got, dtype=float)
        except (TypeError, ValueError):
            return failed(name, f"{where}: expected an array of indices, got {describe(got)}")
        if got.shape != expected.shape:
            return failed(name, f"{where}: expected {len(expected)} indices, got shape {got.shape}")
        if not np.all(np.isfinite(got)) or not np.all(got == np.round(got)):
            return failed(name, f"{where}: indices must be whole numbers, got {got.tolist()}")
        if np.any(got < 0) or np.any(got >= len(weights)):
            return failed(name, f"{where}: index out of range in {got.astype(int).tolist()} (valid: 0..{len(weights) - 1})")
        got = got.astype(int)
        if not np.array_equal(got, expected):
            counts, right = np.bincount(got, minlength=len(weights)), np.bincount(expected, minlength=len(weights))
            hint = ""
            if np.array_equal(np.sort(got), expected):
                hint = " — the right particles but out of order; the positions increase, so should the indices"
            elif np.array_equal(got, _systematic(weights, u, side="left")) or np.any(counts[weights == 0] > 0):
                hint = (" — a position equal to a cumulative sum belongs to the next particle (so a weight-0 "
                        "particle is never picked): use side='right' in searchsorted, or <, not <=")
            return failed(name, f"{where}: expected indices {expected.tolist()} (copies per particle "
                                f"{right.tolist()}), got {got.tolist()} (copies {counts.tolist()}){hint}")
    return passed(name, "the same picks as the reference on five weight vectors, weight-0 particles never chosen")


_HEADING_CASES = [
    (np.array([0.1, 0.3]), np.array([0.5, 0.5]), 0.2),
    (np.array([np.pi - 0.1, -np.pi + 0.1]), np.array([0.5, 0.5]), -np.pi),
    (np.array([np.pi - 0.1, -np.pi + 0.3]), np.array([0.5, 0.5]), -np.pi + 0.1),
    (np.array([3.0, -3.0, 2.9]), np.array([0.2, 0.7, 0.1]), None),
    (np.array([-1.5, -1.7, 0.0]), np.array([0.45, 0.45, 0.1]), None),
]


@checker
def check_weighted_mean_heading(student_mean):
    """``student_mean(headings, weights) -> angle``: the weighted mean on the circle, in [-pi, pi)."""
    name = "weighted mean heading"
    for headings, weights, known in _HEADING_CASES:
        expected = np.arctan2(weights @ np.sin(headings), weights @ np.cos(headings)) if known is None else known
        expected = wrap_angle(expected)
        where = f"for headings {np.round(headings, 3).tolist()} with weights {weights.tolist()}"
        got, error = call_student(name, student_mean, headings.copy(), weights.copy())
        if error is not None:
            return error
        value, wrong = as_number(name, got, where)
        if wrong is not None:
            return wrong
        if abs(wrap_angle(value - expected)) < 1e-6:
            if not -np.pi <= value < np.pi:
                return failed(name, f"{where}: right direction, but wrap the result to [-pi, pi) (got {value:.4f})")
            continue
        if abs(value - float(weights @ headings)) < 1e-6:
            return failed(name, f"{where}: expected {expected:.4f}, got {value:.4f}, the arithmetic mean — "
                                "average the unit vectors (cos, sin) instead, then take atan2")
        return failed(name, f"{where}: expected {expected:.4f}, got {value:.4f}")
    return passed(name, "correct on both sides of ±pi and with unequal weights")


__all__ = ["check_normalise_log_weights", "check_systematic_resample", "check_weighted_mean_heading"]
