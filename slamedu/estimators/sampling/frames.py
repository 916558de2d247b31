r"""The coordinates the sampler moves in: the world's, everything relative to the first pose, or that and
each pose by the range and bearing at which it sees a landmark (:class:`SightingFrame`, the default).

Range and bearing, and the car's motion between two poses, do not change when the whole path
and map are moved rigidly. So the only factor that holds the path's position and orientation is
the first motion factor, from the known start pose to pose 0 (its sd: the motion noise, 0.1 rad
on the matched seed world). Rotating everything about pose 0 by 0.1 rad moves a landmark 30 m
away by 3 m *along an arc*: in the world's coordinates that direction of the posterior is curved,
and a sampler with a fixed mass matrix moves along it slowly (plain HMC on the seed world does not
converge). Written relative to pose 0 it is one straight coordinate, pose 0's heading:

.. math::

    y = \big(s_0,\; R(\theta_0)^\top (p_t - p_0),\; \theta_t - \theta_0 \;(t \ge 1),\;
             R(\theta_0)^\top (m_j - p_0)\big),

with :math:`p` the positions and :math:`R(\theta)` the rotation by :math:`\theta`. The map back,
:math:`p_t = p_0 + R(\theta_0) r_t`, :math:`\theta_t = \theta_0 + \varphi_t`,
:math:`m_j = p_0 + R(\theta_0) l_j`, has a Jacobian that is block triangular with rotations
on its diagonal, so its determinant is 1: the density of :math:`y` is the posterior's, with no
correction. The headings are unwrapped (real numbers, not angles): the factors wrap their own
residuals.
"""
from __future__ import annotations

import numpy as np
import torch

from ...factors import FactorGraph
from ...geometry import wrap_angle
from ...models.sensors import RangeBearingSensor

FRAMES = ("sightings", "first-pose", "world")
#: A pose is written by its sighting where the arc bends by more than this many range sds over one
#: motion heading sd (on the matched seed world by 2 to 18, on the small circuit of the tests at most 0.03).
BEND = 1.0


class FirstPoseFrame:
    """Poses and landmarks relative to pose 0 (module docstring), for ``graph``'s layout."""

    name = "first-pose"

    def __init__(self, graph: FactorGraph):
        self.graph = graph

    def log_det(self, y: torch.Tensor) -> torch.Tensor:
        r""":math:`\log\lvert\det \partial x/\partial y\rvert` (...,): 0, the map keeps volume."""
        return torch.zeros(y.shape[:-1], dtype=y.dtype, device=y.device)

    def pull_back(self, y: np.ndarray, x: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        r"""The gradient in these coordinates, :math:`(\partial x/\partial y)^\top g`, of a function whose
        gradient in the world's is ``gradient``; ``x = to_world(y)``; all (C, n), numpy."""
        graph = self.graph
        poses, landmarks = graph.unpack(x)
        g_poses, g_landmarks = (part.copy() for part in graph.unpack(gradient))
        theta0 = graph.unpack(y)[0][..., 0, 2][..., None]
        cos, sin = np.cos(theta0), np.sin(theta0)

        def unrotate(g):  # R(theta_0)^T g, g (C, k, 2)
            return np.stack([cos * g[..., 0] + sin * g[..., 1], cos * g[..., 1] - sin * g[..., 0]], -1)

        def turn(points, g):  # d/d theta_0 of p_0 + R(theta_0) offset, dotted with g: cross(point - p_0, g)
            offset = points - poses[..., :1, :2]
            return (offset[..., 0] * g[..., 1] - offset[..., 1] * g[..., 0]).sum(-1)

        out_poses, out_landmarks = np.empty_like(g_poses), unrotate(g_landmarks)
        out_poses[..., 1:, :2] = unrotate(g_poses[..., 1:, :2])
        out_poses[..., 1:, 2] = g_poses[..., 1:, 2]
        out_poses[..., 0, :2] = g_poses[..., :, :2].sum(-2) + g_landmarks.sum(-2)
        out_poses[..., 0, 2] = (g_poses[..., :, 2].sum(-1) + turn(poses[..., 1:, :2], g_poses[..., 1:, :2])
                                + turn(landmarks, g_landmarks))
        lead = y.shape[:-1]
        return np.concatenate([out_poses.reshape(*lead, -1), out_landmarks.reshape(*lead, -1)], -1)

    def log_det_gradient(self, y: np.ndarray) -> np.ndarray:
        """The gradient of :meth:`log_det` (C, n): 0."""
        return np.zeros_like(y)

    def to_world(self, y: torch.Tensor) -> torch.Tensor:
        """World coordinates x (..., n) of relative coordinates ``y`` (..., n), in torch (differentiable)."""
        poses, landmarks = self.graph.unpack(y)
        first = poses[..., :1, :]  # (..., 1, 3): pose 0 itself
        cos, sin = torch.cos(first[..., 2:3]), torch.sin(first[..., 2:3])

        def place(offsets):  # p_0 + R(theta_0) offsets, offsets (..., k, 2)
            return first[..., :2] + torch.cat([cos * offsets[..., :1] - sin * offsets[..., 1:],
                                               sin * offsets[..., :1] + cos * offsets[..., 1:]], -1)

        rest = torch.cat([place(poses[..., 1:, :2]), first[..., 2:] + poses[..., 1:, 2:]], -1)
        lead = y.shape[:-1]
        return torch.cat([first.reshape(*lead, 3), rest.reshape(*lead, -1), place(landmarks).reshape(*lead, -1)], -1)

    def from_world(self, x: np.ndarray) -> np.ndarray:
        """Relative coordinates of one world vector ``x`` (n,), the headings unwrapped along the path
        from the start pose (so that nearby world vectors have nearby coordinates)."""
        graph = self.graph
        poses, landmarks = graph.unpack(np.asarray(x, dtype=float))
        headings = np.unwrap(np.concatenate([[graph.data.start_pose[2]], poses[:, 2]]))[1:]
        p0, theta0 = poses[0, :2], headings[0]
        rotation = np.array([[np.cos(theta0), -np.sin(theta0)], [np.sin(theta0), np.cos(theta0)]])
        relative = np.column_stack([(poses[:, :2] - p0) @ rotation, headings - theta0])
        relative[0] = [p0[0], p0[1], theta0]
        return graph.pack(relative, (landmarks - p0) @ rotation)


class WorldFrame:
    """The world's own coordinates (the headings unwrapped along the path)."""

    name = "world"

    def __init__(self, graph: FactorGraph):
        self.graph = graph

    log_det = FirstPoseFrame.log_det
    log_det_gradient = FirstPoseFrame.log_det_gradient

    def pull_back(self, y, x, gradient):
        return np.array(gradient, dtype=float)

    def to_world(self, y: torch.Tensor) -> torch.Tensor:
        return y

    def from_world(self, x: np.ndarray) -> np.ndarray:
        poses, landmarks = self.graph.unpack(np.asarray(x, dtype=float))
        poses = poses.copy()
        poses[:, 2] = np.unwrap(np.concatenate([[self.graph.data.start_pose[2]], poses[:, 2]]))[1:]
        return self.graph.pack(poses, landmarks)


class SightingFrame(FirstPoseFrame):
    r"""As :class:`FirstPoseFrame`, and each pose :math:`t \ge 1` that sees a landmark written as the range
    :math:`\rho_t` and bearing :math:`\beta_t` at which it sees one, :math:`j`:

    .. math::

        p_t = m_j - \rho_t\,\big(\cos(\theta_t + \beta_t),\ \sin(\theta_t + \beta_t)\big),

    the coordinates of pose t being :math:`(\rho_t, \beta_t, \theta_t - \theta_0)`. A precise range and
    bearing pin a pose to an arc about the landmark, along which the loose heading moves it: a curved
    ridge, in the world's coordinates (and in :class:`FirstPoseFrame`'s), that bends away from its own
    tangent by :math:`\rho(1 - \cos\sigma_\theta)` over one motion heading sd :math:`\sigma_\theta`, on
    the matched seed world 2 to 18 range sds. Here the measurement is two of the coordinates
    themselves, so the ridge is straight; the curvature goes to the motion factors, whose noise is ten
    times wider there. Of the landmarks a step sees, the farthest (its arc bends most); a pose is
    written so only where that bend exceeds ``BEND`` range sds (elsewhere the posterior is nearly
    Gaussian in the first-pose frame, and the polar map would only add curvature), and only for a
    range-bearing sensor. The map is not volume-preserving: :math:`\lvert\det\rvert = \prod_t \rho_t`
    over the poses so written (polar coordinates), which :meth:`log_det` gives to the sampler.

    On the matched seed world (64 chains x 1,000 draws, target_accept 0.95) this frame left 4 divergent
    trajectories and a worst R-hat of 1.009 where the first-pose frame left 187 and 1.085; writing each
    pose by the *first* landmark of its step left 64, by the nearest 163
    (``benchmarks/bench_hmc_reference.py``).
    """

    name = "sightings"

    def __init__(self, graph: FactorGraph):
        super().__init__(graph)
        data = graph.data
        steps, landmarks = [], []
        model = graph.model
        if type(model.sensor).h is RangeBearingSensor.h:  # a range and a bearing: the frame applies
            obs_step, ranges = np.asarray(data.obs_step), np.asarray(data.obs_z)[:, 0]
            # the arc's bend over one motion heading sd, rho (1 - cos sd), against the range's sd
            bend = ranges * (1 - np.cos(np.sqrt(model.motion_noise[2, 2]))) / np.sqrt(model.obs_noise[0, 0])
            for step in np.unique(obs_step[obs_step >= 1]):
                rows = np.flatnonzero(obs_step == step)
                farthest = rows[np.argmax(ranges[rows])]  # its arc bends most
                if bend[farthest] > BEND:
                    steps.append(step)
                    landmarks.append(data.obs_landmark[farthest])
        #: the poses written by a sighting, and the landmark each one is written about
        self.steps, self.landmarks = np.asarray(steps, dtype=int), np.asarray(landmarks, dtype=int)
        self._seen = np.zeros((graph.n_landmarks, len(self.steps)))  # (M, S): landmark j of sighted pose s
        self._seen[self.landmarks, np.arange(len(self.steps))] = 1.0

    def to_world(self, y: torch.Tensor) -> torch.Tensor:
        x = super().to_world(y)
        if len(self.steps) == 0:
            return x
        poses, landmarks = self.graph.unpack(x)
        sight = self.graph.unpack(y)[0][..., self.steps, :]  # (..., S, 3): rho, beta, heading - heading_0
        angle = poses[..., self.steps, 2] + sight[..., 1]  # theta_t + beta_t
        seen = landmarks[..., self.landmarks, :]
        placed = seen - sight[..., :1] * torch.stack([torch.cos(angle), torch.sin(angle)], -1)
        positions = poses[..., :2].clone()
        positions[..., self.steps, :] = placed
        poses = torch.cat([positions, poses[..., 2:]], -1)
        lead = y.shape[:-1]
        return torch.cat([poses.reshape(*lead, -1), landmarks.reshape(*lead, -1)], -1)

    def from_world(self, x: np.ndarray) -> np.ndarray:
        y = super().from_world(x)
        poses, landmarks = self.graph.unpack(np.asarray(x, dtype=float))
        relative, rel_landmarks = self.graph.unpack(y)
        relative = relative.copy()
        theta = relative[0, 2] + relative[self.steps, 2]  # the unwrapped headings
        offset = landmarks[self.landmarks] - poses[self.steps, :2]
        relative[self.steps, 0] = np.linalg.norm(offset, axis=1)
        relative[self.steps, 1] = wrap_angle(np.arctan2(offset[:, 1], offset[:, 0]) - theta)
        return self.graph.pack(relative, rel_landmarks)

    def log_det(self, y: torch.Tensor) -> torch.Tensor:
        r""":math:`\sum_t \log\lvert\rho_t\rvert` (...,) over the poses written by a sighting."""
        return torch.log(torch.abs(self.graph.unpack(y)[0][..., self.steps, 0])).sum(-1)

    def log_det_gradient(self, y: np.ndarray) -> np.ndarray:
        out = np.zeros_like(y)
        rows = 3 * self.steps
        out[..., rows] = 1.0 / y[..., rows]
        return out

    def pull_back(self, y, x, gradient):
        graph = self.graph
        poses, landmarks = graph.unpack(x)
        sight = graph.unpack(y)[0][..., self.steps, :]
        g_poses, g_landmarks = (part.copy() for part in graph.unpack(np.asarray(gradient, dtype=float)))
        angle = poses[..., self.steps, 2] + sight[..., 1]
        cos, sin = np.cos(angle), np.sin(angle)
        g_placed = g_poses[..., self.steps, :2]  # p_t = m_j - rho (cos, sin)(theta_t + beta_t)
        g_rho = -(cos * g_placed[..., 0] + sin * g_placed[..., 1])
        g_beta = sight[..., 0] * (sin * g_placed[..., 0] - cos * g_placed[..., 1])
        g_poses[..., self.steps, 2] += g_beta  # theta_t enters as beta_t does
        g_landmarks += self._seen @ g_placed  # and m_j as itself
        g_poses[..., self.steps, :2] = 0.0
        lead = y.shape[:-1]
        world = np.concatenate([g_poses.reshape(*lead, -1), g_landmarks.reshape(*lead, -1)], -1)
        out = FirstPoseFrame.pull_back(self, y, x, world)
        rows = 3 * self.steps
        out[..., rows], out[..., rows + 1] = g_rho, g_beta
        return out


def make_frame(name: str, graph: FactorGraph):
    return {"sightings": SightingFrame, "first-pose": FirstPoseFrame, "world": WorldFrame}[name](graph)
