r"""The iteration of :class:`~slamedu.estimators.smoothers.gauss_newton.GaussNewtonSmoother`: steps and the stopping rule.

At the current :math:`x` the factor graph is linearised (:meth:`FactorGraph.linearise`: residual
:math:`r`, Jacobian :math:`J`, IRLS-weighted under a robust loss), giving the gradient
:math:`g = J^\top r`, the Gauss-Newton matrix :math:`H = J^\top J` and the quadratic model
:math:`m(p) = f + g^\top p + \tfrac12 \lVert J p\rVert^2`. Then:

**The stopping rule** (tested before every step, and at the returned point). Converged means both

* the *scaled gradient* :math:`\max_i |g_i| / \sqrt{H_{ii}}` is at most ``gradient_tolerance``
  (each coordinate's own Newton step would gain at most half its square), and
* the *predicted decrease* of the full Gauss-Newton step, :math:`\tfrac12 g^\top H^{-1} g`, is at
  most ``tolerance`` times :math:`\max(f, 1)`.

Anything else ends with ``converged=False`` and a ``stop_reason`` saying what is left to gain.

**Steps** (``strategy``):

* ``"dogleg"`` (Powell): one factorisation per iteration. The step is the Gauss-Newton step
  :math:`p_{GN} = -H^{-1} g` if it fits in the trust region :math:`\lVert D p\rVert \le \Delta`
  (:math:`D = \operatorname{diag}(H)^{1/2}`), else the Cauchy point (the model's minimum along the
  scaled steepest descent) if that is already outside, else the point where the segment between
  them leaves the region. With :math:`\rho` = actual / predicted decrease, the step is taken when
  :math:`\rho > 0`; :math:`\Delta` shrinks to a quarter of the step when :math:`\rho < 1/4` and
  grows to at least three steps when :math:`\rho > 3/4`. A rejected step costs a residual
  evaluation, not a factorisation.
* ``"levenberg-marquardt"``: :math:`(H + \lambda D^2) p = -g`, refactorised for each
  :math:`\lambda`; taken when :math:`\rho > 0`, then
  :math:`\lambda \leftarrow \lambda \max(1/c, 1 - (2\rho - 1)^3)` (Nielsen,
  :math:`c` = ``max_lambda_decrease``), else :math:`\lambda` grows (2, 4, 8, ... times).
* ``"none"``: plain Gauss-Newton, every step taken (exact in one step on a linear-Gaussian problem).

**Reusing a factorisation** (``reuse_factorisation``, dogleg and plain Gauss-Newton, problems above
the dense limit). Factorising :math:`H` costs the :math:`O(TM^2)` landmark Schur complement; from
one iteration to the next :math:`H` changes little once the steps are small. So the step
:math:`H p = -g` is first sought by conjugate gradients preconditioned with the last
factorisation :math:`\tilde H`: each iteration is one product :math:`J^\top (J v)` and one solve
with :math:`\tilde H` (banded, :math:`O(T + K)`), and they converge in a few iterations when
:math:`\tilde H^{-1} H \approx I`. They stop when the residual's :math:`\tilde H^{-1}`-norm is
``CG_TOLERANCE`` times the right-hand side's (the step is then exact to about that fraction in
the energy norm, which changes the predicted decrease by its square); if they do not within
``MAX_CG_ITERATIONS``, :math:`H` is factorised and the step is exact. This is inexact
Gauss-Newton: the iterates are those of exact Gauss-Newton up to the CG error. The stopping rule
is never judged on a CG step: a point that passes it on one is factorised and tested again, so
the returned MAP always has its own factorisation (which the Laplace step uses).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from tqdm import tqdm

from ...linalg.cg import CG_TOLERANCE, MAX_CG_ITERATIONS, preconditioned_cg
from ...validation import all_finite


STRATEGIES = ("dogleg", "levenberg-marquardt", "none")


#: Above this damping (LM) no step decreases the objective any more: the iteration has stalled.
MAX_LAMBDA = 1e16
#: Below this trust radius (dogleg, relative to the scaled size of x) the iteration has stalled.
MIN_RADIUS = 1e-12


@dataclass(frozen=True)
class Settings:
    """How :func:`optimise` iterates (the options of :class:`GaussNewtonSmoother`, which documents
    each one; these defaults are its defaults)."""

    strategy: str = "dogleg"
    tolerance: float = 1e-8
    gradient_tolerance: float = 1e-3
    max_iterations: int = 100
    initial_lambda: float = 1e-6
    max_lambda_decrease: float = 10.0
    initial_radius: float | None = None
    reuse_factorisation: bool = True
    max_cg_iterations: int = MAX_CG_ITERATIONS
def diverged(what, iteration):
    return FloatingPointError(
        f"GaussNewtonSmoother diverged: {what} is not finite at iteration {iteration}. Hint: a "
        "landmark may sit on top of a pose that sees it (range 0), or the initial guess is far "
        "off; start from a filter's estimate (run(data, initial=EKFSLAM(model).run(data))) and keep "
        "strategy='dogleg' or 'levenberg-marquardt'")


class _Point:
    """Everything the iteration needs at one x: objective, gradient, the Gauss-Newton step."""

    def __init__(self, graph, structure, x, iteration, residuals=None):
        self.x = x
        # Small problems (the seed world) in dense numpy, H summed factor by factor: forming the
        # sparse J and J^T J would cost more than the arithmetic.
        self.dense = structure.uses_dense()
        if self.dense:
            self.objective, self.residuals, self.gradient, self._hessian = graph.normal_equations(x, residuals)
            self.jacobian, values, diagonal = None, self._hessian, np.diagonal(self._hessian)
        else:
            self._raw_residuals = graph.residuals(x) if residuals is None else residuals
            self.objective, self.residuals, self.jacobian = graph.linearise(x, self._raw_residuals)
            self._hessian, values = None, self.jacobian.data
        if not np.isfinite(self.objective):
            raise diverged("the objective", iteration)
        if not all_finite(values):
            raise diverged("the Jacobian", iteration)
        if not self.dense:
            self.gradient = self.jacobian.T @ self.residuals
            # diag(J^T J) without forming J^T J: the column sums of J's squares.
            diagonal = np.bincount(self.jacobian.indices, weights=values ** 2, minlength=len(x))
        self.scale = np.sqrt(np.maximum(diagonal, 1e-12 * max(diagonal.max(), 1e-300))) if len(x) else diagonal
        self.scaled_gradient = float(np.abs(self.gradient / self.scale).max()) if len(x) else 0.0
        self.structure, self.graph = structure, graph
        self.factor = None
        self.gn_step = None
        self.predicted = np.inf
        self.cg_iterations = 0
        self.by_cg = False  # the step in gn_step came from conjugate gradients

    def curvature(self, v):
        """:math:`\\lVert J v\\rVert^2 = v^\\top H v`."""
        if self.dense:
            return float(v @ self._hessian @ v)
        jv = self.jacobian @ v
        return float(jv @ jv)

    @property
    def hessian(self):
        """The Gauss-Newton matrix :math:`H = J^\\top J` (sparse CSR), formed when first needed."""
        if self.dense:  # row-major non-zeros are CSR's order: built directly (scipy's converter is slower)
            rows, cols = np.nonzero(self._hessian)
            indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=len(self.x)))])
            return sparse.csr_matrix((self._hessian[rows, cols], cols, indptr), shape=self._hessian.shape)
        if self._hessian is None:
            self._hessian = (self.jacobian.T @ self.jacobian).tocsr()
        return self._hessian

    def newton(self, preconditioner=None, max_cg_iterations=MAX_CG_ITERATIONS):
        """The Gauss-Newton step :math:`-H^{-1} g` (once). With ``preconditioner`` (an earlier point's
        factor) it is first sought by preconditioned conjugate gradients; if they do not reach
        ``CG_TOLERANCE`` in ``max_cg_iterations``, H is factorised here."""
        if self.gn_step is None and preconditioner is not None:
            jac = self.jacobian  # (a factorisation is reused only above the dense limit: J is sparse here)
            step, iterations, ok = preconditioned_cg(lambda v: jac.T @ (jac @ v), -self.gradient, preconditioner.solve,
                                        CG_TOLERANCE, max_cg_iterations)
            self.cg_iterations = iterations
            if ok:
                self.gn_step, self.by_cg = step, True
                self.predicted = 0.5 * float(-self.gradient @ step)
        if self.gn_step is None:
            self.factorise()
        return self.gn_step

    def factorise(self):
        """Factorise H at this point and take the exact Gauss-Newton step (replacing a CG one)."""
        if self.factor is None:
            if self.dense:  # straight to the dense Cholesky: H = J^T J is ours, checked finite above
                self.factor = self.structure.factorize_dense(self._hessian, finite=True,
                                                             lower=self._envelope_factor(self._hessian))
            elif hasattr(self.graph, "information_blocks"):  # summed factor by factor into the factor's storage
                motion, obs = self.graph.information_blocks(self.x, self._raw_residuals)
                self.factor = self.structure.factorize_blocks(motion, obs, self.graph.prior_scale ** 2)
            else:
                self.factor = self.structure.factorize(self.hessian)
            self.gn_step, self.by_cg = -self.factor.solve(self.gradient), False
            self.predicted = 0.5 * float(-self.gradient @ self.gn_step)
        return self.factor

    def shifted(self, shift):
        """The factorisation of :math:`H + \\mathrm{diag}(\\text{shift})` (Levenberg-Marquardt's system)."""
        if self.dense:
            matrix = self._hessian.copy()
            matrix[np.diag_indices_from(matrix)] += shift
            return self.structure.factorize_dense(matrix, lower=self._envelope_factor(matrix))
        return self.structure.factorize(self.hessian, shift=shift)

    def _envelope_factor(self, matrix):
        """L of a dense ``matrix`` from the graph's compiled envelope Cholesky (the fused small-problem
        graph), or None: then LAPACK's dense Cholesky factorises it."""
        lower_factor = getattr(self.graph, "lower_factor", None)
        return None if lower_factor is None else lower_factor(matrix)

    def model_decrease(self, step):
        return -float(self.gradient @ step) - 0.5 * self.curvature(step)

    def converged(self, tolerance, gradient_tolerance, preconditioner=None, max_cg_iterations=MAX_CG_ITERATIONS):
        if self.scaled_gradient > gradient_tolerance:
            return False
        self.newton(preconditioner, max_cg_iterations)
        passed = self.predicted <= tolerance * max(self.objective, 1.0)
        if passed and self.factor is None:
            # Only an exact step may say "converged" (and the Laplace step needs H factorised here).
            self.factorise()
            passed = self.predicted <= tolerance * max(self.objective, 1.0)
        return passed


def optimise(graph, structure, x, settings: Settings, progress=True, align=None):
    """Minimise ``graph.objective`` from ``x``: ``(point at the answer, info)``; see the module docstring.

    ``align``: None, or a map ``x -> x'`` along directions the objective is almost flat in (the rigid
    motion of the whole solution, :func:`~slamedu.estimators.smoothers.gauge.rigid_alignment`), tried at
    the start and after each step taken; its point replaces the step's when its objective is lower
    (``info["n_aligned"]`` counts those)."""
    strategy = settings.strategy
    tol, gtol = settings.tolerance, settings.gradient_tolerance
    max_iterations = settings.max_iterations
    lam, growth = settings.initial_lambda, 2.0
    radius = settings.initial_radius
    # Reuse the last factorisation as a preconditioner (dogleg and plain Gauss-Newton; LM's shifted
    # systems are refactorised; small problems are cheaper to refactorise than to iterate on).
    reuse = (settings.reuse_factorisation and strategy != "levenberg-marquardt"
             and not structure.uses_dense())
    last_factor, cg_steps, cg_iterations, n_aligned = None, 0, 0, 0
    x = np.array(x, dtype=float)
    residuals = None
    if align is not None:
        x, residuals, moved = _aligned(graph, align, x, graph.residuals(x))
        n_aligned += moved
    point = _Point(graph, structure, x, 0, residuals)
    objectives, lambdas, radii = [point.objective], [], []
    n_rejected, first_count = 0, structure.n_factorisations
    converged, reason = False, ""
    bar = tqdm(total=max_iterations, desc="Gauss-Newton", delay=0.5) if progress else None  # (no setup cost otherwise)
    for iteration in range(max_iterations + 1):
        if point.converged(tol, gtol, last_factor, settings.max_cg_iterations):
            converged = True
            reason = (f"converged: scaled gradient {point.scaled_gradient:.2g} <= {gtol:g} and predicted "
                      f"decrease {point.predicted:.2g} <= {tol:g} x max(objective, 1)")
            break
        if iteration == max_iterations:
            reason = (f"max_iterations reached ({max_iterations}): the scaled gradient is still "
                      f"{point.scaled_gradient:.3g} (tolerance {gtol:g}); raise max_iterations or start from "
                      "a filter's estimate (run(data, initial=EKFSLAM(model).run(data)))")
            break
        stalled = False
        if strategy == "none":
            step = point.newton(last_factor, settings.max_cg_iterations)
            trial_x = point.x + step
            trial_residuals = graph.residuals(trial_x)
            trial_objective = graph.objective_of(trial_residuals)
            if not np.isfinite(trial_objective):
                raise diverged("the objective", iteration + 1)
            lambdas.append(0.0)
        elif strategy == "dogleg":
            gn = point.newton(last_factor, settings.max_cg_iterations)
            d = point.scale
            q_gn = np.linalg.norm(d * gn)
            if radius is None:
                radius = q_gn  # first try the full Gauss-Newton step
            g_scaled = point.gradient / d
            alpha = float(g_scaled @ g_scaled) / max(point.curvature(g_scaled / d), 1e-300)
            q_sd = -alpha * g_scaled
            while True:
                step = _dogleg(d * gn, q_gn, q_sd, g_scaled, radius) / d if q_gn > radius else gn
                size = min(q_gn, radius)
                predicted = point.model_decrease(step)
                trial_x = point.x + step
                trial_residuals = graph.residuals(trial_x)
                trial_objective = graph.objective_of(trial_residuals)
                gain = (point.objective - trial_objective) / predicted if predicted > 0 else -1.0
                if not np.isfinite(gain):
                    gain = -1.0
                if gain < 0.25:
                    radius = 0.25 * size
                elif gain > 0.75:
                    radius = max(radius, 3.0 * size)
                if gain > 0:
                    break
                n_rejected += 1
                if radius < MIN_RADIUS * (1.0 + np.linalg.norm(d * point.x)):
                    stalled = True
                    reason = (f"stalled: the trust region shrank to {radius:.3g} without a decrease of the "
                              f"objective; the scaled gradient is {point.scaled_gradient:.3g} (tolerance {gtol:g}). "
                              "The objective is not smooth or not finite nearby; start from a filter's estimate")
                    break
            lambdas.append(0.0)
            radii.append(radius)
        else:  # Levenberg-Marquardt
            while True:
                factor = point.shifted(lam * point.scale ** 2)
                step = -factor.solve(point.gradient)
                predicted = point.model_decrease(step)
                trial_x = point.x + step
                trial_residuals = graph.residuals(trial_x)
                trial_objective = graph.objective_of(trial_residuals)
                gain = (point.objective - trial_objective) / predicted if predicted > 0 else -1.0
                if np.isfinite(gain) and gain > 0:
                    break
                n_rejected += 1
                lam, growth = lam * growth, growth * 2.0
                if lam > MAX_LAMBDA:
                    stalled = True
                    reason = (f"stalled: the damping grew to lambda={lam:.3g} without a decrease of the objective; "
                              f"the scaled gradient is {point.scaled_gradient:.3g} (tolerance {gtol:g}). "
                              "Try strategy='dogleg' or start from a filter's estimate")
                    break
            lambdas.append(lam)
            if not stalled:
                lam, growth = lam * max(1.0 / settings.max_lambda_decrease, 1.0 - (2.0 * gain - 1.0) ** 3), 2.0
        if stalled:
            objectives.append(point.objective)
            break
        if point.factor is not None and reuse:
            last_factor = point.factor
        cg_steps += point.by_cg
        cg_iterations += point.cg_iterations
        if align is not None:
            trial_x, trial_residuals, moved = _aligned(graph, align, trial_x, trial_residuals)
            n_aligned += moved
        point = _Point(graph, structure, trial_x, iteration + 1, trial_residuals)
        objectives.append(point.objective)
        if progress:
            bar.update()
            bar.set_postfix(objective=f"{point.objective:.6g}", refresh=False)
    if bar is not None:
        bar.close()
    point.factorise()  # the Laplace approximation needs H factorised at the answer
    cg_iterations += point.cg_iterations
    info = {
        "iterations": len(objectives) - 1, "converged": converged, "stop_reason": reason,
        "strategy": strategy, "objective_history": np.array(objectives), "lambda_history": np.array(lambdas),
        "n_rejected": n_rejected, "n_factorisations": structure.n_factorisations - first_count,
        "n_cg_steps": cg_steps, "cg_iterations": cg_iterations, "n_aligned": n_aligned,
        "gradient_norm": float(np.abs(point.gradient).max()) if len(point.x) else 0.0,
        "scaled_gradient": point.scaled_gradient, "predicted_decrease": point.predicted,
        "x": point.x, "objective": point.objective,
    }
    if strategy == "dogleg":
        info["radius_history"] = np.array(radii)
    return point, info


def _aligned(graph, align, x, residuals):
    """``(x, residuals, moved)``: ``align(x)`` and its residuals if its objective is below that of ``x``, else ``x``."""
    candidate = align(x)
    if candidate is x:
        return x, residuals, False
    candidate_residuals = graph.residuals(candidate)
    if graph.objective_of(candidate_residuals) < graph.objective_of(residuals):
        return candidate, candidate_residuals, True
    return x, residuals, False


def _dogleg(q_gn_vec, q_gn, q_sd, g_scaled, radius):
    """The scaled dogleg point on the trust region's boundary (the full step is outside it)."""
    q_sd_norm = np.linalg.norm(q_sd)
    if q_sd_norm >= radius:
        return -(radius / np.linalg.norm(g_scaled)) * g_scaled
    b = q_gn_vec - q_sd
    ab, bb = float(q_sd @ b), float(b @ b)
    tau = (-ab + np.sqrt(ab * ab + bb * (radius * radius - q_sd_norm * q_sd_norm))) / bb
    return q_sd + tau * b
