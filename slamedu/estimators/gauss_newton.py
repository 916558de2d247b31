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
(:mod:`slamedu.estimators.gauss_newton_steps`, which also holds the stopping rule: converged
only when the scaled gradient and the predicted decrease of a Gauss-Newton step are both small).

:math:`J^\top J` is sparse (a pose touches its neighbours in time and the landmarks it sees); it is
factorised by the one solver core every smoother shares (:mod:`slamedu.estimators.sparse_core`:
banded Cholesky of the pose chain, dense Cholesky of the landmark Schur complement; a dense
Cholesky for small problems such as the seed world). Its layout is computed once per run.

The **Laplace approximation** of the posterior is :math:`N(\hat x, \Lambda^{-1})` with
:math:`\Lambda = J^\top J` at the MAP. The estimate reports the 3x3 and 2x2 diagonal blocks of
:math:`\Lambda^{-1}`, by selected inversion on the factorisation the last iteration made.
"""
from __future__ import annotations

import time
import warnings

import numpy as np
from scipy import sparse
from tqdm import tqdm

from ..data import Dataset, Estimate
from .. import validation
from ..factors import FactorGraph, initial_vector
from ..models import SlamModel
from ..validation import finite_array, positive_int, positive_scalar
from .gauss_newton_steps import STRATEGIES, optimise
from .posteriors import LaplacePosterior
from .registry import EstimatorSpec, register
from .sparse_core import SlamStructure

#: ``laplace_covariance`` builds a dense matrix: only for problems this small.
DENSE_LIMIT = 4000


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
        linear-Gaussian problem). See :mod:`slamedu.estimators.gauss_newton_steps`.
    damping : the older name of ``strategy`` (kept for compatibility; ``strategy`` wins if both are given).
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
        robot 3, lesson 7); building the answer up in time is how incremental smoothers (iSAM)
        avoid that. None: one batch solve from dead reckoning.
    incremental_iterations : int
        The most iterations for each stretch (each stops earlier by the stopping rule below).
    reuse_factorisation : bool
        Between factorisations, find the Gauss-Newton step by conjugate gradients preconditioned
        with the last factorisation (``"dogleg"`` and ``"none"``, on problems too large for the
        dense Cholesky); :math:`H` is factorised afresh when they do not converge within
        ``MAX_CG_ITERATIONS`` (:mod:`slamedu.estimators.gauss_newton_steps`). A CG iteration costs
        two sparse products and two banded solves, a factorisation the :math:`O(TM^2)` Schur
        complement; convergence is always confirmed on a fresh factorisation. False: factorise at
        every iteration.
    wrap_residuals : bool
        Wrap the heading residual of the motion factors (the bearing residual is always
        wrapped). ``False`` reproduces the seed notebook, for teaching.
    progress : bool
        Show a tqdm bar for long solves.

    ``run(data)`` returns an :class:`~slamedu.Estimate` (``kind="smoother"``) with ``info``:

    - ``iterations``; ``converged``: True only when the stopping rule passed; ``stop_reason``: str
      (what passed, or what is left: "max_iterations reached ...", "stalled: the damping grew to ...")
    - ``objective_history``: :math:`f` at the start and after every iteration (length
      ``iterations + 1``); ``lambda_history``: :math:`\lambda` of each iteration's accepted (or last
      tried) step (0 for ``"dogleg"`` and ``"none"``); ``radius_history`` (dogleg): the trust radius
      after each iteration; ``n_rejected``: rejected trials; ``n_factorisations``; ``n_cg_steps``:
      steps found by preconditioned conjugate gradients, ``cg_iterations``: all their iterations
      (with those of attempts that fell back to a factorisation)
    - ``gradient_norm``: :math:`\lVert g\rVert_\infty`, ``scaled_gradient`` and ``predicted_decrease`` at
      the returned MAP
    - ``x``: the MAP vector (poses flattened, then landmarks); ``objective``: :math:`f(\hat x)`
    - ``log_posterior``: the unnormalised log posterior at the MAP, including Gaussian constants
    - ``regularised`` (bool) and ``regularisation`` (str): whether the information matrix at the MAP
      had to be regularised to be factorised (ill-conditioned problems; the Laplace marginals are
      then those of the regularised matrix)
    - ``optimise_s``, ``laplace_s``: seconds spent finding the MAP and computing the marginals
    - ``incremental_stages``: stretches solved before the whole run (0: one batch solve)
    """

    def __init__(self, model: SlamModel, max_iterations: int = 100, tolerance: float = 1e-8,
                 damping: str | None = None, initial_lambda: float = 1e-6,
                 max_lambda_decrease: float = 10.0,
                 wrap_residuals: bool = True, progress: bool = True,
                 strategy: str | None = None, gradient_tolerance: float = 1e-3, initial_radius=None,
                 incremental: int | None = 400, incremental_iterations: int = 10,
                 reuse_factorisation: bool = True):
        self.model = validation.model(model)
        self.max_iterations = positive_int("max_iterations", max_iterations)
        self.tolerance = positive_scalar("tolerance", tolerance)
        self.gradient_tolerance = positive_scalar("gradient_tolerance", gradient_tolerance)
        name = "strategy" if strategy is not None else "damping"
        strategy = strategy if strategy is not None else (damping if damping is not None else "dogleg")
        if strategy not in STRATEGIES:
            raise ValueError(f"{name}: unknown value {strategy!r}, expected one of {list(STRATEGIES)}")
        self.strategy = strategy
        self.initial_lambda = positive_scalar("initial_lambda", initial_lambda)
        self.max_lambda_decrease = positive_scalar("max_lambda_decrease", max_lambda_decrease)
        if self.max_lambda_decrease < 1.0:
            raise ValueError(f"max_lambda_decrease: must be >= 1, got {max_lambda_decrease}")
        self.initial_radius = None if initial_radius is None else positive_scalar("initial_radius", initial_radius)
        self.incremental = None if incremental is None else positive_int("incremental", incremental)
        self.incremental_iterations = positive_int("incremental_iterations", incremental_iterations)
        self.wrap_residuals = bool(wrap_residuals)
        self.progress = bool(progress)
        self.reuse_factorisation = bool(reuse_factorisation)

    @property
    def damping(self) -> str:
        """The older name of :attr:`strategy`."""
        return self.strategy

    # --- public -------------------------------------------------------------------
    def run(self, data: Dataset, initial=None) -> Estimate:
        """The MAP path and map of ``data`` with their Laplace marginal covariances.

        ``initial``: where the iteration starts: None or ``"dead-reckoning"`` (dead-reckoned
        poses, landmarks at their first sighting), an :class:`~slamedu.Estimate` (e.g. an EKF's,
        to start from a filter's answer), or an array ``x0`` of length 3T + 2M.
        """
        validation.dataset(data, self.model)
        start = time.perf_counter()
        graph = FactorGraph(self.model, data, wrap_residuals=self.wrap_residuals)
        structure = SlamStructure(graph.n_steps, graph.n_landmarks, data.obs_step, data.obs_landmark)
        config = self._config()
        from_dead_reckoning = initial is None or (isinstance(initial, str) and initial == "dead-reckoning")
        if from_dead_reckoning and (self.incremental is None or data.n_steps <= self.incremental):
            x0, stages = graph.initial_guess(), 0  # what grown_start gives, without a second graph
        elif from_dead_reckoning:
            x0, stages = self.grown_start(data)
        else:
            x0, stages = initial_vector(graph, initial), 0
        point, info = optimise(graph, structure, x0, config, progress=self.progress)
        info["incremental_stages"] = stages
        if not info["converged"]:
            warnings.warn(f"GaussNewtonSmoother: not converged in {info['iterations']} iterations "
                          f"(objective {info['objective']:.6g}): {info['stop_reason']}", RuntimeWarning, stacklevel=2)
        info["optimise_s"] = time.perf_counter() - start
        # The Laplace approximation: the Gauss-Newton information at the MAP, already factorised.
        pose_covs, landmark_covs = point.factor.marginals()
        info["regularised"] = bool(point.factor.info["regularised"])
        info["regularisation"] = point.factor.info["message"].strip()
        info["laplace_s"] = time.perf_counter() - start - info["optimise_s"]
        poses, landmarks = graph.unpack(point.x)
        info["log_posterior"] = graph.log_normaliser - info["objective"]
        return Estimate(poses=poses, pose_covs=pose_covs, landmarks=landmarks, landmark_covs=landmark_covs,
                        method="Gauss-Newton (Laplace)", kind="smoother",
                        runtime_s=time.perf_counter() - start, info=info,
                        posterior=LaplacePosterior(graph, point.x, lambda: point.hessian, factor=point.factor))

    def grown_start(self, data: Dataset):
        """``(x0, stages)``: where a run from dead reckoning starts, the answer of its stretch-by-stretch solve
        (see ``incremental``; dead reckoning itself when the run has at most ``incremental`` steps).
        The variational smoother starts from it too."""
        validation.dataset(data, self.model)
        if self.incremental is None or data.n_steps <= self.incremental:
            return FactorGraph(self.model, data, wrap_residuals=self.wrap_residuals).initial_guess(), 0
        config = {**self._config(), "max_iterations": self.incremental_iterations}
        return grow_from_dead_reckoning(self.model, data, self.incremental, config, self.wrap_residuals, self.progress)

    def _config(self) -> dict:
        return dict(strategy=self.strategy, tolerance=self.tolerance, gradient_tolerance=self.gradient_tolerance,
                    max_iterations=self.max_iterations, initial_lambda=self.initial_lambda,
                    max_lambda_decrease=self.max_lambda_decrease, initial_radius=self.initial_radius,
                    reuse_factorisation=self.reuse_factorisation)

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
    build=lambda model, options: GaussNewtonSmoother(model, progress=options.progress),
))


class _Fixed:
    """``graph`` with the unknowns outside ``free`` held at their values in ``x``: the objective and
    the linearisation over the free ones (what :func:`optimise` needs of a graph)."""

    def __init__(self, graph, x, free):
        self.graph, self.x, self.free = graph, np.array(x, dtype=float), free

    def _full(self, x_free):
        full = self.x.copy()
        full[self.free] = x_free
        return full

    def linearise(self, x_free, residuals=None):
        objective, residuals, jacobian = self.graph.linearise(self._full(x_free), residuals)
        return objective, residuals, jacobian.tocsc()[:, self.free].tocsr()

    def normal_equations(self, x_free, residuals=None):
        objective, residuals, gradient, hessian = self.graph.normal_equations(self._full(x_free), residuals)
        return objective, residuals, gradient[self.free], hessian[np.ix_(self.free, self.free)]

    def residuals(self, x_free):
        return self.graph.residuals(self._full(x_free))

    def objective_of(self, residuals):
        return self.graph.objective_of(residuals)


def _window(data: Dataset, start_pose, begin: int, end: int) -> Dataset:
    """Steps ``begin .. end-1`` of ``data`` as a run of their own, started from ``start_pose``."""
    rows = slice(data.obs_offsets[begin], data.obs_offsets[end])
    return Dataset(start_pose=np.asarray(start_pose, dtype=float), controls=data.controls[begin:end],
                   obs_step=data.obs_step[rows] - begin, obs_landmark=data.obs_landmark[rows], obs_z=data.obs_z[rows],
                   n_landmarks=data.n_landmarks, name=f"{data.name} [{begin}:{end}]")


def grow_from_dead_reckoning(model, data: Dataset, chunk: int, config: dict, wrap_residuals: bool = True,
                    progress: bool = False):
    """``(x0, stages)``: a start for the whole run built ``chunk`` steps at a time, each new stretch
    solved on its own: its poses (dead-reckoned from the last solved pose) and the landmarks it sees
    first are the unknowns, the landmarks mapped before are held where they were solved (the new
    stretch is localised against the map so far, which removes its heading drift). Each stage costs
    O(chunk), not O(prefix)."""
    T, M = data.n_steps, data.n_landmarks
    whole = FactorGraph(model, data, wrap_residuals=wrap_residuals)
    poses = np.empty((T, 3))
    landmarks = np.array(whole.unpack(whole.initial_guess())[1])  # the never-seen keep the prior mean
    seen = np.zeros(M, dtype=bool)
    stages = 0
    for begin in tqdm(range(0, T, chunk), desc="Gauss-Newton, stretch by stretch", delay=0.5, disable=not progress):
        end = min(begin + chunk, T)
        start_pose = data.start_pose if begin == 0 else poses[begin - 1]
        part = _window(data, start_pose, begin, end)
        guess = model.motion.rollout(start_pose, part.controls)
        new = np.zeros(M, dtype=bool)
        new[part.obs_landmark] = True
        new &= ~seen
        first = np.unique(part.obs_landmark, return_index=True)[1]
        fresh = first[new[part.obs_landmark[first]]]
        landmarks[part.obs_landmark[fresh]] = model.sensor.inverse(guess[part.obs_step[fresh]], part.obs_z[fresh])
        graph = FactorGraph(model, part, wrap_residuals=wrap_residuals)
        x = graph.pack(guess, landmarks)
        free = np.concatenate([np.arange(3 * (end - begin)), graph.landmark_index(np.flatnonzero(new)).ravel()])
        structure = SlamStructure(end - begin, int(new.sum()))
        point, _ = optimise(_Fixed(graph, x, free), structure, x[free], config, progress=False)
        x[free] = point.x
        window_poses, window_landmarks = graph.unpack(x)
        poses[begin:end], landmarks[new] = window_poses, window_landmarks[new]
        seen |= new
        stages += 1
    return whole.pack(poses, landmarks), stages
