"""The claims lesson 2 makes, computed."""
import numpy as np

import slamedu as se


def test_from_the_start_only_the_landmark_ahead_is_visible(seed_world):
    """Lesson 2: 'From the start only the landmark at (20, 0) is in view'."""
    seen = seed_world.sensor.visible(seed_world.start_pose, seed_world.landmarks)
    assert seen.tolist() == [False, True, False, False]


def test_the_seed_sees_nothing_at_step_6_and_at_most_two_landmarks(seed_data):
    """Lesson 2: 'one or two landmarks at a time, and at step 6 none at all'."""
    counts = np.bincount(seed_data.obs_step, minlength=seed_data.n_steps)
    assert counts[6] == 0 and counts.max() == 2 and np.sum(counts == 0) == 1


def test_heading_error_of_dead_reckoning_is_a_random_walk(seed_world):
    """Lesson 2: heading error RMS follows 0.1 sqrt(t)."""
    runs = [se.simulate(seed_world, seed=s) for s in range(300)]
    rms = np.sqrt(np.mean([se.wrap_angle(r.dead_reckoning[:, 2] - r.true_poses[:, 2]) ** 2 for r in runs], axis=0))
    theory = 0.1 * np.sqrt(np.arange(1, 41))
    assert np.all(np.abs(rms / theory - 1) < 0.15)


def test_dead_reckoning_is_metres_off_within_ten_steps(seed_world, seed_data):
    """Lesson 2: 'within ten steps it is already several metres' and 'off by metres within ten steps'."""
    drift = np.linalg.norm(seed_data.dead_reckoning[:, :2] - seed_data.true_poses[:, :2], axis=1)
    assert drift[9] > 2.0
    runs = [se.simulate(seed_world, seed=s) for s in range(100)]
    rms10 = np.sqrt(np.mean([np.sum((r.dead_reckoning[9, :2] - r.true_poses[9, :2]) ** 2) for r in runs]))
    assert rms10 > 3.0


def test_one_measurement_leaves_a_circle_of_poses(seed_world, seed_data):
    """Lesson 2: with the landmark known, every pose on the circle (heading from the bearing) explains z."""
    sensor, landmark, pose = seed_world.sensor, seed_world.landmarks[1], seed_data.true_poses[0]
    r, bearing = sensor.h(pose, landmark)
    around = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    positions = landmark + r * np.column_stack([np.cos(around), np.sin(around)])
    headings = np.arctan2(landmark[1] - positions[:, 1], landmark[0] - positions[:, 0]) - bearing
    z = sensor.h(np.column_stack([positions, headings]), landmark)
    assert np.allclose(z[:, 0], r) and np.allclose(se.wrap_angle(z[:, 1] - bearing), 0, atol=1e-12)


def test_landmark_uncertainty_is_wider_across_the_ray(seed_world, seed_data):
    """Lesson 2: with the pose known, the landmark is r sigma_beta / sigma_r times wider across the ray."""
    sensor, pose, landmark = seed_world.sensor, seed_data.true_poses[0], seed_world.landmarks[1]
    z = sensor.h(pose, landmark)
    _, g_z = sensor.inverse_jacobians(pose, z)
    cov = g_z @ seed_world.obs_noise @ g_z.T
    sds = np.sqrt(np.linalg.eigvalsh(cov))
    assert np.isclose(sds[1] / sds[0], z[0] * 0.01 / 0.01, rtol=1e-6)
    assert sds[1] / sds[0] > 10


def test_linearised_ellipse_misses_the_banana(seed_world, seed_data):
    """Lesson 2: with 0.3 rad heading uncertainty the 2-sigma ellipse holds far fewer than 86% of the samples."""
    sensor, pose, landmark = seed_world.sensor, seed_data.true_poses[0], seed_world.landmarks[1]
    rng = np.random.default_rng(0)
    z = sensor.h(pose, landmark)
    g_pose, g_z = sensor.inverse_jacobians(pose, z)
    pose_cov = np.diag([0.5, 0.5, 0.3]) ** 2
    cov = g_pose @ pose_cov @ g_pose.T + g_z @ seed_world.obs_noise @ g_z.T
    samples = sensor.inverse(pose + rng.multivariate_normal(np.zeros(3), pose_cov, 4000),
                             z + rng.multivariate_normal(np.zeros(2), seed_world.obs_noise, 4000))
    inside = np.einsum("ni,ij,nj->n", samples - landmark, np.linalg.inv(cov), samples - landmark) <= 4.0
    assert inside.mean() < 0.8
