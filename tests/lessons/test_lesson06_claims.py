"""The claims lesson 6 (filtering versus smoothing) makes, computed on the lesson's own worlds."""
import numpy as np
import pytest

import slamedu as se

FILTERS, SMOOTHERS = ("ekf", "fastslam"), ("vi-mean-field", "vi-structured", "gauss-newton")
METHODS = list(FILTERS + SMOOTHERS)  # the lesson's two camps (lesson 9 has the estimators between them)


@pytest.fixture(scope="module")
def lesson_run():
    world = se.scenarios.circuit(300, 40, seed=2, motion_std=(0.1, 0.1, 0.02))
    data = se.simulate(world, seed=2)
    estimates, rows = se.compare(data, world.model(), METHODS, n_particles=200, fastslam_version=1, seed=0, progress=False)
    return world, data, estimates, {r["method"]: r for r in rows}


def test_every_smoother_beats_both_filters_and_all_beat_dead_reckoning(lesson_run):
    """Lesson 6: 'every method beats dead reckoning by a wide margin, and every smoother is closer than either filter'."""
    _, _, _, rows = lesson_run
    for method in METHODS:
        assert rows[method]["pose_rmse"] < rows["dead reckoning"]["pose_rmse"] / 4
    assert max(rows[m]["pose_rmse"] for m in SMOOTHERS) < min(rows[m]["pose_rmse"] for m in FILTERS)


def test_smoothing_error_is_below_filtering_error_on_past_poses(lesson_run):
    """Lesson 6: the smoothers' errors are lower, most clearly early in the run."""
    _, data, estimates, _ = lesson_run
    errors = {m: se.metrics.position_errors(e, data) for m, e in estimates.items()}
    half = data.n_steps // 2
    for smoother in SMOOTHERS:
        for filt in FILTERS:
            assert errors[smoother][:half].mean() < errors[filt][:half].mean()
    assert errors["gauss-newton"][-1] < errors["ekf"][-1]


def test_a_filter_never_revises_its_past(lesson_run):
    """Lesson 6: 'its estimate of step 30 was reported at step 30 and is never revisited'."""
    world, data, estimates, _ = lesson_run
    early = se.EKFSLAM(world.model(), progress=False).run(data.truncate(100))
    assert np.allclose(early.poses, estimates["ekf"].poses[:100])
    assert np.allclose(early.pose_covs, estimates["ekf"].pose_covs[:100])


def _first_loop_closure(data, gap=40):
    first = {}
    for t, j in zip(data.obs_step, data.obs_landmark):
        if j in first and t - first[j] >= gap:
            return int(t)
        first.setdefault(j, t)
    raise AssertionError("no loop closure")


def test_loop_closure_moves_the_past_path_in_a_smoother(lesson_run):
    """Lesson 6: one more step of data moves past poses by up to metres; the pose sd collapses."""
    world, data, _, _ = lesson_run
    model = world.model()
    closure = _first_loop_closure(data)

    def smooth(upto):
        part = data.truncate(upto)
        return se.GaussNewtonSmoother(model, progress=False).run(part, initial=se.EKFSLAM(model, progress=False).run(part))

    before, after = smooth(closure), smooth(closure + 1)
    moved = np.linalg.norm(after.poses[:closure, :2] - before.poses[:closure, :2], axis=1)
    assert moved.max() > 1.0
    sd_before = np.sqrt(np.trace(before.pose_covs[closure - 1, :2, :2]))
    sd_after = np.sqrt(np.trace(after.pose_covs[closure - 1, :2, :2]))
    assert sd_after < sd_before / 2.5
    truth = data.true_poses[:closure, :2]
    assert np.linalg.norm(after.poses[:closure, :2] - truth, axis=1).mean() < \
        np.linalg.norm(before.poses[:closure, :2] - truth, axis=1).mean()


def test_gauss_newton_from_dead_reckoning_stalls(lesson_run):
    """Lesson 6: from dead reckoning Gauss-Newton settles in a wrong optimum; from the EKF it converges fast."""
    world, data, estimates, _ = lesson_run
    stalled = se.GaussNewtonSmoother(world.model(), max_iterations=300, progress=False).run(data)
    good = estimates["gauss-newton"]
    assert se.metrics.summary(stalled, data)["pose_rmse"] > 3 * se.metrics.summary(good, data)["pose_rmse"]
    assert good.info["iterations"] < 20


@pytest.mark.slow
def test_whose_uncertainty_is_honest():
    """Lesson 6's Monte Carlo (fast-mode size, 6 runs): Laplace and structured in band, mean-field and FastSLAM far above."""
    world = se.scenarios.circuit(150, 20, seed=2, motion_std=(0.1, 0.1, 0.02))
    n_runs = 6
    nees = {m: [] for m in METHODS}
    for run in range(n_runs):
        data = se.simulate(world, seed=100 + run)
        estimates, _ = se.compare(data, world.model(), METHODS, n_particles=200, fastslam_version=1, seed=run, progress=False)
        for method, est in estimates.items():
            nees[method].append(se.metrics.pose_nees(est, data))
    lo, hi = se.metrics.chi2_band(3, n_runs)
    mean = {m: np.mean(v, axis=0) for m, v in nees.items()}
    inside = {m: np.mean((v >= lo) & (v <= hi)) for m, v in mean.items()}
    assert inside["gauss-newton"] > 0.85 and inside["vi-structured"] > 0.85
    assert mean["ekf"].mean() < hi
    assert mean["vi-mean-field"].mean() > 10 * hi
    assert mean["fastslam"].mean() > 10 * hi


def test_a_wrong_model_makes_the_ekf_overconfident(seed_world, seed_data):
    """Lesson 6: with the seed's model the EKF's NEES is far above the single-run band; matched, inside it."""
    lo, hi = se.metrics.chi2_band(3)
    wrong = se.EKFSLAM(seed_world.model(), progress=False).run(seed_data)
    right = se.EKFSLAM(seed_world.model(matched=True), progress=False).run(seed_data)
    assert se.metrics.summary(wrong, seed_data)["nees"] > 10 * hi
    assert lo < se.metrics.summary(right, seed_data)["nees"] < hi
