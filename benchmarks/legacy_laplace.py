r"""LEGACY (the solver before the shared core, commit b84cd86), kept only so that benchmarks/bench_smoothers.py can time old and new side by side.

The Laplace approximation's marginals: selected blocks of the inverse of a SLAM information matrix.

At the MAP :math:`\hat x` the posterior is approximated by :math:`N(\hat x, \Lambda^{-1})` with
the Gauss-Newton information matrix :math:`\Lambda = J^\top J`. Ordered poses first,

.. math::

    \Lambda = \begin{pmatrix} A & B \\ B^\top & C \end{pmatrix},

:math:`A` (3T x 3T) is block tridiagonal (motion factors tie pose t only to t-1 and t+1),
:math:`B` (3T x 2M) holds one 3x2 block per observed pose-landmark pair and :math:`C` is block
diagonal. We never form :math:`\Lambda^{-1}` (for T = 5000 it would be 15,400^2 numbers); we
eliminate the chain of poses and keep only the blocks an estimate reports:

.. math::

    A = L L^\top \ (\text{block bidiagonal } L), \qquad V = L^{-1} B, \qquad
    S = C - V^\top V = C - B^\top A^{-1} B,

    \Sigma_{mm} = S^{-1}, \qquad
    \Sigma_{tt} = (A^{-1})_{tt} + W_t\, S^{-1} W_t^\top, \quad W = L^{-\top} V = A^{-1} B .

The block diagonal of :math:`A^{-1}` comes from the backward recursion over the chain
(the information form of the Rauch-Tung-Striebel smoother):
:math:`Z_{tt} = L_{tt}^{-\top} L_{tt}^{-1} + K_t Z_{t+1,t+1} K_t^\top`,
:math:`K_t = L_{tt}^{-\top} L_{t+1,t}^\top`.

Cost: :math:`O(T M^2 + M^3)` time and :math:`O(T M)` memory, which is linear in the length
of the run. The forward and backward sweeps over the 3x3 blocks are Python loops over T
with small matrix products; the :math:`O(T M^2)` work is two dense BLAS products.
"""
from __future__ import annotations

import numpy as np
from scipy import linalg, sparse


def _pose_blocks(information, n_steps):
    """Diagonal blocks ``(T, 3, 3)`` and super-diagonal blocks ``(T-1, 3, 3)`` of the pose block A.

    Raises ``ValueError`` if A has entries outside the block tridiagonal (not a pose chain).
    """
    split = 3 * n_steps
    coo = sparse.coo_matrix(information[:split, :split])
    block_row, block_col = coo.row // 3, coo.col // 3
    if coo.nnz and np.abs(block_row - block_col).max() > 1:
        raise ValueError("information: the pose block is not block tridiagonal (a pose is tied to a "
                         "pose other than its neighbours in time)")
    diagonal = np.zeros((n_steps, 3, 3))
    upper = np.zeros((max(n_steps - 1, 0), 3, 3))
    on = block_row == block_col
    np.add.at(diagonal, (block_row[on], coo.row[on] % 3, coo.col[on] % 3), coo.data[on])
    up = block_col == block_row + 1
    np.add.at(upper, (block_row[up], coo.row[up] % 3, coo.col[up] % 3), coo.data[up])
    return diagonal, upper


def _chain_cholesky(diagonal, upper):
    r"""Block Cholesky :math:`A = L L^\top` of a block-tridiagonal A.

    Returns the inverses of the diagonal blocks, :math:`L_{tt}^{-1}` ``(T, 3, 3)``, and the
    sub-diagonal blocks :math:`L_{t+1,t} = A_{t+1,t} L_{tt}^{-\top}` ``(T-1, 3, 3)``.
    """
    n_steps = len(diagonal)
    inv_chol = np.empty_like(diagonal)
    lower = np.empty_like(upper)
    pivot = diagonal[0]
    for t in range(n_steps):
        try:
            inv_chol[t] = np.linalg.inv(np.linalg.cholesky(pivot))
        except np.linalg.LinAlgError:
            raise np.linalg.LinAlgError(
                f"information: not positive definite at pose {t}; every pose needs a motion factor") from None
        if t + 1 < n_steps:
            lower[t] = upper[t].T @ inv_chol[t].T
            pivot = diagonal[t + 1] - lower[t] @ lower[t].T
    return inv_chol, lower


def laplace_marginals(information, n_steps: int, n_landmarks: int):
    """``(pose_covs (T, 3, 3), landmark_covs (M, 2, 2))``: the block diagonal of ``information^{-1}``.

    ``information`` is the (3T + 2M) square sparse information matrix with the SLAM factor
    graph's sparsity (poses first, then landmarks).
    """
    information = sparse.csr_matrix(information)
    T, M = int(n_steps), int(n_landmarks)
    split = 3 * T
    diagonal, upper = _pose_blocks(information, T)
    inv_chol, lower = _chain_cholesky(diagonal, upper)

    # V = L^{-1} B by forward substitution, one pose (3 rows of all 2M columns) at a time.
    coupling = information[:split, split:].toarray().reshape(T, 3, 2 * M)
    v = np.empty_like(coupling)
    v[0] = inv_chol[0] @ coupling[0]
    for t in range(1, T):
        v[t] = inv_chol[t] @ (coupling[t] - lower[t - 1] @ v[t - 1])
    v2 = v.reshape(split, 2 * M)
    schur = information[split:, split:].toarray() - v2.T @ v2
    try:
        schur_chol = linalg.cholesky(0.5 * (schur + schur.T), lower=True)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError("information: the landmark block is not positive definite") from None
    inv_schur_chol = linalg.solve_triangular(schur_chol, np.eye(2 * M), lower=True)
    landmark_cov = inv_schur_chol.T @ inv_schur_chol  # S^{-1}, dense 2M x 2M
    every = np.arange(M)
    landmark_covs = landmark_cov.reshape(M, 2, M, 2)[every, :, every, :]

    # W = L^{-T} V by back substitution (in place of V), then Z_tt and W_t S^{-1} W_t^T.
    w = v
    w[-1] = inv_chol[-1].T @ v[-1]
    chain_covs = np.empty((T, 3, 3))
    chain_covs[-1] = inv_chol[-1].T @ inv_chol[-1]
    for t in range(T - 2, -1, -1):
        gain = inv_chol[t].T @ lower[t].T
        w[t] = inv_chol[t].T @ v[t] - gain @ w[t + 1]
        chain_covs[t] = inv_chol[t].T @ inv_chol[t] + gain @ chain_covs[t + 1] @ gain.T
    # W_t S^{-1} W_t^T = Y_t Y_t^T with Y = W L_S^{-T}: one BLAS product, then 3x3 blocks.
    y = (w.reshape(split, 2 * M) @ inv_schur_chol.T).reshape(T, 3, 2 * M)
    pose_covs = chain_covs + np.einsum("tik,tjk->tij", y, y)  # (batched matmul is 40x slower here)
    return _symmetric(pose_covs), _symmetric(landmark_covs)


def _symmetric(covs):
    return 0.5 * (covs + np.swapaxes(covs, -1, -2))
