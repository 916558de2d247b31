"""Lesson 1's textbook filter and smoothers equal filterpy's and the package's estimators.

On a constant-velocity cart with a measurement outage: the textbook Kalman filter equals
filterpy's ``KalmanFilter.batch_filter``, its RTS pass equals filterpy's ``rts_smoother`` and the
one least-squares solve over the chain. On the package's linear world (``se.scenarios.linear``):
EKF-SLAM is that Kalman filter and one Gauss-Newton step is that smoother, on the stacked state.
"""
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter, rts_smoother

import slamedu as se
from slamedu.textbook import kalman


@pytest.fixture(scope="module")
def cart():
    rng = np.random.default_rng(4)
    F, Q, H, R = kalman.constant_velocity(1.0, 0.2, 1.0)
    m0, P0 = np.array([0.0, 1.0]), np.diag([1.0, 0.25])
    x, zs = m0 + rng.multivariate_normal(np.zeros(2), P0), []
    for _ in range(60):
        x = F @ x + rng.multivariate_normal(np.zeros(2), Q)
        zs.append(H @ x + rng.normal(0.0, 1.0, 1))
    zs = np.array(zs)
    zs[25:40] = np.nan  # an outage: no measurement for fifteen steps
    return zs, F, Q, H, R, m0, P0


def test_the_textbook_filter_is_filterpys(cart):
    zs, F, Q, H, R, m0, P0 = cart
    m, P, _, _ = kalman.kalman_filter(zs, F, Q, H, R, m0, P0)
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x, kf.P, kf.F, kf.H, kf.Q, kf.R = m0.copy(), P0.copy(), F, H, Q, R
    means, covs, _, _ = kf.batch_filter([None if np.isnan(z).any() else z for z in zs])
    np.testing.assert_allclose(m, means, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P, covs, rtol=0, atol=1e-12)
    smoothed, smoothed_covs, _, _ = rts_smoother(means, covs, [F] * len(zs), [Q] * len(zs))
    m_s, P_s = kalman.rts_smoother(*kalman.kalman_filter(zs, F, Q, H, R, m0, P0), F)
    np.testing.assert_allclose(m_s, smoothed, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P_s, smoothed_covs, rtol=0, atol=1e-12)


def test_rts_is_one_least_squares_solve_and_never_less_certain_than_the_filter(cart):
    zs, F, Q, H, R, m0, P0 = cart
    m, P, m_pred, P_pred = kalman.kalman_filter(zs, F, Q, H, R, m0, P0)
    m_s, P_s = kalman.rts_smoother(m, P, m_pred, P_pred, F)
    m_ls, P_ls = kalman.least_squares_smoother(zs, F, Q, H, R, m0, P0)
    np.testing.assert_allclose(m_ls, m_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(P_ls, P_s, rtol=0, atol=1e-9)
    assert np.all(P_s[:, 0, 0] <= P[:, 0, 0] * (1 + 1e-12))  # the smoother's variance below the filter's
    assert P_s[-1, 0, 0] == pytest.approx(P[-1, 0, 0], rel=1e-12)  # equal at the last step


def test_the_chain_information_is_block_tridiagonal(cart):
    zs, F, Q, H, R, m0, P0 = cart
    Lam = kalman.information_matrix(zs, F, Q, H, R, P0).toarray()
    n = len(F)
    rows, cols = np.nonzero(Lam)
    assert np.abs(rows // n - cols // n).max() == 1


def _stacked(data, model):
    """``(F, Q, prior mean, prior cov)`` of the linear world as one linear system over (pose, landmarks)."""
    M = data.n_landmarks
    n = 3 + 2 * M
    Q = np.zeros((n, n))
    Q[:3, :3] = model.motion_noise
    m0 = np.concatenate([data.start_pose, np.tile(model.landmark_prior_mean, M)])
    P0 = np.zeros((n, n))
    P0[3:, 3:] = model.landmark_prior_std**2 * np.eye(2 * M)
    return np.eye(n), Q, m0, P0


def _filterpy_on_the_linear_world(data, model):
    """filterpy's KalmanFilter and rts_smoother on the stacked state, the controls added to the pose."""
    F, Q, m0, P0 = _stacked(data, model)
    n = len(F)
    kf = KalmanFilter(dim_x=n, dim_z=1)
    kf.x, kf.P, kf.F, kf.Q = m0.copy(), P0.copy(), F, Q
    means, covs, m_pred, P_pred = [], [], [], []
    for t in range(data.n_steps):
        kf.predict(u=np.concatenate([data.controls[t], [0.0], np.zeros(n - 3)]), B=np.eye(n))
        m_pred.append(kf.x.copy()), P_pred.append(kf.P.copy())
        rows = np.flatnonzero(data.obs_step == t)
        if len(rows):
            H = np.zeros((2 * len(rows), n))
            for i, (k, j) in enumerate(zip(rows, data.obs_landmark[rows])):
                H[2 * i:2 * i + 2, :2] = -np.eye(2)
                H[2 * i:2 * i + 2, 3 + 2 * j:5 + 2 * j] = np.eye(2)
            kf.update(data.obs_z[rows].ravel(), R=np.kron(np.eye(len(rows)), model.obs_noise), H=H)
        means.append(kf.x.copy()), covs.append(kf.P.copy())
    return np.array(means), np.array(covs), np.array(m_pred), np.array(P_pred)


def test_on_the_linear_world_ekf_slam_is_the_kalman_filter_and_gauss_newton_the_smoother():
    """EKF-SLAM places a landmark from its first sighting alone where the stacked filter multiplies in the
    landmark prior: with a prior of 10 km the difference is of order (sd / prior sd)^2 x 40 m, below
    1e-6 m. Gauss-Newton's first (plain) step minimises the same quadratic as the RTS smoother: equal to
    the solver's rounding."""
    world = se.scenarios.linear()
    data = se.simulate(world, seed=0)
    model = world.model().replace(landmark_prior_std=1e4)
    means, covs, m_pred, P_pred = _filterpy_on_the_linear_world(data, model)
    ekf = se.EKFSLAM(model, progress=False).run(data)
    np.testing.assert_allclose(ekf.poses[:, :2], means[:, :2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(ekf.pose_covs[:, :2, :2], covs[:, :2, :2], rtol=0, atol=1e-6)
    F = np.eye(means.shape[1])
    smoothed, smoothed_covs = kalman.rts_smoother(means, covs, m_pred, P_pred, F)
    gn = se.GaussNewtonSmoother(model, strategy="none", progress=False).run(data)
    assert gn.info.converged and gn.info.iterations == 1
    np.testing.assert_allclose(gn.poses[:, :2], smoothed[:, :2], rtol=0, atol=1e-8)
    np.testing.assert_allclose(gn.pose_covs[:, :2, :2], smoothed_covs[:, :2, :2], rtol=0, atol=1e-8)
    seen = data.landmark_observed
    landmarks = smoothed[-1, 3:].reshape(-1, 2)
    np.testing.assert_allclose(gn.landmarks[seen], landmarks[seen], rtol=0, atol=1e-8)
