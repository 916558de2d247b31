r"""The Gauss-Newton smoother: the MAP of the whole path and map, and its Laplace approximation.

The negative log posterior is a sum of squared whitened residuals
(:class:`slamedu.factors.FactorGraph`),

.. math::

    \hat x = \arg\min_x \tfrac12 \lVert r(x) \rVert^2, \qquad
    x = (s_0, \dots, s_{T-1}, m_0, \dots, m_{M-1}).

(under a robust observation loss the observation terms are :math:`\tfrac12\rho(e_k^2)`, minimised by
iteratively reweighted least squares). Linearising :math:`r(x + \delta) \approx r + J\delta` gives
the Gauss-Newton step :math:`J^\top J\, \delta = -J^\top r`, globalised by Powell's dogleg trust
region or by Levenberg-Marquardt damping :math:`(J^\top J + \lambda D)\,\delta = -J^\top r`
(:mod:`slamedu.estimators.smoothers.gauss_newton_steps`, which also holds the stopping rule: converged
only when the scaled gradient and the predicted decrease of a Gauss-Newton step are both small).

:math:`J^\top J` is sparse (a pose touches its neighbours in time and the landmarks it sees); it is
factorised by the one solver core every smoother shares (:mod:`slamedu.linalg.structure`:
banded Cholesky of the pose chain, dense Cholesky of the landmark Schur complement; a dense
Cholesky for small problems such as the seed world, whose residuals and normal equations come from
the fused passes of :mod:`slamedu.estimators.smoothers.small_problem`, compiled when numba is
installed). Its layout is computed once per run.

The textbook version is :func:`slamedu.textbook.gauss_newton.gauss_newton` (a dense Jacobian
built factor by factor, every Gauss-Newton step taken): this smoother reaches its optimum
(tests/textbook/test_textbook_gauss_newton.py), and is fast by building :math:`J` sparse, factorising
:math:`J^\top J` on its structure, and safe from far starts by its trust region.

The **Laplace approximation** of the posterior is :math:`N(\hat x, \Lambda^{-1})` with
:math:`\Lambda = J^\top J` at the MAP. The estimate reports the 3x3 and 2x2 diagonal blocks of
:math:`\Lambda^{-1}`, by selected inversion on the factorisation the last iteration made.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import replace
from functools import partial

import numpy as np
from scipy import sparse
from tqdm import tqdm

from ...data import Dataset, Estimate
from .. import base
from ...factors import FactorGraph, initial_vector
from ...models import SlamModel
from ...validation import choice, finite_array, positive_int, positive_scalar
from .gauss_newton_steps import STRATEGIES, Settings, optimise
from .gauge import rigid_alignment
from .initialisation import grown_start
from .small_problem import fused
from .. import posteriors
from ..posteriors import LaplacePosterior
from ..registry import EstimatorSpec, register
from ..results import GaussNewtonInfo
from ...linalg import SlamStructure
from ...association import STRATEGIES as ASSOCIATIONS
from . import reassociation
from .initialisation import LONG_RUN_PREFIX, LONG_RUN_PREFIX_ITERATIONS



class GaussNewtonSmoother:
    r"""MAP smoothing of the whole run (dogleg, Levenberg-Marquardt or plain Gauss-Newton), with Laplace marginals.

    Parameters
    ----------
    model : SlamModel
        The assumed motion, sensor and noise (the same object the filters take). Its
        ``obs_loss`` (``"gaussian"``, ``"huber"``, ``"cauchy"``) and ``loss_scale`` set the
        observation loss (:mod:`slamedu.factors`), minimised by iteratively reweighted least squares.
    max_iterations : int
        Outer iterations, each ending with an accepted step (after any rejected trials) or a
        stop; not converging within them warns.
    tolerance : float
        Converged needs the predicted decrease of a full Gauss-Newton step,
        :math:`\tfrac12 g^\top H^{-1} g`, to be at most ``tolerance`` :math:`\times \max(f, 1)` ...
    gradient_tolerance : float
        ... and the scaled gradient :math:`\max_i |g_i|/\sqrt{H_{ii}}` at most this.
    strategy : ``"dogleg"`` (default; Powell's trust region: one factorisation per iteration;
        ``initial_radius``), ``"levenberg-marquardt"`` (adaptive :math:`\lambda` from ``initial_lambda``)
        or ``"none"`` (plain Gauss-Newton: every step is taken; exact in one step on a
        linear-Gaussian problem). See :mod:`slamedu.estimators.smoothers.gauss_newton_steps`.
    initial_lambda : float
        Starting :math:`\lambda` for Levenberg-Marquardt (relative to :math:`\operatorname{diag}(J^\top J)`).
    max_lambda_decrease : float
        The most one good step divides :math:`\lambda` by (>= 1; Nielsen's rule uses 3).
    initial_radius : float or None
        Dogleg's first trust radius in the scaled norm :math:`\lVert \operatorname{diag}(H)^{1/2} p\rVert`;
        None tries the full Gauss-Newton step first.
    incremental : int or None
        Started from dead reckoning (``initial=None``), a run longer than this many steps is first
        solved stretch by stretch, ``incremental`` steps at a time: each stretch's poses (dead-reckoned
        from the last solved pose) and the landmarks it sees first are solved with the landmarks
        mapped before held where they were solved, so each new stretch is localised against the map
        so far (which removes its heading drift) at a cost of O(``incremental``), not of the run;
        then the whole run is iterated to convergence from there. A single batch solve from raw
        dead reckoning can end in a wrong local optimum when the heading has drifted far (MR.CLAM
        robot 3, lesson 8); building the answer up in time is how incremental smoothers (iSAM)
        avoid that (:func:`~slamedu.estimators.smoothers.initialisation.grown_start`). None: one batch
        solve from dead reckoning.
    incremental_iterations : int
        The most iterations for each stretch (each stops earlier by the stopping rule below).
    reuse_factorisation : bool
        Between factorisations, find the Gauss-Newton step by conjugate gradients preconditioned
        with the last factorisation (``"dogleg"`` and ``"none"``, on problems too large for the
        dense Cholesky); :math:`H` is factorised afresh when they do not converge within
        ``MAX_CG_ITERATIONS`` (:mod:`slamedu.linalg.cg`, :mod:`slamedu.estimators.smoothers.gauss_newton_steps`). A CG iteration costs
        two sparse products and two banded solves, a factorisation the :math:`O(TM^2)` Schur
        complement; convergence is always confirmed on a fresh factorisation. False: factorise at
        every iteration.
    long_run : int or None
        A run of more than this many steps (above the dense limit) takes the long-run path:
        every point the iteration reaches is also moved by the rigid motion of the whole solution
        that the objective prefers, kept when it lowers the objective
        (:mod:`slamedu.estimators.smoothers.gauge`: along that motion the objective is almost flat,
        one motion factor tying the run to its start, and Gauss-Newton's own steps approach it a
        fixed fraction at a time: at T = 10^5, M = 1000, 34 iterations, 30 of them creeping); and
        from dead reckoning the start's first ``LONG_RUN_PREFIX`` steps are solved whole before the
        later stretches are localised against their map (the first laps' loop closures solved once,
        not left in the map for the whole-run fit), its small stretches by the fused passes of the
        small-problem path. None: never. The default leaves every run of up
        to 5000 steps (every lesson's, and the 5000 x 200 benchmark against GTSAM) as it was.
    wrap_residuals : bool
        Wrap the heading residual of the motion factors (the bearing residual is always
        wrapped). ``False`` reproduces the seed notebook, for teaching.
    progress : bool
        Show a tqdm bar for long solves.
    association : ``"known"`` (default: the dataset's ``obs_landmark``), ``"nn"`` or ``"jcbb"``
        With unknown association the smoother starts from EKF-SLAM's associations (same strategy),
        then re-associates every step at its estimate and re-solves until the associations stop
        changing (:mod:`slamedu.estimators.smoothers.reassociation`); ``info`` adds the association
        record (:class:`~slamedu.estimators.results.SmootherInfo`). A robust ``obs_loss`` on the model
        limits what a wrong association does before it is repaired.
    association_gate, landmark_life : the gate probability :math:`\alpha` and the new-landmark rule
        and life cycle (:class:`slamedu.association.LifeCycle`) of the re-association, as EKF-SLAM's
        (the filter it starts from keeps its defaults; pass ``initial=`` an EKF-SLAM estimate to choose them).
    max_association_rounds : int
        The most re-associations (each followed by a solve).
    association_loss : ``"cauchy"`` (default), ``"huber"`` or None
        With unknown association, the observation loss of the solves where the model's is Gaussian
        (None: the model's own; a robust model loss is always kept).

    ``run(data)`` returns an :class:`~slamedu.Estimate` (``kind="smoother"``) whose ``info`` is a
    :class:`~slamedu.estimators.results.GaussNewtonInfo`: ``iterations``; ``converged`` (True only
    when the stopping rule passed); ``stop_reason`` (what passed, or what is left: "max_iterations
    reached ...", "stalled: the damping grew to ..."); the objective's history, the MAP vector
    ``x`` and its ``objective``, the solver's counts, and the timings ``optimise_s`` and ``laplace_s``
    (wall clock) and ``optimise_cpu_s`` (this process's CPU time of the optimisation).
    """

    def __init__(self, model: SlamModel, max_iterations: int = 100, tolerance: float = 1e-8,
                 initial_lambda: float = 1e-6,
                 max_lambda_decrease: float = 10.0,
                 wrap_residuals: bool = True, progress: bool = True,
                 strategy: str = "dogleg", gradient_tolerance: float = 1e-3, initial_radius=None,
                 incremental: int | None = 400, incremental_iterations: int = 10,
                 reuse_factorisation: bool = True, association: str = "known", association_gate: float = 0.99,
                 landmark_life=None, max_association_rounds: int = reassociation.MAX_ROUNDS,
                 association_loss: str | None = "cauchy", long_run: int | None = 5000):
        self.model = base.model(model)
        reassociation.configure(self, association, association_gate, landmark_life, max_association_rounds,
                                association_loss)
        self.max_iterations = positive_int("max_iterations", max_iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)
        self.gradient_tolerance = positive_scalar("gradient_tolerance", gradient_tolerance)
        self.strategy = choice("strategy", strategy, STRATEGIES)
        self.initial_lambda = positive_scalar("initial_lambda", initial_lambda)
        self.max_lambda_decrease = positive_scalar("max_lambda_decrease", max_lambda_decrease)
        if self.max_lambda_decrease < 1.0:
            raise ValueError(f"max_lambda_decrease: must be >= 1, got {max_lambda_decrease}")
        self.initial_radius = None if initial_radius is None else positive_scalar("initial_radius", initial_radius)
        self.incremental = None if incremental is None else positive_int("incremental", incremental)
        self.incremental_iterations = positive_int("incremental_iterations", incremental_iterations)
        self.long_run = None if long_run is None else positive_int("long_run", long_run)
        self.wrap_residuals = bool(wrap_residuals)
        self.progress = bool(progress)
        self.reuse_factorisation = bool(reuse_factorisation)

    # --- public -------------------------------------------------------------------
    def run(self, data: Dataset, initial=None) -> Estimate:
        """The MAP path and map of ``data`` with their Laplace marginal covariances.

        ``initial``: where the iteration starts: None or ``"dead-reckoning"`` (dead-reckoned
        poses, landmarks at their first sighting), an :class:`~slamedu.Estimate` (e.g. an EKF's,
        to start from a filter's answer), or an array ``x0`` of length 3T + 2M.
        """
        if self.association != "known":
            return reassociation.run_unknown(self, data, initial)
        base.dataset(data, self.model, who="GaussNewtonSmoother(association='known')")
        start, start_cpu = time.perf_counter(), time.process_time()
        graph = FactorGraph(self.model, data, wrap_residuals=self.wrap_residuals)
        structure = SlamStructure(graph.n_steps, graph.n_landmarks, data.obs_step, data.obs_landmark)
        settings = self._settings()
        long_run = self.long_run is not None and data.n_steps > self.long_run and not structure.uses_dense()
        from_dead_reckoning = initial is None or (isinstance(initial, str) and initial == "dead-reckoning")
        if from_dead_reckoning and (self.incremental is None or data.n_steps <= self.incremental):
            x0, stages = graph.initial_guess(), 0  # what grown_start gives, without a second graph
        elif from_dead_reckoning:
            x0, stages = grown_start(self.model, data, self.incremental, wrap_residuals=self.wrap_residuals,
                                     settings=replace(settings, max_iterations=self.incremental_iterations),
                                     progress=self.progress, prefixes=(LONG_RUN_PREFIX,) if long_run else (),
                                     prefix_settings=replace(settings, max_iterations=LONG_RUN_PREFIX_ITERATIONS),
                                     fused_stretches=long_run)
        else:
            x0, stages = initial_vector(graph, initial), 0
        # Small problems: the fused residuals and normal equations (same values, a fraction of the calls).
        fast = fused(graph) if structure.uses_dense() else None
        align = partial(rigid_alignment, graph) if long_run else None
        point, found = optimise(graph if fast is None else fast, structure, x0, settings, progress=self.progress,
                                align=align)
        if not found["converged"]:
            warnings.warn(f"GaussNewtonSmoother: not converged in {found['iterations']} iterations "
                          f"(objective {found['objective']:.6g}): {found['stop_reason']}", RuntimeWarning, stacklevel=2)
        optimise_s, optimise_cpu_s = time.perf_counter() - start, time.process_time() - start_cpu
        # The Laplace approximation: the Gauss-Newton information at the MAP, already factorised.
        pose_covs, landmark_covs = point.factor.marginals()
        laplace_s = time.perf_counter() - start - optimise_s
        poses, landmarks = graph.unpack(point.x)
        runtime = time.perf_counter() - start
        info = GaussNewtonInfo(**found, incremental_stages=stages,
                               timings={"total_s": runtime, "optimise_s": optimise_s, "laplace_s": laplace_s,
                                        "optimise_cpu_s": optimise_cpu_s},
                               regularised=bool(point.factor.info["regularised"]),
                               regularisation=point.factor.info["message"].strip(),
                               log_posterior=graph.log_normaliser - found["objective"])
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method="Gauss-Newton (Laplace)", kind="smoother", runtime_s=runtime, info=info,
                        posterior=LaplacePosterior(graph, point.x, lambda: point.hessian, factor=point.factor))

    def _settings(self) -> Settings:
        return Settings(strategy=self.strategy, tolerance=self.tolerance, gradient_tolerance=self.gradient_tolerance,
                        max_iterations=self.max_iterations, initial_lambda=self.initial_lambda,
                        max_lambda_decrease=self.max_lambda_decrease, initial_radius=self.initial_radius,
                        reuse_factorisation=self.reuse_factorisation)

    def information_matrix(self, data: Dataset, x) -> sparse.csr_matrix:
        r"""The Gauss-Newton information :math:`\Lambda = J^\top J` of ``data`` at ``x`` (sparse)."""
        graph = FactorGraph(self.model, data, wrap_residuals=self.wrap_residuals)
        return graph.information(self._check_x(graph, x, "x"))

    def laplace_covariance(self, data: Dataset, x) -> np.ndarray:
        r"""The full Laplace covariance :math:`\Lambda^{-1}` at ``x`` (or an Estimate's ``info["x"]``), dense.

        Only for small problems (at most ``posteriors.DENSE_COVARIANCE_LIMIT`` unknowns): this is the joint
        covariance of every pose and landmark, e.g. to compare a full-rank variational fit.
        """
        if isinstance(x, Estimate):
            if "x" not in x.info:
                raise ValueError("x: this Estimate has no info['x']; pass a GaussNewtonSmoother estimate or a vector")
            x = x.info["x"]
        information = self.information_matrix(data, x)
        n = information.shape[0]
        if n > posteriors.DENSE_COVARIANCE_LIMIT:
            raise ValueError(f"data: {n} unknowns is too many for a dense covariance "
                             f"(limit {posteriors.DENSE_COVARIANCE_LIMIT}); "
                             "use the marginals in Estimate.pose_covs / landmark_covs")
        return np.linalg.inv(information.toarray())

    @staticmethod
    def _check_x(graph, x, name):
        x = finite_array(name, x, (None,))
        if len(x) != graph.n_vars:
            raise ValueError(f"{name}: expected a vector of 3T + 2M = {graph.n_vars} numbers "
                             f"(T={graph.n_steps}, M={graph.n_landmarks}), got {len(x)}")
        return x


register(EstimatorSpec(
    name="gauss-newton", kind="smoother", label="Gauss-Newton (Laplace)", color="tab:green", order=90,
    public_name="GaussNewtonSmoother",
    theory="theory/gauss_newton.md",
    summary="Gauss-Newton MAP of the whole path and map, with Laplace covariances (the reference smoother)",
    associations=ASSOCIATIONS,
    build=lambda model, options: GaussNewtonSmoother(model, progress=options.progress, association=options.association,
                                                     incremental=options.incremental),
))
