r"""The natural-gradient optimizer of :class:`~slamedu.estimators.variational.smoother.VariationalSmoother`
(``optimizer="natural"``; the equations are in that module's docstring).

:func:`fit_natural` runs the phases: phase 1 at the mean only (the quadratic model's ELBO, Gauss-Newton steps),
then for the mean field phase 2 on fixed antithetic samples (:func:`natural_phase`, one step per iteration
with backtracking on its length) and for the structured and full-rank families exactly sparse Gaussian VI
(:func:`~slamedu.estimators.variational.gaussian_vi.fit_gaussian_vi`). :func:`evaluate` is one evaluation of
the ELBO and of what a step needs; :func:`log_joint_and_grad` the batched torch evaluation of the log joint.
Each function takes the smoother whose settings it reads (``n_samples``, ``tolerance``, ``seed``, ``device``, ...).

Why the mean field's phase 2 takes more iterations on longer runs (4, 5, 9, 15 at T = 4k, 8k, 16k, 32k, M = 100;
diagnosed, not fixed). Each iteration updates the precision, then steps the mean. The precision update gains
little (0.003-0.07 nats at T = 8,000) but it rescales the fixed samples' offsets
:math:`\delta_s = \varepsilon_s / \sqrt\lambda`, which moves the sample-average objective's optimum in the
mean; the mean then chases it, and its gain falls by only 0.35-0.45 per iteration (``info["gain_history"]``).
Not the cause: the Monte Carlo noise (16, 32, 64 samples: 7, 5, 5 iterations, the same rate); the control
variate's :math:`J^\top J` at the moving mean (frozen, the gains match the quadratic model's predictions
within 1.5x instead of 2.8x, the same 5 iterations); a longer step (the parabola through the step's gain never
rose there). With the precision frozen after its first update the gain falls by 0.1-0.34 per iteration.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np
import torch
from tqdm import tqdm

from ...factors import FactorGraph
from .. import base
from .adam import DIVERGED_HINT, VariationalDiverged
from .families import GaussianFamily, Structured
from .gaussian_vi import FactorExpectations, fit_gaussian_vi

#: Residuals (samples x ``n_residuals``) per torch evaluation of the log joint on the CPU. Some 30
#: arrays of the batch's size pass through memory per evaluation; the whole batch of a long run
#: (32 samples at T = 40,000: 80 MB each, freshly mapped pages past glibc's 32 MB threshold) streams
#: from main memory, a batch this size (1 MB each) stays in cache. Measured per step and sample at
#: T = 5,000, 10,000, 40,000: 421, 431, 514 ns in batches this size, 646, 735, 816 ns whole.
CPU_CHUNK_RESIDUALS = 2**17


@contextmanager
def threads_for(batch_size: int, device):
    """Evaluate small CPU batches on one thread: below ~1e6 entries, thread hand-offs cost more than
    they save (ten times more on a busy two-core machine). The setting is restored afterwards."""
    if device.type != "cpu" or batch_size > 1_000_000:
        yield
        return
    with base.torch_threads(1):
        yield


def log_joint_and_grad(smoother, graph: FactorGraph, x: np.ndarray):
    """log p(x_s, Z) (S,) and its gradients (S, n) for a batch of samples, in torch.

    On the CPU the samples go through a few at a time (:data:`CPU_CHUNK_RESIDUALS`): each
    sample's log joint and gradient are independent of the others, so only the memory the
    intermediates stream through changes (and the numbers by rounding at most)."""
    x = np.asarray(x, dtype=float)
    chunk = len(x) if smoother.device.type != "cpu" else max(1, CPU_CHUNK_RESIDUALS // graph.n_residuals)
    log_joint, grad = np.empty(len(x)), np.empty(x.shape)
    for start in range(0, len(x), chunk):
        rows = slice(start, start + chunk)
        batch = torch.as_tensor(x[rows], dtype=smoother.dtype, device=smoother.device).requires_grad_(True)
        value = graph.log_posterior_torch(batch)
        (gradient,) = torch.autograd.grad(value.sum(), batch)
        log_joint[rows], grad[rows] = value.detach().cpu().double().numpy(), gradient.cpu().double().numpy()
    return log_joint, grad

def evaluate(smoother, graph: FactorGraph, family: GaussianFamily, eps: np.ndarray, jacobian=None, jtj=None):
    """Everything one natural step needs at the family's current (mean, precision); None if non-finite.

    ``jacobian``, ``jtj``: the Jacobian and Gauss-Newton matrix at this mean, when already known."""
    at_mean = None
    if jacobian is None:
        with np.errstate(over="ignore", invalid="ignore"):
            at_mean = graph.linearise(family.mean)  # (objective, r, J), IRLS-weighted under a robust loss
        jacobian = at_mean[2]
        jtj = (jacobian.T @ jacobian).tocsr()
    if eps.any():
        delta = family.offsets(eps)
        log_joint, grads = log_joint_and_grad(smoother, graph, family.mean + delta)
    else:  # phase 1, at the mean: log p and its gradient -J^T r in numpy, no autograd needed
        delta = np.zeros_like(eps)
        with np.errstate(over="ignore", invalid="ignore"):
            objective, residuals, weighted = at_mean if at_mean is not None else graph.linearise(family.mean)
            log_joint = np.array([graph.log_normaliser - objective])
            grads = -(weighted.T @ residuals)[None]
    if not (np.all(np.isfinite(log_joint)) and np.all(np.isfinite(grads))):
        return None
    elbo = log_joint.mean() + family.quadratic_control(delta, eps, jtj) + family.entropy()
    if not np.isfinite(elbo):
        return None
    return SimpleNamespace(elbo=float(elbo), grad=grads.mean(0), jacobian=jacobian, jtj=jtj, delta=delta,
                           corrections=grads + (jtj @ delta.T).T)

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
        done, converged, evaluated = natural_phase(smoother, graph, family, eps, history, bar,
                                                   smoother.max_iterations - iterations, tolerance,
                                                   trace if eps.any() else None)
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

def natural_phase(smoother, graph, family, eps, history, bar, budget, tolerance, trace=None):
    """One phase of natural steps on the fixed ``eps``; ``trace`` (a list) gets ``(length, gain, predicted)``
    of every accepted step."""
    current, evaluated = evaluate(smoother, graph, family, eps), 1  # evaluated: calls of _evaluate
    if current is None:
        raise VariationalDiverged(f"the ELBO is not finite at the initial guess; {DIVERGED_HINT}")
    history.append(current.elbo)
    converged, iteration = False, 0
    for iteration in range(1, budget + 1):
        before = family.snapshot()
        family.update_curvature(current.jtj, current.corrections, current.delta)
        # The mean step is judged against the ELBO at the *new* precision and the old mean, so
        # that a precision update that lowers the ELBO (far from the optimum) is not blamed on it.
        reference, evaluated = evaluate(smoother, graph, family, eps, jacobian=current.jacobian, jtj=current.jtj), evaluated + 1
        if reference is None:
            family.restore(before)
            reference = current
        # Gauss-Newton direction, then backtracking on its length (one factorisation per iteration).
        direction = family.mean_step(reference.grad, reference.jtj)
        slope, curvature = float(reference.grad @ direction), float(direction @ (reference.jtj @ direction))
        accepted, length = None, 1.0
        for _ in range(30):
            family.mean = before[0] + length * direction
            candidate, evaluated = evaluate(smoother, graph, family, eps), evaluated + 1
            if candidate is not None and candidate.elbo >= reference.elbo - 1e-12 * abs(reference.elbo):
                accepted = candidate
                break
            length *= 0.5
        if accepted is None:  # no step raises the (deterministic) objective: the mean is optimal
            family.mean = before[0]
            history.append(reference.elbo)
            converged = True
            break
        gain = accepted.elbo - reference.elbo
        predicted = length * slope - 0.5 * length**2 * curvature  # the quadratic model's gain
        current = accepted
        if trace is not None:
            trace.append((length, gain, predicted))
        history.append(current.elbo)
        bar.update(1)
        bar.set_postfix(elbo=f"{current.elbo:.2f}")
        scale = tolerance * (1.0 + abs(current.elbo))
        if abs(gain) <= scale and abs(predicted) <= scale:
            converged = True
            break
    return iteration, converged, evaluated
