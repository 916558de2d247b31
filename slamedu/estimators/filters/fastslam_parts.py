"""FastSLAM's particle set (known association), every particle's own map (unknown association,
:mod:`~slamedu.estimators.filters.fastslam_association`) and FastSLAM 2.0's pose proposal (shared by the known-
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


FREE = -1  #: the status of a slot holding no landmark
NOWHERE = 1e6  #: where a free slot's mean sits (finite, far from everything: no 0/0 in the Jacobians)


class ParticleMaps:
    """Every particle's own map (unknown association): its landmarks in ``capacity`` slots, ``means``
    (N, C, 2), ``covs`` (N, C, 2, 2), ``status`` (N, C) (FREE, TENTATIVE, CONFIRMED), ``hits``, ``misses``,
    ``track`` (N, C) and ``next_track`` (N,): the id the particle gives its next landmark."""

    def __init__(self, n_particles: int, capacity: int = 16):
        self.means = np.full((n_particles, capacity, 2), NOWHERE)
        self.covs = np.tile(np.eye(2), (n_particles, capacity, 1, 1))
        self.status = np.full((n_particles, capacity), FREE)
        self.hits = np.zeros((n_particles, capacity), dtype=int)
        self.misses = np.zeros((n_particles, capacity), dtype=int)
        self.track = np.full((n_particles, capacity), -1)
        self.next_track = np.zeros(n_particles, dtype=int)

    _FIELDS = ("means", "covs", "status", "hits", "misses", "track", "next_track")

    def ensure_free(self, needed) -> None:
        """Grow (doubling) until every particle i has ``needed[i]`` free slots."""
        while np.any(np.sum(self.status == FREE, axis=1) < needed):
            n, c = self.status.shape
            self.means = np.concatenate([self.means, np.full((n, c, 2), NOWHERE)], 1)
            self.covs = np.concatenate([self.covs, np.tile(np.eye(2), (n, c, 1, 1))], 1)
            self.status = np.concatenate([self.status, np.full((n, c), FREE)], 1)
            self.hits = np.concatenate([self.hits, np.zeros((n, c), int)], 1)
            self.misses = np.concatenate([self.misses, np.zeros((n, c), int)], 1)
            self.track = np.concatenate([self.track, np.full((n, c), -1)], 1)

    def free(self, particles, slots) -> None:
        self.status[particles, slots] = FREE
        self.means[particles, slots] = NOWHERE
        self.covs[particles, slots] = np.eye(2)
        self.track[particles, slots] = -1

    def resample(self, indices) -> None:
        for name in self._FIELDS:
            setattr(self, name, getattr(self, name)[indices])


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
