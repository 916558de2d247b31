r"""The Kalman filter, the RTS smoother, and the same smoother as one least-squares solve.

The world of lesson 1 is linear and Gaussian,

.. math::

    x_t = F x_{t-1} + w_t, \quad w_t \sim N(0, Q), \qquad
    z_t = H x_t + v_t, \quad v_t \sim N(0, R), \qquad x_0 \sim N(m_0, P_0),

and a step without a measurement has a row of NaN in ``zs``. Each function is written as on
the board (mean ``m``, covariance ``P``, gain ``K``, smoother gain ``G``); nothing is optimised.
``tests/textbook/test_textbook_kalman.py`` proves them equal to filterpy's ``KalmanFilter`` and
``rts_smoother``, and to the package's EKF-SLAM and Gauss-Newton smoother on the linear world.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import linalg as sparse_linalg


def predict(m, P, F, Q):
    """The motion step: the belief is carried forward and widened by the motion noise."""
    return F @ m, F @ P @ F.T + Q


def update(m, P, z, H, R):
    """Bayes' rule for Gaussians: the prior N(m, P) times the likelihood N(z; Hx, R), renormalised."""
    S = H @ P @ H.T + R                # how uncertain the predicted measurement is
    K = P @ H.T @ np.linalg.inv(S)     # the Kalman gain: how far to move towards the measurement
    m = m + K @ (z - H @ m)
    P = (np.eye(len(m)) - K @ H) @ P
    return m, P


def kalman_filter(zs, F, Q, H, R, m0, P0):
    """``(means (T, n), covariances (T, n, n), predicted means, predicted covariances)`` of steps 1..T."""
    m, P = m0, P0
    means, covs, m_pred, P_pred = [], [], [], []
    for z in zs:
        m, P = predict(m, P, F, Q)
        m_pred.append(m), P_pred.append(P)
        if not np.isnan(z).any():      # no measurement this step: the prediction is the belief
            m, P = update(m, P, z, H, R)
        means.append(m), covs.append(P)
    return np.array(means), np.array(covs), np.array(m_pred), np.array(P_pred)


def rts_smoother(means, covs, m_pred, P_pred, F):
    """The Rauch-Tung-Striebel backward pass: ``(smoothed means, smoothed covariances)``."""
    m_s, P_s = means.copy(), covs.copy()
    for t in range(len(means) - 2, -1, -1):
        G = covs[t] @ F.T @ np.linalg.inv(P_pred[t + 1])   # what step t learns from the steps after it
        m_s[t] = means[t] + G @ (m_s[t + 1] - m_pred[t + 1])
        P_s[t] = covs[t] + G @ (P_s[t + 1] - P_pred[t + 1]) @ G.T
    return m_s, P_s


def information_blocks(zs, F, Q, H, R, P0):
    r"""The chain's information :math:`\Lambda`, block by block: ``(diagonal (T, n, n), below (T-1, n, n))``.

    The motion factor of step t, :math:`\lVert x_t - F x_{t-1} \rVert^2_Q`, adds :math:`Q^{-1}` to
    block (t, t), :math:`F^\top Q^{-1} F` to block (t-1, t-1) and :math:`-Q^{-1} F` to block (t, t-1);
    a measurement :math:`\lVert z_t - H x_t \rVert^2_R` adds :math:`H^\top R^{-1} H` to block (t, t).
    The first step's factor ties :math:`x_1` to the prior, predicted: :math:`N(F m_0, F P_0 F^\top + Q)`.
    Nothing else: every other block is zero, so :math:`\Lambda` is block-tridiagonal.
    """
    T = len(zs)
    Qi, Ri = np.linalg.inv(Q), np.linalg.inv(R)
    diagonal = np.array([Qi + (F.T @ Qi @ F if t < T - 1 else 0) for t in range(T)])
    diagonal[0] += np.linalg.inv(F @ P0 @ F.T + Q) - Qi
    measured = ~np.isnan(zs).any(axis=1)
    diagonal[measured] += H.T @ Ri @ H
    below = np.repeat((-Qi @ F)[None], T - 1, axis=0)
    return diagonal, below


def information_matrix(zs, F, Q, H, R, P0):
    """The blocks of :func:`information_blocks` as one sparse ``(nT, nT)`` matrix."""
    diagonal, below = information_blocks(zs, F, Q, H, R, P0)
    n = len(F)
    D = sparse.block_diag(diagonal)
    L = sparse.bmat([[None, sparse.csr_matrix((n, n))], [sparse.block_diag(below), None]])  # blocks (t, t-1)
    return (D + L + L.T).tocsc()


def least_squares_smoother(zs, F, Q, H, R, m0, P0, covariances=True):
    """The smoother as one solve of the normal equations :math:`\\Lambda x = \\eta` over the whole chain:
    ``(means (T, n), covariances (T, n, n))``. :math:`\\Lambda` is sparse and banded, so a sparse
    solver factorises it in O(T) time and memory; the covariances are the diagonal blocks of
    :math:`\\Lambda^{-1}` (formed whole here: for lesson-sized chains; ``covariances=False`` returns the
    means alone, and None)."""
    T, n = len(zs), len(F)
    Lam = information_matrix(zs, F, Q, H, R, P0)
    eta = np.zeros((T, n))                          # each factor's pull, J^T W b
    eta[0] += np.linalg.solve(F @ P0 @ F.T + Q, F @ m0)
    measured = ~np.isnan(zs).any(axis=1)
    eta[measured] += np.linalg.solve(R, zs[measured].T).T @ H
    x = sparse_linalg.spsolve(Lam, eta.ravel()).reshape(T, n)
    if not covariances:
        return x, None
    inverse = np.linalg.inv(Lam.toarray())
    return x, np.array([inverse[n * t:n * t + n, n * t:n * t + n] for t in range(T)])


def constant_velocity(dt: float, acceleration_sd: float, position_sd: float):
    """``(F, Q, H, R)`` of a cart whose velocity is a random walk and whose position is measured:
    state (position, velocity), white-noise acceleration of ``acceleration_sd`` (m/s^2)."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = acceleration_sd**2 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    H = np.array([[1.0, 0.0]])
    R = np.array([[position_sd**2]])
    return F, Q, H, R
