r"""Selected inversion for :mod:`slamedu.linalg.structure`: the blocks of :math:`\Lambda^{-1}` on
the factor graph's sparsity, from the factorisation, without forming the inverse.

With :math:`A = L L^\top`, :math:`V = L^{-1} B`, :math:`S = C - V^\top V = L_S L_S^\top`,
:math:`W = A^{-1} B = L^{-\top} V` and :math:`Y = W L_S^{-\top}`:

.. math::

    \Sigma_{mm} = S^{-1},\quad \Sigma_{sm} = -W S^{-1} = -Y L_S^{-1},\quad
    \Sigma_{ss} = A^{-1} + Y Y^\top ,

and the band of :math:`Z = A^{-1}` comes from the backward (Takahashi) recursion over the
super-blocks of the pose chain, the information form of the Rauch-Tung-Striebel smoother.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from .coupling import gather

@dataclass
class MarginalBlocks:
    """Blocks of :math:`\\Sigma = \\Lambda^{-1}` on the factor graph's sparsity (see the module docstring)."""

    pose: np.ndarray
    pose_pair: np.ndarray
    landmark: np.ndarray
    pose_landmark: np.ndarray | None


def _chain_inverse_band(factor):
    """Band of :math:`Z = A^{-1}`: the diagonal super-blocks (nb, rows, rows) and the 3x3 blocks
    linking the last pose of super-block k with the first of k+1 (nb-1, 3, 3)."""
    s, bw = factor.structure, factor._corner.shape[-1]  # the half-bandwidth of the pose chain
    nb = s.n_blocks
    inv = factor._inv
    z = np.swapaxes(inv, 1, 2) @ inv  # L_kk^{-T} L_kk^{-1}
    links = np.zeros((max(nb - 1, 0), 3, 3))
    if nb == 1:
        return z, links
    # Z_kk += F_k N_k F_k^T with F_k = (L_kk^{-1}[-bw:, :])^T, N_k = C_{k+1}^T Z_{k+1}[:bw, :bw] C_{k+1};
    # the recursion needs only the bw x bw corner of Z_{k+1}.
    f = np.swapaxes(inv[:-1, -bw:, :], 1, 2)  # (nb-1, rows, bw)
    corner_t = np.swapaxes(factor._corner, 1, 2)
    n = np.empty((nb - 1, bw, bw))
    head = z[-1, :bw, :bw]
    heads = np.empty((nb, bw, bw))
    heads[-1] = head
    for k in range(nb - 2, -1, -1):
        n[k] = corner_t[k] @ heads[k + 1] @ factor._corner[k]
        heads[k] = z[k, :bw, :bw] + f[k, :bw] @ n[k] @ f[k, :bw].T
    z[:-1] += f @ n @ np.swapaxes(f, 1, 2)
    # Z_{k,k+1}[-3:, :3] = -F_k[-3:] C_{k+1}^T Z_{k+1}[:bw, :3]
    links = -f[:, -3:] @ corner_t @ z[1:, :bw, :3]
    return z, links

def marginal_blocks(factor, pose_landmark: bool = True) -> MarginalBlocks:
    """Blocks of :math:`\\Lambda^{-1}` of a :class:`~slamedu.linalg.structure.SlamCholesky` on the factor graph's sparsity."""
    s = factor.structure
    T, M, rows = s.n_steps, s.n_landmarks, s.block_rows
    z, links = _chain_inverse_band(factor)
    per = rows // 3
    zb = z.reshape(s.n_blocks, per, 3, per, 3)
    p = np.arange(per)
    pose = zb[:, p, :, p, :].transpose(1, 0, 2, 3).reshape(-1, 3, 3)[:T]
    inner = zb[:, p[:-1], :, p[1:], :].transpose(1, 0, 2, 3)  # (nb, per-1, 3, 3)
    pair = np.concatenate([inner, np.concatenate([links, np.zeros((1, 3, 3))])[:, None]], axis=1)
    pose_pair = pair.reshape(-1, 3, 3)[: max(T - 1, 0)]
    landmark = np.zeros((M, 2, 2))
    pose_lm = np.zeros((len(s.obs_step), 3, 2)) if pose_landmark else None
    if M:
        free = factor._free
        inv_schur_chol = linalg.solve_triangular(factor._schur_chol, np.eye(2 * M), lower=True, check_finite=False)
        sigma_mm = inv_schur_chol.T @ inv_schur_chol  # S^{-1}, the landmarks' joint covariance (factor order)
        every = np.arange(M)
        landmark = np.empty((M, 2, 2))
        landmark[factor._order] = sigma_mm.reshape(M, 2, M, 2)[every, :, every, :]
        if factor._v.n_cols:
            pose, pose_pair, pose_lm = _coupled_terms(factor, sigma_mm[free:, free:], pose, pose_pair, pose_lm)
    return MarginalBlocks(pose=_symmetric(pose), pose_pair=pose_pair, landmark=_symmetric(landmark),
                          pose_landmark=pose_lm)


def _coupled_terms(factor, sigma, pose, pose_pair, pose_lm):
    r"""Add :math:`W_t S^{-1} W_t^\top` to the pose blocks, :math:`W_t S^{-1} W_{t+1}^\top` to the pairs and
    fill :math:`-(W S^{-1})_{t_k j_k}` for each observation, with :math:`W = A^{-1} B` by row chunks
    (:meth:`~slamedu.linalg.coupling.ChunkedCoupling.backward`): a chunk's rows of :math:`W` are zero off its
    columns, so only :math:`S^{-1}` (``sigma``, observed coordinates) on those columns enters."""
    s = factor.structure
    T, free = s.n_steps, factor._free
    pose, pose_pair = pose.copy(), pose_pair.copy()
    position = np.argsort(factor._order) - free // 2  # landmark -> its place among the observed ones
    by_step = np.argsort(s.obs_step, kind="stable")
    steps = s.obs_step[by_step]
    later = None  # (first pose's row of W, its columns) of the chunk after this one
    for r0, r1, cols, w, bounds in factor._v.backward(factor):
        t0, t1 = r0 // 3, min(r1 // 3, T)
        if t1 <= t0:
            later = None
            continue
        w3 = w[: 3 * (t1 - t0)].reshape(t1 - t0, 3, -1)
        if not len(cols):
            later = None
            continue
        x3 = (w[: 3 * (t1 - t0)] @ gather(sigma, bounds, bounds)).reshape(t1 - t0, 3, -1)  # rows of W S^{-1}
        pose[t0:t1] += np.einsum("tik,tjk->tij", x3, w3)
        if t1 - t0 > 1:
            pose_pair[t0:t1 - 1] += np.einsum("tik,tjk->tij", x3[:-1], w3[1:])
        if later is not None and t1 < T:
            w_next, bounds_next = later
            pose_pair[t1 - 1] += w3[-1] @ gather(sigma, bounds, bounds_next) @ w_next.T
        later = (w3[0], bounds)
        if pose_lm is not None and len(steps):
            lo, hi = np.searchsorted(steps, [t0, t1])
            if hi > lo:
                k = by_step[lo:hi]
                coord = 2 * position[s.obs_landmark[k]][:, None] + np.arange(2)  # (n, 2) observed coordinates
                place = np.searchsorted(cols, coord)
                rows = x3[s.obs_step[k] - t0]  # (n, 3, a)
                pose_lm[k] = -np.take_along_axis(rows, np.broadcast_to(place[:, None, :], (len(k), 3, 2)), axis=2)
    return pose, pose_pair, pose_lm


def _symmetric(covs):
    return 0.5 * (covs + np.swapaxes(covs, -1, -2))
