"""Every claim lesson 03 ("Particles") makes in its text, checked on the lesson's own runs.

The worlds, seeds and particle counts are the lesson's full-mode ones; where the
lesson's fast mode uses fewer runs, the claim is checked on those too.
"""
import numpy as np
import pytest

import slamedu as se


@pytest.fixture(scope="module")
def circuit_run():
    world = se.scenarios.circuit(150, 40, seed=1)
    data = se.simulate(world, seed=1)
    est = se.FastSLAM(world.model(), n_particles=200, record_particles_at=[10, 60, 120], seed=0,
                      progress=False).run(data)
    ekf = se.EKFSLAM(world.model(), progress=False).run(data)
    return data, est, ekf


def test_both_filters_beat_dead_reckoning(circuit_run):
    """Lesson 03: 'Both filters beat dead reckoning by a wide margin'."""
    data, est, ekf = circuit_run
    dead = se.metrics.dead_reckoning_summary(data)["pose_rmse"]
    assert se.metrics.summary(est, data)["pose_rmse"] < 0.3 * dead
    assert se.metrics.summary(ekf, data)["pose_rmse"] < 0.3 * dead


def test_cloud_width_changes_and_truth_outside_at_step_120(circuit_run):
    """Lesson 03: the cloud's width 'changes a lot from step to step'; at step 120 the truth
    'lies well outside the cloud'."""
    data, est, _ = circuit_run
    spread = {t: est.info["particle_poses"][t][:, :2].std(axis=0).max() for t in (10, 60, 120)}
    assert max(spread.values()) > 5 * min(spread.values())
    miss = np.linalg.norm(est.poses[120, :2] - data.true_poses[120, :2])
    assert miss > 4 * spread[120]


def test_weights_span_orders_of_magnitude_and_resampling_is_frequent(circuit_run):
    """Lesson 03: weights 'span many orders of magnitude', 'only a minority weigh more than 1/N',
    the filter 'resamples at most steps'."""
    _, est, _ = circuit_run
    weights = est.info["particle_weights"][60]
    assert weights.max() / weights.min() > 1e4
    assert np.mean(weights > 1 / 200) < 0.5
    assert est.info["resampled"].mean() > 0.5


def test_path_degeneracy(circuit_run):
    """Lesson 03: 'a few steps back the 200 particles share only a handful of ancestors, and beyond
    that one single particle is the ancestor of them all'."""
    _, est, _ = circuit_run
    ancestors = est.info["distinct_ancestors"]
    assert ancestors[-1] > 50
    assert ancestors[-11] <= 20
    assert np.all(ancestors[:100] == 1)


def test_long_run_fastslam_is_overconfident():
    """Lesson 03: over 400 steps the errors are of the same size, FastSLAM's landmark NEES is
    'hundreds or thousands of times the EKF's', the EKF's 'near the honest value', and
    'more particles do not cure it'."""
    world = se.scenarios.circuit(400, 60, seed=0)
    data = se.simulate(world, seed=0)
    fast = se.metrics.summary(se.FastSLAM(world.model(), n_particles=100, seed=0, progress=False).run(data), data)
    ekf = se.metrics.summary(se.EKFSLAM(world.model(), progress=False).run(data), data)
    assert 0.5 < fast["pose_rmse"] / ekf["pose_rmse"] < 2
    assert 0.5 < fast["landmark_rmse"] / ekf["landmark_rmse"] < 2
    assert fast["landmark_nees"] > 100 * ekf["landmark_nees"]
    assert 1.0 < ekf["landmark_nees"] < 4.0
    many = se.metrics.summary(se.FastSLAM(world.model(), n_particles=1000, seed=0, progress=False).run(data), data)
    assert many["landmark_nees"] > 100


def test_long_run_fastslam2_resamples_less_and_is_less_overconfident():
    """Lesson 03: FastSLAM 2.0 'resamples at fewer steps and is less overconfident, though still
    far from honest'."""
    world = se.scenarios.circuit(400, 60, seed=0)
    data = se.simulate(world, seed=0)
    runs = [se.FastSLAM(world.model(), n_particles=100, version=v, seed=0, progress=False).run(data) for v in (1, 2)]
    (one, two), (one_nees, two_nees) = runs, [se.metrics.summary(r, data)["landmark_nees"] for r in runs]
    assert two.info["resampled"].mean() < one.info["resampled"].mean()
    assert two_nees < one_nees and two_nees > 20


def test_accuracy_against_particle_count():
    """Lesson 03: 'Ten particles are clearly worse than a thousand. Beyond a few tens the curve is
    nearly flat, and it stays above EKF-SLAM's line' (five runs; the fast mode's two runs too)."""
    counts = [10, 30, 100, 300, 1000]
    fast_rmse, ekf_rmse = [], []
    for s in range(5):
        world = se.scenarios.circuit(150, 40, seed=s)
        data = se.simulate(world, seed=s)
        ekf_rmse.append(se.metrics.summary(se.EKFSLAM(world.model(), progress=False).run(data), data)["pose_rmse"])
        fast_rmse.append([se.metrics.summary(se.FastSLAM(world.model(), n_particles=n, seed=s, progress=False)
                                             .run(data), data)["pose_rmse"] for n in counts])
    fast_rmse = np.array(fast_rmse)
    for runs in (slice(0, 5), slice(0, 2)):
        median = np.median(fast_rmse[runs], axis=0)
        assert median[0] > 1.5 * median[-1]
        assert np.all(median[1:] > np.median(ekf_rmse[runs]))
    median = np.median(fast_rmse, axis=0)
    assert median[1:].max() < 1.3 * median[1:].min()


def dark_loop(heading_std, seed):
    """The lesson's dark loop, verbatim."""
    rng = np.random.default_rng(seed)
    route = se.scenarios.EllipseRoute(semi_axes=(25.0, 25.0), speed=2.0, lookahead=4.0)
    angle, radius = rng.uniform(-0.5, 0.5, 12), 25 + rng.uniform(-8, 8, 12)
    noise, obs = np.diag([0.05, 0.05, heading_std]) ** 2, np.diag([0.1, 0.01]) ** 2
    return se.Scenario(name="dark loop", landmarks=np.column_stack([radius * np.cos(angle), radius * np.sin(angle)]),
                       start_pose=route.start_pose(), route=route, n_steps=100, motion=se.CarMotion(),
                       sensor=se.RangeBearingSensor(0.5, 15.0, -np.pi / 3, np.pi / 3), motion_noise=noise,
                       obs_noise=obs, assumed_motion_noise=noise, assumed_obs_noise=obs)


def test_particles_win_under_large_heading_noise():
    """Lesson 03: after the return 'the EKF's error is several times FastSLAM 2.0's', the EKF
    'leaves the landmarks with a worse heading', FastSLAM 1.0 'ends up worse than FastSLAM 2.0',
    and at step 60 'the particles are spread over tens of metres' (eight runs; fast mode: three)."""
    after_return = slice(85, 100)
    errors, headings = [], []
    for s in range(8):
        world = dark_loop(0.05, s)
        data = se.simulate(world, seed=s)
        runs = [se.EKFSLAM(world.model(), progress=False).run(data)] + [
            se.FastSLAM(world.model(), n_particles=1000, version=v, record_particles_at=[60], seed=s,
                        progress=False).run(data) for v in (1, 2)]
        errors.append([se.metrics.rmse(se.metrics.position_errors(r, data)[after_return]) for r in runs])
        headings.append([se.metrics.rmse(se.metrics.pose_errors(r, data)[after_return, 2]) for r in runs])
        if s == 0:
            assert runs[2].info["particle_poses"][60][:, :2].std(axis=0).max() > 5.0
    errors, headings = np.array(errors), np.array(headings)
    for runs in (slice(0, 8), slice(0, 3)):
        ekf, fast1, fast2 = np.median(errors[runs], axis=0)
        assert ekf > 2 * fast2
        assert fast1 > fast2
        heading_ekf, _, heading_fast2 = np.median(headings[runs], axis=0)
        assert heading_ekf > heading_fast2


# --------------------------------------------------------------------------- why FastSLAM 1.0 fails on the seed world


def _one_step_ess_fraction(model, data):
    """E[ESS]/N of one step for proposal N(0, Q) and the step's measurements, median over steps (lesson 03)."""
    fractions = []
    for t in np.unique(data.obs_step):
        information = sum(
            (lambda h: h.T @ np.linalg.solve(model.obs_noise, h))(
                model.sensor.jacobians(data.true_poses[t], data.true_landmarks[j])[0])
            for j in data.obs_landmark[data.obs_step == t])
        qa = model.motion_noise @ information
        fractions.append(np.sqrt(np.linalg.det(np.eye(3) + 2 * qa)) / np.linalg.det(np.eye(3) + qa))
    return float(np.median(fractions))


def test_one_step_ess_formula_matches_importance_sampling():
    """The Gaussian formula the lesson uses, against a Monte Carlo importance sampler."""
    rng = np.random.default_rng(0)
    q = np.diag([0.3, 0.5, 0.2]) ** 2
    information = np.diag([20.0, 5.0, 50.0])
    qa = q @ information
    formula = np.sqrt(np.linalg.det(np.eye(3) + 2 * qa)) / np.linalg.det(np.eye(3) + qa)
    draws = rng.multivariate_normal(np.zeros(3), q, size=400_000)
    weights = np.exp(-0.5 * np.einsum("ni,ij,nj->n", draws, information, draws))
    monte_carlo = weights.mean() ** 2 / (weights**2).mean()
    assert abs(monte_carlo - formula) < 0.02 * formula, (monte_carlo, formula)


@pytest.fixture(scope="module")
def seed_world_runs():
    world = se.scenarios.seed()
    data = se.simulate(world, seed=0)
    runs = {}
    for name, model in (("seed", world.model()), ("matched", world.model(matched=True))):
        fast = {v: se.FastSLAM(model, n_particles=100, version=v, seed=0, progress=False).run(data) for v in (1, 2)}
        runs[name] = (model, fast, se.EKFSLAM(model, progress=False).run(data))
    return data, runs


def test_fastslam_1_collapses_on_the_seed_world_and_2_does_not(seed_world_runs):
    """Lesson 03: with the seed's model FastSLAM 1.0 has median ESS 1 and is 'no better than dead
    reckoning'; 2.0 'keeps many particles alive' and has 'a fraction of its error'."""
    data, runs = seed_world_runs
    _, fast, _ = runs["seed"]
    dead = se.metrics.dead_reckoning_summary(data)["pose_rmse"]
    assert np.median(fast[1].info["ess"]) < 1.5
    assert se.metrics.summary(fast[1], data)["pose_rmse"] > 0.95 * dead
    assert np.median(fast[2].info["ess"]) > 5
    assert se.metrics.summary(fast[2], data)["pose_rmse"] < 0.5 * dead


def test_with_the_seeds_model_the_cause_is_the_mismatch(seed_world_runs):
    """Lesson 03: true steps 'several model standard deviations long', an NIS 'far above 2', and a
    one-step ESS fraction that 'is not small'."""
    data, runs = seed_world_runs
    model, _, ekf = runs["seed"]
    before = np.vstack([data.start_pose, data.true_poses[:-1]])
    predicted = np.array([model.motion.f(p, u) for p, u in zip(before, data.controls)])
    error = data.true_poses - predicted
    error[:, 2] = se.wrap_angle(error[:, 2])
    assert np.median(np.abs(error) / np.sqrt(np.diag(model.motion_noise))) > 3
    assert np.nanmedian(ekf.info["nis"]) > 10
    assert _one_step_ess_fraction(model, data) > 0.5


def test_with_the_matched_model_the_proposal_is_wider_than_the_likelihood(seed_world_runs):
    """Lesson 03: matched model, 'the one-step fraction is a few per cent' and 1.0's ESS falls to
    'about one or two of 100'; 2.0's ESS stays high, but its path is 'less accurate than 1.0's'."""
    data, runs = seed_world_runs
    model, fast, ekf = runs["matched"]
    assert _one_step_ess_fraction(model, data) < 0.05
    assert np.nanmedian(ekf.info["nis"]) < 3  # no mismatch: the NIS is about its mean of 2
    assert np.median(fast[1].info["ess"]) < 3
    assert np.median(fast[2].info["ess"]) > 50
    assert se.metrics.summary(fast[2], data)["pose_rmse"] > se.metrics.summary(fast[1], data)["pose_rmse"]
