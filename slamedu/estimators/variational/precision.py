r"""A Gaussian over (poses, landmarks) whose precision has the sparsity of the SLAM factor graph.

:class:`SlamPrecision` is the structured variational family's view of the shared solver core
(:mod:`slamedu.linalg.structure`): the precision, ordered poses first,

.. math::

    \Lambda = \begin{pmatrix} A & B \\ B^\top & C \end{pmatrix},

has a block-tridiagonal pose block :math:`A`, a pose-landmark block :math:`B` (one 3x2 block per
observed pair) and a block-diagonal landmark block :math:`C`. Eliminating the poses, the Schur
complement :math:`S = C - B^\top A^{-1} B` (2M x 2M) gives everything in :math:`O(T M^2 + M^3)`
time and :math:`O(T M)` memory:

* :math:`\log\det\Lambda = \log\det A + \log\det S`;
* solves by block elimination; samples of :math:`N(0, \Lambda^{-1})` by back substitution with
  the factor :math:`\begin{pmatrix} L^\top & V \\ 0 & L_S^\top\end{pmatrix}`;
* the marginal blocks on the factor graph's sparsity (pose, consecutive pose pairs, landmark,
  observed pose-landmark pairs) by selected inversion (:meth:`SlamPrecision.marginal_blocks`).

With ``regularise=True`` an ill-conditioned precision (a landmark seen from one place, a prior sd
of 100 m against bearings good to 0.007 rad) is regularised rather than refused, and
:attr:`SlamPrecision.info` says so.
"""
from __future__ import annotations

import numpy as np

from ...linalg import POSE_BANDWIDTH, NotPositiveDefinite, SlamStructure

__all__ = ["NotPositiveDefinite", "POSE_BANDWIDTH", "SlamPrecision"]


class SlamPrecision:
    """Factorised precision ``Lambda`` (scipy.sparse, n x n) of a Gaussian over x = (poses, landmarks).

    Raises :class:`NotPositiveDefinite` when ``Lambda`` is not positive definite (with
    ``regularise=True``: only when it is not positive semi-definite to rounding; an ill-conditioned
    matrix is then regularised, as for a Gauss-Newton ``J^T J``, and ``info`` says so), and
    ``ValueError`` when its pose block is not block-tridiagonal (not a SLAM factor graph's
    sparsity). The default ``regularise=False`` keeps a caller's fallback for an estimated
    precision that is not positive definite; pass ``True`` for ``J^T J``. ``structure`` (a :class:`~slamedu.linalg.structure.SlamStructure` for this
    T and M, e.g. with the observations for :meth:`marginal_blocks`) is reused when given.
    ``info``: ``regularised`` (bool), ``message`` and the details of any regularisation.
    """

    def __init__(self, precision, n_steps: int, n_landmarks: int, structure: SlamStructure | None = None,
                 regularise: bool = False):
        if structure is None:
            structure = SlamStructure(n_steps, n_landmarks)
        elif (structure.n_steps, structure.n_landmarks) != (int(n_steps), int(n_landmarks)):
            raise ValueError(f"structure: made for T={structure.n_steps}, M={structure.n_landmarks}, "
                             f"not T={n_steps}, M={n_landmarks}")
        self.structure = structure
        self.n_steps, self.n_landmarks = structure.n_steps, structure.n_landmarks
        self.split = structure.split
        self._factor = structure.factorize(precision, name="precision", regularise=regularise)
        self.info = self._factor.info

    @property
    def n_vars(self) -> int:
        return self.structure.n_vars

    def logdet(self) -> float:
        r""":math:`\log\det\Lambda`."""
        return self._factor.logdet()

    def solve(self, rhs) -> np.ndarray:
        r""":math:`\Lambda^{-1} b` for ``b`` of shape (n,) or (n, k)."""
        return self._factor.solve(rhs)

    def sample_offsets(self, eps) -> np.ndarray:
        r"""``(S, n)`` draws of :math:`N(0, \Lambda^{-1})` from standard normals ``eps`` (S, n)."""
        return self._factor.sample(eps)

    def marginals(self):
        """``(pose_covs (T, 3, 3), landmark_covs (M, 2, 2))``: the block diagonal of ``Lambda^{-1}``."""
        return self._factor.marginals()

    def marginal_blocks(self, pose_landmark: bool = True):
        """The blocks of ``Lambda^{-1}`` on the factor graph's sparsity
        (:class:`~slamedu.linalg.structure.MarginalBlocks`)."""
        return self._factor.marginal_blocks(pose_landmark=pose_landmark)

    def dense_covariance(self) -> np.ndarray:
        """The full ``Lambda^{-1}`` (dense; for tests on small problems)."""
        return self.solve(np.eye(self.n_vars))
