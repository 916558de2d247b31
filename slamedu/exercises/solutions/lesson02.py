"""Worked solutions of lesson 2's exercises (shown by `slamedu.exercises.solution(2, name)`)."""
import numpy as np

from ...models import RangeBearingSensor, check_jacobian


def car_step(state, control, dt, wheelbase):
    x, y, theta = state
    v, steer = control
    heading = theta + v * dt / wheelbase * np.sin(steer)
    return np.array([x + v * dt * np.cos(theta + steer), y + v * dt * np.sin(theta + steer),
                     (heading + np.pi) % (2 * np.pi) - np.pi])


def bearing_jacobian(pose, landmark):
    dx, dy = landmark[0] - pose[0], landmark[1] - pose[1]
    q = dx * dx + dy * dy
    r = np.sqrt(q)
    return np.array([[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]])


def jacobian_error(jacobian, pose, landmark):
    sensor = RangeBearingSensor()
    check = check_jacobian(lambda p: sensor.h(p, landmark), pose, jacobian(pose, landmark), angle_outputs=(1,))
    return check.max_error


def inverse_model(pose, z):
    r, bearing = z
    return np.array([pose[0] + r * np.cos(pose[2] + bearing), pose[1] + r * np.sin(pose[2] + bearing)])
