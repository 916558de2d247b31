r"""A reference posterior: Hamiltonian Monte Carlo over the whole path and map, many chains at once.

Every approximation in this package (Laplace, the variational families, the filters' Gaussians)
is measured against something; on a nonlinear world the only thing that is not an approximation
is the posterior itself. :class:`HMC` draws from it,

.. math::

    p(x \mid Z, U) \propto \exp\big(\log p(x, Z \mid U)\big), \qquad x = (S, M),

with :meth:`FactorGraph.log_posterior_torch <slamedu.FactorGraph.log_posterior_torch>` and its torch
gradient, the same log joint every estimator works on. It is a *reference*, not an estimator in
``compare``: slower, exact in the limit, and it says whether it got there.

**Where it moves.** Four choices make HMC work on SLAM posteriors:

1. *coordinates relative to pose 0* (:mod:`~slamedu.estimators.sampling.frames`): the global
   rotation about pose 0, held only by the first motion factor, is a curved direction in the
   world's coordinates and one straight coordinate in these;
2. *each pose that sees a landmark written as the range and bearing it sees it at* (the
   ``"sightings"`` frame, the default): a precise range and bearing pin a pose to an arc about the
   landmark along which its loose heading swings it, a ridge that bends by many observation sds
   within the heading's spread (on the matched seed world, where 30 of 40 steps see one landmark,
   the bend made 0.3 % of the trajectories of the first-pose frame diverge); in these coordinates the
   ridge is straight and the curvature sits in the motion factors, which are ten times looser;
3. *a mass matrix from the Laplace approximation*: with :math:`H_y = A^\top J^\top J A` the
   Gauss-Newton information at the MAP in those coordinates (:math:`A = \partial x/\partial y`)
   and :math:`H_y = L L^\top`, the chains move in :math:`z` with :math:`y = \hat y + L^{-\top} z`,
   where a Gaussian posterior would be the standard normal (HMC with mass matrix :math:`H_y`);
   where the posterior is not Gaussian, HMC is still exact, only slower;
4. *many chains in lockstep*: every gradient is one evaluation over a ``(n_chains, n)`` batch
   (by hand, :mod:`~slamedu.estimators.sampling.gradient`, on the CPU; torch's autograd elsewhere);
   all chains share one step size (adapted on their mean acceptance), jittered per chain, so
   they take about the same number of leapfrog steps and none waits long for the slowest.

**One iteration** (for every chain at once): draw a momentum :math:`p \sim N(0, I)`, take
:math:`L = \lceil \ell / \epsilon \rceil` leapfrog steps of size :math:`\epsilon` (jittered by
±10 % each iteration, so no trajectory length resonates) with the potential
:math:`U(z) = -\log p(x(z), Z) - \log\lvert\det \partial x/\partial y\rvert` (the frame's volume), and
accept the end point with probability :math:`\min(1, e^{H_0 - H_1})`, :math:`H = U + \tfrac12\lVert p\rVert^2`.
A trajectory whose energy error :math:`H - H_0` exceeds 1000 nats at any of its leapfrog steps, or
that leaves the region where the log joint is finite, is *divergent* (Stan's test and threshold):
the leapfrog integrator was unstable there, the step too large for the posterior's curvature. The warm-up (``n_warmup`` iterations, from starts spread ``dispersion``
times wider than the Laplace approximation) adapts the chains' common :math:`\epsilon` by dual averaging
(Hoffman and Gelman, 2014) to an average acceptance of ``target_accept``; its draws are discarded.
The step size is then fixed, so each chain is an exact sampler of the posterior.

**The verdict.** ``converged`` is True only when the diagnostics pass
(:mod:`~slamedu.estimators.sampling.diagnostics`): split-:math:`\hat R` at most
``rhat_threshold`` and bulk and tail ESS at least ``min_ess`` for every coordinate (the poses
in the world's coordinates, headings continuous about the MAP's, and the landmarks), and no
divergent trajectory. A run that fails says which coordinate failed (``stop_reason``) and warns.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
import torch
from scipy import linalg
from tqdm import tqdm

from ... import validation
from ...data import Dataset, Estimate
from ...factors import FactorGraph
from ...geometry import wrap_angle
from ...models import SlamModel
from ...validation import choice, positive_int, positive_scalar
from .. import base
from ..posteriors import LaplacePosterior
from ..results import RunInfo
from ..smoothers.gauss_newton import GaussNewtonSmoother
from .adaptation import DualAveraging
from .diagnostics import MIN_ESS, RHAT_THRESHOLD, summary
from .draws import SamplePosterior, moments
from .frames import FRAMES, make_frame
from .gradient import BatchLogPosterior

#: The sampler's mass matrix is a dense n x n Cholesky factor: for problems this small (3T + 2M unknowns).
MAX_VARS = 2500
#: An energy error above this many nats marks a trajectory as divergent.
DIVERGENCE_NATS = 1000.0
METHOD = "HMC (reference)"


@dataclass(eq=False, repr=False)
class SamplerInfo(RunInfo):
    """What :class:`HMC` reports (``Estimate.info``); ``iterations`` counts warm-up and draws per chain.

    ``n_chains``, ``n_warmup``, ``n_draws``, ``frame``; ``step_size``: the chains' common one after
    warm-up (each iteration jitters it by ±10 % per chain), and ``n_leapfrog``: the steps per trajectory at that size; ``acceptance``: the mean acceptance
    probability of the kept iterations; ``divergences``: divergent trajectories among them;
    ``gradient_evaluations``: of the batch, warm-up included; ``rhat``, ``ess_bulk``, ``ess_tail``
    (n,): per coordinate, in the order of :meth:`FactorGraph.pack`; ``max_rhat``, ``min_ess_bulk``,
    ``min_ess_tail``: the worst of each; ``rhat_threshold``, ``min_ess``: the tests they passed or failed.
    """

    n_chains: int = 0
    n_warmup: int = 0
    n_draws: int = 0
    frame: str = ""
    step_size: float = float("nan")
    n_leapfrog: int = 0
    acceptance: float = float("nan")
    divergences: int = 0
    gradient_evaluations: int = 0
    rhat: np.ndarray = None
    ess_bulk: np.ndarray = None
    ess_tail: np.ndarray = None
    max_rhat: float = float("nan")
    min_ess_bulk: float = float("nan")
    min_ess_tail: float = float("nan")
    rhat_threshold: float = RHAT_THRESHOLD
    min_ess: float = MIN_ESS


class HMC:
    r"""Hamiltonian Monte Carlo of the SLAM posterior, a reference for the approximations (module docstring).

    Parameters
    ----------
    model : SlamModel, the posterior to sample is this model's given the data.
    n_chains : chains run side by side (one torch batch), at least 2. Default 64.
    n_draws : kept draws per chain, at least 8. Default 400.
    n_warmup : warm-up iterations per chain (step-size adaptation; discarded). Default 200.
    path_length : integration time of a trajectory in whitened coordinates (about a quarter of the
        period of a unit Gaussian, :math:`\pi/2`, by default).
    target_accept : the mean acceptance probability the warm-up aims for, in (0, 1). Default 0.8.
    dispersion : the chains start at :math:`\hat y + \text{dispersion}\cdot L^{-\top} \varepsilon`,
        more spread than the Laplace approximation, so R-hat can see chains that did not mix. Default 2.
    frame : ``"sightings"`` (default), ``"first-pose"`` or ``"world"`` (:mod:`~slamedu.estimators.sampling.frames`).
    rhat_threshold, min_ess : the convergence tests (1.01 and 400).
    seed : every random choice (starts, momenta, jitter, acceptance) comes from it.
    progress : a tqdm bar (quiet for runs under half a second); False is silent.
    device, dtype : where torch evaluates the log joint; float64 by default.
    gradient : ``"by hand"`` (default: the closed-form gradient on the CPU in float64, torch's autograd
        on other devices or dtypes) or ``"autograd"``; the same numbers up to rounding.

    ``run(data, initial=None)`` returns an :class:`~slamedu.Estimate` (method ``"HMC (reference)"``,
    kind ``"smoother"``): the posterior mean and marginal covariances of the draws, ``info`` a
    :class:`SamplerInfo` (the diagnostics and the verdict), ``posterior`` a :class:`SamplePosterior`
    (the draws). ``initial``: the :class:`~slamedu.GaussNewtonSmoother` estimate of the same data and
    model (its MAP and Laplace information centre and precondition the chains); None runs it.
    """

    def __init__(self, model: SlamModel, n_chains: int = 64, n_draws: int = 400, n_warmup: int = 200,
                 path_length: float = math.pi / 2, target_accept: float = 0.8, dispersion: float = 2.0,
                 frame: str = "sightings", rhat_threshold: float = RHAT_THRESHOLD, min_ess: int = MIN_ESS,
                 seed: int = 0, progress: bool = True, device="cpu", dtype=torch.float64, gradient: str = "by hand"):
        self.model = base.model(model)
        self.n_chains = positive_int("n_chains", n_chains, minimum=2)
        self.n_draws = positive_int("n_draws", n_draws, minimum=8)
        self.n_warmup = positive_int("n_warmup", n_warmup, minimum=0)
        self.path_length = positive_scalar("path_length", path_length)
        self.target_accept = positive_scalar("target_accept", target_accept)
        if not self.target_accept < 1:
            raise ValueError(f"target_accept: a probability in (0, 1), got {target_accept}")
        self.dispersion = positive_scalar("dispersion", dispersion)
        self.frame = choice("frame", frame, FRAMES)
        self.rhat_threshold = positive_scalar("rhat_threshold", rhat_threshold)
        if self.rhat_threshold < 1:
            raise ValueError(f"rhat_threshold: R-hat is at least 1; give a threshold >= 1, got {rhat_threshold}")
        self.min_ess = positive_int("min_ess", min_ess)
        self.seed = validation.seed("seed", seed)
        self.progress = bool(progress)
        self.device, self.dtype = base.torch_options(device, dtype)
        self.gradient = choice("gradient", gradient, ("by hand", "autograd"))

    # --- the public entry point -----------------------------------------------------------------
    def run(self, data: Dataset, initial: Estimate | None = None) -> Estimate:
        """Draw from the posterior of ``data``; ``initial``: its Gauss-Newton estimate (class docstring)."""
        base.dataset(data, self.model)
        start = time.perf_counter()
        graph = FactorGraph(self.model, data)
        if graph.n_vars > MAX_VARS:
            raise ValueError(f"data: the sampler's mass matrix is a dense {graph.n_vars}x{graph.n_vars} matrix; it is "
                             f"limited to {MAX_VARS} unknowns (3T + 2M, here T={graph.n_steps}, M={graph.n_landmarks}): "
                             "sample a shorter run")
        laplace = self._laplace(data, initial)
        laplace_s = time.perf_counter() - start
        frame = make_frame(self.frame, graph)
        options = dict(dtype=self.dtype, device=self.device)
        centre = torch.as_tensor(frame.from_world(laplace.mean), **options)
        whitening = torch.as_tensor(self._whitening(graph, frame, laplace, centre), **options)

        def to_world(z):  # z (C, n) -> x (C, n): y = centre + L^{-T} z, then the frame's map
            return frame.to_world(centre + z @ whitening.T)

        with base.torch_threads(1):
            draws, record = self._sample(graph, to_world, self._potential(graph, frame, centre, whitening), options)
        # headings continuous about the MAP's (the chains' own are unwrapped reals)
        reference = frame.to_world(centre[None]).cpu().numpy()[0]
        heading = np.arange(graph.n_steps) * 3 + 2
        draws[..., heading] = reference[heading] + wrap_angle(draws[..., heading] - reference[heading])
        diagnostics = summary(draws, self.rhat_threshold, self.min_ess)
        converged = diagnostics.converged and record["divergences"] == 0
        reason = diagnostics.verdict(coordinate_names(graph))
        if diagnostics.converged and not converged:
            reason = (f"not converged: {record['divergences']} divergent trajectories (the posterior has regions the "
                      "step size cannot follow) — lower the step size by raising target_accept")
        if not converged:
            warnings.warn(f"HMC: {reason}", RuntimeWarning, stacklevel=2)
        poses, pose_covs, landmarks, landmark_covs = moments(graph, draws)
        runtime = time.perf_counter() - start
        info = SamplerInfo(
            iterations=self.n_warmup + self.n_draws, converged=converged, stop_reason=reason,
            timings={"total_s": runtime, "laplace_s": laplace_s, "warmup_s": record["warmup_s"],
                     "sampling_s": record["sampling_s"]},
            n_chains=self.n_chains, n_warmup=self.n_warmup, n_draws=self.n_draws, frame=self.frame,
            step_size=record["step_size"], n_leapfrog=record["n_leapfrog"], acceptance=record["acceptance"],
            divergences=record["divergences"], gradient_evaluations=record["gradient_evaluations"],
            rhat=diagnostics.rhat, ess_bulk=diagnostics.ess_bulk, ess_tail=diagnostics.ess_tail,
            max_rhat=diagnostics.max_rhat, min_ess_bulk=diagnostics.min_ess_bulk,
            min_ess_tail=diagnostics.min_ess_tail, rhat_threshold=self.rhat_threshold, min_ess=self.min_ess)
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method=METHOD, kind="smoother", runtime_s=runtime, info=info,
                        posterior=SamplePosterior(graph=graph, draws=draws))

    # --- set-up -----------------------------------------------------------------------------------
    def _laplace(self, data, initial) -> LaplacePosterior:
        if initial is None:
            initial = GaussNewtonSmoother(self.model, progress=self.progress).run(data)
        if not isinstance(initial, Estimate) or not isinstance(initial.posterior, LaplacePosterior):
            raise TypeError("initial: expected the GaussNewtonSmoother estimate of this data (its MAP and Laplace "
                            f"information precondition the chains), or None to run it; got {type(initial).__name__}")
        made = initial.posterior.graph
        same_data = made.data is data or (made.n_vars == 3 * data.n_steps + 2 * data.n_landmarks
                                          and np.array_equal(made.data.obs_z, data.obs_z))
        same_model = all(np.array_equal(getattr(made.model, key), getattr(self.model, key))
                         for key in ("motion_noise", "obs_noise", "landmark_prior_mean"))
        if not (same_data and same_model):
            raise ValueError("initial: that Gauss-Newton estimate was made from other data or another model; "
                             "run GaussNewtonSmoother(model).run(data) on the data and model given here")
        return initial.posterior

    def _whitening(self, graph, frame, laplace, centre) -> np.ndarray:
        r""":math:`L^{-\top}` with :math:`L L^\top = A^\top (J^\top J) A`, the Laplace information in the frame."""
        jacobian = torch.func.jacrev(frame.to_world)(centre.detach().to(torch.float64).cpu()).numpy()  # A = dx/dy
        information = jacobian.T @ (laplace.information @ jacobian)
        try:
            chol = linalg.cholesky(0.5 * (information + information.T), lower=True)
        except np.linalg.LinAlgError:
            raise ValueError("initial: the Laplace information at the MAP is not positive definite (an unknown "
                             "that no factor holds?); check the model's landmark prior") from None
        return linalg.solve_triangular(chol, np.eye(graph.n_vars), lower=True, trans="T")

    def _potential(self, graph, frame, centre, whitening):
        r"""``potential(z) -> (U (C,), grad U (C, n))``, :math:`U = -\log p(x(y(z))) - \log\lvert\det\partial x/\partial y\rvert`
        (non-finite where the log joint is): by hand (:mod:`~slamedu.estimators.sampling.gradient`) on the CPU
        in float64, by autograd otherwise."""
        if self.gradient == "autograd" or centre.device.type != "cpu" or centre.dtype != torch.float64:
            def potential(z):
                z = z.detach().requires_grad_(True)
                y = centre + z @ whitening.T
                log_p = graph.log_posterior_torch(frame.to_world(y)) + frame.log_det(y)
                (grad,) = torch.autograd.grad(log_p.sum(), z)
                return -log_p.detach(), -grad
            return potential
        joint, centre_np, whitening_np = BatchLogPosterior(graph), centre.numpy(), whitening.numpy()

        def potential(z):
            y = centre_np + z.numpy() @ whitening_np.T
            with torch.no_grad(), np.errstate(all="ignore"):
                y_t = torch.from_numpy(y)
                x = frame.to_world(y_t).numpy()
                log_p, grad_x = joint(x)
                log_p = log_p + frame.log_det(y_t).numpy()
                grad = (frame.pull_back(y, x, grad_x) + frame.log_det_gradient(y)) @ whitening_np
            return torch.from_numpy(-log_p), torch.from_numpy(-grad)
        return potential

    # --- the chains ---------------------------------------------------------------------------------
    def _sample(self, graph, to_world, gradient, options):
        rng = np.random.default_rng(self.seed)
        C, n = self.n_chains, graph.n_vars
        normal = lambda: torch.as_tensor(rng.standard_normal((C, n)), **options)  # noqa: E731
        evaluations = 0

        def potential(z):
            """``(U (C,), grad U (C, n))`` at ``z``; non-finite where the log joint is."""
            nonlocal evaluations
            evaluations += 1
            return gradient(z)

        z = self.dispersion * normal()
        u, grad = potential(z)
        if not bool(torch.isfinite(u).all() and torch.isfinite(grad).all()):
            raise ValueError("initial: the log posterior is not finite at the chains' starts; lower dispersion= "
                             "or check that the Gauss-Newton estimate converged")
        adaptation = DualAveraging(step_size=0.5, target=self.target_accept)
        step = adaptation.step_size
        draws = np.empty((C, self.n_draws, n))
        total = self.n_warmup + self.n_draws
        acceptance, divergences = [], 0
        bar = tqdm(total=total, desc="HMC", delay=0.5, disable=not self.progress)
        began = time.perf_counter()
        warmup_s = 0.0
        for iteration in range(total):
            warming = iteration < self.n_warmup
            if iteration == self.n_warmup:
                step, warmup_s = adaptation.final_step_size, time.perf_counter() - began
            size = step * rng.uniform(0.9, 1.1, C)  # the common step, jittered per chain
            n_steps = np.maximum(1, np.ceil(self.path_length / size)).astype(int)
            size_t = torch.as_tensor(size, **options)[:, None]
            momentum = normal()
            energy = u + 0.5 * (momentum**2).sum(-1)
            z_new, p_new, u_new, grad_new = z, momentum - 0.5 * size_t * grad, u, grad
            worst = torch.zeros_like(u)  # the largest energy error along the trajectory, as Stan checks it
            for leap in range(int(n_steps.max())):  # a chain whose trajectory has ended stands still
                active = torch.as_tensor(leap < n_steps, device=z.device)
                z_try = z_new + size_t * p_new
                u_try, grad_try = potential(z_try)
                step_error = u_try + 0.5 * ((p_new - 0.5 * size_t * grad_try) ** 2).sum(-1) - energy
                worst = torch.where(active, torch.maximum(worst, torch.nan_to_num(step_error, nan=math.inf)), worst)
                half = torch.as_tensor(np.where(leap == n_steps - 1, 0.5, 1.0), **options)[:, None]
                p_try = p_new - half * size_t * grad_try
                z_new = torch.where(active[:, None], z_try, z_new)
                p_new = torch.where(active[:, None], p_try, p_new)
                u_new = torch.where(active, u_try, u_new)
                grad_new = torch.where(active[:, None], grad_try, grad_new)
            energy_new = u_new + 0.5 * (p_new**2).sum(-1)
            error = (energy_new - energy).cpu().numpy()
            finite = np.isfinite(error) & torch.isfinite(grad_new).all(-1).cpu().numpy()
            error = np.where(finite, error, np.inf)
            probability = np.exp(np.minimum(0.0, -error))
            accept = rng.uniform(size=C) < probability
            divergent = ~(error < DIVERGENCE_NATS) | ~(worst.cpu().numpy() < DIVERGENCE_NATS)
            keep = torch.as_tensor(accept, device=z.device)
            z = torch.where(keep[:, None], z_new, z)
            u = torch.where(keep, u_new, u)
            grad = torch.where(keep[:, None], grad_new, grad)
            if warming:
                step = adaptation.update(probability.mean())
            else:
                draws[:, iteration - self.n_warmup] = to_world(z).detach().cpu().double().numpy()
                acceptance.append(float(probability.mean()))
                divergences += int(divergent.sum())
            bar.update(1)
            if iteration % 20 == 0:
                bar.set_postfix(step=f"{np.median(size):.3g}", accept=f"{probability.mean():.2f}")
        bar.close()
        record = {"step_size": float(step), "n_leapfrog": int(max(1, math.ceil(self.path_length / step))),
                  "acceptance": float(np.mean(acceptance)), "divergences": divergences,
                  "gradient_evaluations": evaluations, "warmup_s": warmup_s,
                  "sampling_s": time.perf_counter() - began - warmup_s}
        return draws, record


def coordinate_names(graph: FactorGraph) -> list[str]:
    """What each coordinate of :meth:`FactorGraph.pack`'s vector is: ``"pose 3 heading"``, ``"landmark 0 y"``."""
    return ([f"pose {t} {c}" for t in range(graph.n_steps) for c in ("x", "y", "heading")]
            + [f"landmark {j} {c}" for j in range(graph.n_landmarks) for c in ("x", "y")])
