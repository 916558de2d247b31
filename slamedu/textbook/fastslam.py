r"""FastSLAM 1.0 as it is written on the board: particles over the path, a small EKF per landmark.

Given the whole path the landmarks are independent, so each particle ``i`` carries a pose
:math:`s_i`, a log-weight :math:`\log w_i` and, for each landmark it has seen, its own 2-D
Gaussian :math:`N(\mu_{ij}, P_{ij})` (Montemerlo et al., 2002; Thrun, Burgard and Fox,
*Probabilistic Robotics*, table 13.1). One step (:func:`fastslam_step`), particle by particle:

1. **sample the pose** from the motion model, :math:`s_i \sim N(f(s_i, u), Q)`;
2. for each measurement :math:`z` of landmark ``j``, in the data's order:

   - seen for the first time: **place it** from the inverse sensor model,
     :math:`\mu_{ij} = g(s_i, z)`, :math:`P_{ij} = G_z R G_z^\top` (the weight does not change);
   - seen before: **a 2x2 EKF update** and the **importance weight** from the predictive
     likelihood of :math:`z`,

     .. math::

         \hat z = h(s_i, \mu_{ij}),\quad H = \partial h/\partial m,\quad S = H P_{ij} H^\top + R,\quad
         K = P_{ij} H^\top S^{-1} \\
         \mu_{ij} \leftarrow \mu_{ij} + K (z - \hat z),\quad
         P_{ij} \leftarrow (I - KH) P_{ij} (I - KH)^\top + K R K^\top,\quad
         \log w_i \mathrel{+}= \log N(z;\, \hat z, S);

3. **normalise** the weights; when the effective sample size :math:`1/\sum_i w_i^2` falls below
   half of N, **resample** by the low-variance (systematic) sampler, :func:`low_variance_resample`.

Everything is a Python loop over particles and measurements. :class:`slamedu.FastSLAM` with
``version=1`` is the fast version: ``tests/textbook/test_textbook_fastslam.py`` proves it gives these
numbers (to 1e-9) from the same seed, since both draw the same random numbers in the same order
(the N x 3 motion noises of each step, then one uniform per resampling), while it moves all N
particles and all a step's landmarks at once as arrays.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import logsumexp

from ..geometry import wrap_angle
from ..models import SlamModel


@dataclass
class Particle:
    """One hypothesis: a pose (3,), a log-weight, and a Gaussian ``(mu (2,), P (2, 2))`` per landmark seen."""

    pose: np.ndarray
    log_weight: float
    landmarks: dict = field(default_factory=dict)


def low_variance_resample(weights, rng) -> np.ndarray:
    r"""Indices (N,) of the particles kept: the low-variance sampler (*Probabilistic Robotics*, table 4.4).

    One uniform :math:`r \in [0, 1)` places N equally spaced pointers :math:`(r + m)/N` on the
    cumulative weights; pointer m picks the particle whose stretch of the cumulative sum it falls in.
    A particle of weight w is copied :math:`\lfloor Nw \rfloor` or :math:`\lceil Nw \rceil` times.
    The uniform is drawn as the fast filter draws it: filterpy's resampler takes it from numpy's
    global generator, which the fast filter seeds from ``rng`` for the call.
    """
    r = np.random.RandomState(int(rng.integers(2**32))).random_sample()
    n = len(weights)
    indices = np.empty(n, dtype=np.int64)
    i, c = 0, weights[0]
    for m in range(n):
        pointer = (r + m) / n
        while pointer >= c and i < n - 1:                # walk to the stretch the pointer is in
            i += 1
            c += weights[i]
        indices[m] = i
    return indices


def update_landmark(pose, mu, P, z, model: SlamModel):
    """The 2x2 EKF update of one landmark seen from ``pose``: ``(mu, P, log N(z; z_hat, S))``."""
    z_hat = model.sensor.h(pose, mu)
    _, H = model.sensor.jacobians(pose, mu)
    R = model.obs_noise
    y = model.sensor.residual(z, z_hat)                  # bearing wrapped
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    I_KH = np.eye(2) - K @ H
    log_likelihood = -0.5 * (y @ np.linalg.solve(S, y) + np.log(np.linalg.det(2 * np.pi * S)))
    return mu + K @ y, I_KH @ P @ I_KH.T + K @ R @ K.T, log_likelihood


def fastslam_step(particles, u, landmarks, zs, model: SlamModel, rng, resample_threshold: float = 0.5):
    """One FastSLAM 1.0 step (the module docstring): returns ``(particles, pose, resampled)``.

    ``landmarks`` (K,) and ``zs`` (K, 2) are the step's measurements; ``pose`` is the step's
    estimate, the weighted mean of the particles after the measurements, before resampling
    (:func:`mean_pose`).
    """
    n = len(particles)
    L = np.linalg.cholesky(model.motion_noise)
    noise = rng.standard_normal((n, 3))                  # 1. one draw per particle, N(0, Q) = L eps
    for i, p in enumerate(particles):
        p.pose = model.motion.f(p.pose, u) + L @ noise[i]
        p.pose[2] = wrap_angle(p.pose[2])
        for j, z in zip(landmarks, zs):                  # 2. the step's measurements
            if j not in p.landmarks:
                G_s, G_z = model.sensor.inverse_jacobians(p.pose, z)
                p.landmarks[j] = (model.sensor.inverse(p.pose, z), G_z @ model.obs_noise @ G_z.T)
            else:
                mu, P, log_likelihood = update_landmark(p.pose, *p.landmarks[j], z, model)
                p.landmarks[j] = (mu, P)
                p.log_weight += log_likelihood
    log_w = np.array([p.log_weight for p in particles])  # 3. normalise (log-sum-exp: nothing underflows)
    log_w = log_w - logsumexp(log_w)
    for p, lw in zip(particles, log_w):
        p.log_weight = lw
    weights = np.exp(log_w)
    pose = mean_pose(particles, weights)
    if 1.0 / np.sum(weights**2) >= resample_threshold * n:
        return particles, pose, False
    kept = low_variance_resample(weights, rng)           # each copy owns its own map
    particles = [Particle(particles[k].pose.copy(), -np.log(n),
                          {j: (mu.copy(), P.copy()) for j, (mu, P) in particles[k].landmarks.items()})
                 for k in kept]
    return particles, pose, True


def mean_pose(particles, weights) -> np.ndarray:
    r"""The weighted mean pose, the heading's on the circle:
    :math:`\bar\theta = \operatorname{atan2}(\sum_i w_i \sin\theta_i, \sum_i w_i \cos\theta_i)`."""
    s = np.array([p.pose for p in particles])
    theta = np.arctan2(weights @ np.sin(s[:, 2]), weights @ np.cos(s[:, 2]))
    return np.array([weights @ s[:, 0], weights @ s[:, 1], wrap_angle(theta)])


def fastslam(data, model: SlamModel, n_particles: int = 100, seed: int = 0):
    """The whole run: ``(poses (T, 3), landmarks (M, 2), particles)``.

    ``poses[t]`` is the weighted mean of the particles' poses after step t's measurements
    (:func:`mean_pose`); the map is the weighted mean of the particles' landmarks after the last
    step (a landmark never seen at ``model.landmark_prior_mean``). No gate: every measurement is used.
    """
    if not isinstance(model, SlamModel):
        raise TypeError(f"model: expected a SlamModel, got {type(model).__name__}")
    if isinstance(n_particles, bool) or not isinstance(n_particles, (int, np.integer)) or n_particles < 1:
        raise ValueError(f"n_particles: expected a whole number >= 1, got {n_particles!r}")
    model.check_dataset(data)
    rng = np.random.default_rng(seed)
    particles = [Particle(np.array(data.start_pose, dtype=float), -np.log(n_particles)) for _ in range(n_particles)]
    poses = np.zeros((data.n_steps, 3))
    for t in range(data.n_steps):
        landmarks, zs = data.observations_at(t)
        particles, poses[t], _ = fastslam_step(particles, data.controls[t], landmarks, zs, model, rng)
    w = np.exp([p.log_weight for p in particles])
    w /= w.sum()
    landmarks = np.tile(model.landmark_prior_mean, (data.n_landmarks, 1)).astype(float)
    for j in particles[0].landmarks:                     # every particle has seen the same landmarks
        landmarks[j] = sum(wi * p.landmarks[j][0] for wi, p in zip(w, particles))
    return poses, landmarks, particles
