"""FastSLAM's particle set (known association) and FastSLAM 2.0's pose proposal (shared by the known-
and the unknown-association filters)."""
from __future__ import annotations

import numpy as np

from ...geometry import wrap_angle
from ...linalg import batched2x2 as m2
from ...models import SlamModel


class ParticleSet:
    """The particles' state: poses (N, 3), landmark means (N, M, 2) and
    covariances (N, M, 2, 2), log-weights (N,).

    Every particle observes the same measurements (known data association), so
    whether a landmark has been seen is one mask ``seen`` (M,) shared by all.
    Landmarks not yet seen hold the prior in every particle.
    """

    def __init__(self, model: SlamModel, n_particles: int, n_landmarks: int, start_pose):
        prior_cov = model.landmark_prior_std**2 * np.eye(2)
        self.poses = np.tile(np.asarray(start_pose, dtype=float), (n_particles, 1))
        self.landmark_means = np.tile(model.landmark_prior_mean, (n_particles, n_landmarks, 1))
        self.landmark_covs = np.tile(prior_cov, (n_particles, n_landmarks, 1, 1))
        self.log_weights = np.full(n_particles, -np.log(n_particles))
        self.seen = np.zeros(n_landmarks, dtype=bool)

    @property
    def n_particles(self) -> int:
        return len(self.poses)

    def resample(self, indices) -> None:
        """Keep particles ``indices`` (with repeats), each one an independent copy.

        Fancy indexing returns new arrays, so two copies of one particle own
        separate map buffers: updating one never changes the other.
        """
        self.poses = self.poses[indices]
        self.landmark_means = self.landmark_means[indices]
        self.landmark_covs = self.landmark_covs[indices]
        self.log_weights = np.full(self.n_particles, -np.log(self.n_particles))


def pose_proposal(predicted, h_pose, innovation, innovation_cov, motion_noise):
    r"""FastSLAM 2.0's Gaussian proposal for the pose and the predictive log-likelihood.

    For N particles and K measurements: ``predicted`` (N, 3) the poses
    :math:`\bar s = f(s, u)`, ``h_pose`` (N, K, 2, 3), ``innovation`` (N, K, 2)
    :math:`\nu_j = z_j - \hat z_j` and ``innovation_cov`` (N, K, 2, 2) :math:`S_j`
    (landmark uncertainty plus R), ``motion_noise`` Q. With
    :math:`\Lambda = Q^{-1} + \sum_j H_{s,j}^\top S_j^{-1} H_{s,j}` and
    :math:`b = \sum_j H_{s,j}^\top S_j^{-1} \nu_j`, the proposal is
    :math:`N(\bar s + \Lambda^{-1} b,\ \Lambda^{-1})` and the predictive
    log-likelihood of all K measurements, :math:`\log N(\nu;\ 0,\ H_s Q H_s^\top
    + \operatorname{diag}(S_j))`, is by Woodbury's identity and the matrix
    determinant lemma

    .. math:: -\tfrac12\Big[\sum_j \big(\nu_j^\top S_j^{-1}\nu_j + \log|2\pi S_j|\big)
              - b^\top\Lambda^{-1} b + \log|Q| + \log|\Lambda|\Big]

    Returns ``(mean (N, 3), cov (N, 3, 3), log_likelihood (N,))``.
    """
    cov_inv, cov_det = m2.inv(innovation_cov)
    h_pose_t = np.swapaxes(h_pose, -1, -2)
    information = np.linalg.inv(motion_noise) + np.sum(h_pose_t @ cov_inv @ h_pose, axis=1)
    b = np.sum(h_pose_t @ m2.matvec(cov_inv, innovation)[..., None], axis=1)[..., 0]
    cov = np.linalg.inv(information)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    shift = np.einsum("nij,nj->ni", cov, b)
    mahalanobis = np.sum(m2.quadratic_form(innovation, cov_inv), axis=1) - np.einsum("ni,ni->n", b, shift)
    log_det = (np.sum(np.log((2 * np.pi) ** 2 * cov_det), axis=1)
               + np.linalg.slogdet(motion_noise)[1] + np.linalg.slogdet(information)[1])
    return predicted + shift, cov, -0.5 * (mahalanobis + log_det)


def wrap_heading(poses):
    """Wrap the heading column of ``poses`` (..., 3) to [-pi, pi), in place; returns ``poses``."""
    poses[..., 2] = wrap_angle(poses[..., 2])
    return poses
