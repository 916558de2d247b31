"""Lesson 1's checkers pass the reference solutions and name typical mistakes, each hint only for its own."""
import numpy as np

from slamedu.exercises import lesson01

from slamedu.exercises.solutions import lesson01 as solution


def test_reference_solutions_pass():
    assert lesson01.check_update_1d(solution.update_1d)
    assert lesson01.check_predict(solution.predict)
    assert lesson01.check_kalman_filter(solution.kalman_filter)
    assert lesson01.check_rts_smoother(solution.rts_smoother)


def test_update_mistakes():
    swapped = lambda m, P, z, r: (m + r / (P + r) * (z - m), P * r / (P + r))  # noqa: E731
    grows = lambda m, P, z, r: (m + P / (P + r) * (z - m), P + r)  # noqa: E731
    jumps = lambda m, P, z, r: (z, P * r / (P + r))  # noqa: E731
    feedback = lesson01.check_update_1d(swapped)
    assert not feedback and "P / (P + r)" in feedback.message and "grew" not in feedback.message
    feedback = lesson01.check_update_1d(grows)
    assert not feedback and "grew" in feedback.message and "r / (P + r)" not in feedback.message
    feedback = lesson01.check_update_1d(jumps)
    assert not feedback and "between the prior mean and the measurement" in feedback.message
    assert "not implemented" in lesson01.check_update_1d(lambda *a: (_ for _ in ()).throw(NotImplementedError)).message
    assert "pair" in lesson01.check_update_1d(lambda m, P, z, r: m).message


def test_predict_mistakes():
    no_noise = lambda m, P, F, Q: (F @ m, F @ P @ F.T)  # noqa: E731
    transposed = lambda m, P, F, Q: (F @ m, F.T @ P @ F + Q)  # noqa: E731
    feedback = lesson01.check_predict(no_noise)
    assert not feedback and "add the motion noise Q" in feedback.message
    feedback = lesson01.check_predict(transposed)
    assert not feedback and "F P F^T + Q" in feedback.message and "motion noise" not in feedback.message
    feedback = lesson01.check_predict(lambda m, P, F, Q: (m, F @ P @ F.T + Q))
    assert not feedback and "position mean" in feedback.message


def test_filter_mistakes():
    def updates_on_nan(zs, F, Q, H, R, m0, P0):  # forgets to skip the missing measurements
        m, P, means, covs = m0, P0, [], []
        for z in zs:
            m, P = F @ m, F @ P @ F.T + Q
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            m, P = m + K @ (z - H @ m), (np.eye(2) - K @ H) @ P
            means.append(m), covs.append(P)
        return np.array(means), np.array(covs)

    def no_predict_first(zs, F, Q, H, R, m0, P0):  # updates before it predicts
        m, P, means, covs = m0, P0, [], []
        for z in zs:
            if not np.isnan(z).any():
                K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
                m, P = m + K @ (z - H @ m), (np.eye(2) - K @ H) @ P
            means.append(m), covs.append(P)
            m, P = F @ m, F @ P @ F.T + Q
        return np.array(means), np.array(covs)

    feedback = lesson01.check_kalman_filter(updates_on_nan)
    assert not feedback and "step 10" in feedback.message and "skip the update" in feedback.message
    feedback = lesson01.check_kalman_filter(no_predict_first)
    assert not feedback and "step 0" in feedback.message and "predicts from (m0, P0)" in feedback.message


def test_smoother_mistakes():
    def wrong_gain(means, covs, m_pred, P_pred, F):
        m_s, P_s = means.copy(), covs.copy()
        for t in range(len(means) - 2, -1, -1):
            G = covs[t] @ F.T @ np.linalg.inv(P_pred[t])
            m_s[t] = means[t] + G @ (m_s[t + 1] - m_pred[t + 1])
            P_s[t] = covs[t] + G @ (P_s[t + 1] - P_pred[t + 1]) @ G.T
        return m_s, P_s

    feedback = lesson01.check_rts_smoother(wrong_gain)
    assert not feedback and "prediction of step" in feedback.message
    feedback = lesson01.check_rts_smoother(lambda means, covs, m_pred, P_pred, F: (means * 0, covs))
    assert not feedback and "last step" in feedback.message
