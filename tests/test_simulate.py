"""The seed world replays the 2017 notebook draw for draw; generated circuits behave."""
import numpy as np
import pytest

import slamedu as se


# --- the seed notebook's own simulation, as published (env dict and loop) ---------------
def seed_notebook_simulation():
    n_timepoints = 40
    env = {
        "landmark_locs": np.array([[-20.0, 20.0, 0.0, 0.0], [0.0, 0.0, -10.0, 30.0]]).T,
        "car_init": np.array([0.0, -5.0, 0.0]),
        "control": np.array([5.0 * np.ones(n_timepoints), 0.05 * np.pi * np.ones(n_timepoints)]).T,
        "dt": 1.0, "b": 2.0, "sensor_min_range": 1.0, "sensor_max_range": 50.0,
        "sensor_min_angle": -0.3 * np.pi, "sensor_max_angle": 0.3 * np.pi,
        "noise_move": np.array([0.1, 0.1, 0.1]),
    }

    def simulate_movement(s, u, rng=None):
        vdt = u[0] * env["dt"]
        s_ = np.stack((s[0] + vdt * np.cos(s[2] + u[1]), s[1] + vdt * np.sin(s[2] + u[1]),
                       s[2] + vdt / env["b"] * np.sin(u[1])))
        s_[2] = (s_[2] + np.pi) % (2 * np.pi) - np.pi
        return s_ if rng is None else s_ + env["noise_move"] * rng.randn(3)

    def simulate_observation(s, rng):
        ds, ps, ixs = [], [], []
        for i, m in enumerate(env["landmark_locs"]):
            dx, dy = m[0] - s[0], m[1] - s[1]
            dist = np.sqrt(dx**2 + dy**2)
            angl = (np.arctan2(dy, dx) - s[2] + np.pi) % (2 * np.pi) - np.pi
            if env["sensor_min_range"] <= dist <= env["sensor_max_range"] and \
                    env["sensor_min_angle"] <= angl <= env["sensor_max_angle"]:
                noise_d = 0.01 * rng.randn(1)[0]
                noise_p = 0.01 * rng.randn(1)[0]
                ds.append(dist + noise_d)
                ps.append(angl + noise_p)
                ixs.append(i)
        return (np.array([ds, ps]).T, np.array(ixs)) if ds else (None, None)

    rng = np.random.RandomState(0)
    rs, ss, steps, zs, ixs = [env["car_init"]], [env["car_init"]], [], [], []
    for i in range(n_timepoints):
        s = simulate_movement(ss[-1], env["control"][i], rng)
        zs_, ixs_ = simulate_observation(s, rng)
        ss.append(s)
        rs.append(simulate_movement(rs[-1], env["control"][i]))
        if zs_ is not None:
            zs.append(zs_)
            ixs.append(ixs_)
            steps.extend([i] * len(ixs_))
    return np.vstack(ss[1:]), np.vstack(rs[1:]), np.concatenate(zs), np.concatenate(ixs), np.array(steps)


def test_seed_world_replays_the_notebook_draw_for_draw(seed_world):
    true_states, odometry, zs, ixs, steps = seed_notebook_simulation()
    data = se.simulate(seed_world, seed=0)
    assert data.n_steps == 40 and data.n_landmarks == 4 and data.n_obs == len(zs)
    assert np.array_equal(data.obs_landmark, ixs)
    assert np.array_equal(data.obs_step, steps)
    assert np.allclose(data.obs_z, zs, atol=1e-12)
    assert np.allclose(data.true_poses[:, :2], true_states[:, :2], atol=1e-12)
    assert np.allclose(se.wrap_angle(data.true_poses[:, 2] - true_states[:, 2]), 0, atol=1e-12)
    assert np.allclose(data.dead_reckoning[:, :2], odometry[:, :2], atol=1e-9)
    assert np.allclose(se.wrap_angle(data.dead_reckoning[:, 2] - odometry[:, 2]), 0, atol=1e-9)


def test_seed_world_parameters(seed_world):
    assert np.array_equal(seed_world.landmarks, [[-20, 0], [20, 0], [0, -10], [0, 30]])
    assert np.allclose(seed_world.controls, [[5.0, 0.05 * np.pi]] * 40)
    assert seed_world.motion == se.CarMotion(dt=1.0, wheelbase=2.0)
    assert np.allclose(np.sqrt(np.diag(seed_world.motion_noise)), 0.1)
    assert np.allclose(np.sqrt(np.diag(seed_world.obs_noise)), 0.01)
    assumed, matched = seed_world.model(), seed_world.model(matched=True)
    assert np.allclose(np.sqrt(np.diag(assumed.motion_noise)), 0.01)  # the notebook's overconfident sd
    assert np.allclose(np.sqrt(np.diag(assumed.obs_noise)), 0.01)
    assert assumed.landmark_prior_std == 100.0
    assert np.allclose(np.sqrt(np.diag(matched.motion_noise)), 0.1)


def test_simulation_is_deterministic_and_seeds_differ():
    world = se.scenarios.circuit(300, 40, seed=3)
    a, b, c = se.simulate(world, seed=5), se.simulate(world, seed=5), se.simulate(world, seed=6)
    assert np.array_equal(a.obs_z, b.obs_z) and np.array_equal(a.true_poses, b.true_poses)
    assert not np.array_equal(a.true_poses, c.true_poses)


@pytest.mark.parametrize("motion", ["car", "velocity"])
def test_circuit_closes_loops_and_keeps_landmarks_in_view(motion):
    world = se.scenarios.circuit(2000, 300, seed=0, motion=motion, landmarks_in_view=10)
    data = se.simulate(world, seed=0)
    # The car follows the route lap after lap: it comes back near its start many times.
    near_start = np.linalg.norm(data.true_poses[:, :2] - world.start_pose[:2], axis=1) < 3.0
    assert np.sum(np.diff(near_start.astype(int)) == 1) >= 3
    per_step = np.bincount(data.obs_step, minlength=data.n_steps)
    assert 6 <= per_step.mean() <= 14
    # Every observation is what the sensor model says, plus small noise.
    predicted = world.sensor.h(data.true_poses[data.obs_step], world.landmarks[data.obs_landmark])
    residual = data.obs_z - predicted
    residual[:, 1] = se.wrap_angle(residual[:, 1])
    assert np.allclose(residual.std(0), np.sqrt(np.diag(world.obs_noise)), rtol=0.1)
    # Observations in time order, then landmark order within a step (as the seed does).
    order = data.obs_step * data.n_landmarks + data.obs_landmark
    assert np.all(np.diff(order) > 0)


def test_circuit_motion_noise_is_the_scenarios():
    world = se.scenarios.circuit(3000, 20, seed=0, motion_std=(0.2, 0.1, 0.02))
    data = se.simulate(world, seed=2)
    previous = np.vstack([data.start_pose, data.true_poses[:-1]])
    noise = data.true_poses - world.motion.f(previous, data.controls)
    noise[:, 2] = se.wrap_angle(noise[:, 2])
    assert np.allclose(noise.std(0), [0.2, 0.1, 0.02], rtol=0.08)


@pytest.mark.slow
def test_circuit_scales_to_large_worlds():
    """100,000 steps with 1,000 landmarks (a few seconds; the simulate benchmark in the README)."""
    data = se.simulate(se.scenarios.circuit(100_000, 1000), seed=0)
    assert data.n_steps == 100_000 and data.n_obs > 500_000


@pytest.mark.parametrize("kwargs, field", [
    (dict(n_steps=0, n_landmarks=5), "n_steps"), (dict(n_steps=10, n_landmarks=0), "n_landmarks"),
    (dict(n_steps=10, n_landmarks=5, motion="bicycle"), "motion"),
    (dict(n_steps=10, n_landmarks=5, motion_std=(0.1, -0.1, 0.1)), "motion_std"),
    (dict(n_steps=10, n_landmarks=5, obs_std=(0.1, np.nan)), "obs_std"),
    (dict(n_steps=10, n_landmarks=5, sensor_range=-3), "sensor_range"),
])
def test_circuit_rejects_bad_sizes(kwargs, field):
    with pytest.raises((ValueError, TypeError), match=field):
        se.scenarios.circuit(**kwargs)


def test_unknown_scenario_and_bad_seed():
    with pytest.raises(ValueError, match="scenario.*unknown value 'moon'"):
        se.scenarios.get("moon")
    with pytest.raises(ValueError, match="seed"):
        se.simulate(se.scenarios.seed(), seed=-1)
    with pytest.raises(TypeError, match="scenario"):
        se.simulate("seed")


def test_scenario_rejects_bad_fields(seed_world):
    base = dict(name="x", landmarks=[[1.0, 2.0]], start_pose=[0, 0, 0], motion=se.CarMotion(),
                sensor=se.RangeBearingSensor(), motion_noise=np.eye(3) * 0.01, obs_noise=np.eye(2) * 0.01,
                assumed_motion_noise=np.eye(3) * 0.01, assumed_obs_noise=np.eye(2) * 0.01, controls=[[1.0, 0.0]])
    with pytest.raises(ValueError, match="landmarks"):
        se.Scenario(**{**base, "landmarks": [[1.0, np.nan]]})
    with pytest.raises(ValueError, match="motion_noise"):
        se.Scenario(**{**base, "motion_noise": -np.eye(3)})
    with pytest.raises(ValueError, match="controls"):
        se.Scenario(**{**base, "controls": np.zeros((3, 3))})
    with pytest.raises(ValueError, match="noise_order"):
        se.Scenario(**{**base, "noise_order": "random"})


def test_missed_detections_clutter_and_withheld_identities():
    """By option: missed detections, clutter uniform in the field of view, identities withheld (kept for the
    metrics); deterministic per seed, and the detected measurements are those of the plain run."""
    world = se.scenarios.circuit(200, 20, seed=3)
    plain = se.simulate(world, seed=4)
    data = se.simulate(world, seed=4, identities=False, detection_probability=0.9, clutter_rate=0.5)
    again = se.simulate(world, seed=4, identities=False, detection_probability=0.9, clutter_rate=0.5)
    for name in ("obs_step", "obs_landmark", "obs_z", "true_obs_landmark"):
        assert np.array_equal(getattr(data, name), getattr(again, name))
    np.testing.assert_array_equal(data.true_poses, plain.true_poses)
    truth = data.true_obs_landmark
    assert np.all(data.obs_landmark == -1) and not data.has_identities
    clutter = truth == -1
    assert 0.4 < clutter.sum() / data.n_steps < 0.6
    assert 0.85 < (~clutter).sum() / plain.n_obs < 0.95
    sensor = world.sensor
    spurious = data.obs_z[clutter]
    assert np.all((spurious[:, 0] >= sensor.min_range) & (spurious[:, 0] <= sensor.max_range))
    assert np.all((spurious[:, 1] >= sensor.min_bearing) & (spurious[:, 1] <= sensor.max_bearing))
    # each detection is the plain run's measurement of that landmark at that step
    plain_keys = {(s, j): z for s, j, z in zip(plain.obs_step, plain.obs_landmark, map(tuple, plain.obs_z))}
    assert all(plain_keys[(s, j)] == tuple(z) for s, j, z in zip(data.obs_step[~clutter], truth[~clutter],
                                                                  data.obs_z[~clutter]))
    # with identities: clutter is -1 (of no landmark), the rest known; the oracle drops the clutter
    known = se.simulate(world, seed=4, detection_probability=0.9, clutter_rate=0.5)
    assert known.n_unidentified == clutter.sum() and known.with_true_identities().n_obs == (~clutter).sum()
    with pytest.raises(ValueError, match="detection_probability"):
        se.simulate(world, detection_probability=1.5)
    with pytest.raises(ValueError, match="clutter_rate"):
        se.simulate(world, clutter_rate=-1)
    with pytest.raises(ValueError, match="clutter_rate"):
        se.simulate(se.scenarios.linear(), clutter_rate=0.5)


def test_the_seed_world_with_identities_withheld_keeps_the_notebook_draws(seed_world):
    plain = se.simulate(seed_world, seed=0)
    blind = se.simulate(seed_world, seed=0, identities=False)
    assert blind.n_obs == plain.n_obs and not blind.has_identities
    order = np.lexsort((blind.true_obs_landmark, blind.obs_step))
    np.testing.assert_array_equal(blind.obs_z[order], plain.obs_z)
