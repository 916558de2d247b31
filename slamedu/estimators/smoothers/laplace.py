r"""The Laplace approximation's marginals: selected blocks of the inverse of a SLAM information matrix.

At the MAP :math:`\hat x` the posterior is approximated by :math:`N(\hat x, \Lambda^{-1})` with
the Gauss-Newton information matrix :math:`\Lambda = J^\top J`. Ordered poses first,

.. math::

    \Lambda = \begin{pmatrix} A & B \\ B^\top & C \end{pmatrix},

:math:`A` (3T x 3T) is block tridiagonal (motion factors tie pose t only to t-1 and t+1),
:math:`B` (3T x 2M) holds one 3x2 block per observed pose-landmark pair and :math:`C` is block
diagonal. We never form :math:`\Lambda^{-1}` (for T = 5000 it would be 15,400^2 numbers); with
:math:`A = L L^\top`, :math:`S = C - B^\top A^{-1} B` and :math:`W = A^{-1} B`,

.. math::

    \Sigma_{mm} = S^{-1}, \qquad
    \Sigma_{tt} = (A^{-1})_{tt} + W_t\, S^{-1} W_t^\top ,

and the block diagonal of :math:`A^{-1}` comes from the backward recursion over the chain (the
information form of the Rauch-Tung-Striebel smoother). The computation is the shared solver
core's selected inversion (:mod:`slamedu.linalg.structure`), which the Gauss-Newton
smoother calls on the factorisation its last iteration made; this function is the same for a
matrix given from outside. Cost: :math:`O(T M^2 + M^3)` time and :math:`O(T M)` memory.
"""
from __future__ import annotations

from ...linalg import SlamStructure


def laplace_marginals(information, n_steps: int, n_landmarks: int):
    """``(pose_covs (T, 3, 3), landmark_covs (M, 2, 2))``: the block diagonal of ``information^{-1}``.

    ``information`` is the (3T + 2M) square sparse information matrix with the SLAM factor
    graph's sparsity (poses first, then landmarks). An ill-conditioned matrix is regularised
    (see :class:`~slamedu.linalg.structure.SlamCholesky`), not refused.
    """
    return SlamStructure(n_steps, n_landmarks).factorize(information, name="information", method="schur").marginals()
