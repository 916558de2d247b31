"""One linearisation of each factor: the copies kept for speed are pinned to the factor graph's.

:class:`~slamedu.FactorGraph` is the objective both smoothers minimise (its numpy residuals, the
torch ones and the Jacobians). The variational expectations evaluate the same factors batched over
cubature points, in torch, with their own code for speed; the fixed-lag window's copy is pinned by
``tests/estimators/smoothers/test_fixed_lag.py::test_a_lag_past_the_run_is_the_gauss_newton_smoother``.
"""
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import slamedu as se
from slamedu.estimators.variational.expectations import FactorExpectations


@pytest.fixture(scope="module")
def graph_and_x():
    world = se.scenarios.circuit(40, 8, seed=3)
    data = se.simulate(world, seed=3)
    graph = se.FactorGraph(world.model(), data)
    rng = np.random.default_rng(0)
    x = graph.initial_guess() + rng.normal(scale=0.05, size=graph.n_vars)
    return graph, x


def test_numpy_and_torch_residuals_are_one_function(graph_and_x):
    graph, x = graph_and_x
    torch_residuals = graph.residuals_torch(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(torch_residuals, graph.residuals(x), rtol=0, atol=1e-12)


def test_the_expectations_at_a_vanishing_covariance_are_the_factor_graph(graph_and_x):
    """As q's covariance shrinks to nothing, E_q[phi], E_q[grad phi] and E_q[J^T J] of the variational
    expectations become the factor graph's objective, gradient J^T r and Gauss-Newton matrix at the mean:
    the same residuals and Jacobians, written once in the model and composed alike."""
    graph, x = graph_and_x
    T, M, K = graph.n_steps, graph.n_landmarks, graph.n_obs
    tiny = 1e-14
    blocks = SimpleNamespace(pose=np.tile(tiny * np.eye(3), (T, 1, 1)), pair=np.zeros((T - 1, 3, 3)),
                             landmark=np.tile(tiny * np.eye(2), (M, 1, 1)), cross=np.zeros((K, 3, 2)))
    stats = FactorExpectations(graph).evaluate(x, blocks)
    objective, residuals, jacobian = graph.linearise(x)
    assert stats.expected_phi == pytest.approx(objective, rel=1e-9)
    np.testing.assert_allclose(stats.grad, jacobian.T @ residuals, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(stats.gauss_newton.toarray(), (jacobian.T @ jacobian).toarray(), rtol=1e-6, atol=1e-6)
