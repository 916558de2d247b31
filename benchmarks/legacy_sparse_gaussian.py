r"""LEGACY (before the shared core, commit b84cd86), kept only for the side-by-side timings of benchmarks/bench_smoothers.py.

A Gaussian over (poses, landmarks) whose precision has the sparsity of the SLAM factor graph.

The precision (information) matrix of the SLAM posterior, ordered poses first,

.. math::

    \Lambda = \begin{pmatrix} A & B \\ B^\top & C \end{pmatrix},

has a *block-tridiagonal* pose block :math:`A` (3x3 blocks: pose t is tied only
to poses t-1 and t+1 by motion factors), a pose-landmark block :math:`B`
(one 3x2 block per observed pair) and a block-diagonal landmark block
:math:`C`. Eliminating the poses, the Schur complement

.. math::

    S = C - B^\top A^{-1} B \qquad (2M \times 2M)

gives everything in :math:`O(T\,M^2 + M^3)` time and :math:`O(T\,M)` memory:

* :math:`\log\det\Lambda = \log\det A + \log\det S`;
* solves, by block elimination: :math:`x_m = S^{-1}(b_m - B^\top A^{-1} b_s)`,
  :math:`x_s = A^{-1}(b_s - B x_m)`;
* samples of :math:`N(0, \Lambda^{-1})`: :math:`y_s \sim N(0, A^{-1})`,
  :math:`y_m \sim N(0, S^{-1})`, then :math:`x = (y_s - A^{-1} B\, y_m,\; y_m)`;
* marginals: :math:`\Sigma_{mm} = S^{-1}` and the pose blocks
  :math:`\Sigma_{tt} = (A^{-1})_{tt} + (W S^{-1} W^\top)_{tt}` with
  :math:`W = A^{-1} B`, by the Gauss-Newton smoother's
  :func:`~slamedu.estimators.smoothers.laplace.laplace_marginals` (the same elimination).

:math:`A` is banded (half-bandwidth 5), so it is factorised with LAPACK's banded
Cholesky (``scipy.linalg.cholesky_banded``) in :math:`O(T)`.
"""
from __future__ import annotations

import numpy as np
from scipy import linalg, sparse
from scipy.linalg import lapack

from legacy_laplace import laplace_marginals

#: Half-bandwidth of the pose block: pose t (3 rows) couples to pose t+1 (3 columns).
POSE_BANDWIDTH = 5


class NotPositiveDefinite(np.linalg.LinAlgError):
    """The matrix given as a precision is not positive definite."""


class SlamPrecision:
    """Factorised precision ``Lambda`` (scipy.sparse, n x n) of a Gaussian over x = (poses, landmarks).

    Raises :class:`NotPositiveDefinite` when ``Lambda`` is not positive definite,
    and ``ValueError`` when its pose block is not block-tridiagonal (not a SLAM
    factor graph's sparsity).
    """

    def __init__(self, precision, n_steps: int, n_landmarks: int):
        precision = sparse.csr_matrix(precision)
        self._precision = precision
        self.n_steps, self.n_landmarks = int(n_steps), int(n_landmarks)
        self.split = 3 * self.n_steps
        n = self.split + 2 * self.n_landmarks
        if precision.shape != (n, n):
            raise ValueError(f"precision: expected shape {(n, n)}, got {precision.shape}")
        pose_block = precision[: self.split, : self.split].tocoo()
        if pose_block.nnz and np.abs(pose_block.row - pose_block.col).max() > POSE_BANDWIDTH:
            raise ValueError("precision: the pose block is not block-tridiagonal (poses may only be tied "
                             "to their neighbours in time)")
        self._pose_block = pose_block.tocsr()
        banded = np.zeros((POSE_BANDWIDTH + 1, self.split))
        for k in range(min(POSE_BANDWIDTH + 1, self.split)):
            banded[k, : self.split - k] = self._pose_block.diagonal(-k)
        try:
            self._chol_a = linalg.cholesky_banded(banded, lower=True)
        except np.linalg.LinAlgError as error:
            raise NotPositiveDefinite(f"precision: the pose block is not positive definite ({error})") from None
        self._coupling = precision[: self.split, self.split:].tocsc()  # B, (3T, 2M)
        landmark_block = precision[self.split:, self.split:].toarray()  # C, block diagonal
        self._w = self._solve_a(_dense_fortran(self._coupling))  # W = A^{-1} B, (3T, 2M)
        schur = landmark_block - (self._w.T @ self._coupling).T
        try:
            self._chol_s = linalg.cholesky(0.5 * (schur + schur.T), lower=True)
        except np.linalg.LinAlgError as error:
            raise NotPositiveDefinite(f"precision: the landmark Schur complement is not positive definite "
                                      f"({error})") from None

    def _solve_a(self, rhs):
        solution, info = lapack.dpbtrs(self._chol_a, np.asfortranarray(rhs), lower=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded solve failed (LAPACK info {info})")
        return solution

    @property
    def n_vars(self) -> int:
        return self.split + 2 * self.n_landmarks

    def logdet(self) -> float:
        r""":math:`\log\det\Lambda`."""
        return float(2 * np.log(self._chol_a[0]).sum() + 2 * np.log(np.diag(self._chol_s)).sum())

    def solve(self, rhs) -> np.ndarray:
        r""":math:`\Lambda^{-1} b` for ``b`` of shape (n,) or (n, k)."""
        rhs = np.asarray(rhs, dtype=float)
        b_s, b_m = rhs[: self.split], rhs[self.split:]
        x_m = linalg.cho_solve((self._chol_s, True), b_m - self._w.T @ b_s, check_finite=False)
        x_s = self._solve_a(b_s - self._coupling @ x_m)
        return np.concatenate([x_s, x_m], axis=0)

    def sample_offsets(self, eps) -> np.ndarray:
        r"""``(S, n)`` draws of :math:`N(0, \Lambda^{-1})` from standard normals ``eps`` (S, n)."""
        eps = np.asarray(eps, dtype=float).T  # (n, S)
        # A = L L^T (banded): L^T y = e gives y ~ N(0, A^{-1}); the same for S.
        upper = self._chol_a_upper()
        y_s = linalg.solve_banded((0, POSE_BANDWIDTH), upper, eps[: self.split], check_finite=False)
        y_m = linalg.solve_triangular(self._chol_s, eps[self.split:], lower=True, trans="T", check_finite=False)
        return np.concatenate([y_s - self._w @ y_m, y_m], axis=0).T

    def _chol_a_upper(self):
        """L^T of the banded pose-block Cholesky, in LAPACK's upper banded storage."""
        if not hasattr(self, "_upper"):
            n, bw = self.split, POSE_BANDWIDTH
            upper = np.zeros((bw + 1, n))
            for k in range(bw + 1):  # row k of the lower storage is sub-diagonal k of L = super-diagonal k of L^T
                upper[bw - k, k:] = self._chol_a[k, : n - k]
            self._upper = upper
        return self._upper

    def marginals(self):
        """``(pose_covs (T, 3, 3), landmark_covs (M, 2, 2))``: the block diagonal of ``Lambda^{-1}``
        (the Gauss-Newton smoother's selected inversion, :func:`~slamedu.estimators.smoothers.laplace.laplace_marginals`)."""
        return laplace_marginals(self._precision, self.n_steps, self.n_landmarks)

    def dense_covariance(self) -> np.ndarray:
        """The full ``Lambda^{-1}`` (dense; for tests on small problems)."""
        return self.solve(np.eye(self.n_vars))


def _dense_fortran(matrix):
    """A sparse matrix as a dense Fortran-ordered array (what LAPACK's banded solve wants), by scatter."""
    coo = matrix.tocoo()
    coo.sum_duplicates()
    dense = np.zeros(matrix.shape, order="F")
    dense[coo.row, coo.col] = coo.data
    return dense


