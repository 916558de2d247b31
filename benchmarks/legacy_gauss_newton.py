r"""LEGACY (the solver before the shared core, commit b84cd86), kept only so that benchmarks/bench_smoothers.py can time old and new side by side.

The Gauss-Newton smoother: the MAP of the whole path and map, and its Laplace approximation.

The negative log posterior is a sum of squared whitened residuals
(:class:`slamedu.factors.FactorGraph`),

.. math::

    \hat x = \arg\min_x \tfrac12 \lVert r(x) \rVert^2, \qquad
    x = (s_0, \dots, s_{T-1}, m_0, \dots, m_{M-1}).

Linearising :math:`r(x + \delta) \approx r + J\delta` gives the Gauss-Newton step, damped
here as Levenberg-Marquardt (Marquardt's scaling :math:`D = \operatorname{diag}(J^\top J)`):

.. math::

    (J^\top J + \lambda D)\, \delta = -J^\top r .

:math:`J^\top J` is sparse (a pose touches its neighbours in time and the landmarks it sees),
so the normal equations are solved with a sparse LU factorisation (``scipy.sparse.linalg.splu``)
under a fill-reducing ordering that is computed once per run: the sparsity never changes.
Small problems (up to ``DENSE_SOLVE_LIMIT`` unknowns, e.g. the seed world) use a dense Cholesky.
A step is taken when the gain ratio

.. math::

    \rho = \frac{f(x) - f(x + \delta)}{\tfrac12\, \delta^\top(\lambda D \delta - J^\top r)}

is positive; then :math:`\lambda \leftarrow \lambda \max(1/c, 1 - (2\rho - 1)^3)`,
otherwise :math:`\lambda` doubles (and keeps doubling) and the step is retried (Nielsen's rule,
:math:`c = 3`). On long runs from dead reckoning, a cautious start that is let go quickly
(``initial_lambda=0.1, max_lambda_decrease=10``) often takes far fewer iterations
(``benchmarks/bench_smoothers.py`` measures both).
The iteration stops when the relative decrease of the objective or the relative step is below
``tolerance``.

The **Laplace approximation** of the posterior is :math:`N(\hat x, \Lambda^{-1})` with
:math:`\Lambda = J^\top J` at the MAP. The estimate reports the 3x3 and 2x2 diagonal blocks of
:math:`\Lambda^{-1}`, computed without forming it (:mod:`slamedu.estimators.smoothers.laplace`).
"""
from __future__ import annotations

import time
import warnings

import numpy as np
from scipy import linalg, sparse
from scipy.sparse import linalg as sparse_linalg
from tqdm import tqdm

from slamedu.data import Dataset, Estimate
from slamedu.factors import FactorGraph
from slamedu.models import SlamModel
from slamedu.validation import finite_array, positive_int, positive_scalar
from legacy_laplace import laplace_marginals

DAMPINGS = ("levenberg-marquardt", "none")
#: Above this damping no step can decrease the objective any more (the gradient is
#: numerically zero): the iteration stops.
_MAX_LAMBDA = 1e16
#: ``laplace_covariance`` builds a dense matrix: only for problems this small.
DENSE_LIMIT = 4000
#: Normal equations up to this size are solved dense.
DENSE_SOLVE_LIMIT = 600


class _NormalEquations:
    """Solves ``H x = b`` for SPD ``H`` with a fixed sparsity pattern, reusing the fill-reducing ordering."""

    def __init__(self):
        self._order = None

    def solve(self, matrix, rhs):
        if matrix.shape[0] <= DENSE_SOLVE_LIMIT:
            # Small problems (the seed world): a dense Cholesky beats sparse bookkeeping.
            return linalg.cho_solve(linalg.cho_factor(matrix.toarray()), rhs)
        matrix = sparse.csc_matrix(matrix)
        options = dict(SymmetricMode=True)
        if self._order is None or len(self._order) != matrix.shape[0]:
            # First factorisation: SuperLU's minimum-degree ordering on A + A^T (about 15x less
            # fill than COLAMD here). It factors Pr A Pc, where A Pc = A[:, argsort(perm_c)] (and
            # Pr = Pc^T here), so giving A[q][:, q] with q = argsort(perm_c) and NATURAL ordering
            # later reproduces the same fill without ordering again.
            lu = sparse_linalg.splu(matrix, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=options)
            self._order = np.argsort(lu.perm_c)
            return lu.solve(rhs)
        order = self._order
        lu = sparse_linalg.splu(matrix[order][:, order], permc_spec="NATURAL", diag_pivot_thresh=0.0,
                                options=options)
        solution = np.empty_like(rhs)
        solution[order] = lu.solve(rhs[order])
        return solution


class GaussNewtonSmoother:
    r"""MAP smoothing of the whole run by Levenberg-Marquardt, with Laplace marginals.

    Parameters
    ----------
    model : SlamModel
        The assumed motion, sensor and noise (the same object the filters take).
    max_iterations : int
        Outer iterations, each ending with an accepted step (after any rejected LM trials) or a
        stop; not converging within them warns.
    tolerance : float
        Stop when :math:`(f_{k-1} - f_k) \le \text{tol}\, f_k` on an accepted step, or when
        :math:`\lVert\delta\rVert \le \text{tol}\,(\lVert x\rVert + \text{tol})`.
    damping : ``"levenberg-marquardt"`` (adaptive :math:`\lambda`, starting at
        ``initial_lambda``) or ``"none"`` (plain Gauss-Newton: every step is taken; exact in
        one step on a linear-Gaussian problem).
    initial_lambda : float
        Starting :math:`\lambda` for Levenberg-Marquardt (relative to :math:`\operatorname{diag}(J^\top J)`).
    max_lambda_decrease : float
        The most one good step divides :math:`\lambda` by (>= 1; Nielsen's rule uses 3).
    initial : ``"dead-reckoning"`` (dead-reckoned poses, landmarks at their first sighting), an
        :class:`~slamedu.Estimate` (e.g. an EKF's, to start from a filter's answer), or an
        array ``x0`` of length 3T + 2M.
    wrap_residuals : bool
        Wrap the heading residual of the motion factors (the bearing residual is always
        wrapped). ``False`` reproduces the seed notebook, for teaching.
    progress : bool
        Show a tqdm bar for long solves.

    ``run(data)`` returns an :class:`~slamedu.Estimate` (``kind="smoother"``) with ``info``:

    - ``iterations``: outer iterations done; ``converged``: bool; ``stop_reason``: str
    - ``objective_history``: :math:`f = \tfrac12\lVert r\rVert^2` at the start and after every
      iteration (length ``iterations + 1``); ``lambda_history``: :math:`\lambda` used by each
      iteration's accepted (or last tried) step; ``n_rejected``: rejected LM trials
    - ``gradient_norm``: :math:`\lVert J^\top r\rVert_\infty` at the returned MAP
    - ``x``: the MAP vector (poses flattened, then landmarks); ``objective``: :math:`f(\hat x)`
    - ``log_posterior``: the unnormalised log posterior at the MAP, including Gaussian constants
    - ``optimise_s``, ``laplace_s``: seconds spent finding the MAP and computing the marginals
    """

    def __init__(self, model: SlamModel, max_iterations: int = 100, tolerance: float = 1e-8,
                 damping: str = "levenberg-marquardt", initial_lambda: float = 1e-4,
                 max_lambda_decrease: float = 3.0,
                 initial="dead-reckoning", wrap_residuals: bool = True, progress: bool = True):
        if not isinstance(model, SlamModel):
            raise TypeError(f"model: expected a SlamModel (e.g. scenario.model()), got {type(model).__name__}")
        self.model = model
        self.max_iterations = positive_int("max_iterations", max_iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)
        if damping not in DAMPINGS:
            raise ValueError(f"damping: unknown value {damping!r}, expected one of {list(DAMPINGS)}")
        self.damping = damping
        self.initial_lambda = positive_scalar("initial_lambda", initial_lambda)
        self.max_lambda_decrease = positive_scalar("max_lambda_decrease", max_lambda_decrease)
        if self.max_lambda_decrease < 1.0:
            raise ValueError(f"max_lambda_decrease: must be >= 1, got {max_lambda_decrease}")
        if isinstance(initial, str):
            if initial != "dead-reckoning":
                raise ValueError(f"initial: unknown value {initial!r}, expected 'dead-reckoning', "
                                 "an Estimate or an array x0")
        elif not isinstance(initial, Estimate):
            initial = finite_array("initial", initial, (None,))
        self.initial = initial
        self.wrap_residuals = bool(wrap_residuals)
        self.progress = bool(progress)

    # --- public -------------------------------------------------------------------
    def run(self, data: Dataset) -> Estimate:
        """The MAP path and map of ``data`` with their Laplace marginal covariances."""
        if not isinstance(data, Dataset):
            raise TypeError(f"data: expected a Dataset, got {type(data).__name__}")
        start = time.perf_counter()
        graph = FactorGraph(self.model, data, wrap_residuals=self.wrap_residuals)
        x, info, jacobian = self._optimise(graph, self._initial_x(graph))
        info["optimise_s"] = time.perf_counter() - start
        information = (jacobian.T @ jacobian).tocsr()  # the Gauss-Newton information at the MAP
        pose_covs, landmark_covs = laplace_marginals(information, graph.n_steps, graph.n_landmarks)
        info["laplace_s"] = time.perf_counter() - start - info["optimise_s"]
        poses, landmarks = graph.unpack(x)
        info["log_posterior"] = graph.log_normaliser - info["objective"]
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method="Gauss-Newton (Laplace)", kind="smoother",
                        runtime_s=time.perf_counter() - start, info=info)

    def information_matrix(self, data: Dataset, x) -> sparse.csr_matrix:
        r"""The Gauss-Newton information :math:`\Lambda = J^\top J` of ``data`` at ``x`` (sparse)."""
        graph = FactorGraph(self.model, data, wrap_residuals=self.wrap_residuals)
        return graph.information(self._check_x(graph, x, "x"))

    def laplace_covariance(self, data: Dataset, x) -> np.ndarray:
        r"""The full Laplace covariance :math:`\Lambda^{-1}` at ``x`` (or an Estimate's ``info["x"]``), dense.

        Only for small problems (at most ``DENSE_LIMIT`` unknowns): this is the joint
        covariance of every pose and landmark, e.g. to compare a full-rank variational fit.
        """
        if isinstance(x, Estimate):
            if "x" not in x.info:
                raise ValueError("x: this Estimate has no info['x']; pass a GaussNewtonSmoother estimate or a vector")
            x = x.info["x"]
        information = self.information_matrix(data, x)
        n = information.shape[0]
        if n > DENSE_LIMIT:
            raise ValueError(f"data: {n} unknowns is too many for a dense covariance (limit {DENSE_LIMIT}); "
                             "use the marginals in Estimate.pose_covs / landmark_covs")
        return np.linalg.inv(information.toarray())

    # --- the iteration --------------------------------------------------------------
    def _initial_x(self, graph: FactorGraph) -> np.ndarray:
        if isinstance(self.initial, str):
            return graph.initial_guess()
        if isinstance(self.initial, Estimate):
            est = self.initial
            if est.n_steps != graph.n_steps or est.n_landmarks != graph.n_landmarks:
                raise ValueError(f"initial: the Estimate has T={est.n_steps}, M={est.n_landmarks} but the "
                                 f"dataset has T={graph.n_steps}, M={graph.n_landmarks}")
            return graph.pack(est.poses, est.landmarks)
        return self._check_x(graph, self.initial, "initial")

    @staticmethod
    def _check_x(graph, x, name):
        x = finite_array(name, x, (None,))
        if len(x) != graph.n_vars:
            raise ValueError(f"{name}: expected a vector of 3T + 2M = {graph.n_vars} numbers "
                             f"(T={graph.n_steps}, M={graph.n_landmarks}), got {len(x)}")
        return x

    def _optimise(self, graph: FactorGraph, x: np.ndarray):
        x = x.copy()
        residuals = graph.residuals(x)
        objective = 0.5 * float(residuals @ residuals)
        _check_finite(objective, "the objective at the initial guess", 0)
        lam, growth = self.initial_lambda, 2.0
        lm = self.damping == "levenberg-marquardt"
        objectives, lambdas = [objective], []
        n_rejected, converged, reason = 0, False, "max_iterations reached"
        solver = _NormalEquations()
        bar = tqdm(range(self.max_iterations), desc="Gauss-Newton", delay=0.5, disable=not self.progress)
        for iteration in bar:
            jacobian = graph.jacobian(x)
            _check_finite(jacobian.data, "the Jacobian", iteration)
            hessian = (jacobian.T @ jacobian).tocsc()
            gradient = jacobian.T @ residuals
            if not np.any(gradient):
                converged, reason = True, "zero gradient"
                break
            scaling = np.maximum(hessian.diagonal(), 1e-12 * hessian.diagonal().max())
            while True:
                matrix = hessian + sparse.diags(lam * scaling, format="csc") if lm else hessian
                step = solver.solve(matrix, -gradient)
                trial = x + step
                trial_residuals = graph.residuals(trial)
                trial_objective = 0.5 * float(trial_residuals @ trial_residuals)
                if not lm:
                    _check_finite(trial_objective, "the objective", iteration + 1)
                    break
                predicted = 0.5 * float(step @ (lam * scaling * step - gradient))
                gain = (objective - trial_objective) / predicted if predicted > 0 else -1.0
                if np.isfinite(trial_objective) and gain > 0:
                    break
                n_rejected += 1
                lam, growth = lam * growth, growth * 2.0
                if lam > _MAX_LAMBDA:
                    break
            lambdas.append(lam if lm else 0.0)
            if lm and lam > _MAX_LAMBDA:
                converged, reason = True, "no step decreases the objective (at a minimum to rounding)"
                objectives.append(objective)
                break
            if lm:
                lam, growth = lam * max(1.0 / self.max_lambda_decrease, 1.0 - (2.0 * gain - 1.0) ** 3), 2.0
            decrease = objective - trial_objective
            x, residuals, objective = trial, trial_residuals, trial_objective
            objectives.append(objective)
            bar.set_postfix(objective=f"{objective:.6g}", refresh=False)
            if abs(decrease) <= self.tolerance * objective:
                converged, reason = True, "relative decrease below tolerance"
                break
            if np.linalg.norm(step) <= self.tolerance * (np.linalg.norm(x) + self.tolerance):
                converged, reason = True, "relative step below tolerance"
                break
        bar.close()
        if not converged:
            warnings.warn(f"GaussNewtonSmoother: not converged in {self.max_iterations} iterations "
                          f"(objective {objective:.6g}); raise max_iterations or start from a filter's "
                          "estimate (initial=EKFSLAM(model).run(data))", RuntimeWarning, stacklevel=3)
        jacobian = graph.jacobian(x)
        gradient = jacobian.T @ residuals
        info = {
            "iterations": len(objectives) - 1, "converged": converged, "stop_reason": reason,
            "objective_history": np.array(objectives), "lambda_history": np.array(lambdas),
            "n_rejected": n_rejected, "gradient_norm": float(np.abs(gradient).max()),
            "x": x, "objective": objective,
        }
        return x, info, jacobian


def _check_finite(values, what, iteration):
    if not np.all(np.isfinite(values)):
        raise FloatingPointError(
            f"GaussNewtonSmoother diverged: {what} is not finite at iteration {iteration}. Hint: a "
            "landmark may sit on top of a pose that sees it (range 0), or the initial guess is far "
            "off; start from a filter's estimate (initial=EKFSLAM(model).run(data)) and keep "
            "damping='levenberg-marquardt'")
