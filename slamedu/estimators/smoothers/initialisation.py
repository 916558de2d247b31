r"""Where a smoother starts from dead reckoning on a long run: the answer built up stretch by stretch.

A single batch solve from raw dead reckoning can end in a wrong local optimum when the heading
has drifted far (MR.CLAM robot 3, lesson 8). :func:`grown_start` solves the run ``chunk`` steps at
a time instead: each stretch's poses (dead-reckoned from the last solved pose) and the landmarks it
sees first are the unknowns, the landmarks mapped before are held where they were solved, so each
new stretch is localised against the map so far (which removes its heading drift) at a cost of
O(chunk), not of the run. Incremental smoothers (iSAM) avoid the wrong optimum the same way.
Gauss-Newton and the variational smoother both start from it.
"""
from __future__ import annotations

import numpy as np
from tqdm import tqdm

from ...data import Dataset
from ...factors import FactorGraph
from ...linalg import SlamStructure
from .gauss_newton_steps import Settings, optimise


def grown_start(model, data: Dataset, chunk: int | None, wrap_residuals: bool = True,
                settings: Settings = Settings(max_iterations=10), progress: bool = False):
    """``(x0, stages)``: the start of a run from dead reckoning, built ``chunk`` steps at a time (module
    docstring), each stretch iterated by :func:`optimise` with ``settings``. A run of at most ``chunk``
    steps (or ``chunk=None``) starts from dead reckoning itself, in 0 stages."""
    T, M = data.n_steps, data.n_landmarks
    whole = FactorGraph(model, data, wrap_residuals=wrap_residuals)
    if chunk is None or T <= chunk:
        return whole.initial_guess(), 0
    poses = np.empty((T, 3))
    landmarks = np.array(whole.unpack(whole.initial_guess())[1])  # the never-seen keep the prior mean
    seen = np.zeros(M, dtype=bool)
    stages = 0
    for begin in tqdm(range(0, T, chunk), desc="Gauss-Newton, stretch by stretch", delay=0.5, disable=not progress):
        end = min(begin + chunk, T)
        start_pose = data.start_pose if begin == 0 else poses[begin - 1]
        part = _stretch(data, start_pose, begin, end)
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
        point, _ = optimise(_Held(graph, x, free), structure, x[free], settings, progress=False)
        x[free] = point.x
        stretch_poses, stretch_landmarks = graph.unpack(x)
        poses[begin:end], landmarks[new] = stretch_poses, stretch_landmarks[new]
        seen |= new
        stages += 1
    return whole.pack(poses, landmarks), stages


def _stretch(data: Dataset, start_pose, begin: int, end: int) -> Dataset:
    """Steps ``begin .. end-1`` of ``data`` as a run of their own, started from ``start_pose``."""
    rows = slice(data.obs_offsets[begin], data.obs_offsets[end])
    return Dataset(start_pose=np.asarray(start_pose, dtype=float), controls=data.controls[begin:end],
                   obs_step=data.obs_step[rows] - begin, obs_landmark=data.obs_landmark[rows], obs_z=data.obs_z[rows],
                   n_landmarks=data.n_landmarks, name=f"{data.name} [{begin}:{end}]")


class _Held:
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
