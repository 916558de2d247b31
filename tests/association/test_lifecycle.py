"""The new-landmark rule and the landmarks' life cycle (tentative, confirmed, deleted)."""
import numpy as np
import pytest

import slamedu as se
from slamedu.association import LifeCycle, Tracks, chi2_threshold, expected_in_view, new_landmarks
from slamedu.association.lifecycle import CONFIRMED, DELETED, TENTATIVE

SENSOR = se.RangeBearingSensor(0.5, 30.0, -np.pi / 2, np.pi / 2)


def test_a_measurement_starts_a_landmark_only_far_from_every_one():
    """Between the association gate and the new-landmark gate lies the ambiguous band: used for nothing."""
    gate, new = chi2_threshold(0.99, 2), chi2_threshold(0.999, 2)
    d2 = np.array([[1.0, 50.0],            # associated
                   [0.5 * (gate + new), 60.0],  # ambiguous: too far to be it, too close to be another
                   [new + 1.0, 70.0],      # far from both: a new landmark
                   [np.inf, np.inf]])      # no landmark reachable
    assignment = np.array([0, -1, -1, -1])
    np.testing.assert_array_equal(new_landmarks(d2, assignment, 0.999), [False, False, True, True])
    # with no landmark mapped, every unassociated measurement starts one
    np.testing.assert_array_equal(new_landmarks(np.zeros((2, 0)), [-1, -1]), [True, True])


def test_tentative_until_seen_enough_deleted_when_missed_in_view():
    tracks = Tracks(LifeCycle(confirm_after=3, delete_after_misses=2))
    a, b, c = tracks.start(3)
    assert list(tracks.status) == [TENTATIVE] * 3 and list(tracks.hits) == [1, 1, 1]
    tracks.seen([a, b])
    tracks.seen([a])
    assert tracks.status[a] == CONFIRMED and tracks.status[b] == TENTATIVE
    assert list(tracks.missed([c])) == []  # one miss: still a chance
    np.testing.assert_array_equal(tracks.missed([a, b, c]), [c])  # c out of chances; a confirmed, b on one miss
    assert tracks.status[c] == DELETED
    np.testing.assert_array_equal(tracks.missed([a, a]), [])  # confirmed landmarks are kept
    np.testing.assert_array_equal(tracks.missed([b]), [b])
    np.testing.assert_array_equal(tracks.confirmed, [a])
    # confirm_after=1: a landmark is confirmed at its first sighting
    assert Tracks(LifeCycle(confirm_after=1)).start(1).tolist() == [0]


def test_expected_in_view_keeps_a_margin_inside_the_field_of_view():
    pose = np.zeros(3)
    landmarks = np.array([[10.0, 0.0],     # straight ahead
                          [-10.0, 0.0],    # behind
                          [40.0, 0.0],     # beyond the range
                          [29.5, 0.0],     # inside the range, but in the margin at its edge
                          [0.1, 10.0]])    # at the edge of the field of view (bearing ~ pi/2)
    np.testing.assert_array_equal(expected_in_view(SENSOR, pose, landmarks, 0.1), [True, False, False, False, False])
    np.testing.assert_array_equal(expected_in_view(SENSOR, pose, landmarks, 0.0)[:4], [True, False, False, True])


@pytest.mark.parametrize("field, value", [("confirm_after", 0), ("delete_after_misses", -1),
                                          ("new_landmark_gate", 1.0), ("view_margin", 0.5)])
def test_bad_rules_name_their_field(field, value):
    with pytest.raises(ValueError, match=field):
        LifeCycle(**{field: value})


def test_a_merged_landmark_hands_its_sightings_and_measurements_to_its_twin():
    tracks = Tracks(LifeCycle(confirm_after=3))
    tracks.start(3)  # 0, 1, 2: tentative, one sighting each
    tracks.seen([0])
    tracks.merge(0, 1)  # 0 takes 1's sighting: three, confirmed
    assert tracks.status.tolist() == [CONFIRMED, DELETED, TENTATIVE] and tracks.hits[0] == 3
    tracks.merge(2, 0)  # chains resolve to the last survivor
    assert tracks.resolve([0, 1, 2, -1]).tolist() == [2, 2, 2, -1]
    assert tracks.status[2] == CONFIRMED and tracks.confirmed.tolist() == [2]
