"""What an :class:`~slamedu.estimators.sampling.HMC` run keeps: its draws, and their means and covariances."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ... import validation
from ...factors import FactorGraph
from ...validation import positive_int
from ..posteriors import unpack_samples


@dataclass(frozen=True, eq=False)
class SamplePosterior:
    """The draws of an :class:`HMC` run: ``draws`` (chains, draws per chain, n), world coordinates in
    the order of :meth:`FactorGraph.pack` (headings continuous about the MAP's, not wrapped)."""

    graph: FactorGraph
    draws: np.ndarray

    @property
    def n_draws(self) -> int:
        return self.draws.shape[0] * self.draws.shape[1]

    def sample(self, n: int | None = None, seed: int = 0):
        """``(poses (n, T, 3), landmarks (n, M, 2))``: ``n`` of the draws, chosen at random without
        replacement (all of them, chain after chain, when ``n`` is None), headings wrapped."""
        pooled = self.draws.reshape(-1, self.draws.shape[-1])
        if n is not None:
            n = positive_int("n", n)
            if n > len(pooled):
                raise ValueError(f"n: the run kept {len(pooled)} draws, asked for {n}")
            pooled = pooled[np.random.default_rng(validation.seed("seed", seed)).choice(len(pooled), n, replace=False)]
        return unpack_samples(self.graph, pooled)


def moments(graph: FactorGraph, draws: np.ndarray):
    """``(poses, pose_covs, landmarks, landmark_covs)``: the draws' means and marginal covariances."""
    pooled = draws.reshape(-1, draws.shape[-1])
    mean = pooled.mean(0)
    centred = pooled - mean
    poses_c, landmarks_c = graph.unpack(centred)
    scale = 1.0 / (len(pooled) - 1)
    pose_covs = np.einsum("sti,stj->tij", poses_c, poses_c) * scale
    landmark_covs = np.einsum("smi,smj->mij", landmarks_c, landmarks_c) * scale
    poses, landmarks = graph.unpack(mean)
    return poses, pose_covs, landmarks, landmark_covs
