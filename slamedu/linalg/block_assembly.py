r"""The SLAM information matrix assembled factor by factor, straight into the storage of its factorisation.

Gauss-Newton's :math:`H = J^\top J` is a sum of one small block per factor: a motion factor adds
:math:`J_t^\top J_t` (6 x 6) on the poses :math:`s_{t-1}, s_t`, an observation
:math:`J_k^\top J_k` (5 x 5) on its pose and landmark, the landmark prior a constant diagonal
(:meth:`slamedu.factors.FactorGraph.information_blocks`). :class:`BlockAssembly` adds those blocks
where :class:`~slamedu.linalg.structure.SlamCholesky` keeps them: the band of the pose chain,
the pose-landmark coupling :math:`B` (sparse, CSR), and the
landmark block :math:`C`. Where each block entry goes is fixed by the dataset, so it is computed
once (the symbolic part); each assembly is then a few ``np.bincount`` scatters, with no
``scipy.sparse`` matrix formed or checked on the way.

The landmarks are in the factorisation's order: those no observation touches first (their
columns of :math:`B` are empty), then the observed ones.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse


def sighting_order(first, observed):
    """The observed landmarks by their first sighting (``first``: its step for each landmark): a landmark's
    column of V = L^{-1} B starts there, so the columns a stretch of the run carries lie close together
    (on a circuit driven lap after lap, in the same order every lap)."""
    return np.flatnonzero(observed)[np.argsort(first[observed], kind="stable")]


def _pairs(lo, hi, lower=True):
    """Entry pairs (a, b) of a block's rows and columns ``lo..hi-1`` (a >= b when ``lower``)."""
    a, b = np.meshgrid(np.arange(lo, hi), np.arange(lo, hi), indexing="ij")
    keep = a >= b if lower else np.ones_like(a, dtype=bool)
    return a[keep], b[keep]


class BlockAssembly:
    """Where every entry of every factor's information block goes, for one
    :class:`~slamedu.linalg.structure.SlamStructure` (its ``obs_step``, ``obs_landmark``)."""

    def __init__(self, structure, bandwidth: int):
        s = structure
        T, M, K, split, padded = s.n_steps, s.n_landmarks, len(s.obs_step), s.split, s.n_padded
        step, lm = s.obs_step, s.obs_landmark
        observed = np.zeros(M, dtype=bool)
        observed[lm] = True
        first = np.full(M, T)
        np.minimum.at(first, lm, step)
        self.order = np.concatenate([np.flatnonzero(~observed), sighting_order(first, observed)])
        self.free = 2 * int(np.sum(~observed))
        self.n_coupled = 2 * M - self.free
        place = np.empty(2 * M, dtype=int)
        place[(2 * self.order[:, None] + np.arange(2)).ravel()] = np.arange(2 * M)
        obs_offset = 36 * T  # where the observation blocks start in the flattened values
        # The band (lower triangle; every pose-pose pair of a block is within the bandwidth).
        # Motion factor t >= 1 on (s_{t-1}, s_t): entry (a, b) is row 3(t-1) + a, column 3(t-1) + b.
        a, b = _pairs(0, 6)
        t = np.arange(1, T)[:, None]
        motion_src = 36 * t + 6 * a + b
        motion_dst = (a - b) * padded + 3 * (t - 1) + b
        a0, b0 = _pairs(3, 6)  # t = 0 has no s_{-1}: its own 3 x 3 block only
        first_src, first_dst = 6 * a0 + b0, (a0 - b0) * padded + (b0 - 3)
        a, b = _pairs(0, 3)  # an observation's pose-pose block
        k = np.arange(K)[:, None]
        pose_src = obs_offset + 25 * k + 5 * a + b
        pose_dst = (a - b) * padded + 3 * step[:, None] + b
        self.band_src = np.concatenate([first_src, motion_src.ravel(), pose_src.ravel()])
        self.band_dst = np.concatenate([first_dst, motion_dst.ravel(), pose_dst.ravel()])
        self.band_size = (bandwidth + 1) * padded
        # B: the pose-landmark entries (pose rows a = 0..2, landmark columns c = 3, 4), in CSR order
        a, c = np.meshgrid(np.arange(3), np.arange(2), indexing="ij")
        rows = (3 * step[:, None, None] + a).ravel()
        cols = (place[2 * lm[:, None, None] + c] - self.free).ravel()
        src = (obs_offset + 25 * k[:, :, None] + 5 * a + 3 + c).ravel()
        by_row = np.argsort(rows, kind="stable")
        self.cross_src, self.cross_rows, self.cross_cols = src[by_row], rows[by_row], cols[by_row]
        self.cross_indptr = np.concatenate([[0], np.cumsum(np.bincount(self.cross_rows, minlength=split))])
        # C: each observation's landmark-landmark 2 x 2 block, in the factorisation's order
        c, d = np.meshgrid(np.arange(2), np.arange(2), indexing="ij")
        self.lm_src = (obs_offset + 25 * k[:, :, None] + 5 * (3 + c) + 3 + d).ravel()
        self.lm_dst = (place[2 * lm[:, None, None] + c] * (2 * M) + place[2 * lm[:, None, None] + d]).ravel()
        self.padded, self.split, self.n_landmarks = padded, split, M

    def arrays(self, motion, obs, prior):
        """``(band, sparse_coupling, landmark)`` for the blocks ``motion`` (T, 6, 6),
        ``obs`` (K, 5, 5) and the prior's diagonal ``prior`` (a number, or (2M,) in landmark order)."""
        values = np.concatenate([motion.reshape(-1), obs.reshape(-1)])
        band = np.bincount(self.band_dst, values[self.band_src], minlength=self.band_size).reshape(-1, self.padded)
        band[0, self.split:] = 1.0  # padding poses: identity, decoupled
        cross = values[self.cross_src]
        # duplicate (row, column) entries of a repeated measurement are summed by scipy's products
        sparse_coupling = sparse.csr_matrix((cross, self.cross_cols, self.cross_indptr),
                                            shape=(self.split, self.n_coupled))
        width = 2 * self.n_landmarks
        landmark = np.bincount(self.lm_dst, values[self.lm_src], minlength=width * width).reshape(width, width)
        landmark[np.diag_indices(width)] += prior
        return band, sparse_coupling, landmark
