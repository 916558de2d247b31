"""The solver core: the SLAM information matrix's structure, its Cholesky factors, selected inversion.

It imports nothing of the estimators (the smoothers and the variational families use it):

- :mod:`.structure`, :class:`~.structure.SlamStructure`: the symbolic analysis once per dataset,
  and the choice between the dense and the banded-plus-Schur factorisation;
- :mod:`.slam_cholesky` (the banded pose chain and the landmark Schur complement), :mod:`.coupling`
  (its :math:`V = L^{-1} B` by row chunks, each with the landmark columns it carries) and
  :mod:`.dense_cholesky` (one LAPACK Cholesky for small problems);
- :mod:`.selected_inversion` (the blocks of the inverse on the factor graph's sparsity),
  :mod:`.block_assembly` (the information matrix summed straight into the factor's storage),
  :mod:`.batched2x2` (stacks of 2x2 matrices, FastSLAM's per-landmark EKFs), :mod:`.cg` (conjugate
  gradients preconditioned with an earlier factorisation).
"""
from .dense_cholesky import DENSE_LIMIT, DenseCholesky
from .errors import NotPositiveDefinite
from .selected_inversion import MarginalBlocks
from .slam_cholesky import POSE_BANDWIDTH, SlamCholesky
from .structure import SlamStructure

__all__ = ["DENSE_LIMIT", "DenseCholesky", "MarginalBlocks", "NotPositiveDefinite", "POSE_BANDWIDTH", "SlamCholesky",
           "SlamStructure"]
