"""The small-problem back end of :mod:`slamedu.estimators.sparse_core`: one dense Cholesky.

Up to ``DENSE_LIMIT`` unknowns (the seed world has 128) a dense LAPACK Cholesky beats any
sparse bookkeeping; :class:`DenseFactor` has the same API as the sparse
:class:`~slamedu.estimators.sparse_core.SlamFactor` (``solve``, ``logdet``, ``sample``,
``marginal_blocks``, ``marginals``, ``info``), and the same regularisation when the matrix is
positive definite in exact arithmetic but not numerically.
"""
from __future__ import annotations

import numpy as np
from scipy import linalg
from scipy.linalg import lapack

#: Unknowns (3T + 2M) up to which :meth:`SlamStructure.factorize` uses the dense Cholesky (and
#: Gauss-Newton its dense normal equations). Measured crossover, one BLAS thread: dense wins at
#: 128-210 unknowns, the banded Schur path at 340 and beyond (Gauss-Newton and the structured VI).
DENSE_LIMIT = 250
#: Eigenvalues are kept at least this fraction of the largest when the Cholesky fails.
EIGEN_FLOOR = 1e-12
#: A negative eigenvalue beyond this fraction of the largest diagonal entry is not rounding.
NEGATIVE_TOLERANCE = 1e-6


class DenseFactor:
    """Dense Cholesky ``Lambda = L L^T`` of a small SLAM information matrix."""

    def __init__(self, structure, matrix, name, not_positive_definite, regularise=True):
        self.structure = structure
        self.info = {"regularised": False, "pose_jitter": 0.0, "schur_clipped": 0, "message": ""}
        matrix = 0.5 * (matrix + matrix.T)
        if not np.all(np.isfinite(matrix)):
            raise ValueError(f"{name}: has non-finite entries")
        # LAPACK's dpotrf on the transpose: the same symmetric matrix, already in Fortran order.
        chol, status = lapack.dpotrf(matrix.T, lower=1, clean=1)
        if status == 0:
            self._chol = chol
            return
        if not regularise:
            raise not_positive_definite(f"{name}: not positive definite")
        values, vectors = np.linalg.eigh(matrix)
        top = values.max()
        scale = max(np.abs(np.diag(matrix)).max(), 1e-300)
        if top <= 0 or values.min() < -NEGATIVE_TOLERANCE * scale:
            raise not_positive_definite(f"{name}: not positive definite (eigenvalue {values.min():.3g}, "
                                        f"largest diagonal entry {scale:.3g})")
        floor = EIGEN_FLOOR * top
        clipped = int(np.sum(values < floor))
        self.info.update(regularised=True, schur_clipped=clipped,
                         message=f"not numerically positive definite (smallest eigenvalue {values.min():.3g}); "
                                 f"raised {clipped} eigenvalue(s) to {floor:.3g}. ")
        fixed = (vectors * np.maximum(values, floor)) @ vectors.T
        self._chol = linalg.cholesky(0.5 * (fixed + fixed.T), lower=True, check_finite=False)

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
        inv_chol = linalg.solve_triangular(self._chol, np.eye(self.n_vars), lower=True, check_finite=False)
        return inv_chol.T @ inv_chol

    def marginal_blocks(self, pose_landmark: bool = True):
        from .sparse_core import MarginalBlocks

        s = self.structure
        T, M = s.n_steps, s.n_landmarks
        cov = self.covariance()
        poses = cov[: s.split, : s.split].reshape(T, 3, T, 3)
        t, j = np.arange(T), np.arange(M)
        lms = cov[s.split:, s.split:].reshape(M, 2, M, 2)
        cross = cov[: s.split, s.split:].reshape(T, 3, M, 2)
        return MarginalBlocks(pose=poses[t, :, t, :], pose_pair=poses[t[:-1], :, t[1:], :],
                              landmark=lms[j, :, j, :],
                              pose_landmark=cross[s.obs_step, :, s.obs_landmark, :] if pose_landmark else None)

    def marginals(self):
        blocks = self.marginal_blocks(pose_landmark=False)
        return blocks.pose, blocks.landmark
