"""What an estimate carries beyond its marginals: ``Estimate.posterior``, one typed object per family.

- :class:`LaplacePosterior` (Gauss-Newton): :math:`N(\\hat x, \\Lambda^{-1})` with the sparse
  information :math:`\\Lambda = J^\\top J` at the MAP; its dense covariance for small problems, and
  samples.
- :class:`VariationalPosterior` (the variational smoother): the fitted family q, its samples and
  the ELBO split into its terms.
- :class:`ParticlePosterior` (FastSLAM): the final particle set, weights and per-particle maps.

They live in memory only (``Estimate.save`` writes the marginals and ``info``). Samples come back
as ``(poses (n, T, 3), landmarks (n, M, 2))`` with headings wrapped to [-pi, pi).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from ..factors import FactorGraph
from ..geometry import wrap_angle
from ..validation import positive_int, seed as check_seed

#: ``LaplacePosterior.covariance`` and ``sample`` build a dense matrix: only for problems this small.
DENSE_LIMIT = 4000


def unpack_samples(graph: FactorGraph, x: np.ndarray):
    """``(poses (n, T, 3), landmarks (n, M, 2))`` of sample vectors ``x`` (n, 3T + 2M), headings wrapped."""
    poses, landmarks = graph.unpack(x)
    poses = np.array(poses, copy=True)
    poses[..., 2] = wrap_angle(poses[..., 2])
    return poses, landmarks


@dataclass(frozen=True, eq=False)
class LaplacePosterior:
    """The Laplace approximation :math:`N(\\hat x, \\Lambda^{-1})` at the MAP ``mean``.

    ``graph``: the factor graph of the data; ``mean``: the MAP vector (poses, then landmarks);
    ``information``: the sparse Gauss-Newton information :math:`J^\\top J` there.
    """

    graph: FactorGraph
    mean: np.ndarray
    information: object
    #: The sparse core's factorisation of ``information`` (samples without a dense matrix), or None.
    factor: object = None

    def covariance(self) -> np.ndarray:
        """The dense joint covariance :math:`\\Lambda^{-1}` (at most ``DENSE_LIMIT`` unknowns)."""
        return linalg.cho_solve(self._factor(), np.eye(len(self.mean)))

    def sample(self, n: int, seed: int = 0):
        """``n`` draws of :math:`\\hat x + L^{-\\top} \\varepsilon` (:math:`\\Lambda = L L^\\top`)."""
        n = positive_int("n", n)
        eps = np.random.default_rng(check_seed("seed", seed)).standard_normal((n, len(self.mean)))
        if self.factor is not None:
            return unpack_samples(self.graph, self.mean + self.factor.sample(eps))
        upper, _ = self._factor()  # Lambda = U^T U, so U^{-1} eps has covariance Lambda^{-1}
        offsets = linalg.solve_triangular(upper, eps.T, lower=False).T
        return unpack_samples(self.graph, self.mean + offsets)

    def _factor(self):
        n = len(self.mean)
        if n > DENSE_LIMIT:
            raise ValueError(f"data: {n} unknowns is too many for a dense covariance (limit {DENSE_LIMIT}); "
                             "use the marginals in Estimate.pose_covs / landmark_covs")
        return linalg.cho_factor(self.information.toarray(), lower=False)


@dataclass(frozen=True, eq=False)
class ParticlePosterior:
    """FastSLAM's particle set after the last step (before any resampling of that step).

    ``poses`` (N, 3), ``weights`` (N,) summing to one, ``landmarks`` (N, M, 2) and
    ``landmark_covs`` (N, M, 2, 2): each particle's own map.
    """

    poses: np.ndarray
    weights: np.ndarray
    landmarks: np.ndarray
    landmark_covs: np.ndarray

    @property
    def n_particles(self) -> int:
        return len(self.weights)

    @property
    def effective_sample_size(self) -> float:
        """:math:`1 / \\sum_i w_i^2`."""
        return float(1.0 / np.sum(self.weights**2))
