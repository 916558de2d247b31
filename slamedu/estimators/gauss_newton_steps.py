r"""The iteration of :class:`~slamedu.estimators.gauss_newton.GaussNewtonSmoother`: steps and the stopping rule.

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
"""
from __future__ import annotations

import numpy as np
from tqdm import tqdm

STRATEGIES = ("dogleg", "levenberg-marquardt", "none")
#: Above this damping (LM) no step decreases the objective any more: the iteration has stalled.
MAX_LAMBDA = 1e16
#: Below this trust radius (dogleg, relative to the scaled size of x) the iteration has stalled.
MIN_RADIUS = 1e-12


def diverged(what, iteration):
    return FloatingPointError(
        f"GaussNewtonSmoother diverged: {what} is not finite at iteration {iteration}. Hint: a "
        "landmark may sit on top of a pose that sees it (range 0), or the initial guess is far "
        "off; start from a filter's estimate (run(data, initial=EKFSLAM(model).run(data))) and keep "
        "strategy='dogleg' or 'levenberg-marquardt'")


class _Point:
    """Everything the iteration needs at one x: objective, gradient, Gauss-Newton matrix, factor."""

    def __init__(self, graph, structure, x, iteration):
        self.x = x
        self.objective, self.residuals, self.jacobian = graph.linearise(x)
        if not np.isfinite(self.objective):
            raise diverged("the objective", iteration)
        if not np.all(np.isfinite(self.jacobian.data)):
            raise diverged("the Jacobian", iteration)
        self.gradient = self.jacobian.T @ self.residuals
        self.hessian = (self.jacobian.T @ self.jacobian).tocsr()
        diagonal = self.hessian.diagonal()
        self.scale = np.sqrt(np.maximum(diagonal, 1e-12 * max(diagonal.max(), 1e-300)))
        self.scaled_gradient = float(np.abs(self.gradient / self.scale).max()) if len(x) else 0.0
        self.structure = structure
        self.factor = None
        self.gn_step = None
        self.predicted = np.inf

    def newton(self):
        """Factorise H and take the Gauss-Newton step (once)."""
        if self.factor is None:
            self.factor = self.structure.factorize(self.hessian)
            self.gn_step = -self.factor.solve(self.gradient)
            self.predicted = 0.5 * float(-self.gradient @ self.gn_step)
        return self.gn_step

    def model_decrease(self, step):
        jp = self.jacobian @ step
        return -float(self.gradient @ step) - 0.5 * float(jp @ jp)

    def converged(self, tolerance, gradient_tolerance, need_newton=True):
        if self.scaled_gradient > gradient_tolerance:
            return False
        if need_newton:
            self.newton()
        return self.predicted <= tolerance * max(self.objective, 1.0)


def optimise(graph, structure, x, config, progress=True):
    """Minimise ``graph.objective`` from ``x``: ``(point at the answer, info)``; see the module docstring."""
    strategy = config["strategy"]
    tol, gtol = config["tolerance"], config["gradient_tolerance"]
    max_iterations = config["max_iterations"]
    lam, growth = config["initial_lambda"], 2.0
    radius = config["initial_radius"]
    point = _Point(graph, structure, np.array(x, dtype=float), 0)
    objectives, lambdas, radii = [point.objective], [], []
    n_rejected, first_count = 0, structure.n_factorisations
    converged, reason = False, ""
    bar = tqdm(total=max_iterations, desc="Gauss-Newton", delay=0.5, disable=not progress)
    for iteration in range(max_iterations + 1):
        if point.converged(tol, gtol):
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
            step = point.newton()
            trial_x = point.x + step
            trial_objective = graph.objective(trial_x)
            if not np.isfinite(trial_objective):
                raise diverged("the objective", iteration + 1)
            lambdas.append(0.0)
        elif strategy == "dogleg":
            gn = point.newton()
            d = point.scale
            q_gn = np.linalg.norm(d * gn)
            if radius is None:
                radius = q_gn  # first try the full Gauss-Newton step
            g_scaled = point.gradient / d
            jg = point.jacobian @ (g_scaled / d)
            alpha = float(g_scaled @ g_scaled) / max(float(jg @ jg), 1e-300)
            q_sd = -alpha * g_scaled
            while True:
                step = _dogleg(d * gn, q_gn, q_sd, g_scaled, radius) / d if q_gn > radius else gn
                size = min(q_gn, radius)
                predicted = point.model_decrease(step)
                trial_x = point.x + step
                trial_objective = graph.objective(trial_x)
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
                factor = structure.factorize(point.hessian, shift=lam * point.scale ** 2)
                step = -factor.solve(point.gradient)
                predicted = point.model_decrease(step)
                trial_x = point.x + step
                trial_objective = graph.objective(trial_x)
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
                lam, growth = lam * max(1.0 / config["max_lambda_decrease"], 1.0 - (2.0 * gain - 1.0) ** 3), 2.0
        if stalled:
            objectives.append(point.objective)
            break
        point = _Point(graph, structure, trial_x, iteration + 1)
        objectives.append(point.objective)
        bar.update()
        bar.set_postfix(objective=f"{point.objective:.6g}", refresh=False)
    bar.close()
    if point.factor is None:
        point.newton()  # the Laplace approximation needs H factorised at the answer
    info = {
        "iterations": len(objectives) - 1, "converged": converged, "stop_reason": reason,
        "strategy": strategy, "objective_history": np.array(objectives), "lambda_history": np.array(lambdas),
        "n_rejected": n_rejected, "n_factorisations": structure.n_factorisations - first_count,
        "gradient_norm": float(np.abs(point.gradient).max()) if len(point.x) else 0.0,
        "scaled_gradient": point.scaled_gradient, "predicted_decrease": point.predicted,
        "x": point.x, "objective": point.objective,
    }
    if strategy == "dogleg":
        info["radius_history"] = np.array(radii)
    return point, info


def _dogleg(q_gn_vec, q_gn, q_sd, g_scaled, radius):
    """The scaled dogleg point on the trust region's boundary (the full step is outside it)."""
    q_sd_norm = np.linalg.norm(q_sd)
    if q_sd_norm >= radius:
        return -(radius / np.linalg.norm(g_scaled)) * g_scaled
    b = q_gn_vec - q_sd
    ab, bb = float(q_sd @ b), float(b @ b)
    tau = (-ab + np.sqrt(ab * ab + bb * (radius * radius - q_sd_norm * q_sd_norm))) / bb
    return q_sd + tau * b
