r""":math:`V = L^{-1} B` of :class:`~slamedu.linalg.slam_cholesky.SlamCholesky`, stored in row chunks, each with
only the landmark columns it carries, and :math:`W = A^{-1} B = L^{-\top} V` the same way for the marginals.

A column of :math:`V` (one landmark coordinate) is zero before the landmark's first sighting, and after a
sighting it decays along the pose chain: :math:`A^{-1}` is the covariance of the poses *given the map*, and
poses that see a few landmarks each are localised, so their correlation dies out within some tens of steps.
The forward sweep therefore runs over chunks of super-blocks (about ``CHUNK_ENTRIES`` entries of V each:
few blocks where many columns are carried, more where few are); a chunk holds the columns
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
from scipy.linalg import blas

#: Entries of V per chunk, about: the next chunk's super-blocks are this over its rows times the columns the
#: last chunk carried (at M = 1000, some 4 super-blocks of 8 poses: 2 to 8 measured alike, 1 and 16 slower;
#: where every column is carried, as at M = 100, longer chunks save numpy's per-call overhead).
CHUNK_ENTRIES = 4 * 24 * 350
#: The longest chunk, in super-blocks: taken where the last chunk carried this fraction of the columns or more
#: (at 5000 x 200 a lap is 80 steps and nine in ten columns are carried: there the per-chunk overhead is all
#: that short chunks add).
MAX_CHUNK_BLOCKS = 32
DENSE_FRACTION = 0.75
#: Gaps of at most this many columns between a chunk's columns are filled in (zero columns), to keep them in runs.
GAP = 16
#: A column is no longer carried once its carried rows are below this fraction of its largest entry.
DROP = 1e-17


def runs(index):
    """``(index, bounds)``: sorted ``index`` with every gap of at most ``GAP`` filled in, and the
    ``(lo, hi)`` of its contiguous runs. A filled-in column carries zeros (exact); slices over a few runs
    are much faster than gathering and scattering by index arrays."""
    if len(index) == 0:
        return index, []
    cut = np.flatnonzero(np.diff(index) > GAP)
    starts = np.concatenate([[index[0]], index[cut + 1]])
    stops = np.concatenate([index[cut] + 1, [index[-1] + 1]])
    bounds = list(zip(starts.tolist(), stops.tolist()))
    return np.concatenate([np.arange(lo, hi) for lo, hi in bounds]), bounds


def _blocks(bounds):
    """``(slice in the run-ordered columns, slice in the matrix)`` of each run."""
    out, at = [], 0
    for lo, hi in bounds:
        out.append((slice(at, at + hi - lo), slice(lo, hi)))
        at += hi - lo
    return out


def subtract_lower(matrix, bounds, block) -> None:
    """The lower triangle of ``matrix[index, index] -= block`` for the columns of :func:`runs`, run by run
    (slices), from ``block``'s lower triangle (its upper one is zero: BLAS ``syrk``)."""
    parts = _blocks(bounds)
    for i, (local_a, a) in enumerate(parts):
        for local_b, b in parts[: i + 1]:
            matrix[a, b] -= block[local_a, local_b]


def gather(matrix, rows, cols) -> np.ndarray:
    """``matrix[np.ix_(rows, cols)]`` for the bounds of :func:`runs`, run by run (slices)."""
    row_parts, col_parts = _blocks(rows), _blocks(cols)
    out = np.empty((row_parts[-1][0].stop, col_parts[-1][0].stop))
    for local_a, a in row_parts:
        for local_b, b in col_parts:
            out[local_a, local_b] = matrix[a, b]
    return out


class ChunkedCoupling:
    """V = L^{-1} B by row chunks: ``chunks[c] = (row_lo, row_hi, columns, values, runs)`` (values (rows,
    len(columns)); ``runs`` the ``(lo, hi)`` ranges the sorted ``columns`` fill, :func:`runs`)
    over the ``n_cols`` observed landmark coordinates, built by the forward sweep of ``factor`` (its super-block
    inverses ``_inv`` and corners ``_corner``) from the sparse B ``coupling`` (CSR, split x n_cols)."""

    def __init__(self, factor, coupling, n_cols: int, schur=None):
        s = factor.structure
        self.n_cols, self.n_padded, self.chunks = int(n_cols), s.n_padded, []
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
        k1, width = 0, 350
        while k1 < nb:
            k0 = k1
            dense = width >= DENSE_FRACTION * self.n_cols  # nearly every column carried: short chunks save nothing
            blocks = MAX_CHUNK_BLOCKS if dense else int(np.clip(CHUNK_ENTRIES // (rows * max(width, 1)), 1, MAX_CHUNK_BLOCKS))
            k1 = min(nb, k0 + blocks)
            r0, r1 = k0 * rows, k1 * rows
            lo, hi = indptr[min(r0, s.split)], indptr[min(r1, s.split)]
            active, bounds = runs(np.union1d(carry_cols, indices[lo:hi]))  # every chunk kept (W spreads back into empty ones)
            b = np.zeros((r1 - r0, len(active)))
            row_of = np.repeat(np.arange(min(r0, s.split), min(r1, s.split)), np.diff(indptr[min(r0, s.split):min(r1, s.split) + 1]))
            b[row_of - r0, np.searchsorted(active, indices[lo:hi])] = data[lo:hi]
            prev = None
            if len(carry_cols):
                prev = carried = np.zeros((bw, len(active)))
                carried[:, np.searchsorted(active, carry_cols)] = carry
            bb = b.reshape(k1 - k0, rows, -1)
            # the last bw rows of each block's V first (a recursion on bw rows), then fold them into b
            tails = inv[k0:k1, -bw:, :] @ bb
            for i, k in enumerate(range(k0, k1)):
                if k > 0 and prev is not None:
                    tails[i] -= lead[k - 1] @ prev
                prev = tails[i]
            if k0 > 0 and len(carry_cols):
                bb[0, :bw] -= corner[k0 - 1] @ carried
            bb[1:, :bw] -= corner[k0:k1 - 1] @ tails[:-1]
            values = (inv[k0:k1] @ bb).reshape(r1 - r0, -1)
            if not len(active):
                self.chunks.append((r0, r1, active, values, bounds))
                continue
            np.maximum.at(colmax, active, np.abs(values).max(axis=0))
            if schur is not None:  # S -= V_c^T V_c on the chunk's columns (the lower triangle of S only)
                subtract_lower(schur, bounds, blas.dsyrk(1.0, values.T, trans=0, lower=1))
            self.chunks.append((r0, r1, active, values, bounds))
            width = len(active)
            tail = values[-bw:]
            keep = np.abs(tail).max(axis=0) > DROP * colmax[active]
            carry_cols, carry = active[keep], tail[:, keep]

    def rmatvec(self, u) -> np.ndarray:
        """(n_cols, k) :math:`V^\\top u` for ``u`` (n_padded, k)."""
        out = np.zeros((self.n_cols, u.shape[1]))
        for r0, r1, cols, values, _ in self.chunks:
            out[cols] += values.T @ u[r0:r1]
        return out

    def matvec(self, x) -> np.ndarray:
        """(n_padded, k) :math:`V x` for ``x`` (n_cols, k)."""
        out = np.zeros((self.n_padded, x.shape[1]))
        for r0, r1, cols, values, _ in self.chunks:
            out[r0:r1] = values @ x[cols]
        return out

    @property
    def stored(self) -> int:
        """Entries stored (against ``n_padded * n_cols`` dense)."""
        return sum(chunk[3].size for chunk in self.chunks)

    def backward(self, factor):
        """:math:`W = L^{-\\top} V` by row chunks, last first, each ``(row_lo, row_hi, columns, values, runs)``
        (the same dropping rule, carried backward), yielded from the end of the run to its start."""
        s = factor.structure
        rows, bw = s.block_rows, factor._corner.shape[-1]
        inv_t = np.swapaxes(factor._inv, 1, 2)
        corner_t = np.swapaxes(factor._corner, 1, 2)
        trail = inv_t[:-1, :bw, -bw:] @ corner_t  # (nb-1, bw, bw)
        colmax = np.zeros(self.n_cols)
        carry_cols, carry = np.zeros(0, dtype=int), np.zeros((bw, 0))
        for r0, r1, cols, values, _ in reversed(self.chunks):
            k0, k1 = r0 // rows, r1 // rows
            active, bounds = runs(np.union1d(carry_cols, cols))
            y = np.zeros((r1 - r0, len(active)))
            y[:, np.searchsorted(active, cols)] = values
            nxt = None
            if len(carry_cols):
                nxt = carried = np.zeros((bw, len(active)))
                carried[:, np.searchsorted(active, carry_cols)] = carry
            yy = y.reshape(k1 - k0, rows, -1)
            # the first bw rows of each block's W first (a recursion backward), then fold them into y
            heads = inv_t[k0:k1, :bw, :] @ yy
            for i in range(k1 - k0 - 1, -1, -1):
                k = k0 + i
                if nxt is not None and k < s.n_blocks - 1:
                    heads[i] -= trail[k] @ nxt
                nxt = heads[i]
            if k1 < s.n_blocks and len(carry_cols):
                yy[-1, -bw:] -= corner_t[k1 - 1] @ carried
            yy[:-1, -bw:] -= corner_t[k0:k1 - 1] @ heads[1:]
            w = (inv_t[k0:k1] @ yy).reshape(r1 - r0, -1)
            if not len(active):
                yield r0, r1, active, w, bounds
                continue
            np.maximum.at(colmax, active, np.abs(w).max(axis=0))
            head = w[:bw]
            keep = np.abs(head).max(axis=0) > DROP * colmax[active]
            carry_cols, carry = active[keep], head[:, keep]
            yield r0, r1, active, w, bounds
