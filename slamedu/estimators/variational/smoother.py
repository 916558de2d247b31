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
predicted gain; where two consecutive steps shrink by a steady ratio it jumps ahead along
them, :func:`~slamedu.estimators.variational.natural.extrapolation`); for ``"structured"`` and ``"full-rank"`` by exactly sparse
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

import numpy as np

from ... import validation
from ...data import Dataset, Estimate
from ...factors import FactorGraph, initial_vector
from ...models import SlamModel
from ...validation import choice, positive_int, positive_scalar
from .. import base
from ..posteriors import VariationalPosterior
from ..registry import EstimatorSpec, register
from ..results import VariationalInfo
from ..smoothers.gauss_newton_steps import Settings
from ..smoothers.initialisation import LONG_RUN_PREFIX, LONG_RUN_PREFIX_ITERATIONS, grown_start
from ...linalg import DENSE_LIMIT
from ..smoothers import reassociation
from ...association import STRATEGIES
from .diverged import VariationalDiverged
from .families import FAMILIES, GaussianFamily, make_family

__all__ = ["VariationalDiverged", "VariationalSmoother"]

OPTIMIZERS = ("natural", "adam")
DEFAULTS = {  # (n_samples, max_iterations, tolerance)
    "natural": (32, 200, 1e-7),
    "adam": (16, 40000, 1.0 / 64),
}
METHOD_NAMES = {"mean-field": "mean-field VI", "structured": "structured VI", "full-rank": "full-rank VI"}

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
    device, dtype : where torch evaluates the log joint (``"cuda"`` when present); ``torch.float64`` (None, the
        default) or ``torch.float32``. torch is imported when the smoother is built, not when this module is.
    progress : show a tqdm bar (quiet for runs under half a second); ``False`` is silent.
    wrap_residuals : wrap the heading and bearing residuals (``False`` reproduces the seed).
    incremental : started from dead reckoning, a run longer than this many steps takes its initial
        mean from Gauss-Newton stretch by stretch (:func:`~slamedu.estimators.smoothers.initialisation.grown_start`): one
        fit from raw dead reckoning can end in a wrong local optimum when the heading has drifted far
        (MR.CLAM robot 3, lesson 8). None: raw dead reckoning.
    association, association_gate, landmark_life, max_association_rounds, association_loss : unknown
        association as :class:`GaussNewtonSmoother`'s (:mod:`slamedu.estimators.smoothers.reassociation`:
        each step re-associated with the Laplace covariance at q's mean).
    long_run : int or None
        A run of more than this many steps (above the dense limit) takes the long-run path: from dead
        reckoning, the start of :class:`~slamedu.estimators.smoothers.gauss_newton.GaussNewtonSmoother`'s long
        runs (its first ``LONG_RUN_PREFIX`` steps solved whole); and the natural mean field finds its mean
        steps by conjugate gradients preconditioned with the last factorisation and takes the precision
        update and the mean step together, judged by one sampled evaluation
        (:func:`~slamedu.estimators.variational.natural._iteration`'s ``fast``). None: never. The default
        leaves every run of up to 5000 steps as it was (every lesson's).
    extrapolate : natural optimizer, mean field: jump ahead along the mean and precision's joint mode when the
        sampled phase converges linearly (:func:`~slamedu.estimators.variational.natural.extrapolation`; the same
        optimum in fewer iterations on long runs). ``False``: the plain iteration.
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
                 device="cpu", dtype=None, progress: bool = True, wrap_residuals: bool = True, incremental: int | None = 400,
                 association: str = "known", association_gate: float = 0.99, landmark_life=None,
                 max_association_rounds: int = reassociation.MAX_ROUNDS, association_loss: str | None = "cauchy",
                 extrapolate: bool = True, long_run: int | None = 5000):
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
        self.device, self.dtype = base.torch_options(device, dtype)  # imports torch
        # and the modules that use it (not at the top: the registry imports this module to list the estimators);
        # here, not in run, so that a run's time is the fit's and not the imports'
        from . import adam, log_joint, natural  # noqa: F401
        self.progress = bool(progress)
        self.wrap_residuals = bool(wrap_residuals)
        self.incremental = None if incremental is None else positive_int("incremental", incremental)
        self.extrapolate = bool(extrapolate)
        self.long_run = None if long_run is None else positive_int("long_run", long_run)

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
        long_run = (self.long_run is not None and data.n_steps > self.long_run
                    and graph.n_vars > DENSE_LIMIT)  # above the dense limit, as Gauss-Newton's
        if long_run and self.family == "mean-field" and self.optimizer == "natural":
            family.long_run = True
        if initial is None or (isinstance(initial, str) and initial == "dead-reckoning"):
            # long runs: dead reckoning improved by Gauss-Newton stretch by stretch (as the MAP smoother),
            # on the long-run path with the Gauss-Newton smoother's solved prefix and fused stretches
            x0, _ = grown_start(self.model, data, self.incremental, wrap_residuals=self.wrap_residuals,
                                progress=self.progress, prefixes=(LONG_RUN_PREFIX,) if long_run else (),
                                prefix_settings=Settings(max_iterations=LONG_RUN_PREFIX_ITERATIONS),
                                fused_stretches=long_run)
        else:
            x0 = initial_vector(graph, initial)
        _, _, jacobian = graph.linearise(x0)  # IRLS-weighted under a robust loss
        family.mean = x0
        family.set_precision(family.restrict((jacobian.T @ jacobian).tocsr()))
        fit = self._fit_natural if self.optimizer == "natural" else self._fit_adam
        from . import log_joint  # imported by __init__ already (see there)

        with log_joint.threads_for(self.n_samples * graph.n_residuals, self.device):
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
            n_samples=self.n_samples, entropy=family.entropy(), sampled_from=sampled_from, long_run=long_run,
            **fit_info)
        posterior = VariationalPosterior(graph=graph, family=family, seed=self.seed, device=self.device,
                                         dtype=self.dtype)
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method=METHOD_NAMES[self.family], kind="smoother",
                        runtime_s=runtime, info=info, posterior=posterior)

    # --- fitting (the natural optimizer in .natural) -----------------------------------------
    def _fit_natural(self, graph: FactorGraph, family: GaussianFamily):
        from . import natural

        return natural.fit_natural(self, graph, family)


    def _fit_adam(self, graph: FactorGraph, family: GaussianFamily):
        from .adam import fit_adam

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
                                                     progress=options.progress, association=options.association,
                                                     incremental=options.incremental),
))
register(EstimatorSpec(
    name="vi-structured", kind="smoother", label="structured VI", color="tab:red", order=41,
    theory="theory/variational.md",
    summary="exactly sparse Gaussian VI: q with the factor graph's sparse precision, fitted by cubature",
    associations=STRATEGIES,
    build=lambda model, options: VariationalSmoother(model, family="structured", seed=options.seed,
                                                     progress=options.progress, association=options.association,
                                                     incremental=options.incremental),
))
