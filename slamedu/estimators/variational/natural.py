r"""The natural-gradient optimizer of :class:`~slamedu.estimators.variational.smoother.VariationalSmoother`
(``optimizer="natural"``; the equations are in that module's docstring).

:func:`fit_natural` runs the phases: phase 1 at the mean only (the quadratic model's ELBO, Gauss-Newton steps),
then for the mean field phase 2 on fixed antithetic samples (:func:`natural_phase`, one step per iteration
with backtracking on its length) and for the structured and full-rank families exactly sparse Gaussian VI
(:func:`~slamedu.estimators.variational.gaussian_vi.fit_gaussian_vi`). :func:`evaluate` is one evaluation of
the ELBO and of what a step needs (the log joint by :func:`.log_joint.log_joint_and_grad`).
Each function takes the smoother whose settings it reads (``n_samples``, ``tolerance``, ``seed``, ``device``, ...).

Why the mean field's phase 2 took more iterations on longer runs, and the jump that cuts them. Each plain
iteration updates the precision (to the Stein estimate of :math:`\mathbb E_q[-\nabla^2\log p]`'s diagonal at the
mean), then takes the mean's Gauss-Newton step at that precision: block-coordinate ascent, which is slow along a
direction where the mean and the precision are coupled. On long circuits that direction is the whole map and path
turning about the start (at T = 32,000, M = 100: every heading moves 0.003 rad an iteration, poses far from the
start 0.1 m): turning the map moves the x/y split of each coordinate's information and so the mean field's
entropy, which the precision follows an iteration late; only the first motion factor resists it. The steps then
form a geometric sequence: consecutive changes of (mean in q's standard deviations, log precision) have cosine
1.000 and a fixed ratio (0.84 at T = 32,000, M = 100; ELBO gains falling by 0.87 an iteration at T = 10^5,
M = 1000, where the plain iteration took 4 + 18). The sampled phase therefore jumps along it
(:func:`extrapolation`, a SQUAREM-style step) when two consecutive steps allow, runs one plain iteration from
the jump, and keeps the result only if it ends above the ELBO it left; the stopping test is passed by a plain
iteration only, so the optimum is the plain iteration's fixed point. Measured from the same starts: 4 + 15 -> 4 + 9
iterations at T = 32,000, M = 100 (ELBO 651834.605 -> 651834.679); 4 + 18 -> 4 + 6 at T = 10^5, M = 1000 (ELBO
3462184.42 -> 3462185.03); the seed world's matched model (lesson 5), ratio 0.98: 15 + 107 -> 15 + 50, and the
plain iteration had stopped with its path up to 0.51 m (42 of q's standard deviations) from the optimum that a
400-iteration run with jumps confirms (the jumps end within 0.3 mm of it; ELBO -16.0200 -> -15.9981). Short
circuits that converge in three or four steps have no two steps that qualify; MR.CLAM robot 3 (lesson 8): 22 -> 24
iterations, ELBO 9251.639 -> 9251.709, the path moved 0.24 mm at most. The line search also gives up once a step's linear gain is below the stopping tolerance: at
T = 30,000, M = 1000 its last step had halved 17 times for a gain of -6e-7 nats (5 sampled evaluations, not 19).
On the long-run path (the smoother's ``long_run``, runs of more than 5000 steps: no lesson's) the mean field's
iteration takes the precision update and the mean step together, judged by one sampled evaluation
(:func:`_iteration`'s ``fast``), and its mean steps by conjugate gradients on the last factorisation
(:meth:`~slamedu.estimators.variational.families.MeanField.mean_step`); docs/theory/variational.md, "Long runs",
has what it costs and where both paths stop. Ruled out before (T = 8,000): the sample count (16 / 32 / 64: 7 / 5 / 5 iterations, the same rate); the
control variate's :math:`J^\top J` at the moving mean; a longer mean step at a fixed precision (it lowers the
ELBO at that precision: the gain is in the precision's response).
"""
from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
from tqdm import tqdm

from ...factors import FactorGraph
from .diverged import DIVERGED_HINT, VariationalDiverged
from .families import GaussianFamily, Structured
from .gaussian_vi import FactorExpectations, fit_gaussian_vi
from .log_joint import log_joint_and_grad

def evaluate(smoother, graph: FactorGraph, family: GaussianFamily, eps: np.ndarray, jacobian=None, jtj=None,
             at_mean=None):
    """Everything one natural step needs at the family's current (mean, precision); None if non-finite.

    ``jacobian``, ``jtj``: the Jacobian and Gauss-Newton matrix at this mean, when already known; ``at_mean``:
    :meth:`~slamedu.factors.FactorGraph.linearise` at this mean, when known (phase 1 reads its objective and
    gradient from it)."""
    if jacobian is None:
        with np.errstate(over="ignore", invalid="ignore"):
            at_mean = graph.linearise(family.mean)  # (objective, r, J), IRLS-weighted under a robust loss
        jacobian = at_mean[2]
        jtj = (jacobian.T @ jacobian).tocsr()
    if eps.any():
        delta = family.offsets(eps)
        log_joint, grads = log_joint_and_grad(graph, family.mean + delta, smoother.dtype, smoother.device)
    else:  # phase 1, at the mean: log p and its gradient -J^T r in numpy, no autograd needed
        delta = np.zeros_like(eps)
        with np.errstate(over="ignore", invalid="ignore"):
            objective, residuals, weighted = at_mean if at_mean is not None else graph.linearise(family.mean)
            log_joint = np.array([graph.log_normaliser - objective])
            grads = -(weighted.T @ residuals)[None]
    if not (np.all(np.isfinite(log_joint)) and np.all(np.isfinite(grads))):
        return None
    jtj_delta = (jtj @ delta.T).T  # once: the control variate and the curvature update's corrections share it
    elbo = log_joint.mean() + family.quadratic_control(delta, eps, jtj, jtj_delta) + family.entropy()
    if not np.isfinite(elbo):
        return None
    return SimpleNamespace(elbo=float(elbo), grad=grads.mean(0), jacobian=jacobian, jtj=jtj, delta=delta,
                           corrections=grads + jtj_delta, at_mean=at_mean)

def fit_natural(smoother, graph: FactorGraph, family: GaussianFamily):
    rng = np.random.default_rng(smoother.seed)
    half = rng.standard_normal((smoother.n_samples // 2, graph.n_vars))
    sampled = np.vstack([half, -half])  # antithetic: odd terms of the Taylor expansion cancel exactly
    history, phases, iterations = [], [], 0
    bar = tqdm(total=smoother.max_iterations, desc=f"VI {smoother.family}", delay=0.5, disable=not smoother.progress)
    # Phase 1 evaluates at the mean only (one zero "sample"): the ELBO of the local quadratic
    # model, whose steps are Gauss-Newton steps, cheap while the mean is far away. Phase 2 then
    # fits the sampled (exact) ELBO from there; phase 1 stops at a looser tolerance, as phase 2 moves the mean.
    fit_info, evaluations = {}, []
    if smoother.family == "mean-field":  # its expectations by samples
        phases_to_run = [(np.zeros((1, graph.n_vars)), 100 * smoother.tolerance), (sampled, smoother.tolerance)]
    else:  # phase 1 only brings the mean near the optimum; exactly sparse GVI does the rest
        phases_to_run = [(np.zeros((1, graph.n_vars)), 100 * smoother.tolerance)]
    cpu = time.process_time()
    trace = []  # the sampled phase's accepted steps (the mean field's): (length, gain, predicted)
    for eps, tolerance in phases_to_run:
        sampled_phase = bool(eps.any())
        done, converged, evaluated, jumps = natural_phase(
            smoother, graph, family, eps, history, bar, smoother.max_iterations - iterations, tolerance,
            trace if sampled_phase else None, extrapolate=sampled_phase and smoother.extrapolate,
            fast=sampled_phase and family.long_run)
        if sampled_phase:
            fit_info.update(extrapolated=jumps, factorisations=family.factorisations, cg_steps=family.cg_steps)
        iterations += done
        phases.append(done)
        evaluations.append(evaluated)
        if len(phases) == 1:
            phase1_cpu = time.process_time() - cpu
    if smoother.family != "mean-field":  # exactly sparse (or dense) Gaussian VI, by cubature
        expectations = FactorExpectations(graph, device=smoother.device, dtype=smoother.dtype)
        if isinstance(family, Structured):
            family.structure = expectations.structure  # one factorisation per precision, marginals included
        try:
            done, converged, fit_info = fit_gaussian_vi(
                graph, family, expectations, history, smoother.max_iterations - iterations, smoother.tolerance, bar)
        except FloatingPointError as error:
            bar.close()
            raise VariationalDiverged(f"{error}; {DIVERGED_HINT}") from None
        iterations += done
        phases.append(done)
    bar.close()
    if smoother.family == "mean-field":
        steps = np.asarray(trace, dtype=float).reshape(-1, 3)
        fit_info.update(step_lengths=steps[:, 0], gain_history=steps[:, 1], predicted_gains=tuple(steps[:, 2]))
    # CPU time of this process (less sensitive to other jobs than the wall clock), phase 1's and the rest's
    fit_info["phase_cpu_s"] = {"phase1_cpu_s": phase1_cpu, "phase2_cpu_s": time.process_time() - cpu - phase1_cpu}
    # history[:sampled_from] is phase 1 (the quadratic model at the mean), the rest the ELBO itself
    sampled_from = phases[0] + 1 if len(phases) > 1 else len(history)
    return history, iterations, converged, {"evaluations": tuple(evaluations), **fit_info}, sampled_from

#: The mean field's phase-2 extrapolation (:func:`extrapolation`, see the module docstring): two consecutive
#: steps must point the same way (cosine at least this) and shrink by a ratio in this range.
EXTRAPOLATION_ALIGNMENT = 0.99
EXTRAPOLATION_RATIOS = (0.5, 0.995)  # below: the plain iteration converges fast; above: at most 398 steps ahead
#: The jumps tried in turn, in geometric remainders rho / (1 - rho) of the last step (see :func:`extrapolation`).
EXTRAPOLATION_FACTORS = (2.0, 1.0)


def natural_phase(smoother, graph, family, eps, history, bar, budget, tolerance, trace=None, extrapolate=False,
                  fast=False):
    """One phase of natural steps on the fixed ``eps``; ``trace`` (a list) gets ``(length, gain, predicted)``
    of every accepted step. ``extrapolate`` (the mean field's sampled phase): try the jump of
    :func:`extrapolation` where the last two iterations allow it. Returns ``(iterations, converged,
    evaluations, extrapolated)``, the last the iterations (1-based) whose jump was kept. ``fast``: the iterations
    of :func:`_iteration` with ``fast`` (the mean field's sampled phase on long runs)."""
    current, evaluated = evaluate(smoother, graph, family, eps), 1  # evaluated: calls of _evaluate
    if current is None:
        raise VariationalDiverged(f"the ELBO is not finite at the initial guess; {DIVERGED_HINT}")
    history.append(current.elbo)
    converged, iteration, steps, extrapolated = False, 0, [], []
    for iteration in range(1, budget + 1):
        before = family.snapshot()
        step = None
        for jump in (extrapolation(family, steps) if extrapolate else ()):
            # jump, then one plain iteration from there; kept only if it ends above `current`
            steps.clear()
            step, evaluations = _from_jump(smoother, graph, family, eps, jump, current, tolerance, fast)
            evaluated += evaluations
            if step is not None:  # the plain step from the jump starts the next pair
                extrapolated.append(iteration)
                steps.append((family.mean - jump[0], np.log(family.precision / jump[1])))
                break
            family.restore(before)
        if step is None:
            step = _iteration(smoother, graph, family, eps, current, tolerance, fast)
            evaluated += step.evaluated
            if step.accepted is not None and extrapolate:
                steps.append((family.mean - before[0], np.log(family.precision / before[1])))
        if step.accepted is None:  # no step raises the (deterministic) objective: the mean is optimal
            history.append(step.reference.elbo)
            converged = True
            break
        gain = step.accepted.elbo - step.reference.elbo
        predicted = step.length * step.slope - 0.5 * step.length**2 * step.curvature  # the quadratic model's gain
        current = step.accepted
        if trace is not None:
            trace.append((step.length, gain, predicted))
        history.append(current.elbo)
        bar.update(1)
        bar.set_postfix(elbo=f"{current.elbo:.2f}")
        scale = tolerance * (1.0 + abs(current.elbo))
        # an iteration that jumped is never the last: the test is passed by a plain one
        if abs(gain) <= scale and abs(predicted) <= scale and not (extrapolated and extrapolated[-1] == iteration):
            converged = True
            break
    return iteration, converged, evaluated, tuple(extrapolated)


def _from_jump(smoother, graph, family, eps, jump, current, tolerance, fast=False):
    """``(step, evaluations)``: the plain iteration from ``jump`` (mean, precision), or None for the step when
    the ELBO there is not finite or the iteration does not end above ``current``'s."""
    family.mean, family.precision = jump
    start = evaluate(smoother, graph, family, eps)
    if start is None:
        return None, 1
    step = _iteration(smoother, graph, family, eps, start, tolerance, fast)
    if step.accepted is None or step.accepted.elbo <= current.elbo:
        return None, 1 + step.evaluated
    return step, 1 + step.evaluated


def _iteration(smoother, graph, family, eps, current, tolerance, fast=False):
    """One plain iteration from ``current`` (the evaluation at the family's mean and precision): the
    precision update, then the mean's Gauss-Newton step with backtracking on its length, which gives up once
    the linear model's gain ``length * slope`` is below ``tolerance * (1 + |ELBO|)`` (what the stopping test
    counts as nothing). The family is left at the accepted step (or, when none raises the ELBO, at the old mean
    and the new precision).

    ``fast`` (the mean field's long runs): first the precision update and the full mean step from ``current``'s
    gradient (at the old precision) together, taken if the ELBO does not fall from ``current``'s; the same fixed
    point (where the gradient vanishes and the precision stops moving), one sampled evaluation an iteration
    where the plain iteration needs two (at T = 10^5, M = 1000 each costs some 4 s). Otherwise the plain
    iteration follows."""
    start = family.mean.copy()
    snapshot = family.snapshot()
    family.update_curvature(current.jtj, current.corrections, current.delta)
    evaluated = 0
    if fast:  # both updates at once, judged against `current`: one evaluation instead of two when it is taken
        direction = family.mean_step(current.grad, current.jtj)
        family.mean = start + direction
        candidate, evaluated = evaluate(smoother, graph, family, eps), 1
        if candidate is not None and candidate.elbo >= current.elbo - 1e-12 * abs(current.elbo):
            return SimpleNamespace(reference=current, accepted=candidate, length=1.0,
                                   slope=float(current.grad @ direction),
                                   curvature=float(direction @ (current.jtj @ direction)), evaluated=evaluated)
        family.mean = start  # not taken: the plain iteration from here
    # The mean step is judged against the ELBO at the *new* precision and the old mean, so
    # that a precision update that lowers the ELBO (far from the optimum) is not blamed on it.
    reference = evaluate(smoother, graph, family, eps, jacobian=current.jacobian, jtj=current.jtj,
                         at_mean=current.at_mean)
    evaluated += 1
    if reference is None:
        family.restore(snapshot)
        reference = current
    # Gauss-Newton direction, then backtracking on its length (one factorisation per iteration).
    direction = family.mean_step(reference.grad, reference.jtj)
    slope, curvature = float(reference.grad @ direction), float(direction @ (reference.jtj @ direction))
    accepted, length = None, 1.0
    negligible = tolerance * (1.0 + abs(reference.elbo))
    for _ in range(30):
        family.mean = start + length * direction
        candidate = evaluate(smoother, graph, family, eps)
        evaluated += 1
        if candidate is not None and candidate.elbo >= reference.elbo - 1e-12 * abs(reference.elbo):
            accepted = candidate
            break
        if length * slope <= negligible:  # no shorter step can gain what the stopping test counts: the mean is optimal
            break
        length *= 0.5
    if accepted is None:
        family.mean = start
    return SimpleNamespace(reference=reference, accepted=accepted, length=length, slope=slope, curvature=curvature,
                           evaluated=evaluated)


def extrapolation(family, steps):
    r"""The jumps ``[(mean, precision), ...]`` along the last two iterations' geometric sequence (none: ``[]``).

    ``steps``: the plain iterations' changes :math:`(\Delta\mu, \Delta\log\lambda)` since the last jump. When
    the last two point the same way (in standard deviations of q and in :math:`\log\lambda`: cosine at least
    :data:`EXTRAPOLATION_ALIGNMENT`) and the second is a fraction :math:`\rho` of the first
    (:data:`EXTRAPOLATION_RATIOS`), the iteration is converging linearly along one mode, and the rest of
    its geometric series is :math:`\rho/(1-\rho)` times the last step (the squared extrapolation, SQUAREM, of
    Varadhan and Roland 2008, for such a sequence). Each jump adds a multiple of that
    (:data:`EXTRAPOLATION_FACTORS`) to the mean and to :math:`\log\lambda`: first twice the remainder, because
    two steps underestimate the slow mode's ratio while a faster one is still decaying (at T = 32,000, M = 100:
    0.71, 0.65 and 0.54 from the pairs before the three jumps, against 0.84 in the plain iteration's tail), then
    the remainder itself (the seed world's matched model, whose ratio 0.98 two steps measure well)."""
    if len(steps) < 2:
        return []
    scale = np.sqrt(family.precision)
    (mean_1, log_1), (mean_2, log_2) = steps[-2:]
    first, second = np.concatenate([mean_1 * scale, log_1]), np.concatenate([mean_2 * scale, log_2])
    norms = np.linalg.norm(first) * np.linalg.norm(second)
    if not norms > 0:
        return []
    ratio = np.linalg.norm(second) / np.linalg.norm(first)
    if float(first @ second) < EXTRAPOLATION_ALIGNMENT * norms or not EXTRAPOLATION_RATIOS[0] <= ratio <= EXTRAPOLATION_RATIOS[1]:
        return []
    remainder = ratio / (1.0 - ratio)
    return [(family.mean + factor * remainder * mean_2, family.precision * np.exp(factor * remainder * log_2))
            for factor in EXTRAPOLATION_FACTORS]
