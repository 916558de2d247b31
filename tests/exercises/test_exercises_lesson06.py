"""Lesson 6's checkers: the references pass, typical mistakes fail with a useful message."""
import numpy as np

from slamedu.exercises import lesson06

from slamedu.exercises.solutions import lesson06 as solution


def test_reference_solutions_pass():
    assert lesson06.check_pose_nees(solution.pose_nees)
    assert lesson06.check_nees_band(solution.nees_band)
    assert lesson06.check_rts_backward_pass(solution.rts_backward)


def test_unwrapped_heading_and_covariance_instead_of_inverse():
    unwrapped = lambda e, p, t: float((e - t) @ np.linalg.solve(p, e - t))  # noqa: E731
    assert "wrap it" in lesson06.check_pose_nees(unwrapped).message
    times_cov = lambda e, p, t: float(_wrapped(e - t) @ p @ _wrapped(e - t))  # noqa: E731
    assert "inverse" in lesson06.check_pose_nees(times_cov).message


def _wrapped(error):
    error = error.copy()
    error[2] = (error[2] + np.pi) % (2 * np.pi) - np.pi
    return error


def test_band_not_divided_by_runs():
    from scipy import stats

    total = lambda dof, n, c: (stats.chi2.ppf((1 - c) / 2, dof * n), stats.chi2.ppf(1 - (1 - c) / 2, dof * n))  # noqa: E731
    feedback = lesson06.check_nees_band(total)
    assert not feedback and "divide" in feedback.message


def test_smoother_mistakes():
    def forward_only(fm, fv, pm, pv, q):
        return fm, fv

    feedback = lesson06.check_rts_backward_pass(forward_only)
    assert not feedback and "smoothed mean of step" in feedback.message and "backwards" in feedback.message

    def wrong_variance(fm, fv, pm, pv, q):
        means, variances = solution.rts_backward(fm, fv, pm, pv, q)
        return means, fv

    feedback = lesson06.check_rts_backward_pass(wrong_variance)
    assert not feedback and "smoothed variance of step 0" in feedback.message
    assert "not implemented" in lesson06.check_rts_backward_pass(lambda *a: (_ for _ in ()).throw(NotImplementedError())).message
