"""The association metrics on a hand-made estimate: the map matched to the truth, a twin, a
spurious landmark, clutter associated and a measurement left out."""
import numpy as np
import pytest

import slamedu as se
from slamedu import metrics


@pytest.fixture(scope="module")
def data():
    return se.simulate(se.scenarios.seed(), seed=0).without_identities()


def estimate_with(data, landmarks, association):
    n = len(landmarks)
    return se.Estimate(poses=data.true_poses, pose_covs=np.tile(np.eye(3), (data.n_steps, 1, 1)),
                       landmarks=landmarks, landmark_covs=np.tile(np.eye(2), (n, 1, 1)), method="hand", kind="filter",
                       info={"association": np.asarray(association)})


def test_a_permuted_map_is_matched_back_to_the_truth(data):
    truth = data.true_association
    order = np.random.default_rng(0).permutation(data.n_landmarks)  # estimate landmark e is true order[e]
    inverse = np.argsort(order)
    est = estimate_with(data, data.true_landmarks[order] + 0.1, inverse[truth])
    np.testing.assert_array_equal(metrics.matched_landmarks(est, data), order)
    scores = metrics.association_scores(est, data)
    assert scores == {"precision": 1.0, "recall": 1.0, "n_mapped": data.n_landmarks, "n_spurious": 0, "n_missed": 0}
    observed = data.landmark_observed
    np.testing.assert_allclose(metrics.landmark_errors(est, data)[observed], np.hypot(0.1, 0.1))


def test_twins_spurious_landmarks_and_missed_ones_are_counted(data):
    truth = data.true_association.copy()
    mine = truth.copy()
    first = np.flatnonzero(truth == 0)
    mine[first[: len(first) // 3]] = data.n_landmarks  # a twin of landmark 0 takes a third of its measurements
    mine[truth == 1] = -1  # landmark 1 never mapped: missed
    wrong = np.flatnonzero(truth == 2)[:2]
    mine[wrong] = 3  # two of landmark 2's measurements given to landmark 3
    est = estimate_with(data, np.vstack([data.true_landmarks, [[100.0, 100.0]]]), mine)
    scores = metrics.association_scores(est, data)
    n_real = len(truth)
    correct = n_real - len(first) // 3 - np.sum(truth == 1) - 2
    associated = n_real - np.sum(truth == 1)
    assert scores["precision"] == pytest.approx(correct / associated)
    assert scores["recall"] == pytest.approx(correct / n_real)
    assert scores["n_spurious"] == 1 and scores["n_missed"] == 1
    assert scores["n_mapped"] == int(data.landmark_observed.sum())  # minus landmark 1, plus the twin
    assert np.isnan(metrics.landmark_errors(est, data)[1])


def test_association_metrics_need_the_truth(data):
    blind = se.Dataset(**{**{f: getattr(data, f) for f in data.__dataclass_fields__}, "true_obs_landmark": None})
    est = estimate_with(data, data.true_landmarks, data.true_association)
    with pytest.raises(ValueError, match="true_obs_landmark"):
        metrics.association_scores(est, blind)
