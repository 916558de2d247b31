r""":math:`V = L^{-1} B` of :class:`~slamedu.linalg.slam_cholesky.SlamCholesky`, stored in row chunks, each with
only the landmark columns it carries, and :math:`W = A^{-1} B = L^{-\top} V` the same way for the marginals.

A column of :math:`V` (one landmark coordinate) is zero before the landmark's first sighting, and after a
sighting it decays along the pose chain: :math:`A^{-1}` is the covariance of the poses *given the map*, and
poses that see a few landmarks each are localised, so their correlation dies out within some tens of steps.
The forward sweep therefore runs over chunks of ``CHUNK_BLOCKS`` super-blocks; a chunk holds the columns
of :math:`B` that its rows touch plus those still carried from the chunk before, and a column stops being
carried once its last rows fall below ``DROP`` times its largest entry so far (below rounding: the dense
product's own rounding error in :math:`S = C - V^\top V` is of the same size). On a circuit of M = 1000
landmarks about 140 of the 2,000 columns are carried per row, so :math:`V^\top V` costs some 200 times less
than the dense ``syrk`` and the memory is :math:`O(T)` times the carried width, not :math:`O(TM)` (4.8 GB at
T = 100,000 dense). Where nothing decays (long stretches with no observation) the chunks carry every column:
the dense algorithm's cost, with the same numbers.

:math:`W` runs backward with the same rule; the pose marginals' :math:`W_t S^{-1} W_t^\top` and the
pose-landmark blocks :math:`-(W S^{-1})_{t j}` then need :math:`S^{-1}` only on each chunk's columns.
"""
from __future__ import annotations

import numpy as np

#: Super-blocks of the pose chain per chunk (8 poses each): 4 is 32 poses, measured best at M = 1000.
CHUNK_BLOCKS = 4
#: A column is no longer carried once its carried rows are below this fraction of its largest entry.
DROP = 1e-17


def _subtract(matrix, index, block):
    """``matrix[index, index] -= block`` for sorted ``index``; by slices where it is a contiguous range (the
    usual case: the landmarks are ordered by first sighting)."""
    lo, hi = index[0], index[-1] + 1
    if hi - lo == len(index):
        matrix[lo:hi, lo:hi] -= block
    else:
        matrix[np.ix_(index, index)] -= block


class ChunkedCoupling:
    """V = L^{-1} B by row chunks: ``chunks[c] = (row_lo, row_hi, columns, values)`` (values (rows, len(columns)))
    over the ``n_cols`` observed landmark coordinates, built by the forward sweep of ``factor`` (its super-block
    inverses ``_inv`` and corners ``_corner``) from the sparse B ``coupling`` (CSR, split x n_cols)."""

    def __init__(self, factor, coupling, n_cols: int, schur=None, chunk_blocks: int = CHUNK_BLOCKS):
        s = factor.structure
        self.n_cols, self.n_padded, self.chunks = int(n_cols), s.n_padded, []
        self.chunk_blocks = max(1, int(chunk_blocks))
        if self.n_cols == 0:
            return
        rows, nb, bw = s.block_rows, s.n_blocks, factor._corner.shape[-1]
        inv, corner = factor._inv, factor._corner
        lead = inv[1:, -bw:, :bw] @ corner  # (nb-1, bw, bw): how block k's tail depends on block k-1's
        csr = coupling.tocsr()
        csr.sum_duplicates()  # a landmark measured twice from one pose: its entries summed once
        indptr, indices, data = csr.indptr, csr.indices, csr.data
        colmax = np.zeros(self.n_cols)
        carry_cols, carry = np.zeros(0, dtype=int), np.zeros((bw, 0))
        for k0 in range(0, nb, self.chunk_blocks):
            k1 = min(nb, k0 + self.chunk_blocks)
            r0, r1 = k0 * rows, k1 * rows
            lo, hi = indptr[min(r0, s.split)], indptr[min(r1, s.split)]
            active = np.union1d(carry_cols, indices[lo:hi])  # every chunk is kept (W spreads back into empty ones)
            b = np.zeros((r1 - r0, len(active)))
            row_of = np.repeat(np.arange(min(r0, s.split), min(r1, s.split)), np.diff(indptr[min(r0, s.split):min(r1, s.split) + 1]))
            b[row_of - r0, np.searchsorted(active, indices[lo:hi])] = data[lo:hi]
            prev = None
            if len(carry_cols):
                prev = np.zeros((bw, len(active)))
                prev[:, np.searchsorted(active, carry_cols)] = carry
            bb = b.reshape(k1 - k0, rows, -1)
            tails_own = inv[k0:k1, -bw:, :] @ bb
            for i, k in enumerate(range(k0, k1)):
                if k > 0 and prev is not None:
                    bb[i, :bw] -= corner[k - 1] @ prev
                    prev = tails_own[i] - lead[k - 1] @ prev
                else:
                    prev = tails_own[i]
            values = (inv[k0:k1] @ bb).reshape(r1 - r0, -1)
            if not len(active):
                self.chunks.append((r0, r1, active, values))
                continue
            np.maximum.at(colmax, active, np.abs(values).max(axis=0))
            if schur is not None:  # S -= V_c^T V_c on the chunk's columns
                _subtract(schur, active, values.T @ values)
            self.chunks.append((r0, r1, active, values))
            tail = values[-bw:]
            keep = np.abs(tail).max(axis=0) > DROP * colmax[active]
            carry_cols, carry = active[keep], tail[:, keep]

    def rmatvec(self, u) -> np.ndarray:
        """(n_cols, k) :math:`V^\\top u` for ``u`` (n_padded, k)."""
        out = np.zeros((self.n_cols, u.shape[1]))
        for r0, r1, cols, values in self.chunks:
            out[cols] += values.T @ u[r0:r1]
        return out

    def matvec(self, x) -> np.ndarray:
        """(n_padded, k) :math:`V x` for ``x`` (n_cols, k)."""
        out = np.zeros((self.n_padded, x.shape[1]))
        for r0, r1, cols, values in self.chunks:
            out[r0:r1] = values @ x[cols]
        return out

    @property
    def stored(self) -> int:
        """Entries stored (against ``n_padded * n_cols`` dense)."""
        return sum(v.size for *_, v in self.chunks)

    def backward(self, factor):
        """:math:`W = L^{-\\top} V` by row chunks, last first, each ``(row_lo, row_hi, columns, values)``
        (the same dropping rule, carried backward), yielded from the end of the run to its start."""
        s = factor.structure
        rows, bw = s.block_rows, factor._corner.shape[-1]
        inv_t = np.swapaxes(factor._inv, 1, 2)
        corner_t = np.swapaxes(factor._corner, 1, 2)
        trail = inv_t[:-1, :bw, -bw:] @ corner_t  # (nb-1, bw, bw)
        colmax = np.zeros(self.n_cols)
        carry_cols, carry = np.zeros(0, dtype=int), np.zeros((bw, 0))
        for r0, r1, cols, values in reversed(self.chunks):
            k0, k1 = r0 // rows, r1 // rows
            active = np.union1d(carry_cols, cols)
            y = np.zeros((r1 - r0, len(active)))
            y[:, np.searchsorted(active, cols)] = values
            nxt = None
            if len(carry_cols):
                nxt = np.zeros((bw, len(active)))
                nxt[:, np.searchsorted(active, carry_cols)] = carry
            yy = y.reshape(k1 - k0, rows, -1)
            heads_own = inv_t[k0:k1, :bw, :] @ yy
            for i in range(k1 - k0 - 1, -1, -1):
                k = k0 + i
                if nxt is not None and k < s.n_blocks - 1:
                    yy[i, -bw:] -= corner_t[k] @ nxt
                    nxt = heads_own[i] - trail[k] @ nxt
                else:
                    nxt = heads_own[i]
            w = (inv_t[k0:k1] @ yy).reshape(r1 - r0, -1)
            if not len(active):
                yield r0, r1, active, w
                continue
            np.maximum.at(colmax, active, np.abs(w).max(axis=0))
            head = w[:bw]
            keep = np.abs(head).max(axis=0) > DROP * colmax[active]
            carry_cols, carry = active[keep], head[:, keep]
            yield r0, r1, active, w
