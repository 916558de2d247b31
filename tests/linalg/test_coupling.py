"""V = L^{-1} B in row chunks, each with the landmark columns it carries (slamedu/linalg/coupling.py), at a
size where the chunks drop columns: the factor's solves, samples, log-determinant and marginal blocks equal
dense linear algebra, also across a stretch with no observation (empty chunks that W spreads back into)."""
import numpy as np
import pytest

import slamedu as se
from slamedu.factors import FactorGraph
from slamedu.linalg import SlamStructure


def _blind_stretch(data, lo, hi):
    """``data`` without the observations of steps lo..hi-1."""
    keep = (data.obs_step < lo) | (data.obs_step >= hi)
    fields = {k: getattr(data, k) for k in ("start_pose", "controls", "n_landmarks", "true_poses", "true_landmarks")}
    fields.update(obs_step=data.obs_step[keep], obs_landmark=data.obs_landmark[keep], obs_z=data.obs_z[keep])
    return se.Dataset(**fields)


@pytest.fixture(scope="module", params=["whole", "blind"])
def problem(request):
    """360 steps, 400 landmarks (about 160 steps a lap): 45 super-blocks of 8 poses, in several chunks."""
    world = se.scenarios.circuit(360, 400, seed=1)
    data = se.simulate(world, seed=1)
    if request.param == "blind":
        data = _blind_stretch(data, 150, 230)
    graph = FactorGraph(world.model(), data)
    information = graph.information(np.concatenate([data.true_poses.ravel(), data.true_landmarks.ravel()]))
    structure = SlamStructure(data.n_steps, data.n_landmarks, data.obs_step, data.obs_landmark)
    return data, information, structure


def test_chunks_drop_columns_and_match_dense_algebra(problem):
    data, information, structure = problem
    factor = structure.factorize(information, method="schur")
    v = factor._v
    assert len(v.chunks) > 3
    assert v.stored < 0.6 * structure.n_padded * v.n_cols  # the chunks carry fewer columns than the dense V
    dense = information.toarray()
    cov = np.linalg.inv(dense)
    assert factor.logdet() == pytest.approx(np.linalg.slogdet(dense)[1], rel=1e-10)
    rhs = np.random.default_rng(0).standard_normal((structure.n_vars, 8))
    want = cov @ rhs
    np.testing.assert_allclose(factor.solve(rhs), want, rtol=1e-7, atol=1e-10 * np.abs(want).max())
    root = factor.sample(np.eye(structure.n_vars)).T  # D D^T = Sigma
    np.testing.assert_allclose(root @ root.T, cov, rtol=1e-6, atol=1e-10 * np.abs(cov).max())
    T, M = data.n_steps, data.n_landmarks
    t, j = np.arange(T), np.arange(M)
    poses = cov[:3 * T, :3 * T].reshape(T, 3, T, 3)
    cross = cov[:3 * T, 3 * T:].reshape(T, 3, M, 2)
    blocks = factor.marginal_blocks()
    for got, expected in zip((blocks.pose, blocks.pose_pair, blocks.landmark, blocks.pose_landmark),
                             (poses[t, :, t, :], poses[t[:-1], :, t[1:], :],
                              cov[3 * T:, 3 * T:].reshape(M, 2, M, 2)[j, :, j, :],
                              cross[data.obs_step, :, data.obs_landmark, :])):
        np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_the_assembled_factor_drops_the_same_columns(problem):
    """Gauss-Newton's path (blocks summed into the factor) gives the same chunks as the sparse matrix's."""
    data, information, structure = problem
    graph = FactorGraph(se.scenarios.circuit(360, 400, seed=1).model(), data)
    x = np.concatenate([data.true_poses.ravel(), data.true_landmarks.ravel()])
    assembled = structure.factorize_blocks(*graph.information_blocks(x), graph.prior_scale ** 2)
    reference = structure.factorize(information, method="schur")
    assert assembled._v.stored == reference._v.stored
    np.testing.assert_allclose(assembled.marginals()[0], reference.marginals()[0], rtol=1e-8,
                               atol=1e-12 * np.abs(reference.marginals()[0]).max())
