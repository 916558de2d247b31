"""Worked solutions of lesson 3's exercises (shown by `slamedu.exercises.solution(3, name)`)."""
import numpy as np

from ...models import RangeBearingSensor


def predict_covariance(cov, F, Q):
    cov = cov.copy()
    cross = F @ cov[:3, 3:]
    cov[:3, :3] = F @ cov[:3, :3] @ F.T + Q
    cov[:3, 3:] = cross
    cov[3:, :3] = cross.T
    return cov


def add_landmark(mean, cov, z, R):
    sensor = RangeBearingSensor()
    pose = mean[:3]
    g_pose, g_z = sensor.inverse_jacobians(pose, z)
    dim = len(mean)
    new_cov = np.zeros((dim + 2, dim + 2))
    new_cov[:dim, :dim] = cov
    new_cov[dim:, :dim] = g_pose @ cov[:3, :]
    new_cov[:dim, dim:] = new_cov[dim:, :dim].T
    new_cov[dim:, dim:] = g_pose @ cov[:3, :3] @ g_pose.T + g_z @ R @ g_z.T
    return np.concatenate([mean, sensor.inverse(pose, z)]), new_cov


def nis(z, z_predicted, S):
    y = z - z_predicted
    y[1] = (y[1] + np.pi) % (2 * np.pi) - np.pi
    return float(y @ np.linalg.solve(S, y))
