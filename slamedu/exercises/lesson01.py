"""Exercises of lesson 1, "Filtering and smoothing on a line": the Kalman update, the prediction,
the whole filter with a missing measurement, the RTS smoother.

Each checker runs the student's function on cases where the answer is known (the textbook versions
of :mod:`slamedu.textbook.kalman`) and names what differs, and the usual mistake behind it.
"""
from __future__ import annotations

import numpy as np

from ..textbook import kalman
from . import call_student, checker, compare_array, failed, passed, plain

_CASES_1D = [(0.0, 4.0, 2.0, 1.0), (10.0, 0.5, 9.0, 2.0), (-3.0, 1.0, 1.0, 1.0), (2.5, 9.0, -1.0, 0.25)]


def _close(a, b) -> bool:
    return bool(np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-9, atol=1e-12))


@checker
def check_update_1d(student_update):
    """``student_update(m, P, z, r) -> (m, P)``: the prior N(m, P) times the measurement N(z; x, r)."""
    name = "Kalman update in 1-D"
    for m, P, z, r in _CASES_1D:
        got, error = call_student(name, student_update, m, P, z, r)
        if error is not None:
            return error
        if not isinstance(got, tuple) or len(got) != 2:
            return failed(name, "return the pair (mean, variance), e.g. `return m_new, P_new`")
        K = P / (P + r)
        right = (m + K * (z - m), (1 - K) * P)
        if _close(got, right):
            continue
        where = f"for m={m:g}, P={P:g}, z={z:g}, r={r:g}"
        swapped = r / (P + r)
        if _close(got[0], m + swapped * (z - m)):
            return failed(name, f"{where} your mean is {float(got[0]):.4g}, expected {right[0]:.4g}: the gain is "
                                "K = P / (P + r), the prior's share of the total variance (you used r / (P + r))")
        if _close(got[0], right[0]) and float(got[1]) > P:
            return failed(name, f"{where} the mean is right but the variance grew to {float(got[1]):.4g}: a measurement "
                                f"can only shrink it, to (1 - K) P = {right[1]:.4g}")
        if _close(got[0], right[0]):
            return failed(name, f"{where} the mean is right; the variance should be (1 - K) P = {right[1]:.4g}, "
                                f"got {float(got[1]):.4g}")
        return failed(name, f"{where} expected the mean {right[0]:.4g}, got {float(got[0]):.4g}: the posterior mean is "
                            "m + K (z - m), between the prior mean and the measurement")
    return passed(name, "your update is the product of the two Gaussians on four cases")


@checker
def check_predict(student_predict):
    """``student_predict(m, P, F, Q) -> (m, P)``: the belief carried one step by x' = F x + w."""
    name = "prediction"
    F, Q, _, _ = kalman.constant_velocity(1.0, 0.5, 1.0)
    cases = [(np.array([0.0, 1.0]), np.diag([1.0, 0.25])), (np.array([5.0, -2.0]), np.array([[2.0, 0.5], [0.5, 1.0]]))]
    for m, P in cases:
        got, error = call_student(name, student_predict, m.copy(), P.copy(), F, Q)
        if error is not None:
            return error
        if not isinstance(got, tuple) or len(got) != 2:
            return failed(name, "return the pair (mean, covariance)")
        right_m, right_P = kalman.predict(m, P, F, Q)
        where = f"from m={plain(m)}"
        wrong = compare_array(name, got[0], right_m, where, labels=lambda i: ("position", "velocity")[i[0]] + " mean")
        if wrong is not None:
            return wrong
        if _close(got[1], F @ P @ F.T):
            return failed(name, f"{where} your covariance is F P F^T: add the motion noise Q, which is what makes "
                                "a prediction less certain than the belief it came from")
        if _close(got[1], F.T @ P @ F + Q):
            return failed(name, f"{where} your covariance is F^T P F + Q: the order is F P F^T + Q")
        wrong = compare_array(name, got[1], right_P, where,
                              labels=lambda i: "covariance (" + ", ".join(("position", "velocity")[k] for k in i) + ")")
        if wrong is not None:
            return wrong
    return passed(name, "your prediction is F m and F P F^T + Q")


def _cart(seed: int = 3, n_steps: int = 30):
    rng = np.random.default_rng(seed)
    F, Q, H, R = kalman.constant_velocity(1.0, 0.3, 1.0)
    m0, P0 = np.array([0.0, 1.0]), np.diag([1.0, 0.25])
    x, zs = m0.copy(), []
    for _ in range(n_steps):
        x = F @ x + rng.multivariate_normal(np.zeros(2), Q)
        zs.append(H @ x + rng.normal(0.0, 1.0, 1))
    zs = np.array(zs)
    zs[10:16] = np.nan
    return zs, F, Q, H, R, m0, P0


@checker
def check_kalman_filter(student_filter):
    """``student_filter(zs, F, Q, H, R, m0, P0) -> (means (T, 2), covariances (T, 2, 2))``, with missing
    measurements (NaN rows) skipped: checked step by step against the textbook filter."""
    name = "Kalman filter"
    zs, F, Q, H, R, m0, P0 = _cart()
    got, error = call_student(name, student_filter, zs.copy(), F, Q, H, R, m0.copy(), P0.copy())
    if error is not None:
        return error
    if not isinstance(got, tuple) or len(got) < 2:
        return failed(name, "return (means, covariances): two arrays, one row per step")
    means, covs = np.asarray(got[0], dtype=float), np.asarray(got[1], dtype=float)
    right_m, right_P, _, _ = kalman.kalman_filter(zs, F, Q, H, R, m0, P0)
    if means.shape != right_m.shape or covs.shape != right_P.shape:
        return failed(name, f"expected means of shape {right_m.shape} and covariances of shape {right_P.shape}, got "
                            f"{means.shape} and {covs.shape}")
    for t in range(len(zs)):
        if _close(means[t], right_m[t]) and _close(covs[t], right_P[t]):
            continue
        missing = bool(np.isnan(zs[t]).any())
        what = "mean" if not _close(means[t], right_m[t]) else "covariance"
        hint = ""
        if missing and not np.all(np.isfinite(means[t])):
            hint = ": this step has no measurement (NaN); skip the update and keep the prediction"
        elif missing:
            hint = ": this step has no measurement; the belief is the prediction alone"
        elif t == 0:
            hint = ": the first step predicts from (m0, P0) before it updates"
        return failed(name, f"step {t}: your {what} differs from the textbook filter's (expected mean "
                            f"{plain(right_m[t])}, got {plain(means[t])}){hint}")
    return passed(name, f"your filter matches the textbook one at all {len(zs)} steps, through the gap in the measurements")


@checker
def check_rts_smoother(student_smoother):
    """``student_smoother(means, covs, m_pred, P_pred, F) -> (smoothed means, smoothed covariances)``."""
    name = "RTS smoother"
    zs, F, Q, H, R, m0, P0 = _cart()
    filtered = kalman.kalman_filter(zs, F, Q, H, R, m0, P0)
    got, error = call_student(name, student_smoother, *(a.copy() for a in filtered), F)
    if error is not None:
        return error
    if not isinstance(got, tuple) or len(got) < 2:
        return failed(name, "return (smoothed means, smoothed covariances)")
    means, covs = np.asarray(got[0], dtype=float), np.asarray(got[1], dtype=float)
    right_m, right_P = kalman.rts_smoother(*filtered, F)
    if means.shape != right_m.shape:
        return failed(name, f"expected smoothed means of shape {right_m.shape}, got {means.shape}")
    if not _close(means[-1], right_m[-1]):
        return failed(name, "the last step's smoothed estimate is the filter's own: the backward pass starts there")
    for t in range(len(means) - 2, -1, -1):
        if _close(means[t], right_m[t]) and _close(covs[t], right_P[t]):
            continue
        m, P, m_pred, P_pred = filtered
        G_wrong = P[t] @ F.T @ np.linalg.inv(P_pred[t])
        if _close(means[t], m[t] + G_wrong @ (right_m[t + 1] - m_pred[t + 1])):
            return failed(name, f"step {t}: your gain uses the prediction of step {t}; it is "
                                f"G = P_t F^T (P^-_(t+1))^-1, with the prediction of the step after")
        return failed(name, f"step {t} (the first step back that differs): expected mean {plain(right_m[t])}, "
                            f"got {plain(means[t])}")
    return passed(name, "your backward pass matches the textbook RTS smoother at every step")
