r"""A linear-Gaussian SLAM world whose posterior is known exactly (shared by the smoother tests).

The motion model moves the car by its control, :math:`s_t = s_{t-1} + (u_0, u_1, 0)`
(:math:`F = I`, :class:`slamedu.models.LinearMotion`), and the "sensor" measures the landmark's
offset from the car, :math:`z = m - (x, y)`, with no angle component
(:class:`slamedu.models.OffsetSensor`); ``se.scenarios.linear()`` is the public world built on them. Every factor is then linear in
the unknowns, the posterior is exactly Gaussian, and its mean and covariance
follow from one dense least-squares problem built here *without* the package's
factor graph:

.. math::

    \Lambda = A^\top A, \qquad \mu = \Lambda^{-1} A^\top b, \qquad \Sigma = \Lambda^{-1},

where :math:`A x - b` stacks the whitened residuals of all factors.

The offsets are stored in the dataset's "range" and "bearing" columns, so the
world is laid out with every landmark ahead of the car (positive "range") and
within about 3 m sideways (a valid "bearing").

Import with ``from linear_world import linear_world, exact_posterior`` (pytest puts
``tests/`` on the path).
"""
from __future__ import annotations

import numpy as np

import slamedu as se
from slamedu.models import LinearMotion, OffsetSensor


def linear_world(n_steps: int = 8, n_landmarks: int = 3, seed: int = 0, unobserved: int = 0):
    """``(model, data)``: a short straight drive past ``n_landmarks`` landmarks, all linear.

    Correlated motion and observation noise (non-diagonal covariances) so that the
    whitening is exercised. ``unobserved`` extra landmarks are never seen (they keep
    the prior). The true poses and measurements are drawn with ``seed``.
    """
    rng = np.random.default_rng(seed)
    motion_noise = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.005], [0.0, 0.005, 0.01]])
    obs_noise = np.array([[0.02, 0.004], [0.004, 0.03]])
    model = se.SlamModel(
        motion=LinearMotion(), sensor=OffsetSensor(min_range=0.0, max_range=100.0),
        motion_noise=motion_noise, obs_noise=obs_noise, landmark_prior_std=10.0,
        landmark_prior_mean=(5.0, 0.5), n_landmarks=n_landmarks + unobserved,
    )
    start = np.array([0.0, 0.0, 0.1])
    controls = np.column_stack([np.full(n_steps, 0.5), 0.05 * np.sin(np.arange(n_steps))])
    noise = rng.multivariate_normal(np.zeros(3), motion_noise, n_steps)
    true_poses = model.motion.rollout(start, controls, noise)
    seen = np.column_stack([np.linspace(8.0, 12.0, n_landmarks), rng.uniform(-1.5, 1.5, n_landmarks)])
    hidden = np.column_stack([np.full(unobserved, 30.0), np.linspace(-1.0, 1.0, unobserved)])
    true_landmarks = np.vstack([seen, hidden])
    steps, indices = [], []
    for t in range(n_steps):
        for j in range(n_landmarks):
            if (t + j) % 3 != 2:  # not every landmark at every step: uneven information
                steps.append(t)
                indices.append(j)
    steps, indices = np.array(steps), np.array(indices)
    z = model.sensor.h(true_poses[steps], true_landmarks[indices])
    z = z + rng.multivariate_normal(np.zeros(2), obs_noise, len(steps))
    data = se.Dataset(
        start_pose=start, controls=controls, obs_step=steps, obs_landmark=indices, obs_z=z,
        true_poses=true_poses, true_landmarks=true_landmarks,
        dead_reckoning=model.motion.rollout(start, controls), name="linear world",
    )
    return model, data


def exact_posterior(model, data):
    """``(mean, cov)`` of the exact Gaussian posterior over x = (poses, landmarks), by dense algebra.

    Built factor by factor with explicit loops, independently of ``slamedu.factors``.
    """
    T, M = data.n_steps, data.n_landmarks
    n = 3 * T + 2 * M
    motion_w = np.linalg.inv(np.linalg.cholesky(model.motion_noise))
    obs_w = np.linalg.inv(np.linalg.cholesky(model.obs_noise))
    rows_a, rows_b = [], []

    def pose(t):
        return slice(3 * t, 3 * t + 3)

    def landmark(j):
        return slice(3 * T + 2 * j, 3 * T + 2 * j + 2)

    for t in range(T):  # s_t - s_{t-1} = (u, 0) + w
        a = np.zeros((3, n))
        a[:, pose(t)] = np.eye(3)
        offset = np.array([*data.controls[t], 0.0])
        if t == 0:
            rhs = data.start_pose + offset
        else:
            a[:, pose(t - 1)] = -np.eye(3)
            rhs = offset
        rows_a.append(motion_w @ a)
        rows_b.append(motion_w @ rhs)
    for t, j, z in zip(data.obs_step, data.obs_landmark, data.obs_z):  # m_j - p_t = z + v
        a = np.zeros((2, n))
        a[:, landmark(j)] = np.eye(2)
        a[:, pose(t)] = -np.eye(2, 3)
        rows_a.append(obs_w @ a)
        rows_b.append(obs_w @ z)
    for j in range(M):  # m_j = mu_0 + prior noise
        a = np.zeros((2, n))
        a[:, landmark(j)] = np.eye(2) / model.landmark_prior_std
        rows_a.append(a)
        rows_b.append(np.asarray(model.landmark_prior_mean) / model.landmark_prior_std)
    design, target = np.vstack(rows_a), np.concatenate(rows_b)
    precision = design.T @ design
    cov = np.linalg.inv(precision)
    return cov @ design.T @ target, cov
