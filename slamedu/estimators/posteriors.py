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

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import linalg

from ..factors import FactorGraph
from ..geometry import wrap_angle
from ..validation import positive_int, seed as check_seed

#: :meth:`sampled_elbo` evaluates its draws this many numbers (samples x unknowns) at a time: on a
#: long run 4096 draws at once would hold gigabytes.
ELBO_CHUNK_ELEMENTS = 1 << 22
#: ``LaplacePosterior.covariance`` and ``sample`` build a dense matrix: only for problems this small.
DENSE_COVARIANCE_LIMIT = 4000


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
    ``information_source``: the sparse Gauss-Newton information :math:`J^\\top J` there, or a
    function of no arguments that forms it (called once, when :attr:`information` is first read).
    """

    graph: FactorGraph
    mean: np.ndarray
    information_source: object
    #: The sparse core's factorisation of ``information`` (samples without a dense matrix), or None.
    factor: object = None

    @cached_property
    def information(self):
        """The sparse Gauss-Newton information :math:`J^\\top J` at the MAP."""
        source = self.information_source
        return source() if callable(source) else source

    def covariance(self) -> np.ndarray:
        """The dense joint covariance :math:`\\Lambda^{-1}` (at most ``DENSE_COVARIANCE_LIMIT`` unknowns)."""
        return linalg.cho_solve(self._factor(), np.eye(len(self.mean)))

    def sample(self, n: int, seed: int = 0):
        """``n`` draws of :math:`\\hat x + L^{-\\top} \\varepsilon` (:math:`\\Lambda = L L^\\top`)."""
        n = positive_int("n", n)
        eps = np.random.default_rng(check_seed("seed", seed)).standard_normal((n, len(self.mean)))
        return unpack_samples(self.graph, self._draws(eps))

    def entropy(self) -> float:
        r""":math:`H = \tfrac n2 (1 + \log 2\pi) - \tfrac12 \log\det\Lambda` (nats)."""
        n = len(self.mean)
        logdet = self.factor.logdet() if self.factor is not None else 2 * float(np.log(np.diag(self._factor()[0])).sum())
        return 0.5 * n * (1.0 + math.log(2 * math.pi)) - 0.5 * logdet

    def sampled_elbo(self, n_samples: int = 4096, seed: int = 0):
        """``(ELBO, standard error)`` in nats of this Gaussian as an approximation of the posterior
        (plain Monte Carlo, :meth:`FactorGraph.sampled_elbo`): how it compares with a variational fit
        of the same data. The draws are those of :meth:`sample`, made a chunk at a time."""
        n, rng = positive_int("n_samples", n_samples), np.random.default_rng(check_seed("seed", seed))
        chunk = max(1, ELBO_CHUNK_ELEMENTS // max(len(self.mean), 1))
        draws = (self._draws(rng.standard_normal((min(chunk, n - start), len(self.mean))))
                 for start in range(0, n, chunk))
        return self.graph.sampled_elbo(draws, self.entropy())

    def _draws(self, eps):
        if self.factor is not None:
            return self.mean + self.factor.sample(eps)
        upper, _ = self._factor()  # Lambda = U^T U, so U^{-1} eps has covariance Lambda^{-1}
        return self.mean + linalg.solve_triangular(upper, eps.T, lower=False).T

    def _factor(self):
        n = len(self.mean)
        if n > DENSE_COVARIANCE_LIMIT:
            raise ValueError(f"data: {n} unknowns is too many for a dense covariance (limit {DENSE_COVARIANCE_LIMIT}); "
                             "use the marginals in Estimate.pose_covs / landmark_covs")
        return linalg.cho_factor(self.information.toarray(), lower=False)


@dataclass(frozen=True, eq=False)
class VariationalPosterior:
    """The fitted variational family q of a :class:`~slamedu.VariationalSmoother` run.

    ``graph``: the factor graph of the data; ``family``: the fitted Gaussian (mean-field,
    structured or full-rank; ``family.mean``, ``family.marginals()``, ``family.entropy()``);
    ``seed``: the default seed of :meth:`sample`; ``device``, ``dtype``: where torch evaluates
    the log joint for :meth:`elbo_terms`.
    """

    graph: FactorGraph
    family: object
    seed: int = 0
    device: object = "cpu"
    dtype: object = None

    @property
    def mean(self) -> np.ndarray:
        """The mean of q as one vector (poses flattened, then landmarks)."""
        return self.family.mean

    def sample(self, n: int, seed: int | None = None):
        """``(poses (n, T, 3), landmarks (n, M, 2))``: draws from q."""
        x = self.family.sample(positive_int("n", n), self.seed if seed is None else check_seed("seed", seed))
        return unpack_samples(self.graph, x)

    def sampled_elbo(self, n_samples: int = 4096, seed: int = 0):
        """``(ELBO, standard error)`` in nats by plain Monte Carlo over ``n_samples`` draws of q (those of
        :meth:`sample`, made a chunk at a time: :meth:`FactorGraph.sampled_elbo`)."""
        n = positive_int("n_samples", n_samples)
        chunk = max(1, ELBO_CHUNK_ELEMENTS // max(self.family.n_vars, 1))
        return self.graph.sampled_elbo(self.family.sample_chunks(n, check_seed("seed", seed), chunk),
                                       self.family.entropy())

    def elbo_terms(self, n_samples: int = 512, seed: int = 0) -> dict:
        """The ELBO split into its parts (nats), from ``n_samples`` fresh samples of q.

        ``motion``, ``observations``, ``prior``: expected log densities of the motion factors, the
        range-bearing measurements (under the model's observation loss) and the landmark prior;
        ``entropy``: H[q]; ``elbo``: their sum.
        """
        import torch

        graph = self.graph
        x = torch.as_tensor(self.family.sample(positive_int("n_samples", n_samples), check_seed("seed", seed)),
                            dtype=self.dtype or torch.float64, device=self.device)
        with torch.no_grad():
            residuals = graph.residuals_torch(x)
        T, K, M = graph.n_steps, graph.n_obs, graph.n_landmarks
        motion = (residuals[:, : 3 * T] ** 2).sum(-1)
        obs = residuals[:, 3 * T: 3 * T + 2 * K].reshape(len(x), K, 2)
        rho, _ = graph.obs_loss_terms((obs ** 2).sum(-1))
        prior = (residuals[:, 3 * T + 2 * K:] ** 2).sum(-1)
        log_det = lambda w: math.log(abs(np.linalg.det(w)))  # noqa: E731
        terms = {
            "motion": T * (log_det(graph.motion_whitener) - 1.5 * math.log(2 * math.pi)) - 0.5 * float(motion.mean()),
            "observations": K * (log_det(graph.obs_whitener) - math.log(2 * math.pi)) - 0.5 * float(rho.sum(-1).mean()),
            "prior": 2 * M * (math.log(graph.prior_scale) - 0.5 * math.log(2 * math.pi)) - 0.5 * float(prior.mean()),
        }
        terms["entropy"] = float(self.family.entropy())
        terms["elbo"] = sum(terms.values())
        return terms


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
