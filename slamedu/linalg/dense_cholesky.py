"""The small-problem back end of :mod:`slamedu.linalg.structure`: one dense Cholesky.

Up to ``DENSE_LIMIT`` unknowns (the seed world has 128) a dense LAPACK Cholesky beats any
sparse bookkeeping; :class:`DenseCholesky` has the same API as the sparse
:class:`~slamedu.linalg.structure.SlamCholesky` (``solve``, ``logdet``, ``sample``,
``marginal_blocks``, ``marginals``, ``info``), and the same regularisation when the matrix is
positive definite in exact arithmetic but not numerically.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import linalg
from scipy.linalg import lapack

from ..validation import all_finite
from .errors import NotPositiveDefinite
from .selected_inversion import MarginalBlocks

#: Unknowns (3T + 2M) up to which :meth:`SlamStructure.factorize` uses the dense Cholesky (and
#: Gauss-Newton its dense normal equations). Measured crossover, one BLAS thread: dense wins at
#: 128-210 unknowns, the banded Schur path at 340 and beyond (Gauss-Newton and the structured VI).
DENSE_LIMIT = 250
#: Eigenvalues are kept at least this fraction of the largest when the Cholesky fails.
EIGEN_FLOOR = 1e-12
#: A negative eigenvalue beyond this fraction of the largest diagonal entry is not rounding.
NEGATIVE_TOLERANCE = 1e-6


@lru_cache(maxsize=16)
def _diagonal_block_index(n_steps, n_landmarks):
    """Where each entry of the (T, 3, 3) pose and (M, 2, 2) landmark diagonal blocks of a
    (3T + 2M) square matrix lies in its lower triangle (row >= column)."""
    def blocks(start, count, size):
        first = start + size * np.arange(count)[:, None, None]
        rows = first + np.arange(size)[None, :, None]
        cols = first + np.arange(size)[None, None, :]
        return np.maximum(rows, cols), np.minimum(rows, cols)

    return blocks(0, n_steps, 3), blocks(3 * n_steps, n_landmarks, 2)


class DenseCholesky:
    """Dense Cholesky ``Lambda = L L^T`` of a small SLAM information matrix."""

    def __init__(self, structure, matrix, name, regularise=True, symmetric=False, finite=False, lower=None):
        """``symmetric``: ``matrix`` is exactly symmetric (the solvers' own sums of J_f^T J_f), so
        it is factorised as it is; otherwise its symmetric part is. ``finite``: the caller has
        checked that every entry is finite. ``lower``: its Cholesky factor L, already computed (in
        Fortran order; only the lower triangle is read)."""
        self.structure = structure
        self.info = {"regularised": False, "pose_jitter": 0.0, "schur_clipped": 0, "message": ""}
        if lower is not None:
            self._chol = lower
            return
        if not symmetric:
            matrix = 0.5 * (matrix + matrix.T)
        if not finite and not all_finite(matrix):
            raise ValueError(f"{name}: has non-finite entries")
        # LAPACK's dpotrf on the transpose: the same symmetric matrix, already in Fortran order.
        # Only the lower triangle of the result is L (clean=0 leaves the input above it): every
        # use below reads the lower triangle only.
        chol, status = lapack.dpotrf(matrix.T, lower=1, clean=0)
        if status == 0:
            self._chol = chol
            return
        if not regularise:
            raise NotPositiveDefinite(f"{name}: not positive definite")
        matrix = 0.5 * (matrix + matrix.T)
        values, vectors = np.linalg.eigh(matrix)
        top = values.max()
        scale = max(np.abs(np.diag(matrix)).max(), 1e-300)
        if top <= 0 or values.min() < -NEGATIVE_TOLERANCE * scale:
            raise NotPositiveDefinite(f"{name}: not positive definite (eigenvalue {values.min():.3g}, "
                                        f"largest diagonal entry {scale:.3g})")
        floor = EIGEN_FLOOR * top
        clipped = int(np.sum(values < floor))
        self.info.update(regularised=True, schur_clipped=clipped,
                         message=f"not numerically positive definite (smallest eigenvalue {values.min():.3g}); "
                                 f"raised {clipped} eigenvalue(s) to {floor:.3g}. ")
        fixed = (vectors * np.maximum(values, floor)) @ vectors.T
        self._chol = linalg.cholesky(0.5 * (fixed + fixed.T), lower=True, check_finite=False)

    def _inverse_factor(self) -> np.ndarray:
        r""":math:`W = L^{-1}` (lower triangular), so that :math:`\Lambda^{-1} = W^\top W`."""
        inverse, status = lapack.dtrtri(self._chol, lower=1)
        if status != 0:  # a zero pivot: impossible after a successful Cholesky
            raise np.linalg.LinAlgError(f"dtrtri failed (status {status})")
        return np.tril(inverse)

    @property
    def n_vars(self) -> int:
        return self.structure.n_vars

    def logdet(self) -> float:
        return float(2 * np.log(np.diag(self._chol)).sum())

    def solve(self, rhs) -> np.ndarray:
        return lapack.dpotrs(self._chol, np.asarray(rhs, dtype=float), lower=1)[0]

    def sample(self, eps) -> np.ndarray:
        eps = np.asarray(eps, dtype=float)
        if eps.ndim != 2 or eps.shape[1] != self.n_vars:
            raise ValueError(f"eps: expected shape (S, {self.n_vars}), got {eps.shape}")
        return linalg.solve_triangular(self._chol, eps.T, lower=True, trans="T", check_finite=False).T

    def covariance(self) -> np.ndarray:
        """The full inverse (dense)."""
        inverse = self._inverse_factor()
        return inverse.T @ inverse

    def marginal_blocks(self, pose_landmark: bool = True):
        r"""The blocks of :math:`\Lambda^{-1} = W^\top W` (:math:`W = L^{-1}`) that are asked for, each
        from the columns of W of its variables: no full inverse is formed."""
        s = self.structure
        T, M = s.n_steps, s.n_landmarks
        columns = self._inverse_factor().T  # row i: column i of W
        poses = columns[: s.split].reshape(T, 3, -1)
        lms = columns[s.split:].reshape(M, 2, -1)
        blocks = lambda a, b: np.matmul(a, np.swapaxes(b, 1, 2))  # noqa: E731  (n, p, q) blocks a_i b_i^T

        def symmetric(a):
            product = blocks(a, a)
            return 0.5 * (product + np.swapaxes(product, 1, 2))

        return MarginalBlocks(pose=symmetric(poses), pose_pair=blocks(poses[:-1], poses[1:]),
                              landmark=symmetric(lms),
                              pose_landmark=blocks(poses[s.obs_step], lms[s.obs_landmark]) if pose_landmark else None)

    def marginals(self):
        """``(pose (T, 3, 3), landmark (M, 2, 2))``: the diagonal blocks of :math:`\\Lambda^{-1}`, gathered
        from LAPACK's inverse of the factor (``dpotri``, one call) by one index each."""
        inverse, status = lapack.dpotri(self._chol, lower=1)
        if status != 0:  # a zero pivot: impossible after a successful Cholesky
            raise np.linalg.LinAlgError(f"dpotri failed (status {status})")
        pose, landmark = _diagonal_block_index(self.structure.n_steps, self.structure.n_landmarks)
        return inverse[pose], inverse[landmark]
