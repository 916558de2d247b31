"""se.datasets: the bundled MR.CLAM runs, the raw-file loader, binning, calibration; metrics.ate."""
import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest

import slamedu as se
from slamedu.datasets.mrclam import read_raw

RAW = Path(__file__).resolve().parents[2] / "shared" / "data" / "mrclam6"
if not RAW.is_dir():
    RAW = Path("/work/shared/data/mrclam6")
needs_raw = pytest.mark.skipif(not RAW.is_dir(), reason="the raw MR.CLAM files are not here (CI, a fresh clone)")


@pytest.fixture(scope="module")
def run2():
    return se.datasets.mrclam(6, robot=2)


@pytest.fixture(scope="module")
def run3():
    return se.datasets.mrclam(6, robot=3)


def test_bundled_runs_load_with_truth_and_report_what_binning_found(run2, run3):
    for run, robot in ((run2, 2), (run3, 3)):
        data = run.data
        assert data.has_truth and data.n_landmarks == 15 and data.n_steps > 4400
        assert run.robot == robot and run.dataset == 6 and run.dt == 0.2
        assert "Leung" in run.citation and "30(8)" in run.citation
        assert data.n_obs == run.info["n_obs"] > 3000
        assert run.info["dropped_robot_barcodes"] > 500  # the other robots' barcodes are not landmarks
        assert len(run.info["gaps"]) > 10 and len(run.info["gap_steps"]) >= len(run.info["gaps"])
        assert 0.8 < run.info["gap_check"] < 1.2  # the held command explains the Vicon motion over the gaps
        # measurements only between the start and the end, bearings within the camera's field of view
        assert np.abs(data.obs_z[:, 1]).max() < 0.6 and data.obs_z[:, 0].max() < 8
        # the truth is the Vicon path: dead reckoning drifts metres from it
        assert se.metrics.dead_reckoning_summary(data)["ate"] > 1.0
    assert run3.info["repeated_in_step"] > 0 and run3.data.obs_repeat.max() >= 1
    assert run3.info["dropped_unknown_barcodes"] == 2  # barcode 34 is in no table


def test_bundle_is_small_and_shipped():
    path = Path(se.datasets.__file__).with_name("mrclam6.npz")
    assert path.stat().st_size < 2e6
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert '"slamedu.datasets" = ["*.npz"]' in text


def test_prefix_and_bad_requests(run2):
    short = se.datasets.mrclam(6, robot=2, n_steps=500)
    assert short.data.n_steps == 500
    np.testing.assert_allclose(short.data.controls, run2.data.controls[:500])
    with pytest.raises(ValueError, match="bundled"):
        se.datasets.mrclam(6, robot=1)
    with pytest.raises(ValueError, match="n_steps"):
        se.datasets.mrclam(6, robot=2, n_steps=10**6)
    with pytest.raises(FileNotFoundError, match="not a directory"):
        se.datasets.load_mrclam("/nonexistent/folder", 2)


@needs_raw
def test_bundle_equals_the_raw_files(run2, run3):
    for run in (run2, run3):
        raw = se.datasets.load_mrclam(RAW, run.robot, dataset=6)
        a, b = raw.data, run.data
        assert a.n_steps == b.n_steps and a.n_obs == b.n_obs
        np.testing.assert_array_equal(a.obs_step, b.obs_step)
        np.testing.assert_array_equal(a.obs_landmark, b.obs_landmark)
        np.testing.assert_allclose(a.obs_z, b.obs_z, atol=1e-9)
        np.testing.assert_allclose(a.controls, b.controls, atol=1e-6)  # float64 Unix times: ~2e-7 s
        np.testing.assert_allclose(a.true_poses[:, :2], b.true_poses[:, :2], atol=1e-5)
        assert np.abs(se.wrap_angle(a.true_poses[:, 2] - b.true_poses[:, 2])).max() < 1e-4


@needs_raw
def test_loader_reads_plain_and_gzipped_files_and_infers_the_dataset(tmp_path):
    folder = tmp_path / "MRCLAM_Dataset6"
    folder.mkdir()
    for path in RAW.glob("*.dat.gz"):
        if path.name.startswith(("Robot2", "Landmark", "Barcodes")):
            target = folder / path.name[:-3]
            if path.name.startswith("Robot2_Odometry"):
                shutil.copy(path, folder / path.name)  # one left gzipped
            else:
                with gzip.open(path, "rb") as src, open(target, "wb") as dst:
                    dst.write(src.read())
    run = se.datasets.load_mrclam(folder, 2)
    assert run.dataset == 6 and run.data.n_steps > 4400
    (folder / "Robot2_Measurement.dat").write_text("# header\n1.0 2.0\n")
    with pytest.raises(ValueError, match="columns"):
        se.datasets.load_mrclam(folder, 2)
    with pytest.raises(FileNotFoundError, match="Robot3_Odometry"):
        se.datasets.load_mrclam(folder, 3)


def _tiny_raw():
    """Two landmarks, one robot barcode, odometry with a 1 s gap, a measurement twice in a step."""
    t = np.r_[np.arange(0, 2, 0.01), np.arange(3, 5, 0.01)]  # gap 2 -> 3 s
    odometry = np.column_stack([t, np.full_like(t, 0.1), np.zeros_like(t)])
    gt_t = np.arange(0, 5.5, 0.01)
    groundtruth = np.column_stack([gt_t, 0.1 * gt_t, np.zeros_like(gt_t), np.zeros_like(gt_t)])
    landmarks = np.array([[6, 2.0, 1.0, 0, 0], [7, 3.0, -1.0, 0, 0]])
    barcodes = np.array([[1, 5], [6, 63], [7, 81]])
    measurements = np.array([[0.41, 63, 2.0, 0.5], [0.43, 63, 2.0, 0.5], [0.45, 5, 1.0, 0.0], [1.0, 81, 3.0, -0.3]])
    return dict(odometry=odometry, groundtruth=groundtruth, landmarks=landmarks, barcodes=barcodes,
                measurements=measurements)


def test_binning_rules():
    from slamedu.datasets.mrclam import bin_run

    data, info = bin_run(_tiny_raw(), robot=1, dt=0.2)
    assert data.n_steps == 24  # (4.99 - 0) / 0.2
    np.testing.assert_allclose(data.controls[:10, 0], 0.1)  # each step averages the held command
    np.testing.assert_allclose(data.controls[10:15, 0], 0.1)  # across the gap the command holds (< max_hold_s)
    held, info_cut = bin_run(_tiny_raw(), robot=1, dt=0.2, max_hold_s=0.5)
    # the last command before the gap (1.99 s) holds 0.5 s, to 2.49 s: step 12 is [2.4, 2.6)
    assert held.controls[12, 0] == pytest.approx(0.1 * 0.09 / 0.2) and held.controls[13, 0] == 0.0
    assert info["gaps"].shape == (1, 2) and info["gaps"][0, 1] == pytest.approx(1.01, abs=0.01)
    assert list(info["gap_steps"]) == [9, 10, 11, 12, 13, 14]
    # measurements at 0.41 and 0.43 s go to the pose at 0.4 s (step 1), the robot's barcode is dropped
    assert list(data.obs_step) == [1, 1, 4] and list(data.obs_landmark) == [0, 0, 1]
    assert info["dropped_robot_barcodes"] == 1 and info["repeated_in_step"] == 1
    np.testing.assert_allclose(data.true_poses[:, 0], 0.1 * 0.2 * np.arange(1, 25), atol=1e-12)


def test_calibration_is_robust_to_outliers():
    world = se.scenarios.circuit(2000, 30, seed=1, motion="velocity", motion_std=(0.02, 0.02, 0.004),
                                 obs_std=(0.1, 0.01))
    data = se.simulate(world, seed=0)
    z = data.obs_z.copy()
    bad = np.arange(0, data.n_obs, 20)  # 5 % gross outliers
    z[bad, 1] = se.wrap_angle(z[bad, 1] + 2.0)
    import dataclasses

    corrupted = dataclasses.replace(data, obs_z=z)
    cal = se.datasets.calibrate_noise(corrupted, world.motion, world.sensor, horizon=1, obs_horizon=1)
    np.testing.assert_allclose(cal.motion_std, [0.02, 0.02, 0.004], rtol=0.08)
    np.testing.assert_allclose(cal.obs_std, [0.1, 0.01], rtol=0.1)
    assert cal.plain_obs_std[1] > 0.05  # the plain standard deviation is ruined by them
    assert cal.obs_outliers[bad].all() and cal.obs_outlier_fraction < 0.06
    assert cal.obs_residuals.shape == (data.n_obs, 2) and cal.motion_residuals.shape == (data.n_steps, 3)
    # white noise: the horizon changes nothing (up to sampling)
    wide = se.datasets.calibrate_noise(corrupted, world.motion, world.sensor, horizon=20, obs_horizon=1)
    np.testing.assert_allclose(wide.motion_std, cal.motion_std, rtol=0.2)
    assert se.datasets.choose_obs_loss(cal)[0] == "cauchy"  # gross outliers: the redescending loss


def test_recorded_run_model(run2):
    model = run2.model()
    assert isinstance(model.motion, se.VelocityMotion) and model.motion.dt == 0.2
    assert model.sensor.min_bearing == -np.pi and model.sensor.max_bearing == np.pi and model.sensor.max_range == 8
    assert model.gate == 0.999 and model.obs_loss in ("huber", "cauchy")
    np.testing.assert_allclose(np.sqrt(np.diag(model.motion_noise)), run2.calibration.motion_std)
    plain = run2.model(robust=False, motion_std=(0.01, 0.01, 0.02), obs_std=(0.3, 0.02))
    assert plain.gate is None and plain.obs_loss == "gaussian"
    np.testing.assert_allclose(np.diag(plain.obs_noise), [0.09, 0.0004])
    with pytest.raises(ValueError, match="motion_std"):
        run2.model(motion_std=(0.1, 0.1))


def test_filters_on_robot_2_meet_the_targets(run2):
    """Issue 11's targets on the bundled robot 2: EKF ATE <= 0.25 m, FastSLAM <= 0.35 m (their time is
    the benchmark's to show, not a test's)."""
    data, model = run2.data, run2.model()
    ekf = se.EKFSLAM(model, progress=False).run(data)
    fast = se.FastSLAM(model, n_particles=100, seed=0, progress=False).run(data)
    assert se.metrics.ate(ekf, data) <= 0.25 and ekf.info["n_gated"] > 0
    assert se.metrics.ate(fast, data) <= 0.35


def test_robot_3_needs_the_gate(run3):
    """Robot 3's bearing outliers (four of landmark 14 off by 3 rad) ruin the plain EKF; the gate saves it."""
    data = run3.data
    gated = se.EKFSLAM(run3.model(), progress=False).run(data)
    plain = se.EKFSLAM(run3.model(robust=False), progress=False).run(data)
    assert se.metrics.ate(gated, data) < 0.3 < 1.0 < se.metrics.ate(plain, data)


def test_ate_removes_one_rigid_motion(seed_data):
    poses = seed_data.true_poses.copy()
    angle, shift = 0.3, np.array([2.0, -1.0])
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = poses.copy()
    moved[:, :2] = poses[:, :2] @ rot.T + shift
    est = se.Estimate(poses=moved, pose_covs=np.tile(np.eye(3), (len(poses), 1, 1)),
                      landmarks=seed_data.true_landmarks, landmark_covs=np.tile(np.eye(2), (4, 1, 1)),
                      method="moved", kind="smoother")
    assert se.metrics.ate(est, seed_data) < 1e-12 < 1.0 < se.metrics.summary(est, seed_data)["pose_rmse"]
    noisy = moved.copy()
    noisy[:, 0] += np.where(np.arange(len(poses)) % 2, 0.1, -0.1)
    est = se.Estimate(**{**est.__dict__, "poses": noisy})
    assert se.metrics.ate(est, seed_data) <= 0.1 + 1e-9
    r, _ = se.metrics.align_rigid(moved[:, :2], poses[:, :2])
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_smoothers_get_one_factor_per_measurement(seed_world, seed_data):
    """A landmark measured twice in a step: two observation factors, each its own residual."""
    import dataclasses

    from slamedu.factors import FactorGraph

    order = np.repeat(np.arange(seed_data.n_obs), 2)
    doubled = dataclasses.replace(seed_data, obs_step=seed_data.obs_step[order],
                                  obs_landmark=seed_data.obs_landmark[order], obs_z=seed_data.obs_z[order])
    graph = FactorGraph(seed_world.model(), doubled)
    single = FactorGraph(seed_world.model(), seed_data)
    assert graph.n_residuals == single.n_residuals + 2 * seed_data.n_obs
    x = graph.pack(seed_data.true_poses, seed_data.true_landmarks)
    r2, r1 = graph.residuals(x), single.residuals(x)
    # the doubled graph's objective counts every observation twice
    obs = slice(3 * seed_data.n_steps, 3 * seed_data.n_steps + 2 * doubled.n_obs)
    obs1 = slice(3 * seed_data.n_steps, 3 * seed_data.n_steps + 2 * seed_data.n_obs)
    assert np.sum(r2[obs] ** 2) == pytest.approx(2 * np.sum(r1[obs1] ** 2))
    est = se.GaussNewtonSmoother(seed_world.model(), progress=False).run(doubled) if "progress" in \
        se.GaussNewtonSmoother.__init__.__code__.co_varnames else se.GaussNewtonSmoother(seed_world.model()).run(doubled)
    assert est.n_steps == seed_data.n_steps
