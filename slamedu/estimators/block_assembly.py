r"""The SLAM information matrix assembled factor by factor, straight into the storage of its factorisation.

Gauss-Newton's :math:`H = J^\top J` is a sum of one small block per factor: a motion factor adds
:math:`J_t^\top J_t` (6 x 6) on the poses :math:`s_{t-1}, s_t`, an observation
:math:`J_k^\top J_k` (5 x 5) on its pose and landmark, the landmark prior a constant diagonal
(:meth:`slamedu.factors.FactorGraph.information_blocks`). :class:`BlockAssembly` adds those blocks
where :class:`~slamedu.estimators.sparse_core.SlamFactor` keeps them: the band of the pose chain,
the dense pose-landmark coupling :math:`B` (and the same :math:`B` sparse, for the solves), and the
landmark block :math:`C`. Where each block entry goes is fixed by the dataset, so it is computed
once (the symbolic part); each assembly is then a few ``np.bincount`` scatters, with no
``scipy.sparse`` matrix formed or checked on the way.

The landmarks are in the factorisation's order: those no observation touches first (their
columns of :math:`B` are empty), then the observed ones.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse


class BlockAssembly:
    """Where every entry of every factor's information block goes, for one
    :class:`~slamedu.estimators.sparse_core.SlamStructure` (its ``obs_step``, ``obs_landmark``)."""

    def __init__(self, structure, bandwidth: int):
        s = structure
        T, M, split, padded = s.n_steps, s.n_landmarks, s.split, s.n_padded
        t = np.arange(T)
        pose = lambda steps: 3 * np.asarray(steps)[:, None] + np.arange(3)  # noqa: E731
        motion = np.concatenate([pose(np.maximum(t - 1, 0)), pose(t)], -1)  # (T, 6); t = 0's first half is zero
        observed = np.zeros(M, dtype=bool)
        observed[s.obs_landmark] = True
        self.order = np.concatenate([np.flatnonzero(~observed), np.flatnonzero(observed)])
        self.free = 2 * int(np.sum(~observed))
        place = np.empty(2 * M, dtype=int)
        place[(2 * self.order[:, None] + np.arange(2)).ravel()] = np.arange(2 * M)
        obs = np.concatenate([pose(s.obs_step), split + 2 * s.obs_landmark[:, None] + np.arange(2)], -1)  # (K, 5)
        rows = np.concatenate([np.repeat(motion, 6, axis=1).ravel(), np.repeat(obs, 5, axis=1).ravel()])
        cols = np.concatenate([np.tile(motion, 6).ravel(), np.tile(obs, 5).ravel()])
        self.n_motion = 36 * T
        # the band of the pose chain (lower triangle, rows - cols <= bandwidth)
        band = (rows < split) & (cols < split) & (rows >= cols) & (rows - cols <= bandwidth)
        self.band_src = np.flatnonzero(band)
        self.band_dst = (rows[band] - cols[band]) * padded + cols[band]
        self.band_size = (bandwidth + 1) * padded
        # B: pose rows, observed landmarks' coordinates after the free ones
        cross = (rows < split) & (cols >= split)
        self.n_coupled = 2 * M - self.free
        flat = rows[cross] * self.n_coupled + (place[cols[cross] - split] - self.free)
        self.cross_src = np.flatnonzero(cross)
        self.cross_positions, self.cross_slot = np.unique(flat, return_inverse=True)  # duplicates summed
        self.cross_rows = self.cross_positions // self.n_coupled
        self.cross_cols = self.cross_positions % self.n_coupled
        self.cross_indptr = np.concatenate([[0], np.cumsum(np.bincount(self.cross_rows, minlength=split))])
        # C: landmark-landmark entries (2 x 2 blocks) in the factorisation's order
        lms = (rows >= split) & (cols >= split)
        self.lm_src = np.flatnonzero(lms)
        self.lm_dst = place[rows[lms] - split] * (2 * M) + place[cols[lms] - split]
        self.padded, self.split, self.n_landmarks = padded, split, M

    def arrays(self, motion, obs, prior, coupling=None):
        """``(band, coupling, sparse_coupling, landmark)`` for the blocks ``motion`` (T, 6, 6),
        ``obs`` (K, 5, 5) and the prior's diagonal ``prior`` (a number, or (2M,) in landmark order).
        ``coupling``: a zeroed (n_padded, n_coupled) array to write B into."""
        values = np.concatenate([motion.reshape(-1), obs.reshape(-1)])
        band = np.bincount(self.band_dst, values[self.band_src], minlength=self.band_size).reshape(-1, self.padded)
        band[0, self.split:] = 1.0  # padding poses: identity, decoupled
        cross = np.bincount(self.cross_slot, values[self.cross_src], minlength=len(self.cross_positions))
        coupling = np.zeros((self.padded, self.n_coupled)) if coupling is None else coupling
        coupling.reshape(-1)[self.cross_positions] = cross
        sparse_coupling = sparse.csr_matrix((cross, self.cross_cols, self.cross_indptr),
                                            shape=(self.split, self.n_coupled))
        width = 2 * self.n_landmarks
        landmark = np.bincount(self.lm_dst, values[self.lm_src], minlength=width * width).reshape(width, width)
        landmark[np.diag_indices(width)] += prior
        return band, coupling, sparse_coupling, landmark
