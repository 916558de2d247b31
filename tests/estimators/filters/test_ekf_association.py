"""EKF-SLAM that is not told who is who: nearest neighbour and JCBB on a world with clutter and
missed detections; the estimators with known association refuse such data, naming the field."""
import numpy as np
import pytest

import slamedu as se
from slamedu import metrics


@pytest.fixture(scope="module")
def world():
    scenario = se.scenarios.circuit(200, 20, seed=2)
    data = se.simulate(scenario, seed=2, identities=False, detection_probability=0.9, clutter_rate=0.5)
    return scenario.model(), data


@pytest.fixture(scope="module")
def runs(world):
    model, data = world
    known = se.EKFSLAM(model, progress=False).run(data.with_true_identities())
    runs = {"known": known, **{a: se.EKFSLAM(model, progress=False, association=a).run(data) for a in ("nn", "jcbb")}}
    runs["nn-ambiguous"] = se.EKFSLAM(model, progress=False, association="nn", drop_ambiguous=False).run(data)
    return runs


def test_jcbb_finds_who_is_who_and_keeps_the_known_filters_path(world, runs):
    model, data = world
    assert data.n_unidentified == data.n_obs and np.any(data.true_association < 0)  # no identities, some clutter
    scores = metrics.association_scores(runs["jcbb"], data)
    assert scores["precision"] >= 0.99 and scores["recall"] >= 0.95
    assert scores["n_spurious"] == 0 and scores["n_missed"] == 0  # the clutter did not grow the map
    assert metrics.ate(runs["jcbb"], data) <= 1.15 * metrics.ate(runs["known"], data)
    # nearest neighbour, keeping the pairings whose landmark has a second return in its gate, grows twins
    nn = metrics.association_scores(runs["nn-ambiguous"], data)
    assert nn["precision"] < scores["precision"] - 0.05 and nn["n_spurious"] > 0


def test_the_estimate_carries_its_own_map_and_association(world, runs):
    model, data = world
    est = runs["jcbb"]
    info = est.info
    assert info.association.shape == (data.n_obs,) and info.association.max() < est.n_landmarks
    assert info.n_started == info.n_deleted + info.n_tentative + est.n_landmarks
    assert info.jcbb_nodes.shape == (data.n_steps,) and info.jcbb_nodes.max() > 0
    assert runs["nn"].info.jcbb_nodes is None
    # the map matched to the true landmarks before its error is measured
    errors = metrics.landmark_errors(est, data)
    assert errors.shape == (data.n_landmarks,) and np.nanmax(errors) < 2.0
    assert np.count_nonzero(np.isfinite(errors)) == est.n_landmarks
    row = metrics.summary(est, data)
    assert row["association_precision"] == pytest.approx(metrics.association_scores(est, data)["precision"])
    assert "association_precision" not in metrics.summary(runs["known"], data.with_true_identities())


def test_the_known_filters_association_scores_are_perfect(world, runs):
    _, data = world
    known = data.with_true_identities()
    scores = metrics.association_scores(runs["known"], known)
    assert scores["precision"] == 1.0 and scores["recall"] == 1.0 and scores["n_spurious"] == 0


def test_batch_updates_associate_too(world, runs):
    model, data = world
    batch = se.EKFSLAM(model, progress=False, association="jcbb", update="batch").run(data)
    assert metrics.association_scores(batch, data)["precision"] >= 0.99
    assert metrics.ate(batch, data) == pytest.approx(metrics.ate(runs["jcbb"], data), rel=0.1)


@pytest.mark.parametrize("make", [
    lambda m: se.EKFSLAM(m, progress=False),
    lambda m: se.FastSLAM(m, n_particles=5, progress=False),
    lambda m: se.GaussNewtonSmoother(m, progress=False),
], ids=["ekf", "fastslam", "gauss-newton"])
def test_known_association_refuses_data_without_identities(world, make):
    model, data = world
    with pytest.raises(ValueError, match=r"obs_landmark.*association='jcbb'"):
        make(model).run(data)


def test_compare_takes_the_association_option(world):
    model, data = world
    estimates, rows = se.compare(data, model, "ekf", association="jcbb", progress=False)
    assert list(estimates) == ["ekf"] and "ekf" in se.estimators.registry.names_for("jcbb")
    assert rows[-1]["association_precision"] >= 0.99 and rows[-1]["label"] == "EKF-SLAM"
    with pytest.raises(ValueError, match=r"obs_landmark.*association='jcbb'"):
        se.compare(data, model, methods="ekf", progress=False)
    with pytest.raises(ValueError, match="association: fastslam"):
        se.compare(data, model, methods="ekf,fastslam", association="jcbb", progress=False)
    with pytest.raises(ValueError, match="association"):
        se.estimators.registry.Options(association="oracle")


def test_merge_gate_merges_the_twins_a_narrow_new_landmark_gate_grows(world):
    """A new-landmark gate inside the spread of a re-sighting starts twins; merge_gate conditions each on
    its twin (m_i = m_j) and drops one: fewer spurious landmarks, better association and path."""
    model, data = world
    narrow = dict(progress=False, association="jcbb", association_gate=0.5,
                  landmark_life=se.association.LifeCycle(new_landmark_gate=0.6))
    twins = se.EKFSLAM(model, **narrow).run(data)
    merged = se.EKFSLAM(model, merge_gate=0.99, **narrow).run(data)
    assert twins.info.n_merged == 0 and merged.info.n_merged > 10
    before, after = metrics.association_scores(twins, data), metrics.association_scores(merged, data)
    assert after["precision"] > before["precision"] + 0.1 and after["n_spurious"] < before["n_spurious"]
    assert metrics.ate(merged, data) < 0.5 * metrics.ate(twins, data)
    association = merged.info.association
    assert association.max() < merged.n_landmarks and np.all(np.isfinite(merged.landmarks))
    # on this world the default filter starts no twins: merging changes nothing
    plain = se.EKFSLAM(model, progress=False, association="jcbb", merge_gate=0.99).run(data)
    assert plain.info.n_merged == 0
    with pytest.raises(ValueError, match="merge_gate"):
        se.EKFSLAM(model, association="jcbb", merge_gate=1.5)
