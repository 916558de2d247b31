"""``simulate(scenario, seed)``: drive the car, add the noise, record what the sensor sees."""
from __future__ import annotations

import numpy as np

from .data import UNKNOWN, Dataset
from .geometry import wrap_angle
from .scenarios import Scenario
from .validation import positive_scalar

#: Steps whose observations are generated together: few enough that their
#: bounding box, grown by the sensor range, holds only the landmarks nearby.
_STEPS_PER_CHUNK = 128


def simulate(scenario: Scenario, seed: int = 0, identities: bool = True, detection_probability: float = 1.0,
             clutter_rate: float = 0.0) -> Dataset:
    r"""Simulate ``scenario`` with the random seed ``seed`` and return the ``Dataset``.

    On the seed world, ``seed=0`` replays the 2017 notebook draw for draw: its
    ``np.random.RandomState(0)``, three normals for the motion noise at each
    step, then two (range, bearing) per visible landmark in index order.

    What a real sensor adds, by option (the defaults add nothing and keep the numbers above):

    - ``detection_probability`` :math:`p_D` in (0, 1]: each visible landmark is detected with
      probability :math:`p_D`, independently (a missed detection leaves no measurement);
    - ``clutter_rate`` :math:`\lambda \ge 0`: each step adds Poisson(:math:`\lambda`) spurious
      returns, uniform over the area of the sensor's field of view (range density
      :math:`\propto r` on [min_range, max_range], bearing uniform on [min_bearing, max_bearing]);
      their ``obs_landmark`` is -1, since they are of no landmark (and ``true_obs_landmark`` records
      that they are clutter: ``data.with_true_identities()`` drops them);
    - ``identities=False``: every ``obs_landmark`` is -1 (unknown) and the measurements of a step
      are shuffled, so that nothing but the numbers says who is who; the truth is kept in
      ``true_obs_landmark`` (-1 for clutter), for the metrics.

    The detections and the clutter are drawn from a second random stream of the same seed, after
    the measurement noise: the detected measurements are exactly those of the run without them.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario: expected a Scenario (e.g. slamedu.scenarios.seed()), got {type(scenario).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    detection_probability = positive_scalar("detection_probability", detection_probability)
    if detection_probability > 1:
        raise ValueError(f"detection_probability: must lie in (0, 1], got {detection_probability}")
    clutter_rate = positive_scalar("clutter_rate", clutter_rate, allow_zero=True)
    if not isinstance(identities, (bool, np.bool_)):
        raise TypeError(f"identities: expected True or False, got {identities!r}")
    if scenario.noise_order == "interleaved":
        true_poses, controls, obs = _simulate_interleaved(scenario, int(seed))
    else:
        true_poses, controls, obs = _simulate_batched(scenario, int(seed))
    obs_step, obs_landmark, obs_z = obs
    true_obs_landmark = None
    if detection_probability < 1 or clutter_rate > 0 or not identities:
        rng = np.random.default_rng([int(seed), _SENSOR_STREAM])
        obs_step, obs_landmark, obs_z = _detect_and_clutter(scenario, true_poses, rng, detection_probability,
                                                            clutter_rate, obs_step, obs_landmark, obs_z)
        if not identities:
            obs_step, obs_landmark, obs_z = _shuffle_within_steps(rng, obs_step, obs_landmark, obs_z)
            true_obs_landmark, obs_landmark = obs_landmark, np.full(len(obs_landmark), UNKNOWN)
        elif clutter_rate > 0:
            true_obs_landmark = obs_landmark  # the -1 of the spurious returns: known to be clutter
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
        true_obs_landmark=true_obs_landmark,
    )


#: The spawn key of the second random stream (detections, clutter, the shuffle).
_SENSOR_STREAM = 1


def _detect_and_clutter(scenario, true_poses, rng, detection_probability, clutter_rate, obs_step, obs_landmark,
                        obs_z):
    """Keep each measurement with probability ``detection_probability``; add Poisson(``clutter_rate``)
    spurious returns a step (landmark -1), uniform over the area of the field of view; time order."""
    sensor = scenario.sensor
    keep = rng.random(len(obs_step)) < detection_probability
    obs_step, obs_landmark, obs_z = obs_step[keep], obs_landmark[keep], obs_z[keep]
    if clutter_rate == 0:
        return obs_step, obs_landmark, obs_z
    if not sensor.angle_mask[1]:  # no bearing: not a range-bearing field of view
        raise ValueError(f"clutter_rate: the {type(sensor).__name__} has no range-bearing field of view to draw "
                         "spurious returns in; use a RangeBearingSensor")
    counts = rng.poisson(clutter_rate, len(true_poses))
    n = int(counts.sum())
    lo, hi = sensor.min_range, sensor.max_range
    ranges = np.sqrt(lo**2 + rng.random(n) * (hi**2 - lo**2))
    bearings = wrap_angle(sensor.min_bearing + rng.random(n) * (sensor.max_bearing - sensor.min_bearing))
    steps = np.concatenate([obs_step, np.repeat(np.arange(len(true_poses)), counts)])
    landmarks = np.concatenate([obs_landmark, np.full(n, UNKNOWN)])
    z = np.concatenate([obs_z, np.stack([ranges, bearings], 1)])
    order = np.argsort(steps, kind="stable")  # each step's returns after its landmarks
    return steps[order], landmarks[order], z[order]


def _shuffle_within_steps(rng, obs_step, obs_landmark, obs_z):
    """The measurements of each step in a random order (the steps stay in time order)."""
    order = np.lexsort((rng.random(len(obs_step)), obs_step))
    return obs_step[order], obs_landmark[order], obs_z[order]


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
