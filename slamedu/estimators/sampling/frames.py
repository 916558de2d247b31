r"""The coordinates the sampler moves in: the world's, or everything relative to the first pose.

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

FRAMES = ("first-pose", "world")


class FirstPoseFrame:
    """Poses and landmarks relative to pose 0 (module docstring), for ``graph``'s layout."""

    name = "first-pose"

    def __init__(self, graph: FactorGraph):
        self.graph = graph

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

    def to_world(self, y: torch.Tensor) -> torch.Tensor:
        return y

    def from_world(self, x: np.ndarray) -> np.ndarray:
        poses, landmarks = self.graph.unpack(np.asarray(x, dtype=float))
        poses = poses.copy()
        poses[:, 2] = np.unwrap(np.concatenate([[self.graph.data.start_pose[2]], poses[:, 2]]))[1:]
        return self.graph.pack(poses, landmarks)


def make_frame(name: str, graph: FactorGraph):
    return {"first-pose": FirstPoseFrame, "world": WorldFrame}[name](graph)
