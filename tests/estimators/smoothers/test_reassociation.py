"""Gauss-Newton with unknown association: started from EKF-SLAM's (JCBB) associations on a circuit
with clutter and missed detections, re-associated at its own estimate until nothing changes; it
repairs what the filter got wrong (twins, wrong pairings) and reaches the known-association answer."""
import numpy as np
import pytest

import slamedu as se
from slamedu import metrics
from slamedu.estimators.smoothers import reassociation


@pytest.fixture(scope="module")
def world(clutter_circuit):
    # conftest's clutter circuit: EKF-SLAM's ATE is ten times the known-association filter's; the smoother repairs its wrong pairings in two re-associations
    return clutter_circuit


@pytest.fixture(scope="module")
def runs(world):
    model, data = world
    known = data.with_true_identities()
    ekf = se.EKFSLAM(model, progress=False, association="jcbb").run(data)
    reference = se.GaussNewtonSmoother(model, progress=False).run(known, initial=se.EKFSLAM(model, progress=False).run(known))
    smoother = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=ekf)
    return {"ekf": ekf, "known": reference, "jcbb": smoother}


def test_reassociation_repairs_the_filters_associations(world, runs):
    model, data = world
    filtered = metrics.association_scores(runs["ekf"], data)
    smoothed = metrics.association_scores(runs["jcbb"], data)
    assert filtered["precision"] < 0.99  # the filter took wrong pairings ...
    assert smoothed["precision"] > filtered["precision"] and smoothed["precision"] >= 0.99  # ... repaired
    assert smoothed["recall"] >= filtered["recall"] and smoothed["n_spurious"] == 0
    ate = metrics.ate(runs["jcbb"], data)
    assert ate <= metrics.ate(runs["ekf"], data)
    assert ate <= 1.10 * metrics.ate(runs["known"], data.with_true_identities())  # the 10 % target


def test_the_rounds_converge_and_are_recorded(world, runs):
    model, data = world
    info = runs["jcbb"].info
    assert info.association_converged and info.association_changes[-1] == 0
    assert info.association_rounds == len(info.association_changes) <= 10
    assert info.association_strategy == "jcbb" and "associations unchanged" in info.stop_reason
    np.testing.assert_array_equal(info.start_association, runs["ekf"].info.association)
    assert info.association.shape == (data.n_obs,) and info.association.max() == runs["jcbb"].n_landmarks - 1
    assert runs["jcbb"].kind == "smoother" and runs["jcbb"].method == "Gauss-Newton (Laplace)"
    assert runs["known"].info.get("association") is None  # known association: no association record


def test_it_starts_from_its_own_filter_without_initial(world, runs):
    model, data = world
    alone = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data)
    np.testing.assert_array_equal(alone.info.association, runs["jcbb"].info.association)


def test_twins_merge_only_when_never_seen_together():
    landmarks = np.array([[0.0, 0.0], [0.05, 0.0], [5.0, 0.0]])
    covs = np.tile(1e-4 * np.eye(2), (3, 1, 1))
    noise = np.tile(1e-2 * np.eye(2), (3, 1, 1))
    obs_step = np.array([0, 1, 2, 3])
    apart = reassociation.twins(landmarks, covs, None, np.array([0, 1, 2, 0]), obs_step, 0.99, noise)
    np.testing.assert_array_equal(apart, [0, 0, 2])  # 1 into 0 (more sightings); 2 is far
    together = reassociation.twins(landmarks, covs, None, np.array([0, 1, 2, 0]), np.array([0, 0, 2, 3]), 0.99, noise)
    np.testing.assert_array_equal(together, [0, 1, 2])  # seen in one step: two landmarks


def test_bad_options_name_the_field(world):
    model, _ = world
    with pytest.raises(ValueError, match="association"):
        se.GaussNewtonSmoother(model, association="oracle")
    with pytest.raises(ValueError, match="association_loss"):
        se.GaussNewtonSmoother(model, association="jcbb", association_loss="gaussian")
    with pytest.raises(ValueError, match="max_association_rounds"):
        se.GaussNewtonSmoother(model, association="jcbb", max_association_rounds=0)
    with pytest.raises(TypeError, match="landmark_life"):
        se.GaussNewtonSmoother(model, association="jcbb", landmark_life=3)


def test_compare_runs_the_smoother_with_the_option(world):
    model, data = world
    assert "gauss-newton" in se.estimators.registry.names_for("jcbb")
    estimates, rows = se.compare(data, model, "ekf,gauss-newton", association="jcbb", progress=False)
    assert rows[-1]["label"] == "Gauss-Newton (Laplace)" and rows[-1]["association_precision"] >= 0.99
    assert rows[-1]["association_precision"] > rows[-2]["association_precision"]


def test_compare_starts_the_smoother_from_fastslams_associations(world):
    """initial='fastslam': the smoother re-associates from FastSLAM's associations and map (its row is the
    filter's own run, not a second one); with JCBB, which FastSLAM lacks, FastSLAM runs its own rule and the
    smoother re-associates by JCBB."""
    model, data = world
    options = se.estimators.registry.Options(n_particles=30, progress=False, association="nn")
    fast = se.estimators.registry.get("fastslam").build(model, options).run(data)
    estimates, rows = se.compare(data, model, "fastslam,gauss-newton", association="nn", initial="fastslam",
                                 n_particles=30, progress=False)
    np.testing.assert_allclose(estimates["fastslam"].poses, fast.poses, atol=1e-9)
    direct = se.GaussNewtonSmoother(model, progress=False, association="nn").run(data, initial=fast)
    np.testing.assert_allclose(estimates["gauss-newton"].poses, direct.poses, atol=1e-6)
    assert estimates["gauss-newton"].info["association"] is not None
    # JCBB for the smoother, FastSLAM's own per-particle rule for its start (it has no JCBB)
    estimates, _ = se.compare(data, model, "gauss-newton", association="jcbb", initial="fastslam", n_particles=30,
                              progress=False)
    direct = se.GaussNewtonSmoother(model, progress=False, association="jcbb").run(data, initial=fast)
    np.testing.assert_allclose(estimates["gauss-newton"].poses, direct.poses, atol=1e-6)


@pytest.mark.parametrize("family", ["mean-field", "structured"])
def test_the_variational_smoothers_reassociate_too(world, runs, family):
    model, data = world
    est = se.VariationalSmoother(model, family=family, progress=False, association="jcbb").run(data, initial=runs["ekf"])
    scores = metrics.association_scores(est, data)
    assert est.info.association_converged and est.info.association_changes[-1] == 0
    assert scores["precision"] > metrics.association_scores(runs["ekf"], data)["precision"]
    assert scores["precision"] >= 0.99 and scores["n_spurious"] == 0
    assert metrics.ate(est, data) <= 1.10 * metrics.ate(runs["known"], data.with_true_identities())
    assert "vi-structured" in se.estimators.registry.names_for("jcbb")
