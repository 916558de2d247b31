r"""The numeric Cholesky factor of one SLAM information matrix, made by
:meth:`slamedu.linalg.structure.SlamStructure.factorize` (which explains the algebra):
the banded pose chain, :math:`V = L^{-1} B`, the landmark Schur complement, and the solves,
log-determinant, samples and marginal blocks on them.
"""
from __future__ import annotations

import numpy as np
from scipy import linalg, sparse
from scipy.linalg import blas, lapack

from .coupling import ChunkedCoupling
from .errors import NotPositiveDefinite
from .selected_inversion import MarginalBlocks, marginal_blocks

#: Half-bandwidth of the pose block: the last row of pose t+1 reaches the first column of pose t.
POSE_BANDWIDTH = 5
#: Up to this many right-hand sides a solve uses the sparse B and banded LAPACK solves; beyond, the
#: batched sweeps with the chunked V = L^{-1} B (:mod:`.coupling`).
FEW_RHS = 4
#: V = L^{-1} B is computed in place, this many bytes of its rows at a time.
CHUNK_BYTES = 4 << 20
#: Relative diagonal jitters tried, in turn, when the pose block's Cholesky fails.
POSE_JITTERS = (1e-12, 1e-10, 1e-8, 1e-6, 1e-4)
#: Eigenvalues of the landmark Schur complement are kept at least this fraction of the largest.
SCHUR_FLOOR = 1e-12
#: A negative eigenvalue of S beyond this fraction of the landmark block's largest diagonal entry is
#: not rounding: the matrix is refused (a Gauss-Newton J^T J is positive semi-definite).
NEGATIVE_TOLERANCE = 1e-6


class SlamCholesky:
    """The Cholesky factor of one SLAM information matrix (made by :meth:`SlamStructure.factorize`).

    Internally the landmarks are in the order ``landmark_order`` (the ``free`` coordinates of the
    landmarks no pose is tied to first); ``coupling`` holds B's columns of the others only.
    """

    def __init__(self, structure: SlamStructure, band, coupling, landmark, name, landmark_order, free,
                 regularise=True):
        self.structure = s = structure
        self._regularise = regularise
        self.info = {"regularised": False, "pose_jitter": 0.0, "schur_clipped": 0, "message": ""}
        self._order = landmark_order
        self._coords = (2 * landmark_order[:, None] + np.arange(2)).ravel()
        self._free = free
        self._band_chol = self._pose_cholesky(band, name)
        self._pose_band = np.asfortranarray(self._band_chol[:, : s.split])  # L without the padding
        self._coupling = sparse.csr_matrix(coupling)  # B (split, observed coordinates), sparse
        self._blocks()
        schur = landmark.copy() if s.n_landmarks else None
        observed = None if schur is None else schur[free:, free:]  # a view: S -= V^T V chunk by chunk
        # V = L^{-1} B (observed landmarks' columns), chunk by chunk, each with the columns it carries
        self._v = ChunkedCoupling(self, self._coupling, self._coupling.shape[1], schur=observed)
        if s.n_landmarks:  # only S's lower triangle is updated: the Cholesky (and eigh) read that one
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
        diag_src, diag_dst, corner_src, corner_dst = s.band_layout()
        diag = np.zeros((s.n_blocks, s.block_rows, s.block_rows))
        diag[diag_dst] = self._band_chol[diag_src]
        corner = np.zeros((max(s.n_blocks - 1, 0), bw, bw))
        corner[corner_dst] = self._band_chol[corner_src]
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
        x_m[self._free:] -= self._v.rmatvec(u_s)
        if s.n_landmarks:
            x_m = linalg.cho_solve((self._schur_chol, True), x_m, check_finite=False)
        x_s = self.backward(u_s - self._v.matvec(x_m[self._free:]))[: s.split]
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
        x_s = self.backward(self._pad(e[: s.split]) - self._v.matvec(x_m[self._free:]))[: s.split]
        out = np.empty_like(e)
        out[: s.split], out[s.split:][self._coords] = x_s, x_m
        return out.T

    def marginal_blocks(self, pose_landmark: bool = True) -> MarginalBlocks:
        """Blocks of :math:`\\Lambda^{-1}` on the factor graph's sparsity (selected inversion,
        :func:`~slamedu.linalg.selected_inversion.marginal_blocks`)."""
        return marginal_blocks(self, pose_landmark)

    def marginals(self):
        """``(pose_covs (T, 3, 3), landmark_covs (M, 2, 2))``: the block diagonal of :math:`\\Lambda^{-1}`."""
        blocks = self.marginal_blocks(pose_landmark=False)
        return blocks.pose, blocks.landmark
