"""The batched log joint of the variational smoother (:mod:`slamedu.estimators.variational.log_joint`): cut by
samples or by factors, the values and gradients are those of the whole batch through autograd, to rounding."""
import numpy as np
import pytest
import torch

import slamedu as se
from slamedu.estimators.variational.log_joint import log_joint_and_grad
from slamedu.factors import FactorGraph


def _graph(loss, wrap=True):
    world = se.scenarios.circuit(60, 12, seed=1)
    data = se.simulate(world, seed=1)
    return FactorGraph(world.model().replace(obs_loss=loss), data, wrap_residuals=wrap)


def _whole(graph, x):
    batch = torch.as_tensor(x, dtype=torch.float64).requires_grad_(True)
    value = graph.log_posterior_torch(batch)
    (gradient,) = torch.autograd.grad(value.sum(), batch)
    return value.detach().numpy(), gradient.numpy()


@pytest.mark.parametrize("loss, wrap", [("gaussian", True), ("cauchy", True), ("huber", False)])
@pytest.mark.parametrize("per_call", [10_000_000, 300, 120, 6])  # residuals per call: one, by samples, by factors
def test_by_samples_or_by_factors_is_the_whole_batch(loss, wrap, per_call):
    graph = _graph(loss, wrap)
    rng = np.random.default_rng(0)
    # spread enough that headings and bearings wrap and the robust losses leave their quadratic part
    x = graph.initial_guess() + rng.normal(0.0, 0.3, (6, graph.n_vars))
    expected_value, expected_grad = _whole(graph, x)
    assert graph.n_residuals == 290  # 300 residuals a call: one sample each; 120 and 6: by factors
    value, grad = log_joint_and_grad(graph, x, chunk_residuals=per_call)
    np.testing.assert_allclose(value, expected_value, rtol=1e-12)
    np.testing.assert_allclose(grad, expected_grad, rtol=1e-10, atol=1e-9 * np.abs(expected_grad).max())


def test_a_wrong_gradient_would_be_seen():
    """The comparison above can fail: a landmark gradient left out by the cut is caught."""
    graph = _graph("gaussian")
    x = graph.initial_guess() + np.random.default_rng(1).normal(0.0, 0.1, (2, graph.n_vars))
    _, expected = _whole(graph, x)
    _, grad = log_joint_and_grad(graph, x, chunk_residuals=10)
    split = 3 * graph.n_steps
    assert np.abs(grad[:, split:]).max() > 1.0  # the landmarks' part is not zero, so dropping it would show
    np.testing.assert_allclose(grad[:, split:], expected[:, split:], rtol=1e-10, atol=1e-9)
