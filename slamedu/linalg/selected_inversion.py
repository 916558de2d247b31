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
from scipy.linalg import blas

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
        every = np.arange(M)
        landmark = np.empty((M, 2, 2))
        landmark[factor._order] = (inv_schur_chol.T @ inv_schur_chol).reshape(M, 2, M, 2)[every, :, every, :]
        if factor._v.shape[1]:
            # W = A^{-1} B (observed landmarks' columns), then Y and W S^{-1} below, all in one
            # reused buffer (tens of MB on a long run: fresh memory would cost a page fault a page).
            buffer = s.coupling_buffer(factor._v.shape[1], zero=False)
            np.copyto(buffer, factor._v)
            w = factor.backward(buffer, overwrite=True)[: s.split]
            # Y = W L_S^{-T}; W's free columns are zero and L_S^{-1} is lower triangular, so only
            # the trailing block of L_S^{-1} is needed (BLAS trmm on the transposes, in place).
            tail = np.asfortranarray(inv_schur_chol[free:, free:])
            y = blas.dtrmm(1.0, tail, w.T, side=0, lower=1, overwrite_b=1).T  # (3T, observed coordinates)
            y3 = y.reshape(T, 3, -1)
            pose = pose + np.einsum("tik,tjk->tij", y3, y3)
            if T > 1:
                pose_pair = pose_pair + np.einsum("tik,tjk->tij", y3[:-1], y3[1:])
            if pose_landmark and len(s.obs_step):
                # W S^{-1} = Y L_S^{-1}; an observed landmark is among the trailing (coupled)
                # columns, which need only the trailing triangle: Y L_tail^{-1} (trmm).
                x = blas.dtrmm(1.0, tail, y.T, side=0, lower=1, trans_a=1, overwrite_b=1).T
                # Each observation's 3x2 block, gathered by flat index (faster than a 4-D fancy index).
                position = np.argsort(factor._order) - free // 2
                rows = 3 * s.obs_step[:, None, None] + np.arange(3)[:, None]
                cols = 2 * position[s.obs_landmark][:, None, None] + np.arange(2)
                pose_lm = -np.take(x.reshape(-1), rows * x.shape[1] + cols)
            s.release(buffer)  # every result above is a new array, none a view of it
    return MarginalBlocks(pose=_symmetric(pose), pose_pair=pose_pair, landmark=_symmetric(landmark),
                          pose_landmark=pose_lm)


def _symmetric(covs):
    return 0.5 * (covs + np.swapaxes(covs, -1, -2))
