"""Exercises of lesson 9, "From filter to smoother": marginalise by hand, predict where the lag stops paying."""
from __future__ import annotations

import numpy as np

from . import call_student, checker, compare_array, describe, failed, passed, shape_of


def _information_cases():
    rng = np.random.default_rng(8)
    for n, keep in ((4, [2, 3]), (5, [0, 3, 4]), (6, [1, 2, 5])):
        a = rng.normal(size=(n, n))
        yield a @ a.T + 0.5 * np.eye(n), np.array(keep)


def reference_marginal_information(information, keep):
    r"""The information of the marginal on ``keep``: :math:`H_{bb} - H_{ba} H_{aa}^{-1} H_{ab}`."""
    information = np.asarray(information, dtype=float)
    eliminate = np.setdiff1d(np.arange(len(information)), keep)
    h_ba = information[np.ix_(keep, eliminate)]
    return information[np.ix_(keep, keep)] - h_ba @ np.linalg.solve(information[np.ix_(eliminate, eliminate)], h_ba.T)


@checker
def check_schur_complement(student_marginal):
    """``student_marginal(information (n, n), keep (k,)) -> (k, k)``: the information of the marginal on ``keep``."""
    name = "Schur complement"
    for information, keep in _information_cases():
        got, error = call_student(name, student_marginal, information.copy(), keep.copy())
        if error is not None:
            return error
        expected = reference_marginal_information(information, keep)
        where = f"for a {len(information)}x{len(information)} information, keeping {keep.tolist()}"
        if shape_of(got) == expected.shape:
            block = information[np.ix_(keep, keep)]
            covariance = np.linalg.inv(information)[np.ix_(keep, keep)]
            if np.allclose(got, block):
                return failed(name, f"{where}: you kept the block H_bb, the information of b *given* the others "
                                    "(conditioning); marginalising subtracts H_ba H_aa^-1 H_ab")
            if np.allclose(got, covariance):
                return failed(name, f"{where}: that is the marginal *covariance*; the information is its inverse")
            if np.allclose(got, 2 * block - expected):
                return failed(name, f"{where}: the correction has the wrong sign; subtract H_ba H_aa^-1 H_ab")
        wrong = compare_array(name, got, expected, where)
        if wrong is not None:
            return wrong
    return passed(name, "your marginal information matches the inverse of the marginal covariance on three matrices")


def flattening_lag(lags, errors, tolerance: float = 0.1) -> int:
    """The smallest lag whose error is within ``tolerance`` (relative) of the smallest error in ``errors``."""
    lags, errors = np.asarray(lags), np.asarray(errors, dtype=float)
    return int(lags[np.flatnonzero(errors <= (1 + tolerance) * errors.min())[0]])


@checker
def check_flattening_prediction(prediction, lags, errors, tolerance: float = 0.1):
    """Your predicted lag against the measured curve: ``errors[i]`` is the error at ``lags[i]`` (sorted).

    The curve flattens at :func:`flattening_lag` (the first lag within ``tolerance`` of the best).
    A prediction passes when it is that lag or the next lag of the grid ``lags`` (taken to the
    nearest grid lag first); an earlier one is where the curve still falls, a later one is past
    the bend.
    """
    name = "where the error curve flattens"
    lags = np.asarray(lags)
    if prediction is None:
        return failed(name, "no prediction yet: set my_prediction to the lag you expect, before the dial runs")
    if isinstance(prediction, bool) or not isinstance(prediction, (int, np.integer)):
        return failed(name, f"expected your predicted lag as an integer (a number of steps), got {describe(prediction)}")
    if prediction < 0:
        return failed(name, f"a lag is a number of steps, 0 or more; got {prediction}")
    answer = flattening_lag(lags, errors, tolerance)
    position = int(np.flatnonzero(lags == answer)[0])
    accepted = lags[position:position + 2]
    closest = int(lags[np.argmin(np.abs(lags - prediction))])
    best = float(np.min(errors))
    if closest in accepted:
        return passed(name, f"the curve flattens at L = {answer} here (the first lag within {tolerance:.0%} of the "
                            f"best, {best:.3f} m), and you predicted {prediction}")
    at = float(np.asarray(errors, dtype=float)[lags == closest][0])
    if closest > answer:
        return failed(name, f"the curve flattens earlier, at L = {answer}: once the window spans the few steps "
                            "a landmark stays in view, older poses share no measurement with the new ones")
    return failed(name, f"at L = {closest} the error ({at:.3f} m) is still more than {tolerance:.0%} above the best "
                        f"({best:.3f} m); the curve keeps falling until L = {answer}: a lag shorter than the time a "
                        "landmark stays in view leaves measurements of the same landmark on both sides of the "
                        "window's edge")


#: This checker takes a value (the predicted lag) and the lesson's measured curve, not a function.
check_flattening_prediction.takes_value = True
