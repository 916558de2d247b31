"""Lesson 3's checkers pass the reference solutions and catch typical mistakes with a useful message."""
import numpy as np

from slamedu import RangeBearingSensor
from slamedu.exercises import lesson03

from slamedu.exercises.solutions import lesson03 as solution


def test_reference_solutions_pass():
    assert lesson03.check_predict_covariance(solution.predict_covariance)
    assert lesson03.check_add_landmark(solution.add_landmark)
    assert lesson03.check_nis(solution.nis)


def test_unfilled_stubs_give_feedback():
    def stub(*args):
        raise NotImplementedError

    for check in (lesson03.check_predict_covariance, lesson03.check_add_landmark, lesson03.check_nis):
        feedback = check(stub)
        assert not feedback and "not implemented yet" in feedback.message


def test_prediction_mistakes():
    def no_noise(cov, F, Q):
        return solution.predict_covariance(cov, F, np.zeros((3, 3)))

    def pose_block_only(cov, F, Q):
        cov = cov.copy()
        cov[:3, :3] = F @ cov[:3, :3] @ F.T + Q
        return cov

    def rows_only(cov, F, Q):
        cov = cov.copy()
        cov[:3, :3] = F @ cov[:3, :3] @ F.T + Q
        cov[:3, 3:] = F @ cov[:3, 3:]
        return cov

    def dense_with_q_everywhere(cov, F, Q):
        big_f = np.eye(len(cov))
        big_f[:3, :3] = F
        return big_f @ cov @ big_f.T + np.kron(np.eye(len(cov) // 3 + 1), Q)[: len(cov), : len(cov)]

    feedback = lesson03.check_predict_covariance(no_noise)
    assert not feedback and "add the motion noise Q" in feedback.message
    feedback = lesson03.check_predict_covariance(pose_block_only)
    assert not feedback and "cross-covariance must become F P_sm" in feedback.message
    feedback = lesson03.check_predict_covariance(rows_only)
    assert not feedback and "transpose" in feedback.message
    feedback = lesson03.check_predict_covariance(dense_with_q_everywhere)
    assert not feedback and "P_mm changed" in feedback.message


def test_add_landmark_mistakes():
    def diagonal_guess(mean, cov, z, R):
        new_mean, new_cov = solution.add_landmark(mean, cov, z, R)
        dim = len(mean)
        new_cov[dim:, :dim] = 0.0
        new_cov[:dim, dim:] = 0.0
        return new_mean, new_cov

    def no_pose_uncertainty(mean, cov, z, R):
        new_mean, new_cov = solution.add_landmark(mean, cov, z, R)
        _, g_z = RangeBearingSensor().inverse_jacobians(mean[:3], z)
        dim = len(mean)
        new_cov[dim:, dim:] = g_z @ R @ g_z.T
        return new_mean, new_cov

    def wrong_cross_sign(mean, cov, z, R):
        new_mean, new_cov = solution.add_landmark(mean, cov, z, R)
        dim = len(mean)
        new_cov[dim:, 3:dim] *= -1
        new_cov[3:dim, dim:] *= -1
        return new_mean, new_cov

    def bearing_without_heading(mean, cov, z, R):
        new_mean, new_cov = solution.add_landmark(mean, cov, z, R)
        new_mean[-2:] = mean[:2] + z[0] * np.array([np.cos(z[1]), np.sin(z[1])])
        return new_mean, new_cov

    feedback = lesson03.check_add_landmark(diagonal_guess)
    assert not feedback and "zero cross-covariance" in feedback.message
    feedback = lesson03.check_add_landmark(no_pose_uncertainty)
    assert not feedback and "G_s P_ss G_s^T" in feedback.message
    feedback = lesson03.check_add_landmark(wrong_cross_sign)
    assert not feedback and "cross-covariance" in feedback.message and "landmark 0/landmark 2 cross-covariance" in feedback.message
    feedback = lesson03.check_add_landmark(bearing_without_heading)
    assert not feedback and "mean[" in feedback.message


def test_nis_mistakes():
    def no_wrap(z, z_predicted, S):
        y = z - z_predicted
        return float(y @ np.linalg.solve(S, y))

    def times_s(z, z_predicted, S):
        y = z - z_predicted
        y[1] = (y[1] + np.pi) % (2 * np.pi) - np.pi
        return float(y @ S @ y)

    def distance(z, z_predicted, S):
        return np.sqrt(solution.nis(z, z_predicted, S))

    feedback = lesson03.check_nis(no_wrap)
    assert not feedback and "wrap it" in feedback.message
    feedback = lesson03.check_nis(times_s)
    assert not feedback and "not its inverse" in feedback.message
    feedback = lesson03.check_nis(distance)
    assert not feedback and "Mahalanobis" in feedback.message
