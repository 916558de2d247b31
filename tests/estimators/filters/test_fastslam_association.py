"""FastSLAM that is not told who is who: each particle associates by maximum likelihood in its own map
(slamedu.estimators.filters.fastslam_association), on a circuit with clutter and missed detections."""
import dataclasses

import numpy as np
import pytest

import slamedu as se
from slamedu import metrics
from slamedu.estimators import registry


@pytest.fixture(scope="module")
def world():
    # a precise odometry (motion sd 1 cm, 0.002 rad a step): 30 particles' paths stay inside their gates
    # at the loop closures (the default circuit's noise and N = 100: benchmarks/association.py)
    scenario = se.scenarios.circuit(200, 20, seed=2, motion_std=(0.01, 0.01, 0.002))
    data = se.simulate(scenario, seed=2, identities=False, detection_probability=0.9, clutter_rate=0.5)
    return scenario.model(), data


@pytest.fixture(scope="module")
def runs(world):
    model, data = world
    known = se.FastSLAM(model, n_particles=30, seed=1, progress=False).run(data.with_true_identities())
    nn = se.FastSLAM(model, n_particles=30, seed=1, progress=False, association="nn",
                     record_particles_at=range(90, 121)).run(data)
    return known, nn


def test_each_particle_finds_who_is_who_and_keeps_the_known_runs_path(world, runs):
    model, data = world
    known, nn = runs
    assert data.n_unidentified == data.n_obs and np.any(data.true_association < 0)
    scores = metrics.association_scores(nn, data)
    assert scores["precision"] >= 0.97 and scores["recall"] >= 0.95
    assert scores["n_spurious"] <= 1 and scores["n_missed"] == 0  # the clutter did not grow the map
    assert metrics.ate(nn, data) <= 1.25 * metrics.ate(known, data)


def test_the_estimate_is_the_best_particles_map_and_its_association(world, runs):
    model, data = world
    _, est = runs
    info = est.info
    assert info.association.shape == (data.n_obs,) and info.association_strategy == "nn"
    assert info.association.max() < est.n_landmarks and info.association.min() >= -1
    assert est.n_landmarks in info.n_landmarks_particles
    assert info.n_started >= est.n_landmarks + info.n_deleted
    assert info.n_deleted > 0  # clutter started landmarks that died tentative
    assert est.posterior is None and np.all(np.isfinite(est.landmarks)) and est.landmark_covs.shape == (
        est.n_landmarks, 2, 2)
    # the recorded particle maps: NaN in the free slots, every particle its own map
    landmarks = info.particle_landmarks[100]
    assert landmarks.shape[0] == 30 and landmarks.shape[2] == 2 and np.isnan(landmarks).any()


def test_particles_disagree_about_some_measurements(world, runs):
    """Each particle its own hypothesis: on some measurements the particles decide differently (one
    pairs it with a landmark, another leaves it or starts a landmark of its own), and the weights and
    resampling resolve it (the final association is right: the test above)."""
    model, data = world
    _, est = runs
    hypotheses = est.info.n_hypotheses
    assert hypotheses.shape == (data.n_obs,) and hypotheses.min() >= 1
    assert np.sum(hypotheses > 1) >= 5
    assert np.median(hypotheses) == 1  # mostly they agree


def test_the_recorded_decisions_and_parents_tell_each_particles_history(world, runs):
    """What each particle did with each measurement, and whom it copies: a measurement paired with a
    track of the particle's map before the step (its parent's), or started a track new to it; the
    tracks a particle holds after a step are its parent's (less deletions) and those it started; the
    distinct decisions are ``n_hypotheses``."""
    model, data = world
    _, est = runs
    info, offsets = est.info, data.obs_offsets
    assert info.parents.shape == (data.n_steps, 30)
    assert np.array_equal(info.parents[~info.resampled], np.tile(np.arange(30), (np.sum(~info.resampled), 1)))
    n_started = 0
    for t in range(91, 121):
        lo, hi = offsets[t], offsets[t + 1]
        decisions, started = info.particle_decisions[t], info.particle_started[t]
        assert decisions.shape == started.shape == (30, hi - lo)
        ordered = np.sort(decisions, axis=0)
        assert np.array_equal(1 + np.sum(np.diff(ordered, axis=0) != 0, axis=0), info.n_hypotheses[lo:hi])
        for i in range(30):
            before = set(info.particle_tracks[t - 1][info.parents[t - 1, i]].tolist()) - {-1}
            after = set(info.particle_tracks[t][i].tolist()) - {-1}
            fresh = set(decisions[i, started[i]].tolist())
            paired = set(decisions[i, ~started[i] & (decisions[i] >= 0)].tolist())
            assert paired <= before and not fresh & before and fresh <= after
            assert after - fresh <= before
            n_started += len(fresh)
    assert n_started > 0  # clutter starts tentative landmarks in these steps


def test_known_association_records_the_parents_too(world):
    model, data = world
    est = se.FastSLAM(model, n_particles=20, seed=3, progress=False).run(data.with_true_identities())
    assert est.info.parents.shape == (data.n_steps, 20) and est.info.resampled.any()
    resampled = np.flatnonzero(est.info.resampled)
    assert not np.array_equal(est.info.parents[resampled[0]], np.arange(20))


def test_two_landmarks_closer_than_the_noise_split_the_particles():
    """An ambiguous case made on purpose: a second landmark 0.14 m beside the first (about the range
    noise, inside each other's gates). Who is who of the pair is a coin toss for a pose a few cm off,
    so the particles hold different hypotheses about its measurements; elsewhere they agree."""
    scenario = se.scenarios.circuit(60, 12, seed=4)
    landmarks = scenario.landmarks.copy()
    landmarks[1] = landmarks[0] + [0.1, 0.1]
    scenario = dataclasses.replace(scenario, landmarks=landmarks)
    data = se.simulate(scenario, seed=4, identities=False)
    est = se.FastSLAM(scenario.model(), n_particles=30, seed=0, progress=False, association="nn").run(data)
    pair = np.isin(data.true_association, [0, 1])
    assert np.any(est.info.n_hypotheses[pair] > 1)
    assert np.all(est.info.n_hypotheses[~pair] == 1)


def test_known_association_refuses_unidentified_data_and_bad_options(world):
    model, data = world
    with pytest.raises(ValueError, match="obs_landmark"):
        se.FastSLAM(model, progress=False).run(data)
    with pytest.raises(ValueError, match="association"):
        se.FastSLAM(model, association="jcbb")
    with pytest.raises(ValueError, match="association_gate"):
        se.FastSLAM(model, association="nn", association_gate=1.5)
    with pytest.raises(TypeError, match="landmark_life"):
        se.FastSLAM(model, association="nn", landmark_life={"confirm_after": 2})
    with pytest.raises(ValueError, match="proposal_iterations"):
        se.FastSLAM(model, association="nn", version=2, proposal_iterations=2, progress=False).run(data)


def test_the_registry_takes_fastslam_with_its_own_association(world):
    model, data = world
    assert registry.get("fastslam").associations == ("known", "nn")
    assert "fastslam" in registry.names_for("nn") and "fastslam" not in registry.names_for("jcbb")
    estimates, rows = se.compare(data, model, ["fastslam"], association="nn", n_particles=10, progress=False)
    assert estimates["fastslam"].info.association_strategy == "nn"
    with pytest.raises(ValueError, match="association"):
        se.compare(data, model, ["fastslam"], association="jcbb", n_particles=10, progress=False)


def test_the_new_landmark_rule_at_each_particles_own_pose(world):
    """new_landmark_pose='particle' runs the same filter with the rule asked without the cloud's spread;
    a bad value names the field."""
    model, data = world
    est = se.FastSLAM(model, n_particles=10, seed=1, progress=False, association="nn",
                      new_landmark_pose="particle").run(data)
    assert est.n_steps == data.n_steps and np.all(np.isfinite(est.poses))
    assert est.info.association.max() < est.n_landmarks
    with pytest.raises(ValueError, match="new_landmark_pose"):
        se.FastSLAM(model, association="nn", new_landmark_pose="mine")


def test_the_trimmed_cloud_spread_runs_and_bad_values_name_their_field(world):
    model, data = world
    est = se.FastSLAM(model, n_particles=10, seed=1, progress=False, association="nn",
                      cloud_spread="trimmed").run(data)
    assert np.all(np.isfinite(est.poses)) and est.info.association.max() < est.n_landmarks
    with pytest.raises(ValueError, match="cloud_spread"):
        se.FastSLAM(model, association="nn", cloud_spread="robust")


def test_the_trimmed_spread_leaves_out_a_far_minority_of_the_cloud():
    from slamedu.estimators.filters.particle_tools import trimmed_pose_cov, weighted_pose_stats
    rng = np.random.default_rng(0)
    poses = np.r_[rng.normal(0.0, 0.1, (95, 3)), rng.normal(0.0, 0.1, (5, 3)) + [5.0, 0.0, 0.0]]
    weights = np.full(100, 0.01)
    full = weighted_pose_stats(poses, weights)[1]
    trimmed = trimmed_pose_cov(poses, weights)
    assert full[0, 0] > 1.0  # the far five widen the full spread to metres
    np.testing.assert_allclose(trimmed, weighted_pose_stats(poses[:95], np.full(95, 1 / 95))[1], atol=1e-9)
    # a unimodal cloud keeps (nearly) its full covariance
    close = rng.normal(0.0, 0.1, (100, 3))
    np.testing.assert_allclose(np.diag(trimmed_pose_cov(close, weights)), np.diag(weighted_pose_stats(close, weights)[1]),
                               rtol=0.25)  # a sample: its few farthest points go
