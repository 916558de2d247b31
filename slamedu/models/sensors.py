r"""What the sensor sees: :math:`z = h(s, m) + v`, range and bearing, with its Jacobians and inverse.

``pose`` is ``(..., 3)``, ``landmark`` and ``z`` ``(..., 2)``, any leading batch shape, numpy or
torch (:mod:`.arrays`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from ..validation import finite_array, positive_scalar
from .arrays import prepare, stack_matrix


@dataclass(frozen=True)
class RangeBearingSensor:
    r"""Range and bearing to landmarks, within a range band and a field of view.

    .. math::

        r = \sqrt{\Delta_x^2 + \Delta_y^2}, \qquad
        \beta = \operatorname{wrap}\!\big(\operatorname{atan2}(\Delta_y, \Delta_x) - \theta\big),
        \qquad \Delta = m - (x, y)

    A landmark is visible when ``min_range <= r <= max_range`` and
    ``min_bearing <= beta <= max_bearing``.
    """

    min_range: float = 1.0
    max_range: float = 50.0
    min_bearing: float = -0.3 * np.pi
    max_bearing: float = 0.3 * np.pi
    #: Which measurement components are angles (their residuals are wrapped).
    angle_mask = (False, True)
    #: ``h`` depends on the pose and the landmark only through the landmark's offset
    #: :math:`m - (x, y)` and the heading: :math:`h(s, m) = h((0, 0, \theta), m - (x, y))`. An
    #: estimator that integrates an observation factor over a Gaussian (the structured VI's
    #: cubature) then works in these 3 coordinates instead of 5. A subclass whose ``h`` is not of
    #: this form must set it to False.
    translation_invariant = True

    def __post_init__(self):
        lo = positive_scalar("min_range", self.min_range, allow_zero=True)
        hi = positive_scalar("max_range", self.max_range)
        if lo >= hi:
            raise ValueError(f"min_range: must be below max_range, got min_range={lo} >= max_range={hi}")
        for name in ("min_bearing", "max_bearing"):
            value = float(finite_array(name, getattr(self, name), shape=()))
            if not -np.pi <= value <= np.pi:
                raise ValueError(f"{name}: must lie in [-pi, pi], got {value}")
            object.__setattr__(self, name, value)
        if self.min_bearing >= self.max_bearing:
            raise ValueError(
                f"min_bearing: must be below max_bearing, got {self.min_bearing} >= {self.max_bearing}"
            )
        object.__setattr__(self, "min_range", lo)
        object.__setattr__(self, "max_range", hi)

    def h(self, pose, landmark):
        """Predicted measurement ``(..., 2)``: range and wrapped bearing of ``landmark`` from ``pose``."""
        xp, (pose, landmark) = prepare(pose, landmark)
        dx = landmark[..., 0] - pose[..., 0]
        dy = landmark[..., 1] - pose[..., 1]
        return xp.stack([xp.sqrt(dx * dx + dy * dy), wrap_angle(xp.arctan2(dy, dx) - pose[..., 2])], -1)

    def residual(self, z, predicted):
        """``z - predicted`` with the bearing difference wrapped to [-pi, pi) (numpy or torch).

        The one place a measurement residual (innovation) is formed: every estimator uses it.
        """
        xp, (z, predicted) = prepare(z, predicted)
        difference = z - predicted
        return xp.stack([difference[..., 0], wrap_angle(difference[..., 1])], -1)

    def visible(self, pose, landmark):
        """Boolean mask ``(...)``: is ``landmark`` inside the range band and field of view?"""
        z = self.h(pose, landmark)
        r, bearing = z[..., 0], z[..., 1]
        return (
            (self.min_range <= r) & (r <= self.max_range)
            & (self.min_bearing <= bearing) & (bearing <= self.max_bearing)
        )

    def jacobians(self, pose, landmark):
        r"""``(H_pose (..., 2, 3), H_landmark (..., 2, 2))`` of :math:`h` at ``pose, landmark``.

        .. math::

            H_s = \begin{pmatrix} -\Delta_x/r & -\Delta_y/r & 0 \\
                                  \Delta_y/q & -\Delta_x/q & -1 \end{pmatrix}, \quad
            H_m = \begin{pmatrix} \Delta_x/r & \Delta_y/r \\ -\Delta_y/q & \Delta_x/q \end{pmatrix},
            \quad q = r^2
        """
        xp, (pose, landmark) = prepare(pose, landmark)
        dx = landmark[..., 0] - pose[..., 0]
        dy = landmark[..., 1] - pose[..., 1]
        q = dx * dx + dy * dy
        r = xp.sqrt(q)
        zero = xp.zeros_like(r)
        h_landmark = stack_matrix([[dx / r, dy / r], [-dy / q, dx / q]], xp)
        h_pose = stack_matrix([[-dx / r, -dy / r, zero], [dy / q, -dx / q, zero - 1.0]], xp)
        return h_pose, h_landmark

    def inverse(self, pose, z):
        r"""The landmark that would produce measurement ``z`` from ``pose``: ``(..., 2)``.

        :math:`m = (x + r\cos(\theta + \beta),\; y + r\sin(\theta + \beta))`; used to
        initialise a landmark at its first sighting.
        """
        xp, (pose, z) = prepare(pose, z)
        direction = pose[..., 2] + z[..., 1]
        return xp.stack(
            [pose[..., 0] + z[..., 0] * xp.cos(direction), pose[..., 1] + z[..., 0] * xp.sin(direction)], -1
        )

    def inverse_jacobians(self, pose, z):
        """``(G_pose (..., 2, 3), G_z (..., 2, 2))``: Jacobians of :meth:`inverse`."""
        xp, (pose, z) = prepare(pose, z)
        r = z[..., 0]
        direction = pose[..., 2] + z[..., 1]
        c, s = xp.cos(direction), xp.sin(direction)
        zero, one = xp.zeros_like(c), xp.ones_like(c)
        g_pose = stack_matrix([[one, zero, -r * s], [zero, one, r * c]], xp)
        g_z = stack_matrix([[c, -r * s], [s, r * c]], xp)
        return g_pose, g_z


@dataclass(frozen=True)
class OffsetSensor(RangeBearingSensor):
    """:math:`h(s, m) = m - (x, y)`: the landmark's offset from the car, linear, with constant Jacobians.

    No angle component (nothing to wrap). Stored in a dataset's "range" and "bearing" columns, so a
    world lays its landmarks out ahead of the car: ``visible`` means a positive first offset."""

    angle_mask = (False, False)

    def residual(self, z, predicted):
        """No angle to wrap: the plain difference."""
        xp, (z, predicted) = prepare(z, predicted)
        return z - predicted

    def h(self, pose, landmark):
        xp, (pose, landmark) = prepare(pose, landmark)
        return landmark - pose[..., :2]

    def visible(self, pose, landmark):
        z = self.h(pose, landmark)
        return z[..., 0] > 0

    def jacobians(self, pose, landmark):
        xp, (pose, landmark) = prepare(pose, landmark)
        shape = np.broadcast_shapes(tuple(pose.shape[:-1]), tuple(landmark.shape[:-1]))
        h_pose = np.broadcast_to(-np.eye(2, 3), shape + (2, 3)).copy()
        h_landmark = np.broadcast_to(np.eye(2), shape + (2, 2)).copy()
        if xp is np:
            return h_pose, h_landmark
        as_t = lambda a: xp.as_tensor(a, dtype=pose.dtype, device=pose.device)  # noqa: E731
        return as_t(h_pose), as_t(h_landmark)

    def inverse(self, pose, z):
        xp, (pose, z) = prepare(pose, z)
        return pose[..., :2] + z

    def inverse_jacobians(self, pose, z):
        xp, (pose, z) = prepare(pose, z)
        shape = np.broadcast_shapes(tuple(pose.shape[:-1]), tuple(z.shape[:-1]))
        g_pose = np.broadcast_to(np.eye(2, 3), shape + (2, 3)).copy()
        g_z = np.broadcast_to(np.eye(2), shape + (2, 2)).copy()
        if xp is np:
            return g_pose, g_z
        as_t = lambda a: xp.as_tensor(a, dtype=pose.dtype, device=pose.device)  # noqa: E731
        return as_t(g_pose), as_t(g_z)
