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
cost is :math:`O(T M^2 + M^3)` time and :math:`O(T M)` memory, linear in the length of the run.

How it is computed (chosen by measurement, ``benchmarks/bench_smoothers.py --solver``: SuperLU
with its ordering reused is about as fast for one factorisation but gives no marginals; cholespy,
which has no way to reuse its analysis, is about twice as slow at 5000 x 200):

* :math:`A = L L^\top` by LAPACK's banded Cholesky (``dpbtrf``);
* the sweeps with :math:`L` over the 2M right-hand sides of :math:`B` are done on *super-blocks*
  of ``block_poses`` poses: :math:`L` is block bidiagonal in them, the diagonal blocks are
  inverted once (batched) and only a 5x5 corner links neighbouring super-blocks, so a sweep is one
  batched matrix product plus a short recursion on 5 rows;
* :math:`S = C - V^\top V` by one BLAS ``syrk`` and its Cholesky by LAPACK; landmarks no pose is
  tied to (never observed) are ordered first, so these products run over the observed ones only.

The ordering itself is fixed by the problem (poses in time order, then landmarks): no
fill-reducing analysis is needed, and what *is* symbolic (where the band storage of
:math:`L` lands in the super-blocks) is computed once per :class:`SlamStructure`.

The API (``n = 3T + 2M``):

``structure = SlamStructure(T, M, obs_step, obs_landmark)``
    the symbolic part, computed once per dataset (super-block layout and scatter indices);
``factor = structure.factorize(H, shift=None, method="auto")``
    the numeric factorisation of ``H`` (scipy.sparse, n x n), with an optional vector added to the
    diagonal (Levenberg-Marquardt); ``"auto"`` uses a dense Cholesky up to ``DENSE_LIMIT``
    unknowns (:class:`~slamedu.estimators.dense_factor.DenseFactor`, the same API) and this
    module's :class:`SlamFactor` beyond. Never raises for a matrix that is merely
    ill-conditioned: it regularises and says so in ``factor.info``
    (``"regularised"``: bool, ``"pose_jitter"``: relative diagonal jitter added to A,
    ``"schur_clipped"``: eigenvalues of S raised to the floor, ``"message"``). A matrix that is
    not positive semi-definite to rounding raises :class:`NotPositiveDefinite`;
``factor = structure.factorize_blocks(motion, obs, prior)``
    the same for an information matrix given as its factors' blocks (Gauss-Newton's
    :math:`J^\top J`), summed straight into the factorisation's storage
    (:mod:`~slamedu.estimators.block_assembly`), with no ``scipy.sparse`` matrix formed;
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

import weakref

import numpy as np
from scipy import linalg, sparse
from scipy.linalg import blas, lapack

from .block_assembly import BlockAssembly
from .dense_factor import DENSE_LIMIT, DenseFactor
from .selected_inversion import MarginalBlocks, marginal_blocks

#: Half-bandwidth of the pose block: the last row of pose t+1 reaches the first column of pose t.
POSE_BANDWIDTH = 5
#: Poses per super-block in the sweeps (measured best at 5000 x 200 among 8, 16, 32).
BLOCK_POSES = 8
#: Up to this many right-hand sides a solve uses the sparse B and banded LAPACK solves (memory-bound
#: passes over the dense V = L^{-1} B cost more); beyond, the batched sweeps with V.
FEW_RHS = 4
#: V = L^{-1} B is computed in place, this many bytes of its rows at a time.
CHUNK_BYTES = 4 << 20
#: Buffers for V kept by a structure for its next factorisations.
SPARE_BUFFERS = 2
#: Relative diagonal jitters tried, in turn, when the pose block's Cholesky fails.
POSE_JITTERS = (1e-12, 1e-10, 1e-8, 1e-6, 1e-4)
#: Eigenvalues of the landmark Schur complement are kept at least this fraction of the largest.
SCHUR_FLOOR = 1e-12
#: A negative eigenvalue of S beyond this fraction of the landmark block's largest diagonal entry is
#: not rounding: the matrix is refused (a Gauss-Newton J^T J is positive semi-definite).
NEGATIVE_TOLERANCE = 1e-6


class NotPositiveDefinite(np.linalg.LinAlgError):
    """The matrix given as an information (precision) matrix is not positive definite."""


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
        self._spare = []  # V buffers of factorisations no longer referenced, for the next ones

        # Where each entry of the band storage of L goes in the super-block view (diagonal blocks,
        # corners linking neighbours): fixed by the layout, so computed once.
        d, col = np.meshgrid(np.arange(POSE_BANDWIDTH + 1), np.arange(self.n_padded), indexing="ij")
        row = col + d
        valid = row < self.n_padded
        same = valid & (row // rows == col // rows)
        cross = valid & ~same
        self._diag_src = (d[same], col[same])
        self._diag_dst = (col[same] // rows, row[same] % rows, col[same] % rows)
        self._corner_src = (d[cross], col[cross])
        self._corner_dst = (col[cross] // rows, row[cross] % rows, col[cross] % rows - (rows - POSE_BANDWIDTH))

    def coupling_buffer(self, columns: int, zero: bool = True) -> np.ndarray:
        """A zeroed (n_padded, columns) array for B, which the factorisation turns into V = L^{-1} B in
        place. It reuses the V of a factorisation nobody holds any more: on a long run this is tens of
        MB, and fresh memory costs a page fault per page (on some virtual machines more than the
        arithmetic that fills it)."""
        for i, spare in enumerate(self._spare):
            if spare.shape == (self.n_padded, columns):
                del self._spare[i]
                if zero:
                    spare.fill(0.0)
                return spare
        return np.zeros((self.n_padded, columns))

    def release(self, buffer) -> None:
        """Hand back a :meth:`coupling_buffer` array no result refers to."""
        if len(self._spare) < SPARE_BUFFERS:
            self._spare.append(buffer)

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
        if not np.all(np.isfinite(csr.data)):
            raise ValueError(f"{name}: has non-finite entries")
        pose_rows = np.repeat(np.arange(self.n_vars), np.diff(csr.indptr))
        pose = (pose_rows < self.split) & (csr.indices < self.split)
        if np.any(pose) and np.abs(pose_rows[pose] // 3 - csr.indices[pose] // 3).max() > 1:
            raise ValueError(f"{name}: the pose block is not block-tridiagonal (a pose is tied to a pose "
                             "other than its neighbours in time)")
        return csr, pose_rows

    def factorize_dense(self, matrix, name: str = "information", regularise: bool = True):
        """The dense Cholesky of a dense, symmetric ``matrix`` the caller built (no checks of its
        shape or sparsity: for the solvers' own small matrices, e.g. Gauss-Newton's J^T J)."""
        self.n_factorisations += 1
        return DenseFactor(self, np.asarray(matrix, dtype=float), name, NotPositiveDefinite, regularise)

    def factorize_blocks(self, motion, obs, prior, name: str = "information", regularise: bool = True):
        """The factorisation of the information matrix summed from its factors' blocks (Gauss-Newton's
        J^T J: ``motion`` (T, 6, 6), ``obs`` (K, 5, 5), the prior's diagonal ``prior``), assembled
        straight into the factorisation's storage (:mod:`~slamedu.estimators.block_assembly`)."""
        if self._assembly is None:
            self._assembly = BlockAssembly(self, POSE_BANDWIDTH)
        a = self._assembly
        band, coupling, sparse_coupling, landmark = a.arrays(motion, obs, prior, self.coupling_buffer(a.n_coupled))
        self.n_factorisations += 1
        return SlamFactor(self, band, coupling, landmark, name, a.order, a.free, regularise, sparse_coupling)

    def factorize(self, information, shift=None, name: str = "information", method: str = "auto",
                  regularise: bool = True):
        """The numeric factorisation of ``information`` (+ ``diag(shift)``).

        ``regularise=False`` raises :class:`NotPositiveDefinite` as soon as a Cholesky fails
        (for a matrix that is only an estimate, whose caller has a fallback).

        ``method``: ``"schur"`` (:class:`SlamFactor`), ``"dense"``
        (:class:`~slamedu.estimators.dense_factor.DenseFactor`) or ``"auto"`` (dense up to
        ``DENSE_LIMIT`` unknowns). Both have the same API.
        """
        if method not in ("auto", "schur", "dense"):
            raise ValueError(f"method: expected 'auto', 'schur' or 'dense', got {method!r}")
        csr, row = self._checked(information, name)
        self.n_factorisations += 1
        if method == "dense" or (method == "auto" and self.n_vars <= DENSE_LIMIT):
            matrix = csr.toarray()
            if shift is not None:
                matrix[np.diag_indices_from(matrix)] += np.asarray(shift, dtype=float)
            return DenseFactor(self, matrix, name, NotPositiveDefinite, regularise)
        col, val, split = csr.indices, csr.data, self.split
        band = np.zeros((POSE_BANDWIDTH + 1, self.n_padded))
        lower = (row < split) & (col < split) & (row >= col)
        band[row[lower] - col[lower], col[lower]] = val[lower]
        # Landmarks no pose is tied to (never observed) go first: their columns of V = L^{-1} B are
        # zero, so the O(T M^2) products run over the observed landmarks only.
        cross = (row < split) & (col >= split)
        coupled = np.zeros(self.n_landmarks, dtype=bool)
        coupled[(col[cross] - split) // 2] = True
        order = np.concatenate([np.flatnonzero(~coupled), np.flatnonzero(coupled)])
        coords = (2 * order[:, None] + np.arange(2)).ravel()
        free = 2 * int(np.sum(~coupled))
        place = np.empty(len(coords), dtype=int)
        place[coords] = np.arange(len(coords))  # coordinate -> position in the new order
        coupling = self.coupling_buffer(len(coords) - free)
        coupling_cols = place[col[cross] - split] - free
        coupling[row[cross], coupling_cols] = val[cross]
        # B again, sparse (CSR: the rows stay in order), for the solves with few right-hand sides.
        coupling_indptr = np.concatenate([[0], np.cumsum(np.bincount(row[cross], minlength=split))])
        sparse_coupling = sparse.csr_matrix((val[cross], coupling_cols, coupling_indptr),
                                            shape=(split, len(coords) - free))
        width = 2 * self.n_landmarks
        landmark = np.zeros((width, width))
        lms = (row >= split) & (col >= split)
        landmark[place[row[lms] - split], place[col[lms] - split]] = val[lms]
        if shift is not None:
            shift = np.asarray(shift, dtype=float)
            band[0, :split] += shift[:split]
            landmark[np.diag_indices_from(landmark)] += shift[split:][coords]
        band[0, split:] = 1.0  # padding poses: identity, decoupled
        return SlamFactor(self, band, coupling, landmark, name, order, free, regularise, sparse_coupling)


class SlamFactor:
    """The Cholesky factor of one SLAM information matrix (made by :meth:`SlamStructure.factorize`).

    Internally the landmarks are in the order ``landmark_order`` (the ``free`` coordinates of the
    landmarks no pose is tied to first); ``coupling`` holds B's columns of the others only.
    """

    def __init__(self, structure: SlamStructure, band, coupling, landmark, name, landmark_order, free,
                 regularise=True, sparse_coupling=None):
        self.structure = s = structure
        self._regularise = regularise
        self.info = {"regularised": False, "pose_jitter": 0.0, "schur_clipped": 0, "message": ""}
        self._order = landmark_order
        self._coords = (2 * landmark_order[:, None] + np.arange(2)).ravel()
        self._free = free
        self._band_chol = self._pose_cholesky(band, name)
        self._pose_band = np.asfortranarray(self._band_chol[:, : s.split])  # L without the padding
        self._coupling = sparse.csr_matrix(coupling[: s.split]) if sparse_coupling is None else sparse_coupling
        self._blocks()
        self._v = self.forward(coupling, overwrite=True)  # V = L^{-1} B (observed landmarks' columns), in place
        weakref.finalize(self, s.release, self._v)  # back to the structure when this factor is dropped
        if s.n_landmarks:
            schur = landmark.copy()
            if self._v.shape[1]:
                schur[free:, free:] = blas.dsyrk(-1.0, self._v.T, beta=1.0, c=np.asfortranarray(landmark[free:, free:]),
                                                 trans=0, lower=1)
            schur = np.tril(schur) + np.tril(schur, -1).T
            self._schur_chol = self._schur_cholesky(schur, landmark, name)
        else:
            self._schur_chol = np.zeros((0, 0))

    # --- factorisation ----------------------------------------------------------------
    def _pose_cholesky(self, band, name):
        chol, info = lapack.dpbtrf(band, lower=1)
        if info == 0:
            return chol
        first = (info - 1) // 3
        if not self._regularise:
            raise NotPositiveDefinite(f"{name}: the pose block is not positive definite at pose {first}")
        scale = np.abs(band[0, : self.structure.split]).max()
        for jitter in POSE_JITTERS:
            shifted = band.copy()
            shifted[0, : self.structure.split] += jitter * scale
            chol, retry = lapack.dpbtrf(shifted, lower=1)
            if retry == 0:
                self.info.update(regularised=True, pose_jitter=jitter)
                self.info["message"] += (f"the pose block was not numerically positive definite at pose {first}; "
                                         f"added {jitter:g} x its largest diagonal entry to its diagonal. ")
                return chol
        raise NotPositiveDefinite(f"{name}: not positive definite at pose {first} even with a relative diagonal "
                                  f"jitter of {POSE_JITTERS[-1]:g}; every pose needs a motion factor")

    def _schur_cholesky(self, schur, landmark, name):
        try:
            return linalg.cholesky(schur, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            if not self._regularise:
                raise NotPositiveDefinite(f"{name}: the landmark Schur complement is not positive definite") from None
        values, vectors = np.linalg.eigh(schur)
        # S = C - V^T V is a difference: its rounding error scales with C's diagonal, not with S.
        scale = max(np.abs(np.diag(landmark)).max(), 1e-300)
        if values.max() <= 0 or values.min() < -NEGATIVE_TOLERANCE * scale:
            raise NotPositiveDefinite(f"{name}: the landmark Schur complement is not positive definite "
                                      f"(eigenvalue {values.min():.3g}, largest diagonal entry of the landmark "
                                      f"block {scale:.3g})")
        floor = SCHUR_FLOOR * values.max()
        clipped = int(np.sum(values < floor))
        self.info.update(regularised=True, schur_clipped=clipped)
        self.info["message"] += (f"the landmark Schur complement was not numerically positive definite "
                                 f"(smallest eigenvalue {values.min():.3g}); raised {clipped} eigenvalue(s) "
                                 f"to {floor:.3g} (a landmark the data barely constrains). ")
        fixed = (vectors * np.maximum(values, floor)) @ vectors.T
        return linalg.cholesky(0.5 * (fixed + fixed.T), lower=True, check_finite=False)

    def _blocks(self):
        """Super-block view of L: inverted diagonal blocks and the 5x5 corners linking neighbours."""
        s, bw = self.structure, POSE_BANDWIDTH
        diag = np.zeros((s.n_blocks, s.block_rows, s.block_rows))
        diag[s._diag_dst] = self._band_chol[s._diag_src]
        corner = np.zeros((max(s.n_blocks - 1, 0), bw, bw))
        corner[s._corner_dst] = self._band_chol[s._corner_src]
        self._inv = np.linalg.inv(diag)  # L_kk^{-1}, (nb, rows, rows)
        self._corner = corner  # L_{k+1,k}[:bw, -bw:]

    # --- sweeps with L ------------------------------------------------------------------
    def forward(self, rhs, overwrite=False):
        r"""(n_padded, k) :math:`L^{-1} b` for ``b`` (n_padded, k) (pose rows only)."""
        s, bw = self.structure, POSE_BANDWIDTH
        rows, nb = s.block_rows, s.n_blocks
        b = (np.asarray(rhs, dtype=float) if overwrite else np.array(rhs, dtype=float)).reshape(nb, rows, -1)
        if nb > 1:
            # L_kk V_k = b_k - C_k V_{k-1}[-bw:]: only the last bw rows of each V_k carry on, so
            # find them first (a recursion on bw rows), fold them into b, then one batched product.
            tails_own = self._inv[:, -bw:, :] @ b  # (nb, bw, k)
            lead = self._inv[1:, -bw:, :bw] @ self._corner  # (nb-1, bw, bw)
            tails = np.empty_like(tails_own)
            tails[0] = tails_own[0]
            for k in range(1, nb):
                tails[k] = tails_own[k] - lead[k - 1] @ tails[k - 1]
            b[1:, :bw] -= self._corner @ tails[:-1]
        if not overwrite:
            return (self._inv @ b).reshape(s.n_padded, -1)
        chunk = max(1, CHUNK_BYTES // max(b[0].nbytes, 1))  # in place, a few blocks at a time
        for lo in range(0, nb, chunk):
            b[lo:lo + chunk] = self._inv[lo:lo + chunk] @ b[lo:lo + chunk]
        return b.reshape(s.n_padded, -1)

    def backward(self, rhs, overwrite=False):
        r"""(n_padded, k) :math:`L^{-\top} y` for ``y`` (n_padded, k) (in place in ``rhs``, a C-ordered
        float array, with ``overwrite``)."""
        s, bw = self.structure, POSE_BANDWIDTH
        rows, nb = s.block_rows, s.n_blocks
        y = (np.asarray(rhs, dtype=float) if overwrite else np.array(rhs, dtype=float)).reshape(nb, rows, -1)
        inv_t = np.swapaxes(self._inv, 1, 2)
        if nb > 1:
            # L_kk^T X_k = y_k - C_{k+1}^T X_{k+1}[:bw]: only the first bw rows carry back.
            corner_t = np.swapaxes(self._corner, 1, 2)
            heads_own = inv_t[:, :bw, :] @ y
            trail = inv_t[:-1, :bw, -bw:] @ corner_t  # (nb-1, bw, bw)
            heads = np.empty_like(heads_own)
            heads[-1] = heads_own[-1]
            for k in range(nb - 2, -1, -1):
                heads[k] = heads_own[k] - trail[k] @ heads[k + 1]
            y[:-1, -bw:] -= corner_t @ heads[1:]
        if not overwrite:
            return (inv_t @ y).reshape(s.n_padded, -1)
        chunk = max(1, CHUNK_BYTES // max(y[0].nbytes, 1))
        for lo in range(0, nb, chunk):
            y[lo:lo + chunk] = inv_t[lo:lo + chunk] @ y[lo:lo + chunk]
        return y.reshape(s.n_padded, -1)

    def _pad(self, pose_part):
        s = self.structure
        out = np.zeros((s.n_padded,) + pose_part.shape[1:])
        out[: s.split] = pose_part
        return out

    # --- public ------------------------------------------------------------------------
    @property
    def n_vars(self) -> int:
        return self.structure.n_vars

    def logdet(self) -> float:
        r""":math:`\log\det\Lambda` (of the regularised matrix when ``info["regularised"]``)."""
        s = self.structure
        return float(2 * np.log(self._band_chol[0, : s.split]).sum() + 2 * np.log(np.diag(self._schur_chol)).sum())

    def solve(self, rhs) -> np.ndarray:
        r""":math:`\Lambda^{-1} b` for ``b`` of shape (n,) or (n, k)."""
        s = self.structure
        b = np.asarray(rhs, dtype=float)
        vector = b.ndim == 1
        b = b.reshape(s.n_vars, -1)
        if b.shape[1] <= FEW_RHS:
            out = self._solve_few(b)
            return out[:, 0] if vector else out
        u_s = self.forward(self._pad(b[: s.split]))
        x_m = b[s.split:][self._coords]
        x_m[self._free:] -= self._v.T @ u_s
        if s.n_landmarks:
            x_m = linalg.cho_solve((self._schur_chol, True), x_m, check_finite=False)
        x_s = self.backward(u_s - self._v @ x_m[self._free:])[: s.split]
        out = np.empty_like(b)
        out[: s.split], out[s.split:][self._coords] = x_s, x_m
        return out[:, 0] if vector else out

    def _solve_few(self, b):
        r"""The solve for a few right-hand sides, by block elimination with the sparse B (no pass over V):
        :math:`x_m = S^{-1}(b_m - B^\top A^{-1} b_s)`, :math:`x_s = A^{-1}(b_s - B x_m)`, each
        :math:`A^{-1}` two banded triangular solves (LAPACK ``dpbtrs``)."""
        s, free = self.structure, self._free
        x_m = b[s.split:][self._coords]
        if x_m.shape[0] > free:
            w, _ = lapack.dpbtrs(self._pose_band, b[: s.split], lower=1)
            x_m[free:] -= self._coupling.T @ w
        if s.n_landmarks:
            x_m = linalg.cho_solve((self._schur_chol, True), x_m, check_finite=False)
        rhs = b[: s.split] - self._coupling @ x_m[free:] if x_m.shape[0] > free else b[: s.split]
        x_s, _ = lapack.dpbtrs(self._pose_band, rhs, lower=1)
        out = np.empty_like(b)
        out[: s.split], out[s.split:][self._coords] = x_s, x_m
        return out

    def sample(self, eps) -> np.ndarray:
        r"""``(S, n)`` draws of :math:`N(0, \Lambda^{-1})` from standard normals ``eps`` (S, n):
        :math:`x_m = L_S^{-\top} e_m`, :math:`x_s = L^{-\top}(e_s - V x_m)`."""
        s = self.structure
        eps = np.asarray(eps, dtype=float)
        if eps.ndim != 2 or eps.shape[1] != s.n_vars:
            raise ValueError(f"eps: expected shape (S, {s.n_vars}), got {eps.shape}")
        e = eps.T
        x_m = linalg.solve_triangular(self._schur_chol, e[s.split:][self._coords], lower=True, trans="T",
                                      check_finite=False) if s.n_landmarks else e[s.split:]
        x_s = self.backward(self._pad(e[: s.split]) - self._v @ x_m[self._free:])[: s.split]
        out = np.empty_like(e)
        out[: s.split], out[s.split:][self._coords] = x_s, x_m
        return out.T

    def marginal_blocks(self, pose_landmark: bool = True) -> MarginalBlocks:
        """Blocks of :math:`\\Lambda^{-1}` on the factor graph's sparsity (selected inversion,
        :func:`~slamedu.estimators.selected_inversion.marginal_blocks`)."""
        return marginal_blocks(self, pose_landmark)

    def marginals(self):
        """``(pose_covs (T, 3, 3), landmark_covs (M, 2, 2))``: the block diagonal of :math:`\\Lambda^{-1}`."""
        blocks = self.marginal_blocks(pose_landmark=False)
        return blocks.pose, blocks.landmark
