"""Worked solutions of lesson 1's exercises (shown by `slamedu.exercises.solution(1, name)`)."""
import numpy as np


def update_1d(m, P, z, r):
    K = P / (P + r)
    return m + K * (z - m), (1 - K) * P


def predict(m, P, F, Q):
    return F @ m, F @ P @ F.T + Q


def kalman_filter(zs, F, Q, H, R, m0, P0):
    m, P, means, covs = m0, P0, [], []
    for z in zs:
        m, P = F @ m, F @ P @ F.T + Q
        if not np.isnan(z).any():
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            m, P = m + K @ (z - H @ m), (np.eye(len(m)) - K @ H) @ P
        means.append(m)
        covs.append(P)
    return np.array(means), np.array(covs)


def rts_smoother(means, covs, m_pred, P_pred, F):
    m_s, P_s = means.copy(), covs.copy()
    for t in range(len(means) - 2, -1, -1):
        G = covs[t] @ F.T @ np.linalg.inv(P_pred[t + 1])
        m_s[t] = means[t] + G @ (m_s[t + 1] - m_pred[t + 1])
        P_s[t] = covs[t] + G @ (P_s[t + 1] - P_pred[t + 1]) @ G.T
    return m_s, P_s
