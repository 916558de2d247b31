"""Dataset and Estimate: built from arrays, validated at the boundary, saved losslessly."""
import numpy as np
import pytest

import slamedu as se


def arrays(data):
    return dict(start_pose=data.start_pose, controls=data.controls, obs_step=data.obs_step,
                obs_landmark=data.obs_landmark, obs_z=data.obs_z, true_poses=data.true_poses,
                true_landmarks=data.true_landmarks, dead_reckoning=data.dead_reckoning)


def test_build_from_keyword_arrays(seed_data):
    rebuilt = se.Dataset(**arrays(seed_data))
    assert rebuilt.n_steps == 40 and rebuilt.n_landmarks == 4 and rebuilt.n_obs == seed_data.n_obs


def test_ground_truth_is_optional(seed_data):
    recording = se.Dataset(start_pose=seed_data.start_pose, controls=seed_data.controls,
                           obs_step=seed_data.obs_step, obs_landmark=seed_data.obs_landmark,
                           obs_z=seed_data.obs_z, n_landmarks=4)
    assert not recording.has_truth and recording.n_landmarks == 4
    inferred = se.Dataset(start_pose=seed_data.start_pose, controls=seed_data.controls,
                          obs_step=seed_data.obs_step, obs_landmark=seed_data.obs_landmark, obs_z=seed_data.obs_z)
    assert inferred.n_landmarks == 4
    with pytest.raises(ValueError, match="no ground truth"):
        se.metrics.dead_reckoning_summary(recording)


def test_save_load_roundtrip_is_lossless(seed_data, tmp_path):
    path = seed_data.save(tmp_path / "world.npz")
    loaded = se.Dataset.load(path)
    for key, value in arrays(seed_data).items():
        assert np.array_equal(getattr(loaded, key), value), key
    assert loaded.name == seed_data.name and loaded.n_landmarks == seed_data.n_landmarks
    no_truth = se.Dataset(start_pose=[0, 0, 0], controls=[[1.0, 0.0]], obs_step=[], obs_landmark=[],
                          obs_z=np.zeros((0, 2)), n_landmarks=3)
    again = se.Dataset.load(no_truth.save(tmp_path / "empty"))
    assert again.true_poses is None and again.n_obs == 0 and again.n_landmarks == 3


def test_per_step_access(seed_data):
    total = 0
    for t in range(seed_data.n_steps):
        landmarks, z = seed_data.observations_at(t)
        assert len(landmarks) == len(z)
        assert np.all(seed_data.obs_step[total:total + len(z)] == t)
        total += len(z)
    assert total == seed_data.n_obs
    assert len(seed_data.observations_at(6)[0]) == 0  # the seed sees nothing at step 6
    short = seed_data.truncate(10)
    assert short.n_steps == 10 and np.all(short.obs_step < 10)
    assert short.n_obs == np.sum(seed_data.obs_step < 10)


@pytest.mark.parametrize("change, field, message", [
    (dict(start_pose=[0, 0]), "start_pose", "shape"),
    (dict(controls=np.zeros((0, 2))), "controls", "at least one step"),
    (dict(controls=np.full((40, 2), np.nan)), "controls", "finite"),
    (dict(controls=np.zeros((40, 3))), "controls", "shape"),
    (dict(true_poses=np.zeros((39, 3))), "true_poses", "shape"),
    (dict(obs_z=np.zeros((48, 3))), "obs_z", "shape"),
    (dict(obs_step=np.arange(48)[::-1] % 40), "obs_step", "time order"),
    (dict(obs_step=np.full(48, 40)), "obs_step", "out of range"),
    (dict(obs_landmark=np.full(48, 7)), "obs_landmark", "index 7 is out of range"),
    (dict(obs_landmark=np.full(48, -2)), "obs_landmark", "out of range.*or -1 \\(unknown\\)"),
    (dict(true_obs_landmark=np.full(48, 4)), "true_obs_landmark", "index 4 is out of range"),
    (dict(true_obs_landmark=np.zeros(47, int)), "true_obs_landmark", "expected 48 entries"),
    (dict(obs_landmark=np.full(48, 0.5)), "obs_landmark", "integer"),
    (dict(obs_step=np.zeros(47, int)), "obs_step", "expected 48 entries"),
])
def test_dataset_rejects_bad_fields(seed_data, change, field, message):
    fields = arrays(seed_data)
    fields.update(change)
    with pytest.raises((ValueError, TypeError), match=f"{field}.*{message}"):
        se.Dataset(**fields)


def test_dataset_rejects_bad_observations(seed_data):
    fields = arrays(seed_data)
    z = seed_data.obs_z.copy()
    z[3, 0] = np.nan
    with pytest.raises(ValueError, match="obs_z.*finite.*index \\(3, 0\\)"):
        se.Dataset(**{**fields, "obs_z": z})
    z = seed_data.obs_z.copy()
    z[0, 0] = -1
    with pytest.raises(ValueError, match="obs_z: ranges must be > 0"):
        se.Dataset(**{**fields, "obs_z": z})
    z = seed_data.obs_z.copy()
    z[0, 1] = 4.0
    with pytest.raises(ValueError, match="obs_z: bearings must be wrapped"):
        se.Dataset(**{**fields, "obs_z": z})
    with pytest.raises(ValueError, match="n_landmarks: 5 disagrees"):
        se.Dataset(**fields, n_landmarks=5)


def test_several_measurements_of_one_landmark_in_one_step(seed_data):
    """A real sensor measures a landmark more than once per step: accepted, numbered by obs_repeat."""
    fields = arrays(seed_data)
    fields.update(obs_step=np.repeat(np.arange(24), 2), obs_landmark=np.zeros(48, int))
    twice = se.Dataset(**fields)
    assert twice.n_obs == 48
    assert np.array_equal(twice.obs_repeat, np.tile([0, 1], 24))
    assert np.array_equal(twice.observations_at(3)[0], [0, 0])
    assert not np.any(seed_data.obs_repeat)
    mixed = se.Dataset(**dict(arrays(seed_data), obs_step=np.zeros(48, int), obs_landmark=np.arange(48) % 3))
    assert np.array_equal(mixed.obs_repeat, np.arange(48) // 3)


def make_estimate(data, **changes):
    fields = dict(poses=data.true_poses, pose_covs=np.tile(np.eye(3), (data.n_steps, 1, 1)),
                  landmarks=data.true_landmarks, landmark_covs=np.tile(np.eye(2), (data.n_landmarks, 1, 1)),
                  method="truth", kind="smoother", runtime_s=0.5,
                  info={"elbo": np.arange(5.0), "iterations": 7, "note": "ok", "snapshots": {3: np.ones(2), 9: np.zeros(3)}})
    fields.update(changes)
    return se.Estimate(**fields)


def test_estimate_roundtrip(seed_data, tmp_path):
    est = make_estimate(seed_data)
    loaded = se.Estimate.load(est.save(tmp_path / "est.npz"))
    assert np.array_equal(loaded.poses, est.poses) and np.array_equal(loaded.landmark_covs, est.landmark_covs)
    assert loaded.method == "truth" and loaded.kind == "smoother" and loaded.runtime_s == 0.5
    assert np.array_equal(loaded.info["elbo"], np.arange(5.0)) and loaded.info["iterations"] == 7
    assert loaded.info["note"] == "ok" and set(loaded.info["snapshots"]) == {3, 9}
    with pytest.raises(TypeError, match="info\\['bad'\\]"):
        make_estimate(seed_data, info={"bad": object()}).save(tmp_path / "bad.npz")


@pytest.mark.parametrize("change, field, message", [
    (dict(poses=np.full((40, 3), np.nan)), "poses", "finite"),
    (dict(pose_covs=np.zeros((40, 2, 2))), "pose_covs", "shape"),
    (dict(pose_covs=np.tile(-np.eye(3), (40, 1, 1))), "pose_covs", "positive semi-definite"),
    (dict(pose_covs=np.tile(np.triu(np.ones((3, 3))), (40, 1, 1))), "pose_covs", "symmetric"),
    (dict(landmarks=np.zeros((4, 3))), "landmarks", "shape"),
    (dict(kind="oracle"), "kind", "filter"),
])
def test_estimate_rejects_bad_fields(seed_data, change, field, message):
    with pytest.raises(ValueError, match=f"{field}.*{message}"):
        make_estimate(seed_data, **change)


def test_metrics_of_the_truth_and_of_dead_reckoning(seed_data):
    row = se.metrics.summary(make_estimate(seed_data), seed_data)
    assert row["pose_rmse"] == 0 and row["landmark_rmse"] == 0 and row["nees"] == 0
    dr = se.metrics.dead_reckoning_summary(seed_data)
    assert 5.0 < dr["pose_rmse"] < 15.0  # the seed's dead reckoning drifts by metres
    lo, hi = se.metrics.chi2_band(3, 50)
    assert lo < 3 < hi and hi - lo < 1.5
    table = se.metrics.format_table([row])
    assert "truth" in table and "pose [m]" in table


def test_standardised_errors_and_coverage_count_each_coordinate(seed_data):
    """Errors set by hand in units of the reported sd: the order is poses' x, y, then headings, then the
    observed landmarks' x, y; a heading error is wrapped; coverage counts each coordinate once."""
    T, seen = seed_data.n_steps, seed_data.landmark_observed
    poses = seed_data.true_poses.copy()
    poses[:, 0] += 0.5 * 2.0  # x half an sd off (sd 2)
    poses[:, 2] = seed_data.true_poses[:, 2] + 2 * np.pi + 3 * 0.1  # three sds off once wrapped (sd 0.1)
    pose_covs = np.tile(np.diag([4.0, 1.0, 0.01]), (T, 1, 1))
    landmarks = seed_data.true_landmarks + [1.5, 0.0]  # x 1.5 sd off (sd 1)
    est = make_estimate(seed_data, poses=poses, pose_covs=pose_covs, landmarks=landmarks)
    z = se.metrics.standardised_errors(est, seed_data)
    n_lm = int(seen.sum())
    assert z.shape == (3 * T + 2 * n_lm,)
    np.testing.assert_allclose(z[:2 * T].reshape(T, 2), np.tile([0.5, 0.0], (T, 1)), atol=1e-12)
    np.testing.assert_allclose(z[2 * T:3 * T], 3.0, atol=1e-9)
    np.testing.assert_allclose(z[3 * T:].reshape(n_lm, 2), np.tile([1.5, 0.0], (n_lm, 1)), atol=1e-12)
    within = se.metrics.coverage(est, seed_data, widths=(1.0, 2.0, 4.0))
    total = 3 * T + 2 * n_lm
    np.testing.assert_allclose(within, [(2 * T + n_lm) / total, (2 * T + 2 * n_lm) / total, 1.0])
    with pytest.raises(ValueError, match="widths"):
        se.metrics.coverage(est, seed_data, widths=(1.0, -1.0))


def test_a_dataset_without_identities_keeps_the_truth_for_the_metrics_only(seed_data, tmp_path):
    """obs_landmark -1 is "unknown"; the true association travels in true_obs_landmark, through
    save/load and truncate, and the oracle's dataset gives the identities back."""
    blind = seed_data.without_identities()
    assert not blind.has_identities and blind.n_unidentified == blind.n_obs and seed_data.has_identities
    assert np.all(blind.obs_landmark == -1)
    assert np.array_equal(blind.true_obs_landmark, seed_data.obs_landmark)
    assert np.array_equal(blind.landmark_observed, seed_data.landmark_observed)
    assert "identities withheld" in repr(blind)
    loaded = se.Dataset.load(blind.save(tmp_path / "blind.npz"))
    assert np.array_equal(loaded.obs_landmark, blind.obs_landmark)
    assert np.array_equal(loaded.true_obs_landmark, blind.true_obs_landmark)
    assert np.array_equal(blind.truncate(10).true_obs_landmark, seed_data.obs_landmark[seed_data.obs_step < 10])
    oracle = blind.with_true_identities()
    assert oracle.has_identities and oracle.true_obs_landmark is None
    assert np.array_equal(oracle.obs_landmark, seed_data.obs_landmark)
    # no truth and no identities: the number of landmarks is not known (0), and there is no oracle
    unknown = se.Dataset(start_pose=seed_data.start_pose, controls=seed_data.controls, obs_step=seed_data.obs_step,
                         obs_landmark=np.full(seed_data.n_obs, -1), obs_z=seed_data.obs_z)
    assert unknown.n_landmarks == 0 and unknown.true_association is None
    with pytest.raises(ValueError, match="true_obs_landmark"):
        unknown.with_true_identities()
    assert np.all(unknown.obs_repeat == 0)
