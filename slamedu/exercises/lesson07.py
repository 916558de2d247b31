"""Exercises of lesson 7, "Scaling": fit an exponent, the sparsity of the smoother, the EKF's memory."""
from __future__ import annotations

import numpy as np

from . import as_number, call_student, checker, compare_array, describe, failed, passed, shape_of


@checker
def check_loglog_slope(student_slope):
    """``student_slope(sizes, times) -> b`` with ``times ~ a * sizes**b`` (least squares in log-log)."""
    name = "log-log slope"
    rng = np.random.default_rng(6)
    for exponent in (1.0, 2.0, 0.5):
        sizes = np.array([50, 100, 200, 400, 800])
        times = 1e-4 * sizes**exponent * np.exp(rng.normal(0, 0.05, sizes.size))
        got, error = call_student(name, student_slope, sizes.copy(), times.copy())
        if error is not None:
            return error
        got, wrong = as_number(name, got, f"for times growing like size^{exponent:g}")
        if wrong is not None:
            return wrong
        expected = np.polyfit(np.log(sizes), np.log(times), 1)[0]
        linear = np.polyfit(sizes, times, 1)[0]
        if np.isclose(got, linear):
            return failed(name, "you fitted a straight line to the raw numbers; fit log(time) against log(size)")
        wrong = compare_array(name, got, expected, f"for times growing like size^{exponent:g}", labels=lambda i: "slope",
                              rtol=1e-3)
        if wrong is not None:
            return wrong
    return passed(name, "your slopes recover exponents 1, 2 and 0.5 from noisy timings")


def _reference_pattern(n_steps, n_landmarks, obs_step, obs_landmark):
    n = 3 * n_steps + 2 * n_landmarks
    mask = np.zeros((n, n), bool)

    def connect(a, b):
        mask[np.ix_(a, b)] = True
        mask[np.ix_(b, a)] = True

    poses = [np.arange(3 * t, 3 * t + 3) for t in range(n_steps)]
    for t in range(n_steps):
        connect(poses[t], poses[t])
        if t:
            connect(poses[t - 1], poses[t])
    for j in range(n_landmarks):
        block = 3 * n_steps + np.arange(2 * j, 2 * j + 2)
        connect(block, block)
    for t, j in zip(obs_step, obs_landmark):
        connect(poses[t], 3 * n_steps + np.arange(2 * j, 2 * j + 2))
    return mask


@checker
def check_information_sparsity(student_pattern):
    """``student_pattern(n_steps, n_landmarks, obs_step, obs_landmark) -> (n, n) bool``: the blocks of J^T J.

    Block level: a 3x3 block per pose pair and a 2x2 (or 3x2) block per landmark pair that a factor links.
    """
    name = "sparsity of the information matrix"
    cases = [(4, 2, [0, 1, 3], [0, 0, 1]), (6, 3, [0, 2, 2, 5], [0, 1, 2, 0])]
    for n_steps, n_landmarks, steps, landmarks in cases:
        got, error = call_student(name, student_pattern, n_steps, n_landmarks, list(steps), list(landmarks))
        if error is not None:
            return error
        expected = _reference_pattern(n_steps, n_landmarks, steps, landmarks)
        if shape_of(got) != expected.shape:
            return failed(name, f"for T={n_steps}, M={n_landmarks} expected an array of shape {expected.shape}, "
                                f"got {describe(got)}")
        got = np.asarray(got, dtype=float)
        got = got.astype(bool)
        if not np.array_equal(got, expected):
            i, j = np.argwhere(got != expected)[0]
            part = lambda k: f"pose {k // 3}" if k < 3 * n_steps else f"landmark {(k - 3 * n_steps) // 2}"  # noqa: E731
            should = "non-zero" if expected[i, j] else "zero"
            return failed(name, f"for T={n_steps}, M={n_landmarks}: entry ({i}, {j}), linking {part(i)} and "
                                f"{part(j)}, should be {should}")
    return passed(name, "your pattern is exactly the pose chain plus one block per observation")


@checker
def check_ekf_memory(student_bytes):
    """``student_bytes(n_landmarks) -> bytes`` of the EKF's dense float64 covariance of pose and map."""
    name = "EKF covariance memory"
    for m in (1, 10, 1000):
        got, error = call_student(name, student_bytes, m)
        if error is not None:
            return error
        got, wrong = as_number(name, got, f"for M={m}")
        if wrong is not None:
            return wrong
        expected = 8 * (3 + 2 * m) ** 2
        if np.isclose(got, 8 * (3 + m) ** 2):
            return failed(name, "each landmark adds two numbers (x and y) to the state, not one")
        if np.isclose(8 * got, expected):
            return failed(name, f"for M={m} you counted {got:g} numbers; each float64 takes 8 bytes")
        wrong = compare_array(name, got, expected, f"for M={m}", labels=lambda i: "byte count")
        if wrong is not None:
            return wrong
    return passed(name, f"right: at M = 10,000 the covariance alone takes {8 * 20003**2 / 2**30:.1f} GiB")


@checker
def check_apparent_slope(student_slope):
    """``student_slope(a, b, sizes) -> s``: the log-log slope fitted to times ``a + b * sizes`` (a fixed
    part ``a`` per iteration and a linear part)."""
    name = "apparent slope"
    for a, b in ((0.0, 1e-3), (0.2, 1e-4), (0.05, 1e-5)):
        sizes = np.array([250, 500, 1000, 2000, 4000], dtype=float)
        got, error = call_student(name, student_slope, a, b, sizes.copy())
        if error is not None:
            return error
        got, wrong = as_number(name, got, f"for a={a:g}, b={b:g}")
        if wrong is not None:
            return wrong
        times = a + b * sizes
        expected = float(np.polyfit(np.log(sizes), np.log(times), 1)[0])
        if np.isclose(got, expected, rtol=1e-6, atol=1e-9):
            continue
        if np.isclose(got, 1.0):
            return failed(name, f"for a={a:g} you gave 1, the slope of the growing part b*T alone; "
                                "the fixed part a is in every time the clock measures")
        local = b * sizes / times  # d log t / d log T at each size
        if np.any(np.isclose(got, local, rtol=1e-6)):
            return failed(name, "that is the local slope d log t / d log T at one size; fit one line through "
                                "all the sizes")
        if np.isclose(got, np.polyfit(sizes, times, 1)[0]):
            return failed(name, "you fitted a straight line to the raw numbers; fit log(time) against log(size)")
        wrong = compare_array(name, got, expected, f"for a={a:g}, b={b:g}", labels=lambda i: "slope", rtol=1e-6)
        if wrong is not None:
            return wrong
    return passed(name, "right: a fixed part flattens the log-log slope below 1 though the cost that grows is linear")
