r"""Plain Gauss-Newton on the whole SLAM problem, as it is written on the board.

The unknowns are every pose and every landmark, :math:`x = (s_0, \dots, s_{T-1}, m_0, \dots, m_{M-1})`,
and the negative log posterior is half a sum of squared whitened residuals,

.. math::

    \tfrac12 \lVert r(x) \rVert^2 = \tfrac12 \sum_t \lVert s_t - f(s_{t-1}, u_t) \rVert^2_Q
    + \tfrac12 \sum_k \lVert h(s_{t_k}, m_{j_k}) - z_k \rVert^2_R
    + \tfrac12 \sum_j \lVert m_j - \mu_0 \rVert^2_{\sigma_0^2 I},

with :math:`\lVert e \rVert^2_\Sigma = e^\top \Sigma^{-1} e = \lVert L^{-1} e \rVert^2` (:math:`LL^\top = \Sigma`),
:math:`s_{-1}` the known start pose, and the heading and bearing differences wrapped to
:math:`[-\pi, \pi)`. Linearising :math:`r(x + \delta) \approx r + J \delta` and minimising over
:math:`\delta` gives the normal equations

.. math:: J^\top J \, \delta = -J^\top r, \qquad x \leftarrow x + \delta,

repeated until the step is small. Here :math:`r` and :math:`J` are built factor by factor into
dense arrays (:func:`residuals_and_jacobian`) and the normal equations solved densely: ``O(n^3)``
for :math:`n = 3T + 2M` unknowns, for lesson-sized worlds.

:class:`slamedu.GaussNewtonSmoother` is the fast version of the same objective
(:class:`slamedu.factors.FactorGraph`, the Gaussian loss): ``tests/textbook/test_textbook_gauss_newton.py``
proves the two reach the same optimum. It builds :math:`J` sparse, factorises :math:`J^\top J`
on its structure (the banded pose chain, the landmark Schur complement), and globalises each step
with a trust region, so that it also converges from a far start.
"""
from __future__ import annotations

import numpy as np

from ..geometry import wrap_angle
from ..models import SlamModel


def residuals_and_jacobian(x, data, model: SlamModel):
    """``(r, J)``: the whitened residuals of every factor at ``x`` and their Jacobian, dense.

    Rows in the order of :class:`slamedu.factors.FactorGraph`: the T motion factors (3 rows each),
    the K observations (2 rows each), the M landmark priors (2 rows each).
    """
    T, M, K = data.n_steps, data.n_landmarks, data.n_obs
    poses, landmarks = x[:3 * T].reshape(T, 3), x[3 * T:].reshape(M, 2)
    Lq_inv = np.linalg.inv(np.linalg.cholesky(model.motion_noise))   # whitening: r = L^-1 e
    Lr_inv = np.linalg.inv(np.linalg.cholesky(model.obs_noise))
    r, J = np.zeros(3 * T + 2 * K + 2 * M), np.zeros((3 * T + 2 * K + 2 * M, 3 * T + 2 * M))

    def s(t):                                            # the columns of pose t
        return slice(3 * t, 3 * t + 3)

    def m(j):                                            # the columns of landmark j
        return slice(3 * T + 2 * j, 3 * T + 2 * j + 2)

    for t in range(T):                                   # motion: e = s_t - f(s_{t-1}, u_t)
        previous = data.start_pose if t == 0 else poses[t - 1]
        row = slice(3 * t, 3 * t + 3)
        r[row] = Lq_inv @ model.motion.residual(poses[t], model.motion.f(previous, data.controls[t]))
        J[row, s(t)] = Lq_inv
        if t > 0:
            J[row, s(t - 1)] = -Lq_inv @ model.motion.jacobian_state(previous, data.controls[t])

    for k in range(K):                                   # observation: e = h(s_t, m_j) - z
        t, j = data.obs_step[k], data.obs_landmark[k]
        row = slice(3 * T + 2 * k, 3 * T + 2 * k + 2)
        r[row] = Lr_inv @ -model.sensor.residual(data.obs_z[k], model.sensor.h(poses[t], landmarks[j]))
        H_s, H_m = model.sensor.jacobians(poses[t], landmarks[j])
        J[row, s(t)], J[row, m(j)] = Lr_inv @ H_s, Lr_inv @ H_m

    for j in range(M):                                   # prior: e = m_j - mu_0
        row = slice(3 * T + 2 * K + 2 * j, 3 * T + 2 * K + 2 * j + 2)
        r[row] = (landmarks[j] - model.landmark_prior_mean) / model.landmark_prior_std
        J[row, m(j)] = np.eye(2) / model.landmark_prior_std
    return r, J


def initial_guess(data, model: SlamModel):
    """Where the fast smoother starts: the dead-reckoned poses, each landmark where its first sighting
    puts it (a landmark never seen at the prior mean), packed into one vector ``x``."""
    poses = model.motion.rollout(data.start_pose, data.controls)
    landmarks = np.tile(model.landmark_prior_mean, (data.n_landmarks, 1))
    for k in range(data.n_obs)[::-1]:                    # backwards: the first sighting is written last
        landmarks[data.obs_landmark[k]] = model.sensor.inverse(poses[data.obs_step[k]], data.obs_z[k])
    return np.concatenate([poses.ravel(), landmarks.ravel()])


def gauss_newton(data, model: SlamModel, x0=None, tolerance: float = 1e-10, max_iterations: int = 50):
    r"""Iterate :math:`J^\top J\,\delta = -J^\top r,\ x \leftarrow x + \delta` from ``x0`` (default
    :func:`initial_guess`) until :math:`\max_i |\delta_i| <` ``tolerance``.

    Returns ``(poses (T, 3), landmarks (M, 2), iterations)``, headings wrapped to [-pi, pi). Every step
    is taken (no line search, no trust region): plain Gauss-Newton converges fast from a good start
    and may diverge from a bad one; not converging within ``max_iterations`` raises.
    """
    if not isinstance(model, SlamModel):
        raise TypeError(f"model: expected a SlamModel, got {type(model).__name__}")
    model.check_dataset(data)
    T, M = data.n_steps, data.n_landmarks
    x = initial_guess(data, model) if x0 is None else np.array(x0, dtype=float)
    if x.shape != (3 * T + 2 * M,):
        raise ValueError(f"x0: expected a vector of 3T + 2M = {3 * T + 2 * M} numbers, got shape {x.shape}")
    for iteration in range(1, max_iterations + 1):
        r, J = residuals_and_jacobian(x, data, model)
        delta = np.linalg.solve(J.T @ J, -J.T @ r)
        x = x + delta
        if np.max(np.abs(delta)) < tolerance:
            poses, landmarks = x[:3 * T].reshape(T, 3).copy(), x[3 * T:].reshape(M, 2)
            poses[:, 2] = wrap_angle(poses[:, 2])
            return poses, landmarks, iteration
    raise RuntimeError(f"max_iterations: Gauss-Newton did not converge in {max_iterations} iterations "
                       f"(last step {np.max(np.abs(delta)):.3g}); start nearer (x0) or allow more")
