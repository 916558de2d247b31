r"""One sparse solver core for the SLAM information matrix: factorise, solve, log-determinant,
sample and selected inversion. Gauss-Newton, the Laplace marginals and the structured variational
family all use it.

The information (precision) matrix of the SLAM posterior, ordered poses first,

.. math::

    \Lambda = \begin{pmatrix} A & B \\ B^\top & C \end{pmatrix},

has a block-tridiagonal pose block :math:`A` (3T x 3T: pose t shares a motion factor only with
t-1 and t+1), a pose-landmark block :math:`B` (one 3x2 block per observed pair) and a landmark
block :math:`C` (2M x 2M, block diagonal in a factor graph). Its Cholesky factor is

.. math::

    \Lambda = \begin{pmatrix} L & 0 \\ V^\top & L_S \end{pmatrix}
              \begin{pmatrix} L^\top & V \\ 0 & L_S^\top \end{pmatrix},\qquad
    A = L L^\top,\quad V = L^{-1} B,\quad S = C - V^\top V = L_S L_S^\top ,

with :math:`L` banded (half-bandwidth 5) and :math:`S`, the landmark Schur complement, dense. The
cost is :math:`O(T w^2 + M^3)` time and :math:`O(T w + M^2)` memory, linear in the length of the run,
where :math:`w` is the number of landmark columns a stretch of the run carries in :math:`V`
(:mod:`~slamedu.linalg.coupling`: a column of :math:`V` starts at the landmark's first sighting and decays
after each; about 140 of 2,000 on a circuit of M = 1000; at most 2M, the dense algorithm's cost).

How it is computed (chosen by measurement, ``benchmarks/bench_smoothers.py --solver``: SuperLU
with its ordering reused is about as fast for one factorisation but gives no marginals; cholespy,
which has no way to reuse its analysis, is about twice as slow at 5000 x 200):

* :math:`A = L L^\top` by LAPACK's banded Cholesky (``dpbtrf``);
* the sweeps with :math:`L` over the 2M right-hand sides of :math:`B` are done on *super-blocks*
  of ``block_poses`` poses: :math:`L` is block bidiagonal in them, the diagonal blocks are
  inverted once (batched) and only a 5x5 corner links neighbouring super-blocks, so a sweep is one
  batched matrix product plus a short recursion on 5 rows;
* :math:`V` is never formed whole: the forward sweep runs over chunks of a few super-blocks, each
  with only the columns it carries (:class:`~slamedu.linalg.coupling.ChunkedCoupling`), and
  :math:`S = C - V^\top V` is accumulated chunk by chunk; its Cholesky by LAPACK. Landmarks no pose
  is tied to (never observed) are ordered first, the others by first sighting (a chunk's columns are
  then a contiguous range).

The ordering itself is fixed by the problem (poses in time order, then landmarks): no
fill-reducing analysis is needed, and what *is* symbolic (where the band storage of
:math:`L` lands in the super-blocks) is computed once per :class:`SlamStructure`.

The API (``n = 3T + 2M``):

``structure = SlamStructure(T, M, obs_step, obs_landmark)``
    the symbolic part, computed once per dataset (super-block layout and scatter indices);
``factor = structure.factorize(H, shift=None, method="auto")``
    the numeric factorisation of ``H`` (scipy.sparse, n x n), with an optional vector added to the
    diagonal (Levenberg-Marquardt); ``"auto"`` uses a dense Cholesky up to ``DENSE_LIMIT``
    unknowns (:class:`~slamedu.linalg.dense_cholesky.DenseCholesky`, the same API) and this
    module's :class:`SlamCholesky` beyond. Never raises for a matrix that is merely
    ill-conditioned: it regularises and says so in ``factor.info``
    (``"regularised"``: bool, ``"pose_jitter"``: relative diagonal jitter added to A,
    ``"schur_clipped"``: eigenvalues of S raised to the floor, ``"message"``). A matrix that is
    not positive semi-definite to rounding raises :class:`NotPositiveDefinite`;
``factor = structure.factorize_blocks(motion, obs, prior)``
    the same for an information matrix given as its factors' blocks (Gauss-Newton's
    :math:`J^\top J`), summed straight into the factorisation's storage
    (:mod:`~slamedu.linalg.block_assembly`), with no ``scipy.sparse`` matrix formed;
``factor.solve(b)``, ``factor.logdet()``, ``factor.sample(eps)``
    :math:`\Lambda^{-1} b` for ``b`` (n,) or (n, k); :math:`\log\det\Lambda`; draws of
    :math:`N(0, \Lambda^{-1})` from standard normals ``eps`` (S, n);
``factor.marginal_blocks(pose_landmark=True)`` -> :class:`MarginalBlocks`
    the blocks of :math:`\Sigma = \Lambda^{-1}` on the factor graph's sparsity: ``pose`` (T,3,3)
    :math:`\Sigma_{tt}`, ``pose_pair`` (T-1,3,3) :math:`\Sigma_{t,t+1}`, ``landmark`` (M,2,2)
    :math:`\Sigma_{jj}`, ``pose_landmark`` (K,3,2) :math:`\Sigma_{t_k j_k}` for each observation
    ``k`` (in the structure's observation order); ``factor.marginals()`` gives ``(pose, landmark)``.

Selected inversion (Takahashi): with :math:`W = A^{-1} B = L^{-\top} V` and :math:`Y = W L_S^{-\top}`,

.. math::

    \Sigma_{mm} = S^{-1},\quad \Sigma_{sm} = -W S^{-1} = -Y L_S^{-1},\quad
    \Sigma_{ss} = A^{-1} + Y Y^\top ,

and the band of :math:`Z = A^{-1}` comes from the backward recursion
:math:`Z_{kk} = L_{kk}^{-\top} L_{kk}^{-1} + L_{kk}^{-\top} L_{k+1,k}^\top Z_{k+1,k+1} L_{k+1,k} L_{kk}^{-1}`,
:math:`Z_{k,k+1} = -L_{kk}^{-\top} L_{k+1,k}^\top Z_{k+1,k+1}` over the super-blocks (the
information form of the Rauch-Tung-Striebel smoother), never forming :math:`\Lambda^{-1}`.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from scipy import sparse

from ..validation import all_finite
from .block_assembly import BlockAssembly, sighting_order
from .dense_cholesky import DENSE_LIMIT, DenseCholesky
from .errors import NotPositiveDefinite
from .slam_cholesky import POSE_BANDWIDTH, SlamCholesky

#: Poses per super-block in the sweeps (measured best at 5000 x 200 among 8, 16, 32).
BLOCK_POSES = 8


class SlamStructure:
    """The symbolic part of the factorisation of a SLAM information matrix, computed once per dataset.

    ``obs_step`` and ``obs_landmark`` (K,) name the pose and landmark of every observation; they
    fix where the pose-landmark blocks go. ``block_poses`` is the super-block size of the sweeps.
    """

    def __init__(self, n_steps: int, n_landmarks: int, obs_step=(), obs_landmark=(),
                 block_poses: int = BLOCK_POSES):
        self.n_steps, self.n_landmarks = int(n_steps), int(n_landmarks)
        if self.n_steps < 1 or self.n_landmarks < 0:
            raise ValueError(f"n_steps, n_landmarks: need T >= 1 and M >= 0, got {n_steps}, {n_landmarks}")
        self.obs_step = np.asarray(obs_step, dtype=int).reshape(-1)
        self.obs_landmark = np.asarray(obs_landmark, dtype=int).reshape(-1)
        if self.obs_step.shape != self.obs_landmark.shape:
            raise ValueError("obs_step, obs_landmark: must have the same length")
        self.split = 3 * self.n_steps
        self.n_vars = self.split + 2 * self.n_landmarks
        rows = 3 * max(1, min(int(block_poses), self.n_steps))
        if rows <= POSE_BANDWIDTH:
            rows = 3 * 2
        self.block_rows = rows
        self.n_blocks = -(-self.split // rows)
        self.n_padded = self.n_blocks * rows
        #: numeric factorisations made from this structure (a statistic the solvers report)
        self.n_factorisations = 0
        self._assembly = None  # where each factor's block goes (factorize_blocks), made when first needed
        self._csr_plan = None  # where a CSR matrix's entries go (factorize), for the last pattern seen
        self._band_layout = None  # where the band storage's entries go in the super-blocks (band_layout)

    def band_layout(self):
        """``(diag_src, diag_dst, corner_src, corner_dst)``: where each entry of the band storage of L goes
        in the super-block view (diagonal blocks, corners linking neighbours). Fixed by the layout, so
        computed once, when the banded path first needs it."""
        if self._band_layout is None:
            rows = self.block_rows
            d, col = np.meshgrid(np.arange(POSE_BANDWIDTH + 1), np.arange(self.n_padded), indexing="ij")
            row = col + d
            valid = row < self.n_padded
            same = valid & (row // rows == col // rows)
            cross = valid & ~same
            self._band_layout = ((d[same], col[same]), (col[same] // rows, row[same] % rows, col[same] % rows),
                                 (d[cross], col[cross]),
                                 (col[cross] // rows, row[cross] % rows, col[cross] % rows - (rows - POSE_BANDWIDTH)))
        return self._band_layout

    def uses_dense(self) -> bool:
        """Whether ``factorize(method="auto")`` (and Gauss-Newton) take the dense path: at most ``DENSE_LIMIT`` unknowns."""
        return self.n_vars <= DENSE_LIMIT

    def _plan(self, csr, name):
        """Where each stored entry of a canonical CSR matrix goes in the factorisation's arrays, computed once
        per sparsity pattern (a solver that refactorises the same pattern, e.g. the structured VI, reuses it);
        a new pattern is checked first (:meth:`_pattern_rows`)."""
        cached = self._csr_plan
        if cached is not None and np.array_equal(cached.indptr, csr.indptr) and np.array_equal(cached.indices, csr.indices):
            return cached
        row = self._pattern_rows(csr, name)
        col, split = csr.indices, self.split
        lower = (row < split) & (col < split) & (row >= col)
        # Landmarks no pose is tied to (never observed) go first: their columns of V = L^{-1} B are
        # zero, so the O(T M^2) products run over the observed landmarks only.
        cross = (row < split) & (col >= split)
        coupled = np.zeros(self.n_landmarks, dtype=bool)
        coupled[(col[cross] - split) // 2] = True
        first = np.full(self.n_landmarks, self.n_steps)  # the step of each landmark's first sighting
        np.minimum.at(first, (col[cross] - split) // 2, row[cross] // 3)
        order = np.concatenate([np.flatnonzero(~coupled), sighting_order(first, coupled)])
        coords = (2 * order[:, None] + np.arange(2)).ravel()
        free = 2 * int(np.sum(~coupled))
        place = np.empty(len(coords), dtype=int)
        place[coords] = np.arange(len(coords))  # coordinate -> position in the new order
        cross_cols = place[col[cross] - split] - free
        lms = (row >= split) & (col >= split)
        width = 2 * self.n_landmarks
        self._csr_plan = SimpleNamespace(
            indptr=csr.indptr.copy(), indices=csr.indices.copy(), order=order, coords=coords, free=free,
            band_src=np.flatnonzero(lower), band_flat=(row[lower] - col[lower]) * self.n_padded + col[lower],
            cross_src=np.flatnonzero(cross), cross_cols=cross_cols,
            cross_indptr=np.concatenate([[0], np.cumsum(np.bincount(row[cross], minlength=split))]),
            lm_src=np.flatnonzero(lms), lm_flat=place[row[lms] - split] * width + place[col[lms] - split])
        return self._csr_plan

    # --- numeric -------------------------------------------------------------------------
    def _checked(self, matrix, name):
        """``matrix`` as canonical CSR, after checking its shape, values and the pose chain's sparsity."""
        if not (sparse.issparse(matrix) or isinstance(matrix, np.ndarray)):
            raise TypeError(f"{name}: expected a scipy.sparse matrix or an array, got {type(matrix).__name__}")
        if matrix.shape != (self.n_vars, self.n_vars):
            raise ValueError(f"{name}: expected shape {(self.n_vars, self.n_vars)} "
                             f"(T={self.n_steps}, M={self.n_landmarks}), got {matrix.shape}")
        csr = sparse.csr_matrix(matrix)
        csr.sum_duplicates()  # free when already canonical (e.g. J^T J)
        if not all_finite(csr.data):
            raise ValueError(f"{name}: has non-finite entries")
        return csr

    def _pattern_rows(self, csr, name):
        """The row of each stored entry of ``csr``, after checking that its pose block is block-tridiagonal."""
        pose_rows = np.repeat(np.arange(self.n_vars), np.diff(csr.indptr))
        pose = (pose_rows < self.split) & (csr.indices < self.split)
        if np.any(pose) and np.abs(pose_rows[pose] // 3 - csr.indices[pose] // 3).max() > 1:
            raise ValueError(f"{name}: the pose block is not block-tridiagonal (a pose is tied to a pose "
                             "other than its neighbours in time)")
        return pose_rows

    def factorize_dense(self, matrix, name: str = "information", regularise: bool = True, finite: bool = False,
                        lower=None):
        """The dense Cholesky of a dense, exactly symmetric ``matrix`` the caller built (no checks of
        its shape, symmetry or sparsity: for the solvers' own small matrices, e.g. Gauss-Newton's
        J^T J summed factor by factor); ``finite``: the caller has checked its entries are finite;
        ``lower``: its factor L if the caller has computed it (Fortran order)."""
        self.n_factorisations += 1
        return DenseCholesky(self, np.asarray(matrix, dtype=float), name, regularise,
                           symmetric=True, finite=finite, lower=lower)

    def factorize_blocks(self, motion, obs, prior, name: str = "information", regularise: bool = True):
        """The factorisation of the information matrix summed from its factors' blocks (Gauss-Newton's
        J^T J: ``motion`` (T, 6, 6), ``obs`` (K, 5, 5), the prior's diagonal ``prior``), assembled
        straight into the factorisation's storage (:mod:`~slamedu.linalg.block_assembly`)."""
        if self._assembly is None:
            self._assembly = BlockAssembly(self, POSE_BANDWIDTH)
        a = self._assembly
        band, sparse_coupling, landmark = a.arrays(motion, obs, prior)
        self.n_factorisations += 1
        return SlamCholesky(self, band, sparse_coupling, landmark, name, a.order, a.free, regularise)

    def factorize(self, information, shift=None, name: str = "information", method: str = "auto",
                  regularise: bool = True):
        """The numeric factorisation of ``information`` (+ ``diag(shift)``).

        ``regularise=False`` raises :class:`NotPositiveDefinite` as soon as a Cholesky fails
        (for a matrix that is only an estimate, whose caller has a fallback).

        ``method``: ``"schur"`` (:class:`SlamCholesky`), ``"dense"``
        (:class:`~slamedu.linalg.dense_cholesky.DenseCholesky`) or ``"auto"`` (dense up to
        ``DENSE_LIMIT`` unknowns). Both have the same API.
        """
        if method not in ("auto", "schur", "dense"):
            raise ValueError(f"method: expected 'auto', 'schur' or 'dense', got {method!r}")
        csr = self._checked(information, name)
        self.n_factorisations += 1
        if method == "dense" or (method == "auto" and self.uses_dense()):
            self._pattern_rows(csr, name)
            matrix = csr.toarray()
            if shift is not None:
                matrix[np.diag_indices_from(matrix)] += np.asarray(shift, dtype=float)
            return DenseCholesky(self, matrix, name, regularise)
        plan = self._plan(csr, name)
        val, split = csr.data, self.split
        band = np.zeros((POSE_BANDWIDTH + 1) * self.n_padded)
        band[plan.band_flat] = val[plan.band_src]
        band = band.reshape(POSE_BANDWIDTH + 1, self.n_padded)
        order, free, coords = plan.order, plan.free, plan.coords
        cross = val[plan.cross_src]
        # B, sparse (CSR: the rows stay in order)
        sparse_coupling = sparse.csr_matrix((cross, plan.cross_cols, plan.cross_indptr), shape=(split, len(coords) - free))
        width = 2 * self.n_landmarks
        landmark = np.zeros(width * width)
        landmark[plan.lm_flat] = val[plan.lm_src]
        landmark = landmark.reshape(width, width)
        if shift is not None:
            shift = np.asarray(shift, dtype=float)
            band[0, :split] += shift[:split]
            landmark[np.diag_indices_from(landmark)] += shift[split:][coords]
        band[0, split:] = 1.0  # padding poses: identity, decoupled
        return SlamCholesky(self, band, sparse_coupling, landmark, name, order, free, regularise)
