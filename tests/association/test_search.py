"""The association room: compatibility against dense algebra, JCBB against the brute force,
nearest neighbour's failure that JCBB repairs."""
import numpy as np
import pytest

import slamedu as se
from slamedu.association import (StepProblem, best_by_enumeration, jcbb, joint_nis, jointly_compatible,
                                 nearest_neighbour, pairs_of)

SENSOR = se.RangeBearingSensor(0.5, 30.0, -np.pi / 2, np.pi / 2)
R = np.diag([0.1, 0.02]) ** 2


def random_problem(rng, n_landmarks=4, n_measurements=3, spread=2.0):
    """Landmarks close together ahead of an uncertain pose; some measured, some clutter."""
    pose = np.array([0.0, 0.0, 0.0])
    landmarks = np.array([8.0, 0.0]) + rng.normal(0, spread, (n_landmarks, 2))
    a = rng.normal(0, 1, (3 + 2 * n_landmarks,) * 2)
    cov = 0.02 * a @ a.T + np.diag(np.r_[0.3, 0.3, 0.01, np.full(2 * n_landmarks, 0.1)])
    truth = rng.multivariate_normal(np.r_[pose, landmarks.ravel()], cov)
    seen = rng.permutation(n_landmarks)[:n_measurements]
    z = SENSOR.h(truth[:3], truth[3:].reshape(-1, 2)[seen]) + rng.multivariate_normal(np.zeros(2), R, len(seen))
    clutter = rng.random(len(seen)) < 0.25
    z[clutter] = np.c_[rng.uniform(4, 12, clutter.sum()), rng.uniform(-0.6, 0.6, clutter.sum())]
    return StepProblem.linearise(SENSOR, pose, landmarks, cov, z, R)


def dense_jacobian(problem, pairs):
    n = problem.n_landmarks
    rows = []
    for i, j in pairs:
        h = np.zeros((2, 3 + 2 * n))
        h[:, :3] = problem.h_pose[i, j]
        h[:, 3 + 2 * j:5 + 2 * j] = problem.h_landmark[i, j]
        rows.append(h)
    return np.vstack(rows)


def test_the_innovation_covariances_are_the_dense_products():
    problem = random_problem(np.random.default_rng(0))
    pairs = np.array([[0, 1], [1, 3], [2, 0]])
    y, s = problem.joint(pairs)
    h = dense_jacobian(problem, pairs)
    np.testing.assert_allclose(s, h @ problem.cov @ h.T + np.kron(np.eye(3), R), rtol=1e-10, atol=1e-12)
    d2 = problem.individual()
    for i, j in pairs:
        assert d2[i, j] == pytest.approx(joint_nis(problem, [[i, j]]), rel=1e-9)
    # the sub-problem of some candidates: the same distances
    sub = problem.subset([3, 1])
    np.testing.assert_allclose(sub.individual(), d2[:, [3, 1]], rtol=1e-10)


@pytest.mark.parametrize("case", range(12))
def test_jcbb_finds_the_brute_forces_hypothesis(case):
    """On small random steps JCBB's hypothesis is the enumeration's: the most pairings, then the lowest D²."""
    rng = np.random.default_rng(100 + case)
    problem = random_problem(rng, n_landmarks=int(rng.integers(2, 5)), n_measurements=int(rng.integers(2, 4)))
    found, stats = jcbb(problem)
    expected = best_by_enumeration(problem)
    np.testing.assert_array_equal(found, expected)
    assert jointly_compatible(problem, found)
    assert stats["pairings"] == len(pairs_of(found))
    assert stats["nodes"] <= (problem.n_landmarks + 1) ** problem.n_measurements * 2


@pytest.mark.parametrize("case", range(6))
def test_jcbb_and_the_brute_force_agree_on_larger_steps(case):
    """Five landmarks, four measurements (6^4 = 1296 hypotheses), landmarks packed closer."""
    rng = np.random.default_rng(500 + case)
    problem = random_problem(rng, n_landmarks=5, n_measurements=4, spread=1.0)
    found, stats = jcbb(problem)
    np.testing.assert_array_equal(found, best_by_enumeration(problem))
    assert stats["nodes"] < 6 ** 4


def test_the_cases_are_not_trivial():
    """The random cases include steps where nearest neighbour and JCBB disagree, and steps with
    measurements left unpaired (else the comparison above would prove little)."""
    disagree = unpaired = 0
    for case in range(12):
        rng = np.random.default_rng(100 + case)
        problem = random_problem(rng, n_landmarks=int(rng.integers(2, 5)), n_measurements=int(rng.integers(2, 4)))
        found, _ = jcbb(problem)
        disagree += not np.array_equal(found, nearest_neighbour(problem))
        unpaired += np.any(found < 0)
    assert disagree >= 1 and unpaired >= 1


def test_nearest_neighbour_falls_for_a_shifted_pose_and_jcbb_does_not():
    """The car is 1 m left of where it believes (lateral sd 1 m). Seen from there, the three landmarks
    in a row 1 m apart each look one slot over: nearest neighbour pairs the measurements of B and C
    with A and B (each exactly where those are predicted) and leaves A's measurement unpaired (a twin of
    A to come); JCBB prefers the hypothesis that moves the pose once and explains all three."""
    pose = np.zeros(3)
    landmarks = np.array([[10.0, -1.0], [10.0, 0.0], [10.0, 1.0]])
    cov = np.diag(np.r_[0.05, 1.0, 1e-4, np.full(6, 1e-4)])
    true_pose = np.array([0.0, 1.0, 0.0])
    z = SENSOR.h(true_pose, landmarks)  # noise-free: A, B, C seen from the true pose
    problem = StepProblem.linearise(SENSOR, pose, landmarks, cov, z, R)
    nn = nearest_neighbour(problem)
    found, stats = jcbb(problem)
    np.testing.assert_array_equal(found, [0, 1, 2])
    np.testing.assert_array_equal(nn, [-1, 0, 1])
    assert stats["pairings"] == 3


def test_no_landmark_and_no_measurement():
    problem = StepProblem.linearise(SENSOR, np.zeros(3), np.zeros((0, 2)), np.eye(3), np.array([[5.0, 0.1]]), R)
    assert problem.individual().shape == (1, 0)
    np.testing.assert_array_equal(jcbb(problem)[0], [-1])
    np.testing.assert_array_equal(nearest_neighbour(problem), [-1])
    with pytest.raises(ValueError, match="gate"):
        jcbb(problem, gate=1.5)


def test_ambiguous_pairings_are_dropped():
    """Landmark 0 has two returns in its new-landmark gate and took one: neither is trusted. Measurement 2
    could be landmark 1 (paired) or landmark 2 (left without a measurement): dropped with the
    association gate given, kept without it."""
    from slamedu.association import unambiguous
    d2 = np.array([[1.0, 80.0, 90.0],
                   [11.0, 70.0, 60.0],   # unpaired, but inside landmark 0's new-landmark gate (13.8)
                   [50.0, 2.0, 8.0],     # paired with 1, but landmark 2 (free) is inside the gate (9.2)
                   [60.0, 40.0, 30.0]])  # far from all: unpaired, no rival
    assignment = np.array([0, -1, 1, -1])
    np.testing.assert_array_equal(unambiguous(assignment, d2, 13.8), [-1, -1, 1, -1])
    np.testing.assert_array_equal(unambiguous(assignment, d2, 13.8, 9.2), [-1, -1, -1, -1])
    clear = np.array([[1.0, 80.0], [60.0, 40.0], [50.0, 2.0]])  # no rival anywhere: all kept
    np.testing.assert_array_equal(unambiguous([0, -1, 1], clear, 13.8, 9.2), [0, -1, 1])
