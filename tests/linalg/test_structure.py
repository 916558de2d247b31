"""The shared solver core: factorisation, solves, log-determinant, samples and selected inversion
against dense linear algebra; regularisation of ill-conditioned matrices instead of a crash."""
import numpy as np
import pytest
from scipy import sparse

import slamedu as se
from slamedu.linalg import NotPositiveDefinite, SlamStructure
from slamedu.factors import FactorGraph


@pytest.fixture(scope="module")
def problem():
    """A 37-step circuit with 6 landmarks: not a multiple of the super-block size, several sightings."""
    world = se.scenarios.circuit(60, 6, seed=3)
    data = se.simulate(world, seed=3).truncate(37)
    graph = FactorGraph(world.model(), data)
    information = graph.information(graph.initial_guess())
    structure = SlamStructure(data.n_steps, data.n_landmarks, data.obs_step, data.obs_landmark, block_poses=4)
    return data, information, structure


def _dense_blocks(cov, data):
    T, M = data.n_steps, data.n_landmarks
    t, j = np.arange(T), np.arange(M)
    poses = cov[:3 * T, :3 * T].reshape(T, 3, T, 3)
    cross = cov[:3 * T, 3 * T:].reshape(T, 3, M, 2)
    return (poses[t, :, t, :], poses[t[:-1], :, t[1:], :],
            cov[3 * T:, 3 * T:].reshape(M, 2, M, 2)[j, :, j, :], cross[data.obs_step, :, data.obs_landmark, :])


@pytest.mark.parametrize("method", ["schur", "dense"])
def test_factor_matches_dense_algebra(problem, method):
    data, information, structure = problem
    factor = structure.factorize(information, method=method)
    dense = information.toarray()
    cov = np.linalg.inv(dense)
    assert not factor.info["regularised"]
    assert factor.logdet() == pytest.approx(np.linalg.slogdet(dense)[1], rel=1e-10)
    rhs = np.random.default_rng(0).standard_normal((structure.n_vars, 8))
    # a few right-hand sides (the sparse B and banded solves) and many (the sweeps over V = L^{-1} B)
    for columns in (rhs[:, 0], rhs[:, :3], rhs):
        np.testing.assert_allclose(factor.solve(columns), cov @ columns, rtol=1e-7, atol=1e-10)
    root = factor.sample(np.eye(structure.n_vars)).T  # D D^T = Sigma for D = samples of the identity
    np.testing.assert_allclose(root @ root.T, cov, rtol=1e-6, atol=1e-10)
    blocks = factor.marginal_blocks()
    for got, want in zip((blocks.pose, blocks.pose_pair, blocks.landmark, blocks.pose_landmark),
                         _dense_blocks(cov, data)):
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-9 * np.abs(want).max())
    pose, landmark = factor.marginals()  # (the dense factor's by another route: equal to rounding)
    np.testing.assert_allclose(pose, blocks.pose, rtol=1e-7, atol=1e-12 * np.abs(blocks.pose).max())
    np.testing.assert_allclose(landmark, blocks.landmark, rtol=1e-7, atol=1e-12 * np.abs(blocks.landmark).max())


def test_a_shift_is_added_to_the_diagonal(problem):
    _, information, structure = problem
    shift = np.linspace(1.0, 2.0, structure.n_vars)
    factor = structure.factorize(information, shift=shift, method="schur")
    want = information.toarray() + np.diag(shift)
    assert factor.logdet() == pytest.approx(np.linalg.slogdet(want)[1], rel=1e-10)


def test_edge_sizes():
    """T = 1 and T = 2 (padding poses), and no landmarks at all."""
    for T, M in ((1, 2), (2, 1), (7, 0)):
        rng = np.random.default_rng(T)
        n = 3 * T + 2 * M
        pose_mask = np.kron(np.eye(T) + np.eye(T, k=1) + np.eye(T, k=-1), np.ones((3, 3)))
        mask = np.ones((n, n))
        mask[:3 * T, :3 * T] = pose_mask
        mask[3 * T:, 3 * T:] = np.kron(np.eye(M), np.ones((2, 2)))
        a = rng.standard_normal((n, n)) * mask
        matrix = a @ a.T * mask + n * np.eye(n)
        factor = SlamStructure(T, M).factorize(sparse.csr_matrix(matrix), method="schur")
        np.testing.assert_allclose(factor.solve(np.ones(n)), np.linalg.solve(matrix, np.ones(n)), rtol=1e-9)
        assert factor.logdet() == pytest.approx(np.linalg.slogdet(matrix)[1], rel=1e-10)


def _singular_landmark(information, data, j, relative):
    """The information with landmark j's block set so that its Schur complement is ``relative`` x its
    size (0: singular in exact arithmetic; negative: indefinite)."""
    dense = information.toarray()
    T = data.n_steps
    idx = 3 * T + 2 * j + np.arange(2)
    rest = np.setdiff1d(np.arange(len(dense)), idx)
    b = dense[np.ix_(rest, idx)]
    explained = b.T @ np.linalg.solve(dense[np.ix_(rest, rest)], b)
    dense[np.ix_(idx, idx)] = explained + relative * np.abs(explained).max() * np.eye(2)
    return sparse.csr_matrix(dense)


@pytest.mark.parametrize("method", ["schur", "dense"])
@pytest.mark.parametrize("relative", [-1e-13, -1e-8])
def test_a_landmark_the_data_barely_constrain_is_regularised_not_a_crash(problem, method, relative):
    """Issue 11: "the landmark Schur complement is not positive definite" becomes a regularised factor
    (the negative eigenvalue is rounding in S = C - V^T V, judged against C's diagonal, not S's size)."""
    data, information, structure = problem
    j = int(data.obs_landmark[0])
    bad = _singular_landmark(information, data, j=j, relative=relative)
    factor = structure.factorize(bad, method=method)
    assert factor.info["regularised"] and factor.info["schur_clipped"] >= 1
    assert "eigenvalue" in factor.info["message"]
    pose, landmark = factor.marginals()
    assert np.all(np.isfinite(pose)) and np.all(np.isfinite(landmark))
    assert np.all(np.linalg.eigvalsh(landmark) > 0)
    # the barely constrained landmark is reported as very uncertain
    good = structure.factorize(information, method=method).marginals()[1]
    assert np.trace(landmark[j]) > 1e6 * np.trace(good[j])


def test_a_pose_without_heading_information_is_regularised(problem):
    """An exactly singular pose chain: the banded Cholesky fails, a relative jitter fixes it and says where."""
    data, information, structure = problem
    dense = information.toarray()
    k = 3 * 20 + 2  # the heading of pose 20
    dense[k, :] = dense[:, k] = 0.0
    factor = structure.factorize(sparse.csr_matrix(dense), method="schur")
    assert factor.info["regularised"] and factor.info["pose_jitter"] > 0
    assert "pose 20" in factor.info["message"]
    assert np.all(np.isfinite(factor.marginals()[0]))


def test_bad_matrices_are_refused(problem):
    data, information, structure = problem
    n, T = structure.n_vars, data.n_steps
    with pytest.raises(NotPositiveDefinite):
        structure.factorize(-sparse.eye(n), method="schur")
    with pytest.raises(NotPositiveDefinite):
        structure.factorize(_singular_landmark(information, data, j=int(data.obs_landmark[0]), relative=-1.0), method="schur")
    tied = sparse.lil_matrix(sparse.eye(n))
    tied[0, 3 * (T - 1)] = tied[3 * (T - 1), 0] = 0.1
    with pytest.raises(ValueError, match="block-tridiagonal"):
        structure.factorize(tied)
    with pytest.raises(ValueError, match="shape"):
        structure.factorize(sparse.eye(n + 1))
    with pytest.raises(ValueError, match="non-finite"):
        structure.factorize(sparse.diags(np.full(n, np.nan)))
    with pytest.raises(TypeError, match="information"):
        structure.factorize("H")
    with pytest.raises(ValueError, match="method"):
        structure.factorize(information, method="cholmod")


def test_strict_mode_refuses_instead_of_regularising(problem):
    """For an estimated precision whose caller has a fallback (the variational curvature)."""
    from slamedu.estimators.variational.precision import SlamPrecision

    data, information, structure = problem
    bad = _singular_landmark(information, data, j=int(data.obs_landmark[0]), relative=-1e-13)
    for method in ("schur", "dense"):
        with pytest.raises(NotPositiveDefinite):
            structure.factorize(bad, method=method, regularise=False)
    with pytest.raises(NotPositiveDefinite):
        SlamPrecision(bad, data.n_steps, data.n_landmarks)
    assert SlamPrecision(bad, data.n_steps, data.n_landmarks, regularise=True).info["regularised"]


@pytest.mark.parametrize("loss", ["gaussian", "cauchy"])
def test_blocks_assembled_into_the_factor_are_the_sparse_matrix(loss):
    """Gauss-Newton's path: J^T J summed factor by factor straight into the factorisation's storage
    equals factorising the sparse J^T J, with a landmark measured twice from one pose (the entries
    summed) and landmarks never observed (the prior only)."""
    import dataclasses

    world = se.scenarios.circuit(60, 9, seed=3)
    data = se.simulate(world, seed=3)
    fields = {k: getattr(data, k) for k in ("start_pose", "controls", "obs_step", "obs_landmark", "obs_z", "n_landmarks")}
    twice = np.sort(np.concatenate([np.arange(data.n_obs), [0, 5]]))  # observations 0 and 5 measured twice
    fields.update(obs_step=data.obs_step[twice], obs_landmark=data.obs_landmark[twice], obs_z=data.obs_z[twice],
                  n_landmarks=data.n_landmarks + 2)  # and two landmarks nobody sees
    data = se.Dataset(**fields)
    assert data.obs_repeat.max() >= 1
    model = dataclasses.replace(world.model(), obs_loss=loss, n_landmarks=data.n_landmarks)
    graph = FactorGraph(model, data)
    x = graph.initial_guess() + np.random.default_rng(2).normal(0, 0.05, graph.n_vars)
    structure = SlamStructure(data.n_steps, data.n_landmarks, data.obs_step, data.obs_landmark, block_poses=4)
    _, residuals, jacobian = graph.linearise(x)
    reference = structure.factorize((jacobian.T @ jacobian).tocsr(), method="schur")
    assembled = structure.factorize_blocks(*graph.information_blocks(x), graph.prior_scale ** 2)
    rhs = np.random.default_rng(0).standard_normal((structure.n_vars, 6))
    for columns in (rhs[:, 0], rhs):
        want = reference.solve(columns)  # equal to rounding at the solution's scale (its largest entry is ~2e4)
        np.testing.assert_allclose(assembled.solve(columns), want, rtol=1e-9, atol=1e-13 * np.abs(want).max())
    assert assembled.logdet() == pytest.approx(reference.logdet(), rel=1e-12)
    np.testing.assert_allclose(assembled.marginals()[0], reference.marginals()[0], rtol=1e-9, atol=1e-14)
