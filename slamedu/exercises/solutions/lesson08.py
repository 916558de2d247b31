"""Worked solutions of lesson 8's exercises (shown by `slamedu.exercises.solution(8, name)`)."""
import numpy as np

from ...datasets import calibrate_noise
from ...models import VelocityMotion


def mad_std(values):
    values = np.asarray(values, dtype=float)
    return 1.4826 * np.median(np.abs(values - np.median(values)))


def align_rigid(estimated, reference):
    p, q = np.asarray(estimated, float), np.asarray(reference, float)
    p_mean, q_mean = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((q - q_mean).T @ (p - p_mean))
    rotation = u @ np.diag([1.0, np.linalg.det(u @ vt)]) @ vt
    return rotation, q_mean - rotation @ p_mean


def one_step_model(run):
    step = calibrate_noise(run.data, VelocityMotion(run.dt), run.sensor, horizon=1, obs_horizon=1)
    return run.model(motion_std=step.step_motion_std, obs_std=step.step_obs_std)


def transferred_model(source, target):
    return target.model(motion_std=source.calibration.motion_std, obs_std=source.calibration.obs_std)
