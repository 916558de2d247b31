"""The textbook Gauss-Newton (slamedu.textbook.gauss_newton) minimises the fast smoother's objective
and reaches the fast GaussNewtonSmoother's optimum."""
import numpy as np
import pytest

import slamedu as se
from slamedu.factors import FactorGraph
from slamedu.textbook import ekf, gauss_newton


@pytest.fixture(scope="module")
def small_world():
    world = se.scenarios.circuit(60, 12, landmarks_in_view=4, seed=2)
    return world.model(), se.simulate(world, seed=0)


def test_the_residuals_and_jacobian_are_the_factor_graphs(small_world):
    model, data = small_world
    graph = FactorGraph(model, data)
    x0 = gauss_newton.initial_guess(data, model)
    np.testing.assert_allclose(x0, graph.initial_guess(), rtol=0, atol=1e-12)  # the fast smoother's start
    x = x0 + np.random.default_rng(0).normal(0.0, 0.1, len(x0))
    r, J = gauss_newton.residuals_and_jacobian(x, data, model)
    np.testing.assert_allclose(r, graph.residuals(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(J, graph.jacobian(x).toarray(), rtol=0, atol=1e-12)


def test_the_textbook_gauss_newton_reaches_the_fast_smoothers_optimum(small_world):
    """The fast smoother asked for a tight optimum (its defaults stop at a 1e-8 relative decrease, about
    1e-4 m here): the same poses and landmarks to 1e-6, the same objective."""
    model, data = small_world
    poses, landmarks, iterations = gauss_newton.gauss_newton(data, model)
    assert 1 < iterations < 50
    fast = se.GaussNewtonSmoother(model, tolerance=1e-13, gradient_tolerance=1e-7, progress=False).run(data)
    assert fast.info.converged
    np.testing.assert_allclose(poses[:, :2], fast.poses[:, :2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(se.wrap_angle(poses[:, 2] - fast.poses[:, 2]), 0.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(landmarks, fast.landmarks, rtol=0, atol=1e-6)
    objective = FactorGraph(model, data).objective(np.concatenate([poses.ravel(), landmarks.ravel()]))
    assert objective == pytest.approx(fast.info.objective, rel=1e-9)


def test_started_from_the_textbook_ekf_it_finds_the_same_optimum(small_world):
    model, data = small_world
    poses, _, landmarks, _ = ekf.ekf_slam(data, model)
    start = np.concatenate([poses.ravel(), landmarks.ravel()])
    from_ekf = gauss_newton.gauss_newton(data, model, x0=start)
    from_dead_reckoning = gauss_newton.gauss_newton(data, model)
    np.testing.assert_allclose(from_ekf[0][:, :2], from_dead_reckoning[0][:, :2], rtol=0, atol=1e-8)
    np.testing.assert_allclose(from_ekf[1], from_dead_reckoning[1], rtol=0, atol=1e-8)


def test_bad_input_names_the_field(small_world):
    model, data = small_world
    with pytest.raises(ValueError, match="x0: expected a vector of 3T \\+ 2M = 204"):
        gauss_newton.gauss_newton(data, model, x0=np.zeros(10))
    with pytest.raises(RuntimeError, match="max_iterations: Gauss-Newton did not converge in 1"):
        gauss_newton.gauss_newton(data, model, max_iterations=1)
    with pytest.raises(TypeError, match="model: expected a SlamModel"):
        gauss_newton.gauss_newton(data, "model")
