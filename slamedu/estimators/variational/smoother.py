r"""Variational smoother: the seed notebook's method (Gaussian VI of the SLAM posterior), made right and fast.

The posterior :math:`p(x \mid Z, U)`, :math:`x = (S, M)`, is approximated by a
Gaussian :math:`q(x) = N(\mu, \Lambda^{-1})` from a family chosen by name
(:mod:`~slamedu.estimators.variational.families`) that maximises the evidence
lower bound

.. math::

    \mathrm{ELBO}(q) = \mathbb E_q[\log p(x, Z \mid U)] + H[q] \;\le\; \log p(Z \mid U),

where :math:`\log p(x, Z \mid U)` sums the motion, observation and landmark-prior
log densities (with their Gaussian constants, so the ELBO is in nats) and
:math:`H[q]` is the entropy. The expectation is a reparameterised Monte Carlo
average, :math:`x_s = \mu + \delta(\varepsilon_s)`, evaluated in torch over a
batch of samples.

Two optimisers:

``optimizer="natural"`` (default, every family): second-order updates of the
Gaussian's parameters, the fixed point of the ELBO's stationarity conditions
:math:`\mathbb E_q[\nabla\log p] = 0`, :math:`\Lambda = \mathbb E_q[-\nabla^2\log p]`:

.. math::

    \Lambda \leftarrow \widehat{\mathbb E_q[-\nabla^2\log p]}, \qquad
    \mu \leftarrow \mu + \alpha\,\Lambda^{-1}\,
    \tfrac1S\textstyle\sum_s \nabla\log p(x_s)

(for the mean field the step uses the full Gauss-Newton matrix :math:`J^\top J`,
the ELBO's Hessian in :math:`\mu`). The samples are fixed antithetic pairs
(a sample-average approximation: the objective is deterministic, so the step
length :math:`\alpha` is halved from 1 until the step raises the ELBO at the new
precision, and the fit converges in tens of iterations). The first phase
evaluates at the mean only (the quadratic model's ELBO; its steps are
Gauss-Newton steps towards the MAP, cheap while the mean is far away), the
second the ELBO itself: for the mean field by the sampled average (it stops when
the ELBO rises by less than ``tolerance * (1 + |ELBO|)`` and so does the step's
predicted gain); for ``"structured"`` and ``"full-rank"`` by exactly sparse
Gaussian VI (:mod:`~slamedu.estimators.variational.gaussian_vi`: per-factor cubature over
the factor's marginal of q, which stops when the predicted gains of both the
mean and the precision update are below ``tolerance * (1 + |ELBO|)``). The
first phase's Gauss-Newton fixed point (the MAP with precision :math:`J^\top J`,
the Laplace approximation) is never reported as a variational result.

The textbook version of the mean field's natural step is :func:`slamedu.textbook.mean_field.natural_step`
(dense :math:`J^\top J`, one sample's gradient at a time, every full step taken from the MAP): from the same
(mean, precision) and seed this smoother's step is the same to 1e-9, and the optima agree within 1% of the
mean field's standard deviation (tests/textbook/test_textbook_mean_field.py). This one is fast by torch autograd
over a batch of samples, :math:`J^\top J` sparse and solved on the SLAM structure, and phase 1's Gauss-Newton
steps to the MAP, and safe from far starts by halving the step length until the ELBO rises.

``optimizer="adam"`` (mean field only): the seed's ADVI, stochastic gradient
ascent on :math:`(\mu, \log\sigma)` with fresh samples at every step and
``torch.optim.Adam``, on a documented schedule:

* initial :math:`\sigma_i = 1/\sqrt{(J^\top J)_{ii}}` at the initial mean (the mean-field
  optimum of the local Gaussian), so the entropy term starts near its optimum;
* learning rate ``lr`` (metres and radians per step, about Adam's step in each coordinate),
  halved whenever ``ADAM_PATIENCE`` (3) consecutive windows of ``window`` steps show no
  drift (below), down to ``lr * tolerance``;
* the drift test is a test of the gradient: over the window, each coordinate's mean
  gradient (scaled by :math:`\sigma_i`) against its own Monte Carlo standard error,
  :math:`\chi = \tfrac1p\sum_i \bar g_i^2 / (s_i^2 / W)`, which is about 1 when the gradient
  is pure noise; "no drift" is :math:`\chi < 1 + 4\sqrt{2/p}`;
* it stops (``converged=True``) when the test passes at the smallest learning rate, and
  reports the average of the iterates over that last window.

From dead reckoning on the seed world the gradient test passes some 400 nats below the
natural optimizer's optimum, metres away: the remaining pull along the pose chain's soft
directions is below the Monte Carlo noise. Started from the Gauss-Newton MAP (``initial=``
its estimate) it stops at the natural optimum (tests/estimators/variational/test_variational.py).
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from types import SimpleNamespace

import numpy as np
import torch
from tqdm import tqdm

from ... import validation
from ...data import Dataset, Estimate
from ...factors import FactorGraph, initial_vector
from ...models import SlamModel
from ...validation import choice, positive_int, positive_scalar
from .. import base
from ..posteriors import VariationalPosterior
from ..registry import EstimatorSpec, register
from ..results import VariationalInfo
from ..smoothers.initialisation import grown_start
from ..smoothers import reassociation
from ...association import STRATEGIES
from .adam import DIVERGED_HINT, VariationalDiverged, fit_adam
from .gaussian_vi import FactorExpectations, fit_gaussian_vi
from .families import FAMILIES, GaussianFamily, Structured, make_family

OPTIMIZERS = ("natural", "adam")
DEFAULTS = {  # (n_samples, max_iterations, tolerance)
    "natural": (32, 200, 1e-7),
    "adam": (16, 40000, 1.0 / 64),
}
METHOD_NAMES = {"mean-field": "mean-field VI", "structured": "structured VI", "full-rank": "full-rank VI"}
#: Residuals (samples x ``n_residuals``) per torch evaluation of the log joint on the CPU. Some 30
#: arrays of the batch's size pass through memory per evaluation; the whole batch of a long run
#: (32 samples at T = 40,000: 80 MB each, freshly mapped pages past glibc's 32 MB threshold) streams
#: from main memory, a batch this size (1 MB each) stays in cache. Measured per step and sample at
#: T = 5,000, 10,000, 40,000: 421, 431, 514 ns in batches this size, 646, 735, 816 ns whole.
CPU_CHUNK_RESIDUALS = 2**17


@contextmanager
def _threads_for(batch_size: int, device):
    """Evaluate small CPU batches on one thread: below ~1e6 entries, thread hand-offs cost more than
    they save (ten times more on a busy two-core machine). The setting is restored afterwards."""
    if device.type != "cpu" or batch_size > 1_000_000:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class VariationalSmoother:
    r"""Gaussian variational inference of the whole SLAM posterior (kind ``"smoother"``).

    Parameters
    ----------
    model : SlamModel, what is assumed (the model); the family is how it is approximated.
    family : ``"mean-field"`` (the seed's ADVI), ``"full-rank"`` (dense, small problems) or
        ``"structured"`` (sparse precision with the factor graph's sparsity).
    optimizer : ``"natural"`` (second-order, default) or ``"adam"`` (mean field only).
    n_samples : Monte Carlo samples per ELBO evaluation (even for ``"natural"``: antithetic
        pairs). Default 32 for the mean field (natural; 16 with adam), 16 for the other families.
    max_iterations : default 200 (natural) or 40000 (adam).
    lr : Adam's initial learning rate (adam only).
    tolerance : natural: relative ELBO change (and predicted gain) that counts as converged,
        default 1e-7; adam: the smallest learning rate relative to ``lr``, default 1/64
        (see the module docstring).
    window : adam: steps per window of the gradient test.
    ``run(data, initial=None)``: ``initial`` is the initial mean (None: dead reckoning and each
    landmark's first sighting; an ``Estimate``, e.g. a filter's; or a vector), as for
    :class:`GaussNewtonSmoother`. The initial
        precision is the family's part of the Gauss-Newton matrix :math:`J^\top J` there
        (for the mean field :math:`\sigma_i = 1/\sqrt{(J^\top J)_{ii}}`, the mean-field
        optimum of the local Gaussian).
    seed : all randomness (the samples) comes from it; same seed, same numbers.
    device, dtype : where torch evaluates the log joint (``"cuda"`` when present); float64 default.
    progress : show a tqdm bar (quiet for runs under half a second); ``False`` is silent.
    wrap_residuals : wrap the heading and bearing residuals (``False`` reproduces the seed).
    incremental : started from dead reckoning, a run longer than this many steps takes its initial
        mean from Gauss-Newton stretch by stretch (:func:`~slamedu.estimators.smoothers.initialisation.grown_start`): one
        fit from raw dead reckoning can end in a wrong local optimum when the heading has drifted far
        (MR.CLAM robot 3, lesson 8). None: raw dead reckoning.
    association, association_gate, landmark_life, max_association_rounds, association_loss : unknown
        association as :class:`GaussNewtonSmoother`'s (:mod:`slamedu.estimators.smoothers.reassociation`:
        each step re-associated with the Laplace covariance at q's mean).
    How the natural optimizer takes the expectations over q follows from the family: the mean field by
    Monte Carlo averages over fixed antithetic samples, so that it reaches its exact optimum; the
    structured and full-rank families by exactly sparse Gaussian VI
    (:mod:`~slamedu.estimators.variational.gaussian_vi`), each factor's expected gradient and exact
    Hessian by a fifth-degree cubature rule over the factor's marginal of q, which is the optimum of
    the ELBO over that family (not the Laplace approximation, which is
    :class:`GaussNewtonSmoother`'s covariance).

    ``run(data)`` returns an :class:`~slamedu.Estimate` whose ``info`` holds:
    ``elbo_history`` (np array, one ELBO per iteration, nats), ``elbo`` (the final one),
    ``iterations``, ``converged`` (bool), ``family``, ``optimizer``, ``n_samples``,
    ``entropy``, ``sampled_from`` (natural: ``elbo_history[:sampled_from]`` are the phase-1
    values of the quadratic model, the rest the sampled ELBO); natural: ``timings`` has ``phase1_cpu_s``
    and ``phase2_cpu_s``, the CPU time of the two phases (the sampled or cubature one second). After ``run``, ``posterior``
    is the fitted family object and :meth:`sample` draws posterior samples of the path
    and map; :meth:`elbo_terms` splits the ELBO into its parts.
    """

    def __init__(self, model: SlamModel, family: str = "mean-field", optimizer: str = "natural",
                 n_samples: int | None = None, max_iterations: int | None = None, lr: float = 0.05,
                 tolerance: float | None = None, window: int = 100, seed: int = 0,
                 device="cpu", dtype=torch.float64, progress: bool = True, wrap_residuals: bool = True, incremental: int | None = 400,
                 association: str = "known", association_gate: float = 0.99, landmark_life=None,
                 max_association_rounds: int = reassociation.MAX_ROUNDS, association_loss: str | None = "cauchy"):
        self.model = base.model(model)
        reassociation.configure(self, association, association_gate, landmark_life, max_association_rounds,
                                association_loss)
        self.family = choice("family", family, FAMILIES)
        self.optimizer = choice("optimizer", optimizer, OPTIMIZERS)
        if self.optimizer == "adam" and self.family != "mean-field":
            raise ValueError(f"optimizer: 'adam' fits the mean-field family only (the seed's ADVI); "
                             f"fit {family!r} with optimizer='natural'")
        default_samples, default_iterations, default_tolerance = DEFAULTS[self.optimizer]
        if self.family != "mean-field":  # samples only average the mean's gradient there (no Stein diagonal)
            default_samples //= 2
        self.n_samples = positive_int("n_samples", default_samples if n_samples is None else n_samples)
        if self.optimizer == "natural" and self.n_samples % 2:
            raise ValueError(f"n_samples: the natural optimizer uses antithetic pairs; give an even number, "
                             f"got {self.n_samples}")
        self.max_iterations = positive_int("max_iterations",
                                           default_iterations if max_iterations is None else max_iterations)
        self.lr = positive_scalar("lr", lr)
        self.tolerance = positive_scalar("tolerance", default_tolerance if tolerance is None else tolerance)
        self.window = positive_int("window", window)
        self.seed = validation.seed("seed", seed)
        self.device, self.dtype = base.torch_options(device, dtype)
        self.progress = bool(progress)
        self.wrap_residuals = bool(wrap_residuals)
        self.incremental = None if incremental is None else positive_int("incremental", incremental)

    # --- the public entry points -----------------------------------------------------------
    def run(self, data: Dataset, initial=None) -> Estimate:
        """Fit q to the posterior of ``data``; ``initial`` is the initial mean (see the class docstring).

        The returned estimate's ``posterior`` is a
        :class:`~slamedu.estimators.posteriors.VariationalPosterior`: samples of q and the ELBO's terms.
        """
        if self.association != "known":
            return reassociation.run_unknown(self, data, initial)
        base.dataset(data, self.model, who=type(self).__name__)
        start = time.perf_counter()
        graph = FactorGraph(self.model, data, wrap_residuals=self.wrap_residuals)
        family = make_family(self.family, graph.n_steps, graph.n_landmarks)
        if initial is None or (isinstance(initial, str) and initial == "dead-reckoning"):
            # long runs: dead reckoning improved by Gauss-Newton stretch by stretch (as the MAP smoother)
            x0, _ = grown_start(self.model, data, self.incremental, wrap_residuals=self.wrap_residuals,
                                progress=self.progress)
        else:
            x0 = initial_vector(graph, initial)
        _, _, jacobian = graph.linearise(x0)  # IRLS-weighted under a robust loss
        family.mean = x0
        family.set_precision(family.restrict((jacobian.T @ jacobian).tocsr()))
        fit = self._fit_natural if self.optimizer == "natural" else self._fit_adam
        with _threads_for(self.n_samples * graph.n_residuals, self.device):
            history, iterations, converged, fit_info, sampled_from = fit(graph, family)
        family.release_workspace()  # the estimate keeps q, not the fit's buffers
        poses, landmarks = graph.unpack(family.mean)
        pose_covs, landmark_covs = family.marginals()
        if converged:
            reason = "converged: the optimality test of the ELBO passed"
        elif iterations >= self.max_iterations:
            reason = f"max_iterations reached ({self.max_iterations})"
        else:
            reason = "stopped: no step raised the ELBO"
        runtime = time.perf_counter() - start
        timings = {"total_s": runtime, **fit_info.pop("phase_cpu_s", {})}
        info = VariationalInfo(
            iterations=iterations, converged=converged, stop_reason=reason, timings=timings,
            elbo_history=np.asarray(history), elbo=float(history[-1]), family=self.family, optimizer=self.optimizer,
            n_samples=self.n_samples, entropy=family.entropy(), sampled_from=sampled_from, **fit_info)
        posterior = VariationalPosterior(graph=graph, family=family, seed=self.seed, device=self.device,
                                         dtype=self.dtype)
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method=METHOD_NAMES[self.family], kind="smoother",
                        runtime_s=runtime, info=info, posterior=posterior)

    # --- fitting -------------------------------------------------------------------------------
    def _log_joint_and_grad(self, graph: FactorGraph, x: np.ndarray):
        """log p(x_s, Z) (S,) and its gradients (S, n) for a batch of samples, in torch.

        On the CPU the samples go through a few at a time (:data:`CPU_CHUNK_RESIDUALS`): each
        sample's log joint and gradient are independent of the others, so only the memory the
        intermediates stream through changes (and the numbers by rounding at most)."""
        x = np.asarray(x, dtype=float)
        chunk = len(x) if self.device.type != "cpu" else max(1, CPU_CHUNK_RESIDUALS // graph.n_residuals)
        log_joint, grad = np.empty(len(x)), np.empty(x.shape)
        for start in range(0, len(x), chunk):
            rows = slice(start, start + chunk)
            batch = torch.as_tensor(x[rows], dtype=self.dtype, device=self.device).requires_grad_(True)
            value = graph.log_posterior_torch(batch)
            (gradient,) = torch.autograd.grad(value.sum(), batch)
            log_joint[rows], grad[rows] = value.detach().cpu().double().numpy(), gradient.cpu().double().numpy()
        return log_joint, grad

    def _evaluate(self, graph: FactorGraph, family: GaussianFamily, eps: np.ndarray, jacobian=None, jtj=None):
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
            log_joint, grads = self._log_joint_and_grad(graph, family.mean + delta)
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

    def _fit_natural(self, graph: FactorGraph, family: GaussianFamily):
        rng = np.random.default_rng(self.seed)
        half = rng.standard_normal((self.n_samples // 2, graph.n_vars))
        sampled = np.vstack([half, -half])  # antithetic: odd terms of the Taylor expansion cancel exactly
        history, phases, iterations = [], [], 0
        bar = tqdm(total=self.max_iterations, desc=f"VI {self.family}", delay=0.5, disable=not self.progress)
        # Phase 1 evaluates at the mean only (one zero "sample"): the ELBO of the local quadratic
        # model, whose steps are Gauss-Newton steps, cheap while the mean is far away. Phase 2 then
        # fits the sampled (exact) ELBO from there; phase 1 stops at a looser tolerance, as phase 2 moves the mean.
        fit_info, evaluations = {}, []
        if self.family == "mean-field":  # its expectations by samples
            phases_to_run = [(np.zeros((1, graph.n_vars)), 100 * self.tolerance), (sampled, self.tolerance)]
        else:  # phase 1 only brings the mean near the optimum; exactly sparse GVI does the rest
            phases_to_run = [(np.zeros((1, graph.n_vars)), 100 * self.tolerance)]
        cpu = time.process_time()
        for eps, tolerance in phases_to_run:
            done, converged, evaluated = self._natural_phase(graph, family, eps, history, bar,
                                                             self.max_iterations - iterations, tolerance)
            iterations += done
            phases.append(done)
            evaluations.append(evaluated)
            if len(phases) == 1:
                phase1_cpu = time.process_time() - cpu
        if self.family != "mean-field":  # exactly sparse (or dense) Gaussian VI, by cubature
            expectations = FactorExpectations(graph, device=self.device, dtype=self.dtype)
            if isinstance(family, Structured):
                family.structure = expectations.structure  # one factorisation per precision, marginals included
            try:
                done, converged, fit_info = fit_gaussian_vi(
                    graph, family, expectations, history, self.max_iterations - iterations, self.tolerance, bar)
            except FloatingPointError as error:
                bar.close()
                raise VariationalDiverged(f"{error}; {DIVERGED_HINT}") from None
            iterations += done
            phases.append(done)
        bar.close()
        # CPU time of this process (less sensitive to other jobs than the wall clock), phase 1's and the rest's
        fit_info["phase_cpu_s"] = {"phase1_cpu_s": phase1_cpu, "phase2_cpu_s": time.process_time() - cpu - phase1_cpu}
        # history[:sampled_from] is phase 1 (the quadratic model at the mean), the rest the ELBO itself
        sampled_from = phases[0] + 1 if len(phases) > 1 else len(history)
        return history, iterations, converged, {"evaluations": tuple(evaluations), **fit_info}, sampled_from

    def _natural_phase(self, graph, family, eps, history, bar, budget, tolerance):
        current, evaluated = self._evaluate(graph, family, eps), 1  # evaluated: calls of _evaluate
        if current is None:
            raise VariationalDiverged(f"the ELBO is not finite at the initial guess; {DIVERGED_HINT}")
        history.append(current.elbo)
        converged, iteration = False, 0
        for iteration in range(1, budget + 1):
            before = family.snapshot()
            family.update_curvature(current.jtj, current.corrections, current.delta)
            # The mean step is judged against the ELBO at the *new* precision and the old mean, so
            # that a precision update that lowers the ELBO (far from the optimum) is not blamed on it.
            reference, evaluated = self._evaluate(graph, family, eps, jacobian=current.jacobian, jtj=current.jtj), evaluated + 1
            if reference is None:
                family.restore(before)
                reference = current
            # Gauss-Newton direction, then backtracking on its length (one factorisation per iteration).
            direction = family.mean_step(reference.grad, reference.jtj)
            slope, curvature = float(reference.grad @ direction), float(direction @ (reference.jtj @ direction))
            accepted, length = None, 1.0
            for _ in range(30):
                family.mean = before[0] + length * direction
                candidate, evaluated = self._evaluate(graph, family, eps), evaluated + 1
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
            history.append(current.elbo)
            bar.update(1)
            bar.set_postfix(elbo=f"{current.elbo:.2f}")
            scale = tolerance * (1.0 + abs(current.elbo))
            if abs(gain) <= scale and abs(predicted) <= scale:
                converged = True
                break
        return iteration, converged, evaluated

    def _fit_adam(self, graph: FactorGraph, family: GaussianFamily):
        history, iterations, converged, fit_info = fit_adam(
            graph, family, n_samples=self.n_samples, max_iterations=self.max_iterations, lr=self.lr,
            smallest_lr=self.lr * min(self.tolerance, 1.0), window=self.window, seed=self.seed, device=self.device,
            dtype=self.dtype, progress=self.progress)
        return history, iterations, converged, fit_info, 0


register(EstimatorSpec(
    name="vi-mean-field", kind="smoother", label="mean-field VI", color="tab:purple", order=40,
    public_name="VariationalSmoother",
    theory="theory/variational.md",
    summary="variational smoother, mean-field Gaussian q, fitted by maximising the ELBO (torch)",
    associations=STRATEGIES,
    build=lambda model, options: VariationalSmoother(model, family="mean-field", seed=options.seed,
                                                     progress=options.progress, association=options.association),
))
register(EstimatorSpec(
    name="vi-structured", kind="smoother", label="structured VI", color="tab:red", order=41,
    theory="theory/variational.md",
    summary="exactly sparse Gaussian VI: q with the factor graph's sparse precision, fitted by cubature",
    associations=STRATEGIES,
    build=lambda model, options: VariationalSmoother(model, family="structured", seed=options.seed,
                                                     progress=options.progress, association=options.association),
))
