r"""Where a smoother starts from dead reckoning on a long run: the answer built up stretch by stretch.

A single batch solve from raw dead reckoning can end in a wrong local optimum when the heading
has drifted far (MR.CLAM robot 3, lesson 8). :func:`grown_start` solves the run ``chunk`` steps at
a time instead: each stretch's poses (dead-reckoned from the last solved pose) and the landmarks it
sees first are the unknowns, the landmarks mapped before are held where they were solved, so each
new stretch is localised against the map so far (which removes its heading drift) at a cost of
O(chunk), not of the run. Incremental smoothers (iSAM) avoid the wrong optimum the same way.
Gauss-Newton and the variational smoother both start from it.

A stretch's graph holds only the landmarks it sees (the others are in none of its factors), so its
cost does not grow with the map. Holding the mapped landmarks keeps the first lap's drift in the map
for every later lap; ``prefixes`` solves the run so far whole at the steps named, so that the later
stretches are localised against a map whose first loop closures are solved (Gauss-Newton's long-run
path: the first 1600 steps, at T = 10^5, M = 1000 the start's objective 6.80e6 -> 0.99e6, the optimum 0.925e6).
"""
from __future__ import annotations

from functools import partial

import numpy as np
from tqdm import tqdm

from ...data import Dataset
from ...factors import FactorGraph
from ...linalg import SlamStructure
from .gauss_newton_steps import Settings, optimise
from .gauge import rigid_alignment
from .small_problem import fused


#: On the long-run path (the smoothers' ``long_run``) from dead reckoning, the stretches' prefix of this many steps is
#: solved whole, ``LONG_RUN_PREFIX_ITERATIONS`` iterations, before the later stretches are localised
#: against its map (:func:`~slamedu.estimators.smoothers.initialisation.grown_start`'s ``prefixes``).
#: Measured on the circuit of T = 10^5, M = 1000 (a lap some 390 steps): the start's objective 6.80e6
#: -> 0.99e6 (the optimum 0.925e6), the whole-run iterations 10 -> 3.
LONG_RUN_PREFIX = 1600
LONG_RUN_PREFIX_ITERATIONS = 2

def grown_start(model, data: Dataset, chunk: int | None, wrap_residuals: bool = True,
                settings: Settings = Settings(max_iterations=10), progress: bool = False, prefixes=(),
                prefix_settings: Settings = Settings(max_iterations=5), fused_stretches: bool = False):
    """``(x0, stages)``: the start of a run from dead reckoning, built ``chunk`` steps at a time (module
    docstring), each stretch iterated by :func:`optimise` with ``settings``. A run of at most ``chunk``
    steps (or ``chunk=None``) starts from dead reckoning itself, in 0 stages.

    ``prefixes``: step counts at which, once the stretches have reached them (at the first stretch end
    at or past each), the whole prefix so far
    (its poses and every landmark it sees) is iterated by :func:`optimise` with ``prefix_settings`` and
    the rigid-motion step (:mod:`~slamedu.estimators.smoothers.gauge`), on the sparse solver core: the
    loop closures of the first laps are then solved before the later stretches are localised against
    the map, which otherwise keeps the first lap's drift for the whole-run fit to undo (each is a stage).
    ``fused_stretches``: the stretches small enough for the dense path use the fused small-problem passes
    (:mod:`~slamedu.estimators.smoothers.small_problem`; the same values to rounding, about half the time;
    off by default so that the runs that start here, lesson 8's, stay as they were to the last digit)."""
    T, M = data.n_steps, data.n_landmarks
    whole = FactorGraph(model, data, wrap_residuals=wrap_residuals)
    if chunk is None or T <= chunk:
        return whole.initial_guess(), 0
    poses = np.empty((T, 3))
    landmarks = np.array(whole.unpack(whole.initial_guess())[1])  # the never-seen keep the prior mean
    seen = np.zeros(M, dtype=bool)
    stages = 0
    pending = sorted(int(p) for p in prefixes)
    local_model = model.replace(n_landmarks=None)  # a stretch's graph holds only the landmarks it sees
    for begin in tqdm(range(0, T, chunk), desc="Gauss-Newton, stretch by stretch", delay=0.5, disable=not progress):
        end = min(begin + chunk, T)
        start_pose = data.start_pose if begin == 0 else poses[begin - 1]
        part, sees = _stretch(data, start_pose, begin, end)
        guess = model.motion.rollout(start_pose, data.controls[begin:end])
        if part is None:  # nothing seen: the motion factors alone, satisfied exactly by dead reckoning
            poses[begin:end] = guess
            stages += 1
            continue
        new = ~seen[sees]  # of the stretch's landmarks (local numbers), those first seen in it
        first = np.unique(part.obs_landmark, return_index=True)[1]  # each local landmark's first sighting
        landmarks[sees[new]] = model.sensor.inverse(guess[part.obs_step[first[new]]], part.obs_z[first[new]])
        graph = FactorGraph(local_model, part, wrap_residuals=wrap_residuals)
        x = graph.pack(guess, landmarks[sees])
        free = np.concatenate([np.arange(3 * (end - begin)), graph.landmark_index(np.flatnonzero(new)).ravel()])
        structure = SlamStructure(end - begin, int(new.sum()))
        # The priors of the landmarks it does not see, constant here, keep the objective (and so the
        # stopping rule's max(f, 1)) that of a stretch graph over the whole map.
        unseen = np.ones(M, dtype=bool)
        unseen[sees] = False
        offset = 0.5 * graph.prior_scale ** 2 * float(((landmarks[unseen] - model.landmark_prior_mean) ** 2).sum())
        fast = fused(graph) if fused_stretches and structure.uses_dense() else None
        point, _ = optimise(_Held(graph if fast is None else fast, x, free, offset), structure, x[free], settings,
                            progress=False)
        x[free] = point.x
        stretch_poses, stretch_landmarks = graph.unpack(x)
        poses[begin:end], landmarks[sees[new]] = stretch_poses, stretch_landmarks[new]
        seen[sees] = True
        stages += 1
        if pending and end >= pending[0] and end < T:  # the first stretch end at or past the next prefix
            _solve_prefix(model, data, end, poses, landmarks, wrap_residuals, prefix_settings)
            stages += 1
            pending = [p for p in pending if p > end]
    return whole.pack(poses, landmarks), stages


def _solve_prefix(model, data, end, poses, landmarks, wrap_residuals, settings):
    """Iterate steps ``0 .. end-1`` of ``data`` and the landmarks they see as a run of their own, from
    ``poses[:end]`` and ``landmarks``; the answer is written back into both."""
    part, sees = _stretch(data, data.start_pose, 0, end)
    if part is None:
        return
    graph = FactorGraph(model.replace(n_landmarks=None), part, wrap_residuals=wrap_residuals)
    structure = SlamStructure(end, len(sees), part.obs_step, part.obs_landmark)
    if structure.uses_dense():
        return
    point, _ = optimise(graph, structure, graph.pack(poses[:end], landmarks[sees]), settings, progress=False,
                        align=partial(rigid_alignment, graph))
    poses[:end], landmarks[sees] = graph.unpack(point.x)


def _stretch(data: Dataset, start_pose, begin: int, end: int):
    """``(part, sees)``: steps ``begin .. end-1`` of ``data`` as a run of their own, started from
    ``start_pose``, with only the landmarks they see, numbered ``0 .. len(sees)-1`` (``sees``: their
    numbers in ``data``, ascending; ``part`` is None when they see none). The landmarks the stretch does not see are in none of its factors
    but their priors (constants here), so leaving them out changes nothing but the size of the problem:
    its matrices are (3 chunk + 2 seen)^2, not (3 chunk + 2M)^2."""
    rows = slice(data.obs_offsets[begin], data.obs_offsets[end])
    sees, local = np.unique(data.obs_landmark[rows], return_inverse=True)
    if len(sees) == 0:
        return None, sees
    part = Dataset(start_pose=np.asarray(start_pose, dtype=float), controls=data.controls[begin:end],
                   obs_step=data.obs_step[rows] - begin, obs_landmark=local.reshape(-1), obs_z=data.obs_z[rows],
                   n_landmarks=len(sees), name=f"{data.name} [{begin}:{end}]")
    return part, sees


class _Held:
    """``graph`` with the unknowns outside ``free`` held at their values in ``x``: the objective and
    the linearisation over the free ones (what :func:`optimise` needs of a graph), the objective plus
    the constant ``offset``."""

    def __init__(self, graph, x, free, offset=0.0):
        self.graph, self.x, self.free, self.offset = graph, np.array(x, dtype=float), free, float(offset)

    def _full(self, x_free):
        full = self.x.copy()
        full[self.free] = x_free
        return full

    def linearise(self, x_free, residuals=None):
        objective, residuals, jacobian = self.graph.linearise(self._full(x_free), residuals)
        return objective + self.offset, residuals, jacobian.tocsc()[:, self.free].tocsr()

    def normal_equations(self, x_free, residuals=None):
        objective, residuals, gradient, hessian = self.graph.normal_equations(self._full(x_free), residuals)
        return objective + self.offset, residuals, gradient[self.free], hessian[np.ix_(self.free, self.free)]

    def residuals(self, x_free):
        return self.graph.residuals(self._full(x_free))

    def objective_of(self, residuals):
        return self.graph.objective_of(residuals) + self.offset
