"""``simulate(scenario, seed)``: drive the car, add the noise, record what the sensor sees."""
from __future__ import annotations

import numpy as np

from .data import Dataset
from .geometry import wrap_angle
from .scenarios import Scenario

#: Steps whose observations are generated together: few enough that their
#: bounding box, grown by the sensor range, holds only the landmarks nearby.
_STEPS_PER_CHUNK = 128


def simulate(scenario: Scenario, seed: int = 0) -> Dataset:
    """Simulate ``scenario`` with the random seed ``seed`` and return the ``Dataset``.

    On the seed world, ``seed=0`` replays the 2017 notebook draw for draw: its
    ``np.random.RandomState(0)``, three normals for the motion noise at each
    step, then two (range, bearing) per visible landmark in index order.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario: expected a Scenario (e.g. slamedu.scenarios.seed()), got {type(scenario).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    if scenario.noise_order == "interleaved":
        true_poses, controls, obs = _simulate_interleaved(scenario, int(seed))
    else:
        true_poses, controls, obs = _simulate_batched(scenario, int(seed))
    obs_step, obs_landmark, obs_z = obs
    return Dataset(
        start_pose=scenario.start_pose,
        controls=controls,
        obs_step=obs_step,
        obs_landmark=obs_landmark,
        obs_z=obs_z,
        true_poses=true_poses,
        true_landmarks=scenario.landmarks,
        dead_reckoning=scenario.motion.rollout(scenario.start_pose, controls),
        name=f"{scenario.name} (seed {seed})",
    )


def _simulate_interleaved(scenario: Scenario, seed: int):
    """The seed notebook's loop, with its order of random draws."""
    rng = np.random.RandomState(seed)
    motion_chol = np.linalg.cholesky(scenario.motion_noise)
    obs_chol = np.linalg.cholesky(scenario.obs_noise)
    landmarks, sensor = scenario.landmarks, scenario.sensor
    pose = scenario.start_pose
    poses, steps, indices, measurements = [], [], [], []
    for t, control in enumerate(scenario.controls):
        pose = scenario.motion.f(pose, control) + motion_chol @ rng.randn(3)
        poses.append(pose)
        predicted = sensor.h(pose, landmarks)
        for j in np.flatnonzero(sensor.visible(pose, landmarks)):
            # The notebook adds noise to the wrapped bearing and does not wrap again.
            measurements.append(predicted[j] + obs_chol @ rng.randn(2))
            steps.append(t)
            indices.append(j)
    true_poses = np.array(poses)
    true_poses[:, 2] = wrap_angle(true_poses[:, 2])
    z = np.array(measurements).reshape(-1, 2)
    z[:, 1] = wrap_angle(z[:, 1])
    return true_poses, scenario.controls, (np.array(steps, int), np.array(indices, int), z)


def _simulate_batched(scenario: Scenario, seed: int):
    """All motion noise first, then the observations vectorised in chunks of steps."""
    rng = np.random.default_rng(seed)
    n_steps = scenario.n_steps
    noise = rng.standard_normal((n_steps, 3)) @ np.linalg.cholesky(scenario.motion_noise).T
    if scenario.controls is not None:
        controls = scenario.controls
        true_poses = scenario.motion.rollout(scenario.start_pose, controls, noise)
    else:
        controls, true_poses = _drive(scenario, noise)
    true_poses[:, 2] = wrap_angle(true_poses[:, 2])
    return true_poses, controls, _observe(scenario, true_poses, rng)


def _drive(scenario: Scenario, noise: np.ndarray):
    """Closed loop: the route's controller commands from the true pose, the noise perturbs it.

    This loop is sequential by nature (each control depends on the last pose),
    so it runs on plain floats with the motion model's formula for one pose.
    """
    route, motion = scenario.route, scenario.motion
    controls = np.empty((scenario.n_steps, 2))
    poses = np.empty((scenario.n_steps, 3))
    pose = scenario.start_pose.copy()
    for t in range(scenario.n_steps):
        controls[t] = route.control(pose, motion)
        pose = motion.f(pose, controls[t]) + noise[t]
        poses[t] = pose
    return controls, poses


def _observe(scenario: Scenario, poses: np.ndarray, rng: np.random.Generator):
    """Every visible (step, landmark) pair, in time order then landmark order, with noise."""
    sensor, landmarks = scenario.sensor, scenario.landmarks
    chunk = _STEPS_PER_CHUNK
    steps, indices, predicted = [], [], []
    for start in range(0, len(poses), chunk):
        block = poses[start : start + chunk]
        # Only landmarks inside the chunk's bounding box grown by the sensor range can be seen.
        lo = block[:, :2].min(0) - sensor.max_range
        hi = block[:, :2].max(0) + sensor.max_range
        near = np.flatnonzero(np.all((landmarks >= lo) & (landmarks <= hi), axis=1))
        if near.size == 0:
            continue
        z = sensor.h(block[:, None, :], landmarks[None, near, :])
        r, bearing = z[..., 0], z[..., 1]
        seen = ((sensor.min_range <= r) & (r <= sensor.max_range)
                & (sensor.min_bearing <= bearing) & (bearing <= sensor.max_bearing))
        step_in_block, k = np.nonzero(seen)
        steps.append(start + step_in_block)
        indices.append(near[k])
        predicted.append(z[step_in_block, k])
    if not steps:
        return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 2))
    steps, indices, predicted = np.concatenate(steps), np.concatenate(indices), np.concatenate(predicted)
    z = predicted + rng.standard_normal(predicted.shape) @ np.linalg.cholesky(scenario.obs_noise).T
    z[:, 1] = wrap_angle(z[:, 1])
    # A range this close to zero is impossible with min_range > 0 unless noise is huge; keep ranges positive.
    z[:, 0] = np.abs(z[:, 0])
    return steps, indices, z
