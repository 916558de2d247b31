"""Lesson 8's checkers: the references pass, typical mistakes fail with a useful message."""
import numpy as np

from slamedu.exercises import lesson08

from slamedu.exercises.solutions import lesson08 as solution


def test_reference_solutions_pass():
    assert lesson08.check_mad_std(solution.mad_std)
    assert lesson08.check_align_rigid(solution.align_rigid)


def test_mad_mistakes():
    assert "1.4826" in lesson08.check_mad_std(lambda v: np.median(np.abs(v - np.median(v)))).message
    assert "plain standard deviation" in lesson08.check_mad_std(np.std).message
    assert "from the median" in lesson08.check_mad_std(lambda v: 1.482602218505602 * np.median(np.abs(v))).message
    assert "not implemented" in lesson08.check_mad_std(_todo).message


def test_alignment_mistakes():
    def reflection(p, q):
        p_mean, q_mean = p.mean(0), q.mean(0)
        u, _, vt = np.linalg.svd((q - q_mean).T @ (p - p_mean))
        return u @ vt, q_mean - u @ vt @ p_mean

    assert "reflection" in lesson08.check_align_rigid(reflection).message

    def transposed(p, q):
        r, _ = solution.align_rigid(p, q)
        return r.T, q.mean(0) - r.T @ p.mean(0)

    assert not lesson08.check_align_rigid(transposed)
    assert "(R, t)" in lesson08.check_align_rigid(lambda p, q: 3).message


def _todo(*args):
    raise NotImplementedError
