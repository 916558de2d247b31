r"""The expectations of exactly sparse Gaussian VI: the marginal blocks of q's covariance, and per-factor cubature.

The iteration, :func:`~slamedu.estimators.variational.gaussian_vi.fit_gaussian_vi`
(:mod:`~slamedu.estimators.variational.gaussian_vi`, whose docstring has the ELBO and its
stationarity conditions), needs at each :math:`q = N(\mu, \Sigma)` only the marginal blocks
:math:`\Sigma_k` of each factor's unknowns (selected inversion of the sparse precision: pose,
pose-pair, landmark and pose-landmark blocks, :func:`marginal_blocks`) and per-factor
expectations (:class:`FactorExpectations`). These are computed by Gaussian cubature: a fifth-degree
fully symmetric rule (Stroud's :math:`2d^2 + 1` points, :func:`cubature_rule`) over each
factor's marginal, with the factor's exact gradient at every point (the model's analytic
Jacobians) and its expected Hessian from those gradients by Stein's lemma
(:meth:`FactorExpectations.evaluate`), so polynomials up to degree five in the unknowns are
integrated exactly. The landmark prior is linear-Gaussian and integrated in closed form.

The imports go one way: the iteration imports this module, never the reverse.
"""
from __future__ import annotations

from functools import lru_cache
from types import SimpleNamespace

import numpy as np
import torch
from scipy import sparse

from ...geometry import wrap_angle
from ...linalg import NotPositiveDefinite, SlamStructure
from .families import FullRank, GaussianFamily, Structured


# --- cubature ----------------------------------------------------------------------------------
@lru_cache(maxsize=None)
def cubature_rule(dim: int):
    r"""``(points (P, d), weights (P,))`` of Stroud's degree-5 rule for :math:`N(0, I_d)`, :math:`P = 2d^2 + 1`.

    Centre weight :math:`2/(d+2)`; :math:`\pm\sqrt{d+2}\,e_i` with weight :math:`(4-d)/(2(d+2)^2)`;
    :math:`\sqrt{(d+2)/2}\,(\pm e_i \pm e_j)`, :math:`i<j`, with weight :math:`1/(d+2)^2`. It
    integrates every polynomial of degree at most five exactly (the weights sum to one, the
    second moments are :math:`I`, the fourth :math:`E x_i^4 = 3`, :math:`E x_i^2 x_j^2 = 1`).
    """
    eye = np.eye(dim)
    points = [np.zeros((1, dim)), np.sqrt(dim + 2) * eye, -np.sqrt(dim + 2) * eye]
    weights = [np.array([2.0 / (dim + 2)]), np.full(2 * dim, (4.0 - dim) / (2.0 * (dim + 2) ** 2))]
    pairs = [(i, j) for i in range(dim) for j in range(i + 1, dim)]
    radius = np.sqrt((dim + 2) / 2.0)
    for si in (1.0, -1.0):
        for sj in (1.0, -1.0):
            block = np.zeros((len(pairs), dim))
            for row, (i, j) in enumerate(pairs):
                block[row, i], block[row, j] = si * radius, sj * radius
            points.append(block)
    weights.append(np.full(4 * len(pairs), 1.0 / (dim + 2) ** 2))
    return np.vstack(points), np.concatenate(weights)


#: :meth:`FactorExpectations.evaluate` takes the factors this many cubature points at a time: the
#: Jacobians of every point of every factor at once held hundreds of megabytes on a 4,430-step run.
CUBATURE_CHUNK_POINTS = 1 << 14


# --- marginal blocks of the covariance ---------------------------------------------------------
def marginal_blocks(family: GaussianFamily, obs_step, obs_landmark, structure=None) -> SimpleNamespace:
    r"""The blocks of :math:`\Sigma = \Lambda^{-1}` the factors need.

    ``pose`` (T, 3, 3) :math:`\Sigma_{tt}`, ``pair`` (T-1, 3, 3) :math:`\Sigma_{t,t+1}`, ``landmark``
    (M, 2, 2) :math:`\Sigma_{jj}` and ``cross`` (K, 3, 2) :math:`\Sigma_{t_k j_k}` for each observation.
    Dense inversion for the full-rank family; for the structured family, selected inversion of
    the sparse precision by the shared solver core (:mod:`slamedu.linalg.structure`, the
    factorisation Gauss-Newton and the Laplace marginals use), ``structure`` its symbolic part
    (a :class:`~slamedu.linalg.structure.SlamStructure`, built here when None). A precision
    that is not positive definite raises :class:`NotPositiveDefinite` (never regularised: the
    caller's line search rejects that step).
    """
    T, M = family.n_steps, family.n_landmarks
    split = 3 * T
    if isinstance(family, FullRank):
        cov = family.covariance()
        poses = cov[:split, :split].reshape(T, 3, T, 3)
        t = np.arange(T)
        lms = cov[split:, split:].reshape(M, 2, M, 2)[np.arange(M), :, np.arange(M), :]
        cross = cov[:split, split:].reshape(T, 3, M, 2)[obs_step, :, obs_landmark, :]
        return SimpleNamespace(pose=poses[t, :, t, :], pair=poses[t[:-1], :, t[1:], :], landmark=lms, cross=cross)
    if not isinstance(family, Structured):
        raise TypeError(f"family: marginal blocks need a full-rank or structured family, got {family.name!r}")
    factor = getattr(family, "factor", None)
    if factor is not None and structure is not None and factor.structure is structure:
        blocks = factor.marginal_blocks()  # the family's own factorisation (it was made on this structure)
    else:
        if structure is None:
            structure = SlamStructure(T, M, obs_step, obs_landmark)
        blocks = structure.factorize(family.precision, regularise=False).marginal_blocks()
    return SimpleNamespace(pose=blocks.pose, pair=blocks.pose_pair, landmark=blocks.landmark,
                           cross=blocks.pose_landmark)


# --- per-factor expectations -------------------------------------------------------------------
class FactorExpectations:
    r"""Cubature expectations of every factor of a :class:`~slamedu.factors.FactorGraph` under q.

    The factors are the motion factor of step 0 (pose 0 against the known start, 3 unknowns),
    the motion factors of steps 1..T-1 (a pose pair, 6), the observations (a pose and a landmark,
    5) and the landmark prior (closed form). Evaluated in torch on ``device``.
    """

    def __init__(self, graph, device="cpu", dtype=torch.float64):
        # A robust obs_loss enters through each observation's rho (and its IRLS weight in the gradient);
        # under a non-convex loss (Cauchy) E_q[Hessian] can be indefinite far from the optimum, where
        # fit_gaussian_vi falls back to the IRLS Gauss-Newton curvature, and it says when it did not converge.
        self.graph, self.device, self.dtype = graph, torch.device(device), dtype
        self.structure = SlamStructure(graph.n_steps, graph.n_landmarks, graph.data.obs_step, graph.data.obs_landmark)
        data, T = graph.data, graph.n_steps
        self.options = dict(dtype=dtype, device=self.device)
        as_t = lambda a: torch.as_tensor(np.asarray(a, dtype=float), **self.options)  # noqa: E731
        self.motion_w, self.obs_w = as_t(graph.motion_whitener), as_t(graph.obs_whitener)
        self.start, self.controls, self.obs_z = as_t(data.start_pose), as_t(data.controls), as_t(data.obs_z)
        t = np.arange(T)
        self.first_index = graph.pose_index(0)[None]  # (1, 3)
        self.pair_index = np.concatenate([graph.pose_index(t[:-1]), graph.pose_index(t[1:])], -1)  # (T-1, 6)
        self.obs_index = np.concatenate([graph.pose_index(data.obs_step), graph.landmark_index(data.obs_landmark)], -1)
        self.rules = {d: tuple(torch.as_tensor(a, **self.options) for a in cubature_rule(d)) for d in (3, 5, 6)}
        self.prior_mean = np.asarray(graph.model.landmark_prior_mean, dtype=float)
        self.prior_precision = graph.prior_scale ** 2
        # A translation-invariant sensor sees (pose, landmark) only through u = (m - (x, y), theta) = A x:
        # the observation factors are integrated over u's 3-d marginal (19 cubature points, not 51), and
        # E[grad] = A^T E[grad_u], E[Hessian] = A^T E[Hessian_u] A exactly (the same degree-5 rule, in u).
        self.obs_projection = _OBS_PROJECTION if getattr(graph.model.sensor, "translation_invariant", False) else None
        self._pattern = None  # the sparsity pattern of the expected Hessian: fixed, made at the first evaluation

    # residuals and their Jacobians (analytic, from the model) for one kind of factor, batched
    def _motion(self, previous, current, control, first: bool, jacobian: bool = True):
        """``(r (..., 3), J (..., 3, d))`` of motion factors; ``d`` = 3 (step 0) or 6 (previous, current)."""
        motion = self.graph.model.motion
        error = current - motion.f(previous, control)
        if self.graph.wrap_residuals:
            error = torch.cat([error[..., :2], wrap_angle(error[..., 2:3])], -1)
        residual = error @ self.motion_w.T
        if not jacobian:
            return residual, None
        own = self.motion_w.expand(residual.shape[:-1] + (3, 3))
        if first:
            return residual, own
        return residual, torch.cat([-self.motion_w @ motion.jacobian_state(previous, control), own], -1)

    def _observation(self, pose, landmark, z, jacobian: bool = True):
        """``(r (..., 2), J (..., 2, 5))`` of range-bearing observations (pose, then landmark)."""
        sensor = self.graph.model.sensor
        error = self._wrapped(sensor.h(pose, landmark) - z)
        if not jacobian:
            return error @ self.obs_w.T, None
        h_pose, h_landmark = sensor.jacobians(pose, landmark)
        return error @ self.obs_w.T, self.obs_w @ torch.cat([h_pose, h_landmark], -1)

    def _observation_reduced(self, u, z, jacobian: bool = True):
        """``(r (..., 2), J (..., 2, 3))`` of observations of a translation-invariant sensor in
        u = (m - (x, y), theta): the sensor's own ``h`` and Jacobians at pose (0, 0, theta), landmark m - (x, y)."""
        sensor = self.graph.model.sensor
        pose = torch.nn.functional.pad(u[..., 2:], (2, 0))  # (0, 0, theta)
        offset = u[..., :2]
        error = self._wrapped(sensor.h(pose, offset) - z)
        if not jacobian:
            return error @ self.obs_w.T, None
        h_pose, h_landmark = sensor.jacobians(pose, offset)
        return error @ self.obs_w.T, self.obs_w @ torch.cat([h_landmark, h_pose[..., 2:]], -1)

    def _wrapped(self, error):
        angle = self.graph.obs_angle
        if not angle.any():
            return error
        return torch.stack([wrap_angle(error[..., i]) if angle[i] else error[..., i] for i in range(2)], -1)

    def _kinds(self, blocks):
        """(unknowns' index (F, d), marginal covariance (F, d, d), is it an observation (robust loss),
        function (x (F', P, d'), derivatives, the slice of the F' factors) -> (r, J), projection A (d', d)
        onto the coordinates the factor depends on, or None for x itself)."""
        T = self.graph.n_steps
        start, first_control = self.start, self.controls[0]
        kinds = [(self.first_index, blocks.pose[:1], False,
                  lambda x, jac, rows: self._motion(start.expand(x.shape[:-1] + (3,)), x,
                                              first_control.expand(x.shape[:-1] + (2,)), True, jac), None)]
        if T > 1:
            pair_cov = _block_2x2(blocks.pose[:-1], blocks.pair, blocks.pose[1:])
            controls = self.controls[1:, None, :]
            kinds.append((self.pair_index, pair_cov, False,
                          lambda x, jac, rows: self._motion(x[..., :3], x[..., 3:],
                                                            controls[rows].expand(x.shape[:-1] + (2,)),
                                                      False, jac), None))
        if self.graph.n_obs:
            data = self.graph.data
            obs_cov = _block_2x2(blocks.pose[data.obs_step], blocks.cross, blocks.landmark[data.obs_landmark])
            z = self.obs_z[:, None, :]
            if self.obs_projection is not None:
                kinds.append((self.obs_index, obs_cov, True,
                              lambda u, jac, rows: self._observation_reduced(u, z[rows].expand(u.shape[:-1] + (2,)),
                                                                             jac),
                              self.obs_projection))
            else:
                kinds.append((self.obs_index, obs_cov, True,
                              lambda x, jac, rows: self._observation(x[..., :3], x[..., 3:],
                                                                     z[rows].expand(x.shape[:-1] + (2,)), jac), None))
        return kinds

    def _assembly(self, indices):
        """The fixed CSR pattern of the expected Hessian (every factor's block and the landmark prior's
        diagonal) and, for the concatenated values of all blocks, where each one lands in it."""
        n = self.graph.n_vars
        prior_index = 3 * self.graph.n_steps + np.arange(2 * self.graph.n_landmarks)
        rows = np.concatenate([np.repeat(i, i.shape[1], axis=1).ravel() for i in indices] + [prior_index])
        cols = np.concatenate([np.tile(i, (1, i.shape[1])).ravel() for i in indices] + [prior_index])
        keys, scatter = np.unique(rows.astype(np.int64) * n + cols, return_inverse=True)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(keys // n, minlength=n))])
        return SimpleNamespace(scatter=scatter.ravel(), indices=(keys % n).astype(np.int32), indptr=indptr,
                               nnz=len(keys), prior_values=np.full(len(prior_index), self.prior_precision))

    def _sparse(self, values):
        """The n x n CSR matrix with the summed block ``values`` on the fixed pattern (canonical, symmetric)."""
        p, n = self._pattern, self.graph.n_vars
        data = np.bincount(p.scatter, weights=np.concatenate(values + [p.prior_values]), minlength=p.nnz)
        return sparse.csr_matrix((data, p.indices, p.indptr), shape=(n, n))

    @torch.no_grad()
    def evaluate(self, mean, blocks, derivatives: bool = True) -> SimpleNamespace:
        r"""``expected_phi`` (float, :math:`\mathbb E_q[\varphi]` without the Gaussian constants) and, with
        ``derivatives``, ``grad`` (n,) :math:`\mathbb E_q[\nabla\varphi]`, ``hessian`` and ``gauss_newton``
        (sparse n x n, :math:`\mathbb E_q[\nabla^2\varphi]` and :math:`\mathbb E_q[J^\top J]`) and
        ``trace`` (:math:`\operatorname{tr}(\mathbb E[\nabla^2\varphi]\,\Sigma)`).

        The expected Hessian comes from gradients only, by Stein's lemma,
        :math:`\mathbb E[\nabla^2\varphi] = \Sigma^{-1}\mathbb E[(x-\mu)\nabla\varphi^\top] = L^{-\top}\,
        \mathbb E[\xi\, \nabla\varphi^\top]` with :math:`x = \mu + L\xi`, the gradient
        :math:`\nabla\varphi = J^\top r` from the model's analytic Jacobians."""
        graph = self.graph
        n = graph.n_vars
        total, trace = 0.0, 0.0
        grad = np.zeros(n)
        hess_values, gn_values = [], []
        kinds = self._kinds(blocks)
        if derivatives and self._pattern is None:
            self._pattern = self._assembly([kind[0] for kind in kinds])
        for index, kind_cov, observation, residual_and_jacobian, projection in kinds:
            d = kind_cov.shape[-1] if projection is None else projection.shape[0]
            points, weights = self.rules[d]
            for rows in _factor_chunks(len(index), len(weights)):  # a few factors at a time: same sums
                index_rows, cov = index[rows], kind_cov[rows]
                centre = mean[index_rows]
                if projection is not None:  # the factor's own coordinates u = A x: N(A mu, A Sigma A^T)
                    cov, centre = projection @ cov @ projection.T, centre @ projection.T
                cov_t = torch.as_tensor(cov, **self.options)
                chol, info = torch.linalg.cholesky_ex(cov_t)
                if bool(info.any()):
                    raise NotPositiveDefinite("a factor's marginal covariance is not positive definite")
                centre = torch.as_tensor(centre, **self.options)
                x = centre[:, None, :] + points @ chol.transpose(1, 2)  # (F, P, d)
                r, jac = residual_and_jacobian(x, derivatives, rows)  # (F, P, m), (F, P, m, d) or None
                squared = (r**2).sum(-1)  # (F, P)
                # a robust observation loss: phi = rho(e^2) / 2, grad phi = rho'(e^2) J^T r (IRLS weight)
                robust = observation and graph.obs_loss != "gaussian"
                rho, loss_weight = graph.obs_loss_terms(squared) if robust else (squared, None)
                total += float(0.5 * (rho @ weights).sum())
                if not derivatives:
                    continue
                g = (jac.transpose(-1, -2) @ r[..., None])[..., 0]  # (F, P, d)
                if robust:
                    g = g * loss_weight[..., None]
                weighted_g = g * weights[None, :, None]
                expected_grad = weighted_g.sum(1)
                # Stein: E[xi g^T] then L^{-T} from the left
                moment = points.T @ weighted_g  # (F, d, d)
                expected_hess = torch.linalg.solve_triangular(chol.transpose(1, 2), moment, upper=True)
                expected_hess = 0.5 * (expected_hess + expected_hess.transpose(1, 2))
                flat = jac.reshape(jac.shape[0], -1, d)  # (F, P*m, d)
                point_weights = weights[None, :, None, None] if not robust else \
                    (weights[None, :] * loss_weight)[..., None, None]
                weighted = (jac * point_weights).reshape(jac.shape[0], -1, d)
                expected_gn = weighted.transpose(1, 2) @ flat
                expected_grad, expected_hess, expected_gn = (a.cpu().double().numpy() for a in
                                                             (expected_grad, expected_hess, expected_gn))
                trace += float(np.einsum("fij,fji->", expected_hess, cov))  # tr(H_u Sigma_u) = tr(H_x Sigma_x)
                if projection is not None:
                    expected_grad = expected_grad @ projection
                    expected_hess = projection.T @ expected_hess @ projection
                    expected_gn = projection.T @ expected_gn @ projection
                grad += np.bincount(index_rows.ravel(), weights=expected_grad.ravel(), minlength=n)
                hess_values.append(expected_hess.ravel())
                gn_values.append(expected_gn.ravel())
        # landmark prior, linear-Gaussian: exact
        landmarks = mean[3 * graph.n_steps:].reshape(-1, 2)
        offset = landmarks - self.prior_mean
        landmark_trace = float(np.trace(blocks.landmark, axis1=1, axis2=2).sum())
        total += 0.5 * self.prior_precision * (float((offset**2).sum()) + landmark_trace)
        if not derivatives:
            return SimpleNamespace(expected_phi=total)
        grad[3 * graph.n_steps:] += self.prior_precision * offset.ravel()
        trace += self.prior_precision * landmark_trace
        return SimpleNamespace(expected_phi=total, grad=grad, hessian=self._sparse(hess_values),
                               gauss_newton=self._sparse(gn_values), trace=trace)


def _factor_chunks(n_factors: int, n_points: int):
    """Slices of the factors whose cubature points, :data:`CUBATURE_CHUNK_POINTS` at most, go through together."""
    step = max(1, CUBATURE_CHUNK_POINTS // n_points)
    return [slice(start, start + step) for start in range(0, n_factors, step)]


#: u = A x for an observation's x = (x, y, theta, m_x, m_y): u = (m_x - x, m_y - y, theta).
_OBS_PROJECTION = np.array([[-1.0, 0, 0, 1, 0], [0, -1, 0, 0, 1], [0, 0, 1, 0, 0]])


def _block_2x2(upper_left, upper_right, lower_right):
    """``(F, a+b, a+b)`` symmetric blocks [[P, C], [C^T, Q]] from (F, a, a), (F, a, b) and (F, b, b)."""
    a = upper_left.shape[-1]
    out = np.empty(upper_left.shape[:-2] + (a + lower_right.shape[-1],) * 2)
    out[..., :a, :a], out[..., :a, a:] = upper_left, upper_right
    out[..., a:, :a], out[..., a:, a:] = np.swapaxes(upper_right, -1, -2), lower_right
    return out
