"""The claims lesson 8 (real data) makes, computed on the lesson's own bundled runs."""
import numpy as np
import pytest

import slamedu as se
from slamedu.datasets.calibration import grouped_obs_std, windowed_std


@pytest.fixture(scope="module")
def runs():
    return se.datasets.mrclam(6, robot=2), se.datasets.mrclam(6, robot=3)


@pytest.fixture(scope="module")
def robot2_filters(runs):
    run = runs[0]
    model = run.model()
    return (se.EKFSLAM(model, progress=False).run(run.data),
            se.FastSLAM(model, n_particles=100, seed=0, progress=False).run(run.data),
            se.EKFSLAM(model, gating=None, progress=False).run(run.data))


@pytest.fixture(scope="module")
def robot3_ekf(runs):
    run = runs[1]
    return (se.EKFSLAM(run.model(), progress=False).run(run.data),
            se.EKFSLAM(run.model(), gating=None, progress=False).run(run.data))


def test_loading_reports_gaps_held_commands_and_dropped_barcodes(runs):
    """Lesson 8: gaps of up to a second, found and reported; the Vicon motion over them agrees with the held command;
    other robots' barcodes dropped; bearings within the camera's field of view, ranges up to 8 m."""
    for run in runs:
        assert 0.9 < run.info["gaps"][:, 1].max() < 1.1 and len(run.info["gap_steps"]) > 100
        assert 0.85 < run.info["gap_check"] < 1.15
        assert run.info["dropped_robot_barcodes"] > 500
        assert run.info["max_abs_bearing"] < 0.6 and run.info["max_range"] < 8
        assert run.model().sensor.max_range == 8


def test_dead_reckoning_is_metres_off(runs):
    """Lesson 8: 'dead reckoning is metres off within minutes'."""
    for run in runs:
        assert se.metrics.dead_reckoning_summary(run.data)["ate"] > 2.0


def test_plain_spread_is_pulled_out_by_the_tails(runs):
    """Lesson 8: the heading's plain sd is several times the core's; the centre is close to Gaussian."""
    for run in runs:
        step = se.datasets.calibrate_noise(run.data, se.VelocityMotion(0.2), horizon=1, obs_horizon=1)
        assert step.plain_motion_std[2] > 2.5 * step.step_motion_std[2]
        assert step.plain_obs_std[1] > 1.4 * step.step_obs_std[1]
        core = np.abs(step.motion_residuals[:, 2] - np.median(step.motion_residuals[:, 2])) < step.step_motion_std[2]
        assert 0.6 < core.mean() < 0.76  # a Gaussian puts 68 % within one sd


def test_the_noise_is_not_white(runs):
    """Lesson 8: over 100 steps the position drifts as if the per-step noise were about five times the one-step
    spread; five sightings average out far less than five independent ones."""
    for run in runs:
        w = run.calibration.motion_residuals
        ratio = windowed_std(w, 100) / windowed_std(w, 1)
        assert 4 < ratio[0] < 7.5 and ratio[2] > 1.5
        v = run.calibration.obs_residuals
        obs = grouped_obs_std(v, run.data.obs_landmark, 5) / grouped_obs_std(v, run.data.obs_landmark, 1)
        assert np.all(obs > 1.5)
        np.testing.assert_allclose(run.calibration.motion_std, windowed_std(w, 100))


def test_the_loss_is_picked_by_the_residuals(runs):
    """Lesson 8: Huber fits robot 2's residuals best, Cauchy robot 3's."""
    assert runs[0].model().obs_loss == "huber" and runs[1].model().obs_loss == "cauchy"
    for run in runs:
        scores = run.info["obs_loss_scores"]
        assert scores["gaussian"] < min(scores["huber"], scores["cauchy"])


def test_both_filters_stay_within_decimetres_on_robot_2(runs, robot2_filters):
    """Lesson 8 and issue 11's targets: EKF ATE <= 0.25 m, FastSLAM <= 0.35 m, ten times better than dead
    reckoning (the time is the benchmark's to show, not a test's)."""
    data = runs[0].data
    ekf, fast, _ = robot2_filters
    dead = se.metrics.dead_reckoning_summary(data)["ate"]
    assert se.metrics.ate(ekf, data) <= 0.25 and se.metrics.ate(fast, data) <= 0.35
    assert max(se.metrics.ate(ekf, data), se.metrics.ate(fast, data)) < dead / 5


def test_nees_ekf_overconfident_by_about_two_and_a_half_fastslam_collapsed(runs, robot2_filters):
    """Lesson 8: the EKF's NEES is about 7 (overconfident by ~2.5); FastSLAM's is astronomical, one ancestor left."""
    data = runs[0].data
    ekf, fast, _ = robot2_filters
    nees = se.metrics.pose_nees(ekf, data).mean()
    assert 5 < nees < 11
    assert se.metrics.pose_nees(fast, data).mean() > 1e4
    assert fast.info["distinct_ancestors"][0] == 1


def test_gate_changes_little_on_robot_2(runs, robot2_filters):
    """Lesson 8: on robot 2 the gate rejects a few dozen of about 3,200 measurements and changes little."""
    data = runs[0].data
    ekf, _, open_ekf = robot2_filters
    assert 10 < ekf.info["n_gated"] < 100 and data.n_obs > 3000
    assert abs(se.metrics.ate(ekf, data) - se.metrics.ate(open_ekf, data)) < 0.02


def test_robot_3_needs_the_gate(runs, robot3_ekf):
    """Lesson 8: without the gate four misread bearings send the EKF metres off; with it, decimetres."""
    data = runs[1].data
    gated, open_ekf = robot3_ekf
    assert se.metrics.ate(gated, data) < 0.3 and se.metrics.ate(open_ekf, data) > 1.0
    residual = runs[1].calibration.obs_residuals
    worst = np.flatnonzero(np.abs(residual[:, 1]) > 1.0)
    assert len(worst) == 4 and len(set(data.obs_landmark[worst])) == 1
    assert np.all(np.abs(np.abs(residual[worst, 1]) - 3.0) < 0.1)
    assert np.all(gated.info["gated"][worst]) and np.all(gated.info["nis"][worst] > 1000)
    assert np.ptp(data.obs_step[worst]) <= 5  # a second apart


def test_robot_3_drives_long_stretches_blind_and_one_step_noise_locks_out(runs):
    """Lesson 8: robot 3 drives up to 55 s without a sighting; with the one-step noise the gated filter
    rejects the good measurements too (exercise 3)."""
    run = runs[1]
    steps = np.unique(run.data.obs_step)
    assert 50 < np.diff(np.r_[-1, steps, run.data.n_steps]).max() * run.dt < 60
    step = se.datasets.calibrate_noise(run.data, se.VelocityMotion(0.2), horizon=1, obs_horizon=1)
    locked = se.EKFSLAM(run.model(motion_std=step.step_motion_std, obs_std=step.step_obs_std), progress=False).run(run.data)
    assert locked.info["n_gated"] > run.data.n_obs / 3 and se.metrics.ate(locked, run.data) > 1.0
