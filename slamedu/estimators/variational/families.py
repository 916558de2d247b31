r"""The variational families (Pyro's "guides"): Gaussians q(x) = N(mu, Lambda^{-1}) over x = (poses, landmarks).

The model (what is assumed) is the :class:`~slamedu.factors.FactorGraph`; a
family (how the posterior is approximated) is a separate, swappable object,
chosen by name:

======================  =====================================================  ==========================
``"mean-field"``        diagonal precision: every coordinate independent,       the seed's ADVI family
                        :math:`q = \prod_i N(x_i;\,\mu_i,\,1/\lambda_i)`
``"full-rank"``         dense precision, kept as its Cholesky factor            small problems only
``"structured"``        sparse precision with the factor graph's sparsity       scales to long runs
                        (pose chain plus pose-landmark blocks)
======================  =====================================================  ==========================

Each family draws its samples by reparameterisation, :math:`x = \mu + \delta(\varepsilon)`
with :math:`\varepsilon \sim N(0, I)` and :math:`\operatorname{Cov}\delta = \Lambda^{-1}`,
and knows its entropy :math:`\tfrac n2 (1 + \log 2\pi) - \tfrac12 \log\det\Lambda`.

**The curvature update.** At an optimum of the ELBO over Gaussians,
:math:`\Lambda = \mathbb E_q[-\nabla^2 \log p(x)]` (for the mean field: its
diagonal). Stein's lemma turns that expectation into one of gradients only,
:math:`\mathbb E_q[\nabla^2\log p] = \mathbb E_q[\nabla\log p(x)\,(x - \mu)^\top]\,\Lambda`,
and the Gauss-Newton linearisation at the mean,
:math:`\nabla\log p(x) \approx \nabla\log p(\mu) - J^\top J\,(x - \mu)`, is a
control variate that removes most of its Monte Carlo noise:

.. math::

    \mathbb E_q[-\nabla^2 \log p] \approx J^\top J \;-\;
    \operatorname{sym}\Big(\tfrac1S \textstyle\sum_s c_s\, (\Lambda\delta_s)^\top\Big),
    \qquad c_s = \nabla\log p(\mu + \delta_s) + J^\top J\,\delta_s ,

On a linear-Gaussian model :math:`c_s = \nabla\log p(\mu)` and (with antithetic
samples) the update is exactly :math:`J^\top J`. The mean field keeps only the
diagonal, whose estimate is accurate with a few dozen samples, so its fixed
point is the true mean-field optimum of the ELBO (a coordinate whose estimate
is not positive, far from the optimum, keeps :math:`(J^\top J)_{ii}`).

For ``"full-rank"`` and ``"structured"`` the off-diagonal entries of that
global estimate are too noisy to stay positive definite with affordable sample
counts. They are fitted instead by exactly sparse Gaussian VI
(:mod:`~slamedu.estimators.variational.gaussian_vi`): the same fixed point, with each
factor's expectations taken by cubature over that factor's own marginal of q.
:meth:`GaussianFamily.curvature` (the Gauss-Newton curvature :math:`J^\top J`
at the mean) serves only the first phase, which brings the mean near the optimum.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import linalg, sparse

from ...linalg import SlamStructure
from ...linalg.cg import CG_TOLERANCE, MAX_CG_ITERATIONS, preconditioned_cg
from .precision import NotPositiveDefinite, SlamPrecision

LOG_2PI = math.log(2 * math.pi)


class GaussianFamily:
    """Interface shared by the families; ``mean`` (n,) and a precision, both numpy, float64."""

    name = ""
    #: The fit is on the smoother's long-run path (``VariationalSmoother(long_run=...)``).
    long_run = False

    def __init__(self, n_steps: int, n_landmarks: int):
        self.n_steps, self.n_landmarks = int(n_steps), int(n_landmarks)
        self.n_vars = 3 * self.n_steps + 2 * self.n_landmarks
        self.mean = np.zeros(self.n_vars)

    # --- what every family provides ------------------------------------------------
    def set_precision(self, precision) -> None:
        """Adopt a new precision (raises NotPositiveDefinite when it is not)."""
        raise NotImplementedError

    def restrict(self, jtj):
        """The family's part of a full sparse curvature matrix ``jtj``."""
        raise NotImplementedError

    def offsets(self, eps) -> np.ndarray:
        r"""``delta`` (S, n) with covariance :math:`\Lambda^{-1}`, from standard normals ``eps`` (S, n)."""
        raise NotImplementedError

    def precision_times(self, delta) -> np.ndarray:
        r""":math:`\Lambda\,\delta_s` for each row of ``delta`` (S, n)."""
        raise NotImplementedError

    def logdet_precision(self) -> float:
        raise NotImplementedError

    def marginals(self):
        """``(pose_covs (T, 3, 3), landmark_covs (M, 2, 2))``."""
        raise NotImplementedError

    def mean_step(self, grad, jtj) -> np.ndarray:
        r"""The natural-gradient direction :math:`\Lambda^{-1} g` for the mean."""
        raise NotImplementedError

    def release_workspace(self) -> None:
        """Drop what the fit kept between iterations to save work (buffers); the fitted q is unchanged."""

    # --- shared ------------------------------------------------------------------------
    def entropy(self) -> float:
        r""":math:`H[q] = \tfrac n2 (1 + \log 2\pi) - \tfrac12\log\det\Lambda` (nats)."""
        return 0.5 * self.n_vars * (1.0 + LOG_2PI) - 0.5 * self.logdet_precision()

    def curvature(self, jtj, corrections, delta):
        r"""The new precision: the Gauss-Newton curvature at the mean, :math:`J(\mu)^\top J(\mu)`, by default."""
        return self.restrict(jtj)

    def quadratic_control(self, delta, eps, jtj, jtj_delta=None) -> float:
        r"""A zero-mean control variate for the Monte Carlo :math:`\mathbb E_q[\log p]`.

        With :math:`\Lambda = J^\top J` the quadratic model's
        :math:`\delta^\top J^\top J \delta = \lVert\varepsilon\rVert^2`, whose mean is exactly
        :math:`n`: this is the "log p - log q" estimator, nearly constant when q fits. ``jtj_delta``:
        :math:`J^\top J\,\delta_s` for each row of ``delta``, when already computed.
        """
        return 0.5 * (np.einsum("si,si->", eps, eps) / len(eps) - self.n_vars)

    def update_curvature(self, jtj, corrections, delta) -> bool:
        """Set the precision to :meth:`curvature`; fall back to J^T J. True when that worked."""
        try:
            self.set_precision(self.curvature(jtj, corrections, delta))
            return True
        except NotPositiveDefinite:
            self.set_precision(self.restrict(jtj))
            return False

    def sample(self, n: int, seed=None) -> np.ndarray:
        """``n`` draws of x from q, ``(n, n_vars)``."""
        return next(self.sample_chunks(n, seed, max(int(n), 1)), np.empty((0, self.n_vars)))

    def sample_chunks(self, n: int, seed, chunk: int):
        """The ``n`` draws of :meth:`sample` (the same numbers), ``chunk`` at a time: an iterator of
        ``(<= chunk, n_vars)`` arrays, for sample sizes that would not fit in memory at once."""
        rng, n = np.random.default_rng(seed), int(n)
        for start in range(0, n, chunk):  # consecutive draws from one generator: one (n, n_vars) draw
            eps = rng.standard_normal((min(chunk, n - start), self.n_vars))
            yield self.mean + self.offsets(eps)

    def snapshot(self):
        return self.mean.copy(), self._precision_state()

    def restore(self, state) -> None:
        self.mean = state[0].copy()
        self._restore_precision(state[1])


class MeanField(GaussianFamily):
    r"""Diagonal Gaussian :math:`q = \prod_i N(\mu_i, \sigma_i^2)`, :math:`\lambda_i = 1/\sigma_i^2`.

    For a Gaussian posterior of precision :math:`\Lambda` its optimum is the exact
    mean with :math:`\sigma_i^2 = 1/\Lambda_{ii}`: smaller than the true marginal
    variance :math:`(\Lambda^{-1})_{ii}` whenever coordinates are correlated.
    """

    name = "mean-field"

    def set_precision(self, precision):
        precision = np.asarray(precision, dtype=float)
        if precision.shape != (self.n_vars,) or not np.all(np.isfinite(precision)) or np.any(precision <= 0):
            raise NotPositiveDefinite("mean-field precision must be finite and positive")
        self.precision = precision

    def restrict(self, jtj):
        return np.asarray(jtj.diagonal(), dtype=float)

    def offsets(self, eps):
        return eps / np.sqrt(self.precision)

    def precision_times(self, delta):
        return delta * self.precision

    def logdet_precision(self):
        return float(np.log(self.precision).sum())

    def marginals(self):
        split = 3 * self.n_steps
        var = 1.0 / self.precision
        pose_covs = np.zeros((self.n_steps, 3, 3))
        pose_covs[:, np.arange(3), np.arange(3)] = var[:split].reshape(-1, 3)
        landmark_covs = np.zeros((self.n_landmarks, 2, 2))
        landmark_covs[:, np.arange(2), np.arange(2)] = var[split:].reshape(-1, 2)
        return pose_covs, landmark_covs

    #: The symbolic factorisation the mean steps' J^T J is factorised on, kept between iterations:
    #: its placement plan of J^T J's pattern and its dense V = L^{-1} B buffer (3T x 2M; 150 MB at
    #: T = 32,000, M = 100) are then made once per fit, not once per iteration (fresh pages fault).
    _structure = None

    #: Long runs (:attr:`GaussianFamily.long_run`): the mean's step is first sought by conjugate gradients
    #: preconditioned with the last factorisation of J^T J (:func:`~slamedu.linalg.cg.preconditioned_cg`,
    #: to ``CG_TOLERANCE`` within ``MAX_CG_ITERATIONS``, as the Gauss-Newton smoother's
    #: ``reuse_factorisation``), factorised afresh when they do not converge: a factorisation costs the
    #: O(T M^2) Schur complement (3 s at T = 10^5, M = 1000), a CG iteration one product and one banded solve.
    _factor = None
    #: mean steps taken by CG, and factorisations (long runs)
    cg_steps = factorisations = 0

    def mean_step(self, grad, jtj):
        # The ELBO's Hessian in the mean is E_q[grad^2 log p], the full matrix ~ J^T J, not its
        # diagonal: using it (Newton in mu) is what makes the mean field converge in tens of steps.
        if self.long_run and self._factor is not None:
            step, _, found = preconditioned_cg(lambda v: jtj @ v, grad, self._factor.solve, CG_TOLERANCE,
                                               MAX_CG_ITERATIONS)
            if found:
                self.cg_steps += 1
                return step
        if self._structure is None:
            self._structure = SlamStructure(self.n_steps, self.n_landmarks)
        self._factor = None  # the old factor's buffers go before the new one's are made
        factor = SlamPrecision(jtj, self.n_steps, self.n_landmarks, structure=self._structure)
        self.factorisations += 1
        if self.long_run:
            self._factor = factor
        return factor.solve(grad)

    def release_workspace(self):
        self._structure = self._factor = None

    def quadratic_control(self, delta, eps, jtj, jtj_delta=None):
        # The quadratic model's expectation is exact for the diagonal: sampled minus exact.
        jtj_delta = (jtj @ delta.T).T if jtj_delta is None else jtj_delta
        sampled = np.einsum("si,si->", delta, jtj_delta) / len(delta)
        return 0.5 * (sampled - float(jtj.diagonal() @ (1.0 / self.precision)))

    def curvature(self, jtj, corrections, delta):
        # Stein with the control variate, diagonal only: the exact mean-field fixed point.
        estimate = self.restrict(jtj) - np.mean(corrections * self.precision_times(delta), axis=0)
        # Elementwise fallback: a coordinate whose estimate is not positive keeps J^T J.
        return np.where(estimate > 0, estimate, self.restrict(jtj))

    def _precision_state(self):
        return self.precision.copy()

    def _restore_precision(self, state):
        self.precision = state.copy()


class FullRank(GaussianFamily):
    r"""Dense Gaussian :math:`N(\mu, \Lambda^{-1})`, :math:`\Lambda = L L^\top` kept as its Cholesky factor.

    Costs :math:`O(n^3)` per step and :math:`O(n^2)` memory: for small problems
    (``MAX_VARS`` unknowns at most; use ``"structured"`` beyond).
    """

    name = "full-rank"
    MAX_VARS = 2500

    def __init__(self, n_steps, n_landmarks):
        super().__init__(n_steps, n_landmarks)
        if self.n_vars > self.MAX_VARS:
            raise ValueError(
                f"family: 'full-rank' keeps a dense {self.n_vars}x{self.n_vars} matrix; it is limited to "
                f"{self.MAX_VARS} unknowns (3T + 2M). Use family='structured', which has the same optimum "
                "with the factor graph's sparsity")

    def set_precision(self, precision):
        precision = precision.toarray() if sparse.issparse(precision) else np.asarray(precision, dtype=float)
        try:
            chol = linalg.cholesky(0.5 * (precision + precision.T), lower=True)
        except np.linalg.LinAlgError as error:
            raise NotPositiveDefinite(str(error)) from None
        self.precision, self.chol = precision, chol

    def restrict(self, jtj):
        return jtj.toarray() if sparse.issparse(jtj) else np.asarray(jtj, dtype=float)

    def offsets(self, eps):
        return linalg.solve_triangular(self.chol, eps.T, lower=True, trans="T").T

    def precision_times(self, delta):
        return delta @ self.precision

    def logdet_precision(self):
        return float(2 * np.log(np.diag(self.chol)).sum())

    def covariance(self) -> np.ndarray:
        return linalg.cho_solve((self.chol, True), np.eye(self.n_vars))

    def marginals(self):
        return _blocks(self.covariance(), self.n_steps, self.n_landmarks)

    def mean_step(self, grad, jtj):
        return linalg.cho_solve((self.chol, True), grad)

    def _precision_state(self):
        return self.precision.copy(), self.chol.copy()

    def _restore_precision(self, state):
        self.precision, self.chol = state[0].copy(), state[1].copy()


class Structured(GaussianFamily):
    r"""Sparse Gaussian whose precision has the factor graph's sparsity (exactly sparse GVI).

    Since :math:`-\log p` is a sum of factors, :math:`\mathbb E_q[-\nabla^2\log p]`
    is non-zero only where two unknowns share a factor, so the optimum over *all*
    Gaussians already has this sparsity (Barfoot et al., 2020): the structured
    family loses nothing against ``"full-rank"`` and costs :math:`O(T M^2)`.
    Factorised with :class:`~slamedu.estimators.variational.precision.SlamPrecision`.
    """

    name = "structured"
    #: The symbolic factorisation (a :class:`~slamedu.linalg.structure.SlamStructure`) to factorise
    #: the precision on; one with the observations lets the marginal blocks reuse the factor.
    structure = None

    def set_precision(self, precision):
        precision = sparse.csr_matrix(precision)
        self.factor = SlamPrecision(precision, self.n_steps, self.n_landmarks, structure=self.structure)
        self.precision = precision

    def restrict(self, jtj):
        return sparse.csr_matrix(jtj)

    def offsets(self, eps):
        return self.factor.sample_offsets(eps)

    def precision_times(self, delta):
        return (self.precision @ delta.T).T

    def logdet_precision(self):
        return self.factor.logdet()

    def marginals(self):
        return self.factor.marginals()

    def mean_step(self, grad, jtj):
        return self.factor.solve(grad)

    def _precision_state(self):
        return self.precision, self.factor

    def _restore_precision(self, state):
        self.precision, self.factor = state


FAMILIES = {family.name: family for family in (MeanField, FullRank, Structured)}


def make_family(name: str, n_steps: int, n_landmarks: int) -> GaussianFamily:
    """The family called ``name`` ("mean-field", "full-rank" or "structured")."""
    if name not in FAMILIES:
        raise ValueError(f"family: expected one of {sorted(FAMILIES)}, got {name!r}")
    return FAMILIES[name](n_steps, n_landmarks)


def _blocks(cov, n_steps, n_landmarks):
    split = 3 * n_steps
    poses = cov[:split, :split].reshape(n_steps, 3, n_steps, 3)[np.arange(n_steps), :, np.arange(n_steps), :]
    lms = cov[split:, split:].reshape(n_landmarks, 2, n_landmarks, 2)[np.arange(n_landmarks), :, np.arange(n_landmarks), :]
    return poses, lms
