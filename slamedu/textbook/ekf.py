r"""EKF-SLAM as it is written on the board: one joint Gaussian over the pose and the map.

The state is the pose and the M landmarks, :math:`\mu = (s, m_0, \dots, m_{M-1})` with
:math:`s = (x, y, \theta)`: landmark ``j`` lives at rows ``3 + 2j, 3 + 2j + 1``. A landmark not seen
yet has zero rows and columns in :math:`P` (it is not part of the Gaussian yet); its first sighting
places it (:func:`add_landmark`), every later one updates the whole state (:func:`update`). The
dataset says which landmark each measurement is of (known data association).

One step of the filter, in the order the fast filter takes (:func:`ekf_slam`):

1. :func:`predict` with the step's control;
2. :func:`update` with each re-sighting of a landmark seen before this step, in the data's order;
3. :func:`add_landmark` from the first measurement of each landmark new in this step;
4. :func:`update` with that new landmark's other measurements of the step, if any.

Everything is dense numpy: each prediction and update costs :math:`O(M^3)`, which is what makes it
readable. :class:`slamedu.EKFSLAM` is the fast version: ``tests/textbook/test_textbook_ekf.py`` proves it
gives these numbers (to 1e-9) with its defaults, the gate included, while touching only the blocks
of :math:`P` the algebra changes (:math:`O(M)` prediction, :math:`O(M^2)` update).
"""
from __future__ import annotations

import numpy as np

from ..geometry import wrap_angle
from ..models import SlamModel


def rows(j: int) -> slice:
    """Where landmark ``j`` lives in the state: rows ``3 + 2j`` and ``3 + 2j + 1``."""
    return slice(3 + 2 * j, 5 + 2 * j)


def predict(mu, P, u, model: SlamModel):
    r"""The motion step: only the pose moves, and the belief widens by the motion noise.

    .. math::

        \mu_s \leftarrow f(\mu_s, u), \qquad
        P \leftarrow F_x P F_x^\top + Q_x, \qquad
        F_x = \begin{pmatrix} F & 0 \\ 0 & I \end{pmatrix},\;
        Q_x = \begin{pmatrix} Q & 0 \\ 0 & 0 \end{pmatrix},

    with :math:`F = \partial f/\partial s` at the old pose (the time step ``dt`` is the motion
    model's own: ``model.motion.dt``). Returns the new ``(mu, P)``.
    """
    n = len(mu)
    F = np.eye(n)
    F[:3, :3] = model.motion.jacobian_state(mu[:3], u)
    Q = np.zeros((n, n))
    Q[:3, :3] = model.motion_noise
    mu = mu.copy()
    mu[:3] = model.motion.f(mu[:3], u)
    return mu, F @ P @ F.T + Q


def update(mu, P, z, j: int, model: SlamModel, gate: float | None = None):
    r"""Bayes' rule for a measurement :math:`z = (r, \beta)` of landmark ``j``, linearised at ``mu``.

    .. math::

        y &= z - h(\mu_s, \mu_j) \quad (\text{bearing wrapped}), \qquad
        H = \big(H_s \;\; 0 \cdots 0 \;\; H_{m_j} \;\; 0 \cdots 0\big) \\
        S &= H P H^\top + R, \qquad K = P H^\top S^{-1}, \qquad \mu \leftarrow \mu + K y \\
        P &\leftarrow (I - KH)\, P\, (I - KH)^\top + K R K^\top \quad (\text{Joseph form})

    The Joseph form equals :math:`(I - KH)P` for the exact gain, and stays symmetric and positive
    semi-definite for any gain. ``gate``: an NIS threshold, :math:`\mathrm{NIS} = y^\top S^{-1} y
    \sim \chi^2_2`; a measurement above it is rejected (the belief returned unchanged). Returns
    ``(mu, P, nis)``.
    """
    n = len(mu)
    if not 0 <= j < (n - 3) // 2:
        raise ValueError(f"j: landmark {j} is not a slot of this state (it holds {(n - 3) // 2} landmarks)")
    if not P[rows(j), rows(j)].any():
        raise ValueError(f"j: landmark {j} is not in the state yet; place it with add_landmark first")
    s, m = mu[:3], mu[rows(j)]
    H_s, H_m = model.sensor.jacobians(s, m)
    H = np.zeros((2, n))
    H[:, :3], H[:, rows(j)] = H_s, H_m
    R = model.obs_noise
    y = model.sensor.residual(z, model.sensor.h(s, m))
    S = H @ P @ H.T + R
    nis = float(y @ np.linalg.solve(S, y))
    if gate is not None and nis > gate:
        return mu, P, nis
    K = P @ H.T @ np.linalg.inv(S)
    mu = mu + K @ y
    mu[2] = wrap_angle(mu[2])
    I_KH = np.eye(n) - K @ H
    return mu, I_KH @ P @ I_KH.T + K @ R @ K.T, nis


def add_landmark(mu, P, z, j: int, model: SlamModel):
    r"""Place landmark ``j`` from its first sighting ``z``, with the inverse sensor model :math:`g`.

    .. math::

        \mu_j = g(\mu_s, z), \qquad
        P \leftarrow Y P Y^\top + \begin{pmatrix} 0 & 0 \\ 0 & G_z R G_z^\top \end{pmatrix}_{jj},

    where :math:`Y` is the identity with landmark j's rows replaced by :math:`(G_s\;0 \cdots 0)`,
    :math:`G_s = \partial g/\partial s` and :math:`G_z = \partial g/\partial z`. So
    :math:`P_{jj} = G_s P_{ss} G_s^\top + G_z R G_z^\top` and :math:`P_{j,x} = G_s P_{s,x}`: the new
    landmark is as uncertain as the pose it was seen from plus the measurement, and correlated
    with the pose (and through it with the whole map) from the start. No prior enters:
    ``model.landmark_prior_std`` is only what a landmark never seen reports. Returns ``(mu, P)``.
    """
    n = len(mu)
    if not 0 <= j < (n - 3) // 2:
        raise ValueError(f"j: landmark {j} is not a slot of this state (it holds {(n - 3) // 2} landmarks)")
    if P[rows(j), rows(j)].any():
        raise ValueError(f"j: landmark {j} is already in the state; a re-sighting is an update")
    G_s, G_z = model.sensor.inverse_jacobians(mu[:3], z)
    mu = mu.copy()
    mu[rows(j)] = model.sensor.inverse(mu[:3], z)
    Y = np.eye(n)
    Y[rows(j), rows(j)] = 0.0
    Y[rows(j), :3] = G_s
    P = Y @ P @ Y.T
    P[rows(j), rows(j)] += G_z @ model.obs_noise @ G_z.T
    return mu, P


def ekf_slam(data, model: SlamModel):
    """The whole run: ``(poses (T, 3), pose_covs (T, 3, 3), landmarks (M, 2), landmark_covs (M, 2, 2))``.

    ``poses[t]`` is the belief after the measurements of step t; the map is the one after the last
    step, a landmark never seen keeping the prior (``model.landmark_prior_mean``, ``_std``). The gate is
    the model's (``model.gate``: None, every measurement used, or a probability, whose chi-square(2)
    quantile is the NIS threshold), applied to re-sightings only, as :class:`slamedu.EKFSLAM` does.
    """
    from scipy import stats  # here, not at the top: its import holds 40-80 MB, which a compare run need not

    if not isinstance(model, SlamModel):
        raise TypeError(f"model: expected a SlamModel, got {type(model).__name__}")
    model.check_dataset(data)
    T, M = data.n_steps, data.n_landmarks
    gate = None if model.gate is None else stats.chi2.ppf(model.gate, 2)
    mu, P = np.zeros(3 + 2 * M), np.zeros((3 + 2 * M, 3 + 2 * M))
    mu[:3] = data.start_pose
    seen = np.zeros(M, dtype=bool)
    poses, pose_covs = np.zeros((T, 3)), np.zeros((T, 3, 3))
    for t in range(T):
        mu, P = predict(mu, P, data.controls[t], model)
        landmarks, zs = data.observations_at(t)
        new = ~seen[landmarks]                           # first seen in this step (all its sightings)
        for j, z in zip(landmarks[~new], zs[~new]):      # 2. the re-sightings
            mu, P, _ = update(mu, P, z, j, model, gate)
        placed = {}                                      # landmark -> its first sighting in this step
        for k in np.flatnonzero(new):                    # 3. each new landmark placed from its first ...
            if landmarks[k] not in placed:
                mu, P = add_landmark(mu, P, zs[k], landmarks[k], model)
                placed[landmarks[k]] = k
        for k in np.flatnonzero(new):                    # 4. ... and updated with the others
            if placed[landmarks[k]] != k:
                mu, P, _ = update(mu, P, zs[k], landmarks[k], model, gate)
        seen[landmarks] = True
        poses[t], pose_covs[t] = mu[:3], P[:3, :3]
    landmarks = np.tile(model.landmark_prior_mean, (M, 1))
    landmark_covs = np.tile(model.landmark_prior_cov, (M, 1, 1))
    for j in np.flatnonzero(seen):
        landmarks[j], landmark_covs[j] = mu[rows(j)], P[rows(j), rows(j)]
    return poses, pose_covs, landmarks, landmark_covs
