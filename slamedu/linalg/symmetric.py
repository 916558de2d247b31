r"""Rank-k updates of a symmetric matrix that are symmetric by construction.

``dgemm`` computes entries (i, j) and (j, i) of :math:`P + X D X^\top` from the same products, but a
BLAS kernel is free to sum them in a different order (AVX-512 kernels do), so its result can differ
from its transpose in the last bit. These updates let BLAS write one triangle (``dsyrk``, ``dsyr2k``:
half the flops of ``dgemm``) and copy it onto the other, so :math:`P = P^\top` holds exactly on
every machine and for every thread count.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import blas

#: Rows mirrored per block: each block's diagonal square is symmetrised from its lower triangle, the
#: rest of its rows copied from the columns below it (a cache-friendly block transpose); 64 was the
#: fastest of 32, 64 and 128 at n = 203, 803 and 1603, one BLAS thread.
MIRROR_BLOCK = 64


def mirror_lower(matrix: np.ndarray) -> np.ndarray:
    """Copy the strict lower triangle of a square ``matrix`` onto its upper one, in place; returns it."""
    n = matrix.shape[0]
    for start in range(0, n, MIRROR_BLOCK):
        stop = min(start + MIRROR_BLOCK, n)
        square = matrix[start:stop, start:stop]
        square[...] = np.tril(square) + np.tril(square, -1).T
        if stop < n:
            matrix[start:stop, stop:] = matrix[stop:, start:stop].T
    return matrix


def subtract_gram(cov: np.ndarray, w: np.ndarray) -> None:
    r""":math:`P \leftarrow P - W W^\top` in place (``cov`` Fortran-ordered float64, ``w`` (n, k))."""
    blas.dsyrk(-1.0, w, beta=1.0, c=cov, lower=1, overwrite_c=True)
    mirror_lower(cov)


def add_signed_gram(cov: np.ndarray, x: np.ndarray, signs: np.ndarray) -> None:
    r""":math:`P \leftarrow P + X \operatorname{diag}(d) X^\top` in place, as ``dsyr2k`` of
    :math:`\tfrac12 X \operatorname{diag}(d)` and :math:`X` (which sums both orders)."""
    blas.dsyr2k(1.0, x * (0.5 * signs), x, beta=1.0, c=cov, lower=1, overwrite_c=True)
    mirror_lower(cov)
