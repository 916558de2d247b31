r"""The batched torch evaluation of the log joint :math:`\log p(x_s, Z)` and its gradient for the samples
:math:`x_s` of q, which the natural-gradient optimizer (:mod:`.natural`) calls once per ELBO evaluation.

Each sample's value and gradient are independent of the others, and each factor's term depends only on its
own few variables, so the batch can be cut either way without changing more than the rounding:

* **by samples** (a short run): a few whole samples at a time, :data:`CPU_CHUNK_RESIDUALS` residuals per
  torch call;
* **by factors** (a long run, where one sample alone has more residuals than that): all the samples, but a
  stretch of the motion factors or a slice of the measurements at a time, each with its own small autograd
  graph on the variables it touches (a motion stretch on its poses, a measurement slice on the poses and
  landmarks it gathers); their gradients are added into the whole gradient by index.

Some 30 arrays of a call's size pass through memory per evaluation: a call of ``CPU_CHUNK_RESIDUALS``
(1 MB arrays) stays in cache, a whole long run's (80 MB a sample at T = 40,000, fresh pages past glibc's
mmap threshold) streams from main memory. Measured per step and sample at T = 5,000, 10,000, 40,000: 421, 431,
514 ns by samples, 646, 735, 816 ns whole. At T = 10^5, M = 1000 (32 samples of 2.2 million residuals) one sample
alone is past the cache; ``benchmarks/bench_log_joint.py`` prints the ways side by side.
"""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import torch

from ...factors import FactorGraph
from .. import base

#: Residuals (samples x residuals) per torch call on the CPU (see the module docstring) ...
CPU_CHUNK_RESIDUALS = 2**17
#: ... and per call by factors, where each slice's call also sets up its autograd graph. At T = 10^5,
#: M = 1000, 32 samples (``benchmarks/bench_log_joint.py``, two runs on the shared machine): 2^17 / 2^18 /
#: 2^19 / 2^20 residuals a call 4.28 / 3.94 / 3.94 / 4.13 s and 6.51 / 6.09 / 5.42 / 5.74 s, against 5.13 and
#: 6.24 s by samples one at a time and 18.7 and 29.5 s for the whole batch in one call.
FACTOR_CHUNK_RESIDUALS = 2**19


@contextmanager
def threads_for(batch_size: int, device):
    """Evaluate small CPU batches on one thread: below ~1e6 entries, thread hand-offs cost more than
    they save (ten times more on a busy two-core machine). The setting is restored afterwards."""
    if device.type != "cpu" or batch_size > 1_000_000:
        yield
        return
    with base.torch_threads(1):
        yield


def log_joint_and_grad(graph: FactorGraph, x: np.ndarray, dtype=torch.float64, device=torch.device("cpu"),
                       chunk_residuals: int | None = None):
    """``(log p (S,), gradients (S, n))`` of the samples ``x`` (S, n), in numpy.

    ``chunk_residuals``: residuals per torch call on the CPU (default :data:`CPU_CHUNK_RESIDUALS`, and
    :data:`FACTOR_CHUNK_RESIDUALS` by factors); by samples when one sample fits, else by factors (see the
    module docstring). Off the CPU: one call."""
    x = np.asarray(x, dtype=float)
    chunk = CPU_CHUNK_RESIDUALS if chunk_residuals is None else int(chunk_residuals)
    if device.type == "cpu" and graph.n_residuals > chunk:
        return _by_factors(graph, x, dtype, device, FACTOR_CHUNK_RESIDUALS if chunk_residuals is None else chunk)
    per_call = len(x) if device.type != "cpu" else max(1, chunk // graph.n_residuals)
    log_joint, grad = np.empty(len(x)), np.empty(x.shape)
    for start in range(0, len(x), per_call):
        rows = slice(start, start + per_call)
        batch = torch.as_tensor(x[rows], dtype=dtype, device=device).requires_grad_(True)
        value = graph.log_posterior_torch(batch)
        (gradient,) = torch.autograd.grad(value.sum(), batch)
        log_joint[rows], grad[rows] = value.detach().cpu().double().numpy(), gradient.cpu().double().numpy()
    return log_joint, grad


def _by_factors(graph: FactorGraph, x: np.ndarray, dtype, device, chunk: int):
    """:func:`log_joint_and_grad` a stretch of factors at a time, every sample in each call."""
    n_samples, data = len(x), graph.data
    like = dict(dtype=dtype, device=device)
    batch = torch.as_tensor(x, **like)
    poses, landmarks = graph.unpack(batch)
    pose_grad, landmark_grad = torch.zeros_like(poses), torch.zeros_like(landmarks)
    value = torch.full((n_samples,), float(graph.log_normaliser), **like)
    controls, start = torch.as_tensor(data.controls, **like), torch.as_tensor(data.start_pose, **like)

    # motion factors, steps [a, b): poses a-1 .. b-1 (the start pose before step 0 is known)
    per_call = max(2, chunk // (3 * n_samples))
    for a in range(0, graph.n_steps, per_call):
        b, low = min(graph.n_steps, a + per_call), max(a - 1, 0)
        leaf = poses[:, low:b].clone().requires_grad_(True)
        if a == 0:
            previous, current = torch.cat([start.expand(n_samples, 1, 3), leaf[:, :-1]], 1), leaf
        else:
            previous, current = leaf[:, :-1], leaf[:, 1:]
        terms = graph.log_density_torch(motion=graph.motion_errors_torch(previous, current, controls[a:b]))
        (gradient,) = torch.autograd.grad(terms.sum(), leaf)
        value += terms.detach()
        pose_grad[:, low:b] += gradient

    # measurements [a, b): the poses and landmarks they gather
    steps, seen = torch.as_tensor(data.obs_step, device=device), torch.as_tensor(data.obs_landmark, device=device)
    z = torch.as_tensor(data.obs_z, **like)
    per_call = max(1, chunk // (2 * n_samples))
    for a in range(0, graph.n_obs, per_call):
        rows = slice(a, a + per_call)
        pose = poses[:, steps[rows]].requires_grad_(True)  # gathered: a copy, its own leaf
        landmark = landmarks[:, seen[rows]].requires_grad_(True)
        terms = graph.log_density_torch(observed=graph.observation_errors_torch(pose, landmark, z[rows]))
        gradient_pose, gradient_landmark = torch.autograd.grad(terms.sum(), (pose, landmark))
        value += terms.detach()
        pose_grad.index_add_(1, steps[rows], gradient_pose)
        landmark_grad.index_add_(1, seen[rows], gradient_landmark)

    # the landmark priors (M of them: one call)
    leaf = landmarks.clone().requires_grad_(True)
    terms = graph.log_density_torch(prior=leaf - torch.as_tensor(graph.model.landmark_prior_mean, **like))
    (gradient,) = torch.autograd.grad(terms.sum(), leaf)
    value += terms.detach()
    landmark_grad += gradient
    grad = torch.cat([pose_grad.reshape(n_samples, -1), landmark_grad.reshape(n_samples, -1)], 1)
    return value.cpu().double().numpy(), grad.cpu().double().numpy()
