r"""How the car moves: :math:`s_t = f(s_{t-1}, u_t) + w_t`, with the Jacobians every estimator uses.

``state`` is ``(..., 3)``, ``control`` ``(..., 2)``, any leading batch shape, numpy or torch
(:mod:`.arrays`); the heading is wrapped to :math:`[-\pi, \pi)`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import array_namespace, wrap_angle
from ..validation import positive_scalar
from .arrays import prepare, stack_matrix


class MotionModel:
    r"""Interface of the motion models, :math:`s_t = f(s_{t-1}, u_t)`.

    Subclasses provide ``f``, ``jacobian_state`` (:math:`F = \partial f/\partial s`,
    ``(..., 3, 3)``) and ``jacobian_control`` (:math:`\partial f/\partial u`, ``(..., 3, 2)``).
    """

    def residual(self, pose, predicted):
        """``pose - predicted`` with the heading difference wrapped to [-pi, pi) (numpy or torch).

        The one place a motion residual is formed: every estimator and factor uses it.
        """
        xp, (pose, predicted) = prepare(pose, predicted)
        difference = pose - predicted
        return xp.stack([difference[..., 0], difference[..., 1], wrap_angle(difference[..., 2])], -1)

    def move(self, theta, control):
        """``(distance, direction)``: how far the car moves, and in which direction, from heading ``theta``
        under ``control`` (the direction is ``theta`` plus an offset that depends on the control only)."""
        return self._step(theta, control)

    def turn(self, control):
        """The change of heading under ``control`` (it does not depend on the pose)."""
        return self._turn(control)

    def jacobians(self, state, control):
        """``(F, G)``: the Jacobians with respect to the state and to the control."""
        return self.jacobian_state(state, control), self.jacobian_control(state, control)

    def rollout(self, start_pose, controls, noise=None):
        """Integrate ``controls`` (T, 2) from ``start_pose`` open loop: poses 1..T, ``(T, 3)``.

        Without ``noise`` this is dead reckoning, what the car believes if it
        trusts its controls. With ``noise`` (T, 3) added after each step it is
        the true path of an open-loop run. The turn of each step depends on the
        control only, so the headings are a cumulative sum and the whole path
        is computed without a Python loop.
        """
        controls = np.asarray(controls, dtype=float)
        noise = np.zeros((len(controls), 3)) if noise is None else np.asarray(noise, dtype=float)
        x0, y0, theta0 = np.asarray(start_pose, dtype=float)
        headings = theta0 + np.cumsum(self._turn(controls) + noise[:, 2])
        previous = np.concatenate([[theta0], headings[:-1]])
        distance, direction = self._step(previous, controls)
        x = x0 + np.cumsum(distance * np.cos(direction) + noise[:, 0])
        y = y0 + np.cumsum(distance * np.sin(direction) + noise[:, 1])
        return np.column_stack([x, y, wrap_angle(headings)])

    def jacobian_state(self, state, control):
        """The 3x3 Jacobian of ``f`` with respect to the state: the same form for both models.

        Both models move the car a distance :math:`d` in a direction :math:`\\alpha`
        that is the heading plus a control-dependent offset, so
        :math:`\\partial x_t/\\partial\\theta = -d\\sin\\alpha` and
        :math:`\\partial y_t/\\partial\\theta = d\\cos\\alpha`.
        """
        xp, (state, control) = prepare(state, control)
        distance, direction = self._step(state[..., 2], control)
        zero, one = xp.zeros_like(direction), xp.ones_like(direction)
        return stack_matrix(
            [
                [one, zero, -distance * xp.sin(direction)],
                [zero, one, distance * xp.cos(direction)],
                [zero, zero, one],
            ],
            xp,
        )

    def f(self, state, control):
        """The next pose: move ``distance`` along ``direction``, then turn."""
        xp, (state, control) = prepare(state, control)
        x, y, theta = state[..., 0], state[..., 1], state[..., 2]
        distance, direction = self._step(theta, control)
        return xp.stack(
            [
                x + distance * xp.cos(direction),
                y + distance * xp.sin(direction),
                wrap_angle(theta + self._turn(control)),
            ],
            -1,
        )


@dataclass(frozen=True)
class CarMotion(MotionModel):
    r"""The seed notebook's car: control :math:`u = (v, \varphi)`, speed and steering angle.

    .. math::

        x_t &= x_{t-1} + v\,\Delta t\,\cos(\theta_{t-1} + \varphi) \\
        y_t &= y_{t-1} + v\,\Delta t\,\sin(\theta_{t-1} + \varphi) \\
        \theta_t &= \theta_{t-1} + \frac{v\,\Delta t}{b}\,\sin\varphi

    with wheelbase :math:`b`: the car moves along its heading turned by the
    steering angle and turns at the rate :math:`v\sin\varphi/b`.
    """

    dt: float = 1.0
    wheelbase: float = 2.0

    def __post_init__(self):
        object.__setattr__(self, "dt", positive_scalar("dt", self.dt))
        object.__setattr__(self, "wheelbase", positive_scalar("wheelbase", self.wheelbase))

    def _step(self, theta, control):
        return control[..., 0] * self.dt, theta + control[..., 1]

    def _turn(self, control):
        array_ns = array_namespace(control)
        return control[..., 0] * self.dt / self.wheelbase * array_ns.sin(control[..., 1])

    def jacobian_control(self, state, control):
        r""":math:`\partial f/\partial(v, \varphi)`, ``(..., 3, 2)``."""
        xp, (state, control) = prepare(state, control)
        v, steer = control[..., 0], control[..., 1]
        dt, b = self.dt, self.wheelbase
        direction = state[..., 2] + steer
        return stack_matrix(
            [
                [dt * xp.cos(direction), -v * dt * xp.sin(direction)],
                [dt * xp.sin(direction), v * dt * xp.cos(direction)],
                [dt / b * xp.sin(steer), v * dt / b * xp.cos(steer)],
            ],
            xp,
        )


@dataclass(frozen=True)
class VelocityMotion(MotionModel):
    r"""The velocity (unicycle) model: control :math:`u = (v, \omega)`, forward speed and turn rate.

    This is what wheel odometry reports. The step is integrated at the midpoint
    heading (second-order Runge-Kutta), which is smooth at :math:`\omega = 0`:

    .. math::

        \alpha &= \theta_{t-1} + \tfrac12\,\omega\,\Delta t \\
        x_t &= x_{t-1} + v\,\Delta t\,\cos\alpha, \quad
        y_t = y_{t-1} + v\,\Delta t\,\sin\alpha \\
        \theta_t &= \theta_{t-1} + \omega\,\Delta t
    """

    dt: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "dt", positive_scalar("dt", self.dt))

    def _step(self, theta, control):
        return control[..., 0] * self.dt, theta + 0.5 * control[..., 1] * self.dt

    def _turn(self, control):
        return control[..., 1] * self.dt

    def jacobian_control(self, state, control):
        r""":math:`\partial f/\partial(v, \omega)`, ``(..., 3, 2)``."""
        xp, (state, control) = prepare(state, control)
        v, omega = control[..., 0], control[..., 1]
        dt = self.dt
        direction = state[..., 2] + 0.5 * omega * dt
        zero = xp.zeros_like(direction)
        return stack_matrix(
            [
                [dt * xp.cos(direction), -0.5 * v * dt * dt * xp.sin(direction)],
                [dt * xp.sin(direction), 0.5 * v * dt * dt * xp.cos(direction)],
                [zero, zero + dt],
            ],
            xp,
        )


@dataclass(frozen=True)
class LinearMotion(MotionModel):
    """:math:`f(s, u) = s + (u_0, u_1, 0)`: the car translates by its control, heading unchanged.

    Linear (:math:`F = I`), so with :class:`~slamedu.models.OffsetSensor` every factor of the
    posterior is linear: the world of lesson 1 (``se.scenarios.linear()``), where the EKF is the
    Kalman filter and one Gauss-Newton step is the exact smoother."""

    control_names = ("dx", "dy")

    def f(self, state, control):
        xp, (state, control) = prepare(state, control)
        zero = xp.zeros_like(control[..., :1])
        concat = np.concatenate if xp is np else xp.cat
        return state + concat([control, zero], -1)

    def jacobian_state(self, state, control):
        xp, (state, control) = prepare(state, control)
        shape = np.broadcast_shapes(tuple(state.shape[:-1]), tuple(control.shape[:-1]))
        eye = np.broadcast_to(np.eye(3), shape + (3, 3)).copy()
        return eye if xp is np else xp.as_tensor(eye, dtype=state.dtype, device=state.device)

    def jacobian_control(self, state, control):
        xp, (state, control) = prepare(state, control)
        shape = np.broadcast_shapes(tuple(state.shape[:-1]), tuple(control.shape[:-1]))
        g = np.broadcast_to(np.eye(3, 2), shape + (3, 2)).copy()
        return g if xp is np else xp.as_tensor(g, dtype=state.dtype, device=state.device)

    def rollout(self, start_pose, controls, noise=None):
        controls = np.asarray(controls, dtype=float)
        steps = np.column_stack([controls, np.zeros(len(controls))])
        if noise is not None:
            steps = steps + np.asarray(noise, dtype=float)
        return np.asarray(start_pose, dtype=float) + np.cumsum(steps, axis=0)
